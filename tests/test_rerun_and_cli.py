import json
import shutil
import subprocess

import numpy as np
import pytest

from harness.cli import main
from harness.viz.rerun_log import log_rollouts


def _poses(n_frames=5):
    from harness.sim.env import HumanoidEnv

    env = HumanoidEnv(2)
    env.reset()
    pos, quat = [], []
    for _ in range(n_frames):
        env.step(np.tile(env.neutral_action, (2, 1)))
        pos.append(env.body_positions())
        quat.append(env.body_quaternions())
    return np.stack(pos, 1), np.stack(quat, 1)


def test_rrd_is_written_and_non_empty(tmp_path):
    pos, quat = _poses()
    path = log_rollouts(tmp_path / "sub" / "r.rrd", pos, quat, ["a person stands", "a person waits"])
    assert path.exists() and path.stat().st_size > 10_000
    assert [p.name for p in path.parent.iterdir()] == ["r.rrd"]  # no temporary left behind
    rerun = shutil.which("rerun")
    if rerun:  # the rerun CLI ships with rerun-sdk; verify the file decodes
        res = subprocess.run([rerun, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr


def test_rrd_bad_shapes(tmp_path):
    pos, quat = _poses(2)
    with pytest.raises(ValueError, match="body_pos"):
        log_rollouts(tmp_path / "x.rrd", pos[..., :2], quat, "c")
    with pytest.raises(ValueError, match="captions"):
        log_rollouts(tmp_path / "x.rrd", pos, quat, ["only one"])


def test_sim_check_writes_summary_and_rrd(tmp_path, capsys):
    rc = main(["sim", "check", "--out", str(tmp_path), "--seconds", "1", "--quiet", "--envs", "2"])
    assert rc == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["state_dim"] == 358 and summary["action_dim"] == 69
    assert summary["physics_hz"] == 450 and summary["control_hz"] == 30.0
    assert 60 <= summary["mass_kg"] <= 75
    assert summary["control_steps"] == 30 and summary["control_steps_per_second"] > 0
    assert summary["fallen"] == [False, False] and summary["max_external_force"] == 0.0
    assert summary["max_penetration_mm"] < 2.0
    prov = summary["provenance"]
    assert prov["config"]["seconds"] == 1.0 and prov["seed"] == 0 and prov["code_version"]
    # the simulator's numbers depend on the CPU's kernels too: the file says which ran
    assert prov["numerics"]["machine"] and prov["numerics"]["cpu"]
    assert (tmp_path / "rollout.rrd").stat().st_size > 10_000
    assert "state_dim" in capsys.readouterr().out


def test_sim_check_is_reproducible_with_seed(tmp_path):
    outs = []
    for name in ("a", "b"):
        main(["sim", "check", "--out", str(tmp_path / name), "--seconds", "0.5", "--quiet",
              "--action-noise", "0.05", "--seed", "7"])  # fmt: skip
        outs.append(json.loads((tmp_path / name / "summary.json").read_text()))
    assert outs[0]["final_root_height_m"] == outs[1]["final_root_height_m"]
    assert outs[0]["root_drift_m"] == outs[1]["root_drift_m"]


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sim", "check", "--out", str(tmp_path), "--envs", "0"])
    assert exc.value.code == 2
    assert "--envs" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["sim", "check", "--out", str(tmp_path), "--seconds", "-1", "--quiet"])
    assert exc.value.code == 2
    assert "seconds must be > 0" in capsys.readouterr().err


def test_sim_xml_prints_the_model(capsys):
    assert main(["sim", "xml"]) == 0
    assert capsys.readouterr().out.count("<position name=") == 69


def test_torch_threads_are_the_usable_cores_unless_omp_num_threads_says(monkeypatch):
    import os

    import torch

    from harness.cli_args import torch_threads as _torch_threads

    before = torch.get_num_threads()
    try:
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
        _torch_threads()
        assert torch.get_num_threads() == len(os.sched_getaffinity(0))
        monkeypatch.setenv("OMP_NUM_THREADS", "1")
        _torch_threads()
        assert torch.get_num_threads() == 1
        monkeypatch.setenv("OMP_NUM_THREADS", "many")  # not a count: every usable core
        _torch_threads()
        assert torch.get_num_threads() == len(os.sched_getaffinity(0))
    finally:
        torch.set_num_threads(before)
