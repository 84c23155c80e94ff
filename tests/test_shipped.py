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


def test_shipped_checkpoints_come_from_the_default_collection_at_a_clean_commit():
    """What is shipped is what the default pipeline (``harness reproduce``) makes: the data
    hash in every shipped checkpoint's provenance is the default collection's, recorded in
    results/physgt/summary.json, and the code that made them was a clean commit."""
    root = SHIPPED.parent
    collection = json.loads((root / "results" / "physgt" / "summary.json").read_text())
    default_hash = collection["data_hash"]
    command = collection["provenance"]["command"]
    assert command.startswith("harness collect ") and "--set" not in command and "--retry" not in command
    for summary_file in (EV / "summary.json", SHIPPED / "mind" / "cpu" / "summary.json"):
        summary = json.loads(summary_file.read_text())
        assert summary["data_hash"] == default_hash, summary_file
        prov = summary["provenance"]
        assert prov["data_hash"] == default_hash, summary_file
        assert not prov["code_version"].endswith("-dirty"), summary_file
    assert not collection["provenance"]["code_version"].endswith("-dirty")
