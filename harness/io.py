"""Atomic file writes and file hashes: a result file is complete or absent, never half-written."""

from __future__ import annotations

import hashlib
import json
import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` to write; on success it is fsynced and
    renamed onto ``path``, on any error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json_atomic(path: str | os.PathLike, obj) -> Path:
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_torch_atomic(path: str | os.PathLike, obj) -> Path:
    """``torch.save`` of ``obj`` to ``path``, atomically, in bytes that depend only on ``obj``.

    ``torch.save`` names a zip archive's records after the file it writes, so saving straight
    to ``atomic_path``'s randomly named sibling made two saves of the same content differ in
    their bytes (and in every hash of the file: pipeline stages, sweep keys, DAgger jobs).
    Saved to memory first, the records are always named ``archive/``."""
    import io

    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.getbuffer())
    return Path(path)


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sha256_path(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes, or of a directory's files (each one's path below it and
    its sha256, in sorted order): a checkpoint may be either."""
    path = Path(path)
    if not path.is_dir():
        return sha256_file(path)
    files = sorted(p for p in path.rglob("*") if p.is_file())
    listing = [[p.relative_to(path).as_posix(), sha256_file(p)] for p in files]
    return hashlib.sha256(json.dumps(listing).encode()).hexdigest()


def frame_arrays(
    label: str, source, spec: dict[str, tuple], error: type[Exception] = ValueError
) -> dict[str, np.ndarray]:
    """The per-frame arrays ``spec`` names (attribute -> trailing shape) of ``source`` as
    contiguous float32, before they are written: each (T >= 1, *tail), all with the same T,
    finite. Errors start with ``label`` (e.g. "episode P00012_0")."""
    out: dict[str, np.ndarray] = {}
    frames = None
    for name, tail in spec.items():
        a = np.ascontiguousarray(getattr(source, name), dtype=np.float32)
        if a.ndim != 1 + len(tail) or a.shape[1:] != tail or len(a) < 1:
            raise error(f"{label}: {name} has shape {a.shape}, expected (T>=1, *{tail})")
        if frames is not None and len(a) != frames:
            raise error(f"{label}: {name} has {len(a)} frames, states have {frames}")
        if not np.isfinite(a).all():
            raise error(f"{label}: {name} contains NaN or inf")
        frames = len(a)
        out[name] = a
    return out


class UnsafeFileError(ValueError):
    """A file that loading would have to run code for (a pickle beyond tensors and plain types)."""


def torch_load_safe(path: str | os.PathLike) -> object:
    """``torch.load`` with ``weights_only=True``: tensors and plain types only, so loading a
    file never runs code from it. A file that asks for anything else raises
    ``UnsafeFileError`` naming it, before any of its objects is built; an unreadable one
    ``ValueError``."""
    import pickle
    import re

    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", str(err))
        what = f" (it asks for {found.group(1)})" if found else ""
        raise UnsafeFileError(
            f"{path}: refused: it holds objects other than tensors and plain types, which loading would "
            f"have to run code for{what}; this project's checkpoints never do"
        ) from None
    except Exception as err:
        raise ValueError(f"{path}: unreadable checkpoint ({type(err).__name__}: {err})") from None
