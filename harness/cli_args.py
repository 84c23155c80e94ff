"""Argument types and helpers shared by every command's parser builder."""

from __future__ import annotations

import argparse
import json
import os


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def parse_sets(items: list[str] | None) -> dict:
    """``key=value`` overrides; values parsed as JSON when they can be (numbers, booleans)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def torch_threads() -> int:
    """Give torch every core this process may run on for its matrix products (torch's
    default may count only one), unless OMP_NUM_THREADS says otherwise (several jobs
    sharing the cores). Returns the count."""
    import torch

    cores = max(1, len(os.sched_getaffinity(0)))
    want = os.environ.get("OMP_NUM_THREADS", "")
    n = int(want) if want.isdigit() and int(want) > 0 else cores
    torch.set_num_threads(n)
    return n


def print_json(summary: dict, keys: tuple[str, ...] | None = None) -> None:
    """A summary on stdout, without its provenance block (or only ``keys``)."""
    view = {k: summary[k] for k in keys if k in summary} if keys else summary
    print(json.dumps({k: v for k, v in view.items() if k != "provenance"}, indent=2))


def add_device_argument(parser) -> None:
    """``--device`` (harness.device): where the command's tensors live."""
    parser.add_argument(
        "--device", default="cpu", metavar="DEV",
        help="cpu (default) | cuda | cuda:N | auto (CUDA when torch sees a GPU); CPU results are unchanged by it",
    )  # fmt: skip
