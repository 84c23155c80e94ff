"""The training workspace every method shares (``methods.common.workspace``) and the one
checkpoint format (``methods.common.checkpoint``): MIND trains on it exactly as it did on its
own trainer, resume points and the loss log, and no loader runs code from a file."""

import json
import os
from pathlib import Path

import pytest
import torch

from methods.common import checkpoint as ck
from methods.common.workspace import LOG, cosine_warmup
from methods.mind.config import MINDConfig
from methods.mind.plugin import MIND
from tests.test_evaluator import make_dataset

REFERENCE = Path(__file__).parent / "data" / "mind_tiny_trained_before_workspace.pt"
# the recipe of configs/mind/cpu.toml at a tiny size, as it was when the reference was
# recorded (before iip_future_mask existed)
TINY = dict(width=32, depth=1, heads=2, text_layers=1, vae_width=32, vae_iters=6, vae_batch=16, iters=6,
            batch=8, warmup=2, checkpoint_every=3, train_steps=20, sample_steps=4, dropout=0.0,
            state_adaln=True, hip_hidden="noisy", iip_future_mask=False)  # fmt: skip


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("ws_data") / "physgt")


def test_mind_on_the_workspace_trains_the_weights_its_own_trainer_did(data, tmp_path):
    """tests/data/mind_tiny_trained_before_workspace.pt was written by MIND's trainer before it
    moved onto the shared workspace (one torch thread, the same seed and data)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        path = MIND.train(data, MINDConfig(**TINY), tmp_path / "m", progress=False)
    finally:
        torch.set_num_threads(threads)
    new = ck.load(path)
    ref = torch.load(REFERENCE, weights_only=True)
    assert new["data_hash"] == ref["data_hash"]
    for part in ("ema", "vae"):
        assert set(new[part]) == set(ref[part])
        for name, value in ref[part].items():
            # bit for bit on the machine that recorded it; other CPUs may round differently
            torch.testing.assert_close(new[part][name], value, rtol=0, atol=1e-5, msg=f"{part}.{name}")
    torch.testing.assert_close(new["latent_mean"], ref["latent_mean"], rtol=0, atol=1e-5)
    # the loss log beside the checkpoint: one line per resume point, as the history
    lines = [json.loads(x) for x in (path.parent / LOG).read_text().splitlines()]
    assert lines == new["history"] and [x["stage"] for x in lines] == ["vae", "vae", "joint", "joint"]
    assert not (path.parent / ck.LAST).exists()


def test_cosine_warmup_schedule():
    assert cosine_warmup(0, 10, 100, 1.0) == pytest.approx(0.1)
    assert cosine_warmup(9, 10, 100, 1.0) == pytest.approx(1.0)
    assert cosine_warmup(100, 10, 100, 1.0) == pytest.approx(0.0)
    assert cosine_warmup(100, 10, 100, 2.0, floor=0.1) == pytest.approx(0.2)
    assert cosine_warmup(55, 10, 100, 1.0) == pytest.approx(0.5)


class _Payload:
    """Runs a shell command when unpickled by a loader that allows arbitrary objects."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _crafted(path: Path, marker: Path, **fields) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"kind": ck.KIND, "method": "mind", **fields, "x": _Payload(marker)}, path)
    return path


def test_every_loader_refuses_a_crafted_pickle_without_running_it(data, tmp_path, capsys):
    from evaluators.evaluator import Evaluator, EvaluatorError
    from evaluators.training import train_evaluator
    from harness.cli import main
    from tests.test_evaluator import TINY as EV_TINY

    marker = tmp_path / "ran"
    # a method checkpoint given to `harness run` / MIND.load
    evil = _crafted(tmp_path / "evil.pt", marker)
    with pytest.raises(ck.CheckpointError, match="refused"):
        MIND.load(evil)
    with pytest.raises(SystemExit) as exc:
        main(["run", "--method", "mind", "--ckpt", str(evil), "--quiet"])
    assert exc.value.code == 2 and "refused" in capsys.readouterr().err
    # a resume point the trainer would continue from
    _crafted(tmp_path / "train" / ck.LAST, marker)
    with pytest.raises(ValueError, match="refused"):
        MIND.train(data, MINDConfig(**TINY), tmp_path / "train", progress=False)
    # an evaluator, and an evaluator's resume point
    _crafted(tmp_path / "ev" / "evaluator.pt", marker)
    with pytest.raises(EvaluatorError, match="refused"):
        Evaluator.load(tmp_path / "ev")
    _crafted(tmp_path / "evtrain" / "last.pt", marker)
    from evaluators.commands import evaluator_config

    with pytest.raises(ValueError, match="refused"):
        train_evaluator(data, tmp_path / "evtrain", evaluator_config(None, EV_TINY), progress=False)
    assert not marker.exists()
    # the same file with a permissive loader does run its payload: the test can fail
    torch.load(evil, weights_only=False)
    assert marker.exists()


def test_another_methods_checkpoint_is_refused_naming_method_and_config(tmp_path):
    path = ck.save(tmp_path / "model.pt", {"kind": ck.KIND, "method": "pdp", "config": {},
                                           "provenance": {"config": {"config_file": "configs/pdp/cpu.toml"}}})  # fmt: skip
    with pytest.raises(ck.CheckpointError, match=r"method 'pdp' \(config configs/pdp/cpu.toml\), not 'mind'"):
        MIND.load(path)


def test_a_checkpoint_saved_twice_under_other_names_has_the_same_bytes(tmp_path):
    # torch.save names its zip records after the file written; the atomic write's temporary
    # sibling has a random name, so the bytes (and every hash of them) once differed per save
    payload = {"kind": ck.KIND, "config": {"width": 8}, "ema": {"w": torch.arange(6.0).reshape(2, 3)}}
    a = ck.save(tmp_path / "a" / "model.pt", payload)
    b = ck.save(tmp_path / "b" / "other.pt", payload)
    assert a.read_bytes() == b.read_bytes()
    assert torch.equal(ck.load(a)["ema"]["w"], payload["ema"]["w"])
