"""The stand-still reference row: no training, no checkpoint, the neutral pose held whatever the
caption, through ``harness run`` with the shipped evaluator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from harness.cli import main
from harness.methods import load_method
from harness.rollout.store import load_rollouts
from harness.sim.env import HumanoidEnv

EVALUATOR = Path(__file__).resolve().parents[1] / "checkpoints" / "evaluator"


def test_the_policy_holds_the_neutral_targets_and_needs_no_training(tmp_path):
    cls = load_method("stand")
    assert cls.needs_checkpoint is False and cls.sampling_options == ()
    policy = cls.load()
    assert policy.checkpoint["data_hash"] is None and "config" in policy.checkpoint
    policy.begin(["a person waves", "a person jumps"], np.zeros((2, 358)), 0)
    actions = policy.act(np.random.default_rng(0).normal(size=(2, 1, 358)))
    assert actions.shape == (2, 1, 69)
    np.testing.assert_array_equal(actions, np.broadcast_to(HumanoidEnv(1).neutral_action, (2, 1, 69)))
    with pytest.raises(ValueError, match="needs no training"):
        cls.train(None, cls.config_class(), tmp_path)


@pytest.mark.skipif(not (EVALUATOR / "evaluator.pt").is_file(), reason="no shipped evaluator")
def test_harness_run_stand_stands_and_ignores_the_caption(tmp_path):
    # 32 captions: the fewest R-Precision evaluates (one batch)
    runs = {}
    for seed in (0, 1):
        out = tmp_path / f"seed{seed}"
        argv = ["run", "--method", "stand", "--max-items", "32", "--reps", "1", "--seed", str(seed),
                "--evaluator", str(EVALUATOR), "--out", str(out), "--quiet"]  # fmt: skip
        assert main(argv) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["fall_rate"] == 0.0 and summary["method"] == "stand"
        runs[seed] = load_rollouts(out)
    # every rollout of both seeds (other captions, other items) is the same standing body, bit for bit
    longest = max(
        (rs.frames_of("states", row) for rs in runs.values() for row in rs.table.itertuples()), key=len
    )
    for rs in runs.values():
        for row in rs.table.itertuples():
            states = rs.frames_of("states", row)
            assert np.array_equal(states, longest[: len(states)])
    assert set(runs[0].table["caption"]) != set(runs[1].table["caption"])
