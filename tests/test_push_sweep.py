"""The comparison sweep's reference rows and pushes: the stand-still row runs without a
training, a profile's ``perturb`` adds a push run per row (the expert's for Phys-GT), and the
physics table gets their "falls under pushes" column."""

from __future__ import annotations

import json

import pytest

from harness.cli import main
from harness.pipeline.sweep import _chains, plan
from harness.pipeline.sweep_file import read_sweep
from harness.pipeline.tables import render
from tests.test_sweep import SWEEPS, _args, ready  # noqa: F401 (the fixture)

SPEC = "push:dv=0.5,every=2"


def _with_pushes(tmp_path, spec: str = SPEC):
    path = tmp_path / "comparison.toml"
    text = open(f"{SWEEPS}/comparison.toml").read()
    path.write_text(
        text.replace(
            "[profiles.smoke]\n", f'[profiles.smoke]\nperturb = "{spec}"\nperturb_run = ["--reps", "1"]\n'
        )
    )
    return path


def test_the_stand_row_runs_alone_without_a_checkpoint(ready, capsys):  # noqa: F811
    jobs = plan(read_sweep("comparison"), "smoke", ready / "physgt", ready / "evaluator", ready / "cache0")
    stand = [j for j in jobs if j.cell.name == "stand"]
    assert [j.kind for j in stand] == ["run"] and "--ckpt" not in stand[0].argv
    assert [stand[0]] in _chains(jobs)
    assert not any(j.kind == "push" for j in jobs)  # no pushes unless the profile asks
    assert main(["sweep", "comparison", *_args(ready), "--dry-run"]) == 0
    assert "stand seed 0 run: to do" in capsys.readouterr().out


def test_a_profile_with_pushes_plans_a_push_run_per_row(ready, tmp_path):  # noqa: F811
    jobs = plan(
        read_sweep(_with_pushes(tmp_path)), "smoke", ready / "physgt", ready / "evaluator", tmp_path / "c"
    )
    pushes = {j.cell.name: j for j in jobs if j.kind == "push"}
    runs = {j.cell.name: j for j in jobs if j.kind == "run"}
    assert set(pushes) == set(runs) | {"physgt"}
    assert pushes["physgt"].argv[:3] == ("run", "--method", "expert")
    for name, j in pushes.items():
        assert j.argv[-4:] == ("--perturb", SPEC, "--reps", "1") and j.key not in {
            r.key for r in jobs if r is not j
        }
        if name in runs:  # the same run (checkpoint, evaluator, protocol), pushed
            assert [a for a in runs[name].argv if a not in ("--out", str(runs[name].out))] == list(
                j.argv[:-6]
            )
    for chain in _chains(jobs):  # a trained row's push run follows its training
        if chain[0].kind == "train":
            assert all(j.kind in ("run", "push") for j in chain[1:])
    assert sorted(id(j) for c in _chains(jobs) for j in c) == sorted(id(j) for j in jobs)


def test_a_bad_push_spec_in_a_profile_names_the_field(tmp_path):
    with pytest.raises(ValueError, match="profile smoke: perturb: .*dv"):
        read_sweep(_with_pushes(tmp_path, "push:dv=-1,every=2"))


def _summary(fall_rate: float, rollouts: int, **extra) -> dict:
    return {"fall_rate": fall_rate, "rollouts": rollouts, "metrics": {}, "physics": {},
            "evaluator": {"data_hash": "d"}, "sweep": {"evaluator_hash": "e"}, **extra}  # fmt: skip


def test_the_physics_table_has_the_falls_under_pushes(tmp_path):
    sweep = read_sweep("comparison")
    cells = tmp_path / "cpu" / "comparison"
    (cells / "pushes").mkdir(parents=True)
    push = {"dv": 0.5, "every": 2.0, "kind": "push", "pushes": 9}
    for name, plain, pushed in (("physgt", 0.0, 0.1), ("stand", 0.0, 0.8), ("mind", 0.137, 0.5)):
        (cells / f"{name}_seed0.json").write_text(json.dumps(_summary(plain, 1124)))
        (cells / "pushes" / f"{name}_seed0.json").write_text(json.dumps(_summary(pushed, 562, perturb=push)))
    (cells / "pdp_seed0.json").write_text(json.dumps(_summary(0.325, 1124)))  # no push run
    md = render(sweep, "physics_comparison", "cpu", tmp_path)["md"].split("The paper's numbers")[0]
    rows = {line.split(" | ")[0].strip("| "): line for line in md.splitlines() if line.startswith("| ")}
    assert "Falls under pushes ↓" in rows["row"]
    assert "0.500±0.041" in rows["MIND"] and "0.800±0.033" in rows["Stand still (floor)"]
    assert "0.100±0.025" in rows["Phys-GT"] and rows["PDP"].endswith("| — | — |")
    assert "--perturb push:dv=0.5,every=2" in md
    ablation = render(read_sweep("mind_ablation"), "physics_ablation", "cpu", tmp_path)["md"]
    assert "Falls under pushes" not in ablation.splitlines()[2]
