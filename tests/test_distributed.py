"""Data-parallel training under torchrun on CPU (gloo, 2 processes): the same effective batch
gives the loss curve of one process, within a tolerance stated below; only rank 0 writes."""

import json
import os
import socket
import subprocess
import sys

import numpy as np

from tests.test_evaluator import make_dataset

SETS = ["--set", "width=32", "--set", "enc_layers=1", "--set", "dec_layers=1", "--set", "heads=2",
        "--set", "iters=60", "--set", "checkpoint_every=5", "--set", "warmup=5", "--set", "lr=1e-3",
        "--set", "p_drop_attn=0.0"]  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def train_argv(data_root, sets=SETS) -> list[str]:
    """``python -m`` arguments of the tiny PDP training (``--out`` and ``batch`` to add)."""
    return [
        "harness.cli",
        "train",
        "--method",
        "pdp",
        "--config",
        "cpu",
        "--data",
        str(data_root),
        "--quiet",
        *sets,
    ]


def _losses(out) -> np.ndarray:
    return np.array([json.loads(x)["loss"] for x in (out / "train_log.jsonl").read_text().splitlines()])


def test_two_processes_match_one_with_the_same_effective_batch(tmp_path):
    data = make_dataset(tmp_path / "physgt")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    base = train_argv(data.root)
    one = tmp_path / "one"
    subprocess.run([sys.executable, "-m", *base, "--out", str(one), "--set", "batch=32"], check=True, env=env)
    two = tmp_path / "two"
    subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
                    str(_free_port()), "-m", *base, "--out", str(two), "--set", "batch=16"],
                   check=True, env=env, timeout=600)  # fmt: skip
    a, b = _losses(one), _losses(two)
    assert len(a) == len(b) == 12  # one log line per resume point, written by rank 0 only
    # the batches differ (each process draws its own), so the curves agree in trend, not
    # bit for bit: the mean loss over the last half within 25 % of each other, and both fall
    tail_a, tail_b = a[6:].mean(), b[6:].mean()
    assert abs(tail_a - tail_b) <= 0.25 * max(tail_a, tail_b)
    assert a[-3:].mean() < a[:3].mean() and b[-3:].mean() < b[:3].mean()
    assert (two / "model.pt").exists() and not (two / "last.pt").exists()


def test_a_single_process_draws_the_seed_it_always_did():
    from methods.common.workspace import iteration_seed

    a, ta = iteration_seed(3, 1, 7)
    b, tb = iteration_seed(3, 1, 7, 0)
    _, tc = iteration_seed(3, 1, 7, 1)
    assert ta == tb and a.random() == b.random() and tc != ta
