"""``harness reproduce``: the stages, their content keys, and (slow) the whole pipeline at
tiny sizes: a second call is a no-op that changes no hash, an interrupted call resumes."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.cli import main
from harness.pipeline import reproduce as rp


def test_dry_run_lists_every_stage_with_its_commands_defaults(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--dry-run"]) == 0
    text = capsys.readouterr().out
    for stage in rp.STAGES:
        assert f"] {stage.name}: harness " in text
    # the commands carry nothing but the paths that chain them (their own defaults otherwise)
    assert f"harness collect --motions {tmp_path}/r/motions --out {tmp_path}/r/physgt --workers 2\n" in text
    assert "harness train --method mind --config cpu --data" in text
    assert not (tmp_path / "r" / rp.RECORD).exists()  # a dry run writes nothing


def test_stage_keys_follow_config_and_inputs_not_the_output_directory():
    stage = next(s for s in rp.STAGES if s.name == "mind")
    a, b = Path("/x/runs"), Path("/y/elsewhere")
    key_a = rp._key(stage, stage.argv(a, 2), a, {"physgt": "h1"})
    assert key_a == rp._key(stage, stage.argv(b, 2), b, {"physgt": "h1"})
    assert key_a != rp._key(stage, stage.argv(a, 2), a, {"physgt": "h2"})
    assert key_a != rp._key(stage, stage.argv(a, 2) + ["--set", "iters=10"], a, {"physgt": "h1"})
    collect = next(s for s in rp.STAGES if s.name == "physgt")
    k1 = rp._key(collect, collect.argv(a, 1), a, {"motions": "m"})
    assert k1 == rp._key(collect, collect.argv(a, 2), a, {"motions": "m"})  # workers change nothing
    assert k1 != rp._key(collect, collect.argv(a, 2) + ["--rewind", "0"], a, {"motions": "m"})


def test_bad_stage_names_and_profiles_are_refused(tmp_path, capsys):
    assert _exit_code(["reproduce", "--out", str(tmp_path), "--from", "nope"]) == 2
    with pytest.raises(ValueError, match="comes after"):
        rp.reproduce(tmp_path, start="run_mind", until="motions", dry_run=True)
    with pytest.raises(ValueError, match="does not record"):
        rp.reproduce(tmp_path, start="evaluator", until="evaluator")


def _exit_code(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _hashes(out: Path) -> dict:
    record = json.loads((out / rp.RECORD).read_text())
    return {k: v["output_hash"] for k, v in record["stages"].items()}


@pytest.mark.slow
def test_smoke_pipeline_end_to_end_second_call_is_a_no_op(tmp_path):
    out = tmp_path / "runs"
    cmd = [
        sys.executable,
        "-m",
        "harness.cli",
        "reproduce",
        "--profile",
        "smoke",
        "--out",
        str(out),
        "--quiet",
    ]
    subprocess.run(cmd, check=True)
    first = _hashes(out)
    assert set(first) == set(rp.NAMES)
    summary = json.loads((out / "run" / "mind" / "summary.json").read_text())
    assert summary["protocol"]["reps"] == 2 and "top3" in summary["metrics"]
    # the tables stage adopts every training and run (the smoke profile is the comparison
    # sweep's): only the Phys-GT row's physics and the stand-still row (no training) are computed
    tables = json.loads((out / "tables" / "smoke" / "comparison.json").read_text())
    assert tables["ran"] == 2 and len(tables["adopted"]) == 9
    assert "| MIND |" in (out / "tables" / "smoke" / "comparison.md").read_text()
    t0 = time.perf_counter()
    log = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    assert time.perf_counter() - t0 < 60
    assert log.count("up to date") == len(rp.STAGES)
    assert _hashes(out) == first


@pytest.mark.slow
def test_smoke_pipeline_interrupted_then_resumed_gives_the_same_hashes(tmp_path):
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    base = [sys.executable, "-m", "harness.cli", "reproduce", "--profile", "smoke", "--quiet"]
    subprocess.run([*base, "--out", str(whole)], check=True)
    # interrupt during the collection, then resume
    proc = subprocess.Popen([*base, "--out", str(cut)], start_new_session=True)
    deadline = time.time() + 600
    episodes = cut / "physgt" / "episodes"
    while time.time() < deadline and not (episodes.is_dir() and len(list(episodes.glob("*.npz"))) >= 20):
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (cut / "physgt" / "manifest.json").exists()
    subprocess.run([*base, "--out", str(cut)], check=True)
    assert _hashes(cut) == _hashes(whole)


def test_tables_hash_follows_the_values_not_the_machines_speed(tmp_path):
    table = tmp_path / "tables" / "cpu" / "physics_comparison.csv"
    table.parent.mkdir(parents=True)
    head = (
        "row,seeds,jerk_mm_per_frame3_mean,jerk_mm_per_frame3_ci,real_time_factor_mean,real_time_factor_ci\n"
    )
    table.write_text(head + "MIND,1,3.05,0.20,7.867,\n")
    first = rp._tables_hash(tmp_path)
    table.write_text(head + "MIND,1,3.05,0.20,5.780,\n")  # the same rollouts timed on a busier machine
    assert rp._tables_hash(tmp_path) == first
    table.write_text(head + "MIND,1,3.06,0.20,7.867,\n")
    assert rp._tables_hash(tmp_path) != first


def test_a_run_stage_s_key_holds_no_pushes_unless_it_is_pushed():
    """``--perturb`` came after the pipeline's run stages: a run without pushes keys as before
    (its options without the field), so an existing pipeline's runs stay current."""
    argv = ["run", "--method", "mind", "--ckpt", "runs/mind/cpu/model.pt", "--evaluator", "runs/evaluator"]
    assert "perturb" not in rp.run_config(argv)["options"]
    pushed = rp.run_config([*argv, "--perturb", "push:dv=0.1,every=2"])["options"]
    assert pushed["perturb"] == "push:dv=0.1,every=2"
