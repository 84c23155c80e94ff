"""``--device``: its resolution and errors, and CPU results unchanged by the device plumbing:
tiny PDP, UniPhys and evaluator trainings through ``--device cpu`` / ``auto`` give the
weights recorded by the code before devices existed (tests/data/devices_reference_cpu.pt;
MIND has its own reference in test_workspace.py)."""

import contextlib
import warnings
from pathlib import Path

import pytest
import torch

from harness import device
from tests.test_evaluator import TINY as EV_TINY
from tests.test_evaluator import make_dataset
from tests.test_pdp import TINY as PDP_TINY
from tests.test_uniphys import TINY as UNI_TINY

REFERENCE = Path(__file__).parent / "data" / "devices_reference_cpu.pt"
NO_CUDA = not torch.cuda.is_available()


def test_resolve_names_and_refuses_what_is_not_here():
    assert device.resolve("cpu") == torch.device("cpu") == device.resolve(None)
    with pytest.raises(ValueError, match="one of cpu | cuda"):
        device.resolve("tpu")
    if NO_CUDA:
        assert device.resolve("auto") == torch.device("cpu")
        with pytest.raises(ValueError, match="--device cuda: torch .* sees no CUDA device"):
            device.resolve("cuda")
        with pytest.raises(ValueError, match="--device cuda:1: torch"):
            device.resolve("cuda:1")
    with pytest.raises(ValueError, match="--amp .* needs a CUDA"):
        with device.on(torch.device("cpu"), amp=True):
            pass


def test_on_the_cpu_nothing_moves():
    batch = {"x": torch.ones(2), "n": 3, "l": [torch.zeros(1)]}
    with device.on(device.resolve("cpu")):
        assert torch.get_default_device() == torch.device("cpu")
        moved = device.here(batch)
        assert moved is batch and device.generator(0).device == torch.device("cpu")
        assert isinstance(device.autocast(), contextlib.nullcontext)  # no autocast without --amp


def test_cpu_trainings_are_the_ones_before_devices_existed(tmp_path):
    from evaluators.commands import run_train_evaluator
    from harness.method_commands import TrainOptions, run_train
    from methods.common import checkpoint as ck

    if not NO_CUDA:
        pytest.skip("--device auto picks CUDA here")
    name = "auto"  # resolves to the CPU here: the whole device path, on the CPU
    ref = torch.load(REFERENCE, weights_only=True)
    make_dataset(tmp_path / "physgt")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the reference was recorded
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # PDP: no noisy episodes in this dataset
            pdp = run_train(TrainOptions("pdp", "cpu", str(tmp_path / "physgt"), str(tmp_path / "pdp"),
                                         dict(PDP_TINY), False, device=name))  # fmt: skip
        uni = run_train(TrainOptions("uniphys", "cpu", str(tmp_path / "physgt"), str(tmp_path / "uni"),
                                     dict(UNI_TINY), False, device=name))  # fmt: skip
        run_train_evaluator(tmp_path / "physgt", tmp_path / "ev", None, dict(EV_TINY, epochs=3), reps=2,
                            progress=False, device=name)  # fmt: skip
    finally:
        torch.set_num_threads(threads)
    u = ck.load(uni["checkpoint"])
    got = {
        "pdp": ck.load(pdp["checkpoint"])["ema"],
        "uniphys": {**{"model." + k: v for k, v in u["model"].items()}, **{"vae." + k: v for k, v in u["vae"].items()}},
        "evaluator": torch.load(tmp_path / "ev" / "evaluator.pt", weights_only=True)["model"],
    }  # fmt: skip
    # bit for bit on the machine that recorded it; other CPUs round differently (an AVX2 AMD
    # EPYC: PDP 1.6e-7, UniPhys 6e-6, the evaluator's 3 contrastive epochs 2.1e-4 at most),
    # while a plumbing change (another draw, dtype or init) moves the weights by about their
    # own scale (1). Only the evaluator's bound is wider than the 1e-5 the test began with.
    atol = {"pdp": 1e-5, "uniphys": 1e-5, "evaluator": 1e-3}
    for part, weights in ref.items():
        assert set(got[part]) == set(weights), part
        for key, value in weights.items():
            torch.testing.assert_close(got[part][key], value, rtol=0, atol=atol[part], msg=f"{part}.{key}")
