"""The one checkpoint format of every method, and its safe reader.

A checkpoint is a ``torch.save`` of a dict holding only tensors and plain types (str, int,
float, bool, None, lists and dicts of them): weights, the config as a dict, normalisation
statistics, training history and provenance. It is read with ``weights_only=True``, so
loading a file never runs code from it: a pickle that asks for anything else is refused
with a message naming the file, before any of its objects is built.

Keys every checkpoint has: ``kind`` (``KIND``), ``method``, ``key`` (config and data hash of
the training run, for resuming), ``config`` (the method's config as a dict), ``data_hash``,
``stage``, ``iteration``, ``train_seconds``, ``history``, ``provenance``. A final checkpoint
(``model.pt``) holds what sampling needs; a resume point (``last.pt``) also the training
state (``"resume"``: models, optimisers, averages).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.io import torch_load_safe, write_torch_atomic

KIND = "harness.method/1"
LAST, FINAL = "last.pt", "model.pt"


class CheckpointError(ValueError):
    pass


def plain(value):
    """``value`` with numpy arrays and scalars turned into lists and Python numbers, so that
    it loads with ``weights_only=True``; tensors are kept."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def save(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` atomically (a half-written file never replaces a good one)."""
    path = Path(path)
    return write_torch_atomic(path, plain(payload))


def load(path: str | Path) -> dict:
    """Read a checkpoint without running code from it; any other file is refused."""
    path = Path(path)
    try:
        ckpt = torch_load_safe(path)
    except ValueError as err:
        raise CheckpointError(str(err)) from None
    if not isinstance(ckpt, dict) or ckpt.get("kind") != KIND:
        raise CheckpointError(f"{path}: not a harness method checkpoint")
    return ckpt


def describe(ckpt: dict) -> str:
    """ "method 'pdp' (config configs/pdp/cpu.toml)" for error messages."""
    prov = ckpt.get("provenance") or {}
    source = (prov.get("config") or {}).get("config_file") if isinstance(prov, dict) else None
    return f"method {ckpt.get('method')!r}" + (f" (config {source})" if source else "")


def read_final(path: str | Path, method: str) -> dict:
    """The final checkpoint of ``method`` at ``path`` (a file, or a directory holding
    ``model.pt``); refuses another method's, an unfinished run's, or a file that is not one."""
    path = Path(path)
    if path.is_dir():
        path = path / FINAL
    if not path.is_file():
        raise CheckpointError(
            f"{path}: no checkpoint here (train one with `harness train --method {method}`)"
        )
    ckpt = load(path)
    if ckpt.get("method") != method:
        raise CheckpointError(f"{path}: a checkpoint of {describe(ckpt)}, not {method!r}")
    if "resume" in ckpt:
        raise CheckpointError(f"{path}: an unfinished training run (resume it with `harness train`)")
    return ckpt
