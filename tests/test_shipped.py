"""The small checkpoints shipped in checkpoints/ (what a fresh `harness run --method mind`
uses) load, agree with each other on the data they were trained on, and act."""

import json

import numpy as np
import pytest

from harness.resolve import SHIPPED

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
    shipped = sorted(SHIPPED.glob("*/cpu/summary.json"))
    assert SHIPPED / "mind" / "cpu" / "summary.json" in shipped
    for summary_file in (EV / "summary.json", *shipped):
        summary = json.loads(summary_file.read_text())
        assert summary["data_hash"] == default_hash, summary_file
        prov = summary["provenance"]
        assert prov["data_hash"] == default_hash, summary_file
        assert not prov["code_version"].endswith("-dirty"), summary_file
    assert not collection["provenance"]["code_version"].endswith("-dirty")


@pytest.mark.parametrize("method", sorted(p.parent.parent.name for p in SHIPPED.glob("*/cpu/summary.json")))
def test_shipped_checkpoint_is_its_cpu_config(method):
    """A shipped checkpoint was trained with the resolved configs/<method>/cpu.toml as it
    stands, so `harness train --method M --config cpu` (the default pipeline's stage) makes it
    again: editing a cpu config without shipping its checkpoint fails here."""
    from dataclasses import asdict

    from harness.config import load
    from harness.methods import load_method
    from harness.resolve import config_path

    config_class = load_method(method).config_class
    trained = json.loads((SHIPPED / method / "cpu" / "summary.json").read_text())["config"]
    cfg = load(config_class, config_path(method, "cpu"), {})

    # to_dict: a config's own key, which leaves out fields added since at the defaults that train
    # what was trained before them (MINDConfig's caption options); a summary written after they
    # were added records them, so both sides go through it
    def key(c):
        return json.loads(json.dumps(c.to_dict() if hasattr(c, "to_dict") else asdict(c)))  # as written

    assert key(config_class(**trained)) == key(cfg)


def test_shipped_table_cells_are_the_shipped_evaluator_on_the_default_collection():
    """The cell summaries under results/tables/cpu (what the committed tables are made of):
    each judged by the shipped evaluator on the default collection, made at a clean commit."""
    from harness.io import sha256_file

    root = SHIPPED.parent
    default_hash = json.loads((root / "results" / "physgt" / "summary.json").read_text())["data_hash"]
    ev_hash = sha256_file(EV / "evaluator.pt")[:16]
    cells = sorted((root / "results" / "tables" / "cpu").glob("*/*_seed*.json"))
    assert any(c.parent.name == "comparison" for c in cells)
    for cell in cells:
        summary = json.loads(cell.read_text())
        assert summary["evaluator"]["data_hash"] == default_hash, cell
        assert summary["sweep"]["evaluator_hash"] == ev_hash, cell
        assert not summary["provenance"]["code_version"].endswith("-dirty"), cell


@pytest.mark.parametrize("name", ["mind", "pdp", "uniphys", "closd", "plan_track"])
def test_every_shipped_method_loads_and_acts(name):
    """A fresh `harness run --method NAME` finds a checkpoint that loads and acts, from the
    neutral pose, with the rollout contract (the simulator's state for a policy that asks)."""
    from harness.methods import load_method, trained_method
    from harness.rollout.loop import act
    from harness.sim.env import HumanoidEnv

    path = SHIPPED / trained_method(name) / "cpu" / "model.pt"
    if not path.exists():
        pytest.skip(f"{path} is not shipped")
    policy = load_method(name).load(path)
    env = HumanoidEnv(1)
    state = env.reset()
    hist = np.repeat(state[:, None], policy.history, 1)
    policy.begin(["a person waves with the right hand"], state, 0)
    actions = act(policy, hist, env)
    assert actions.shape[0] == 1 and actions.shape[-1] == 69 and np.isfinite(actions).all()
