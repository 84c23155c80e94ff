"""The small checkpoints shipped in checkpoints/ (what a fresh `harness run --method mind`
uses) load, agree with each other on the data they were trained on, and act."""

import json

import numpy as np
import pytest

from harness.method_commands import SHIPPED

EV, MIND_CKPT = SHIPPED / "evaluator", SHIPPED / "mind" / "cpu" / "model.pt"
pytestmark = pytest.mark.skipif(not MIND_CKPT.exists(), reason="no shipped checkpoints in this checkout")


def test_shipped_checkpoints_load_and_share_a_data_hash():
    from evaluators.evaluator import Evaluator
    from methods.mind.plugin import MIND

    ev = Evaluator.load(EV)
    policy = MIND.load(MIND_CKPT)
    assert policy.checkpoint["data_hash"] == ev.data_hash
    items = ev.test_items()
    assert len(items) == len(ev.reference) >= 32
    summary = json.loads((EV / "summary.json").read_text())
    assert summary["data_hash"] == ev.data_hash
    policy.begin([items[0]["captions"][0]], np.zeros((1, 358)), 0)
    assert np.isfinite(policy.act(np.zeros((1, policy.history, 358)))).all()
