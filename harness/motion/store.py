"""On-disk motion libraries: one directory, written atomically, verified on load.

Layout of a library directory:

* ``qpos.npy``      (N_frames, 76) float32: every clip's simulator qpos, concatenated;
* ``clips.parquet`` one row per clip: clip_id, source, family, kind, split, captions
                    (list), params (JSON), fps, num_frames, offset (first row in qpos);
* ``manifest.json`` format version, the generator config and its hash, the sha256 of
                    both data files (the library's *data hash*), counts;
* ``summary.json``  the figures a user asks for (counts, plausibility, provenance).

Only source clips are stored; left/right mirrors (``M`` ids) are derived on load when
the manifest says ``mirror: true``, so the files stay half the size.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path

import numpy as np
import pandas as pd

from harness.io import sha256_file, write_json_atomic
from harness.motion.clip import MotionClip

FORMAT_VERSION = 1
QPOS_FILE, TABLE_FILE, MANIFEST_FILE = "qpos.npy", "clips.parquet", "manifest.json"


class LibraryError(ValueError):
    """A motion library directory is missing, truncated or inconsistent."""


def write_library(out_dir: str | Path, clips: list[MotionClip], manifest: dict, summary: dict) -> dict:
    """Write clips to ``out_dir`` atomically (a temporary sibling renamed into place).

    Returns the manifest as written (with the data hashes added).
    """
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.with_name(f".{out_dir.name}.{uuid.uuid4().hex[:8]}.tmp")
    tmp.mkdir()
    try:
        qpos = [c.to_qpos().astype(np.float32) for c in clips]
        offsets = np.cumsum([0] + [len(q) for q in qpos])[:-1]
        np.save(tmp / QPOS_FILE, np.concatenate(qpos) if qpos else np.zeros((0, 76), np.float32))
        table = pd.DataFrame(
            {
                "clip_id": [c.clip_id for c in clips],
                "source": [c.source for c in clips],
                "family": [c.family for c in clips],
                "kind": [c.params.get("kind", "") for c in clips],
                "split": [c.split for c in clips],
                "captions": [list(c.captions) for c in clips],
                "params": [json.dumps(c.params, sort_keys=True) for c in clips],
                "fps": [float(c.fps) for c in clips],
                "num_frames": [c.num_frames for c in clips],
                "offset": offsets.astype(np.int64),
            }
        )
        table.to_parquet(tmp / TABLE_FILE, index=False)
        files = {name: sha256_file(tmp / name) for name in (QPOS_FILE, TABLE_FILE)}
        data_hash = hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()[:16]
        manifest = dict(
            manifest, format_version=FORMAT_VERSION, files=files, data_hash=data_hash, clips=len(clips)
        )
        summary = dict(summary, data_hash=data_hash)
        write_json_atomic(tmp / "summary.json", summary)
        write_json_atomic(tmp / MANIFEST_FILE, manifest)  # last: its presence marks completion
        if out_dir.exists():
            old = out_dir.with_name(f".{out_dir.name}.{uuid.uuid4().hex[:8]}.old")
            os.replace(out_dir, old)
            os.replace(tmp, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


def read_manifest(lib_dir: str | Path) -> dict:
    lib_dir = Path(lib_dir)
    path = lib_dir / MANIFEST_FILE
    if not path.exists():
        raise LibraryError(
            f"{lib_dir}: not a motion library (no {MANIFEST_FILE}; create one with `harness data`)"
        )
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise LibraryError(f"{path}: corrupt manifest ({err})") from err
    if manifest.get("format_version") != FORMAT_VERSION:
        raise LibraryError(f"{path}: format version {manifest.get('format_version')} != {FORMAT_VERSION}")
    return manifest


def verify_library(lib_dir: str | Path) -> dict:
    """Check that both data files exist and match the manifest's hashes; returns the manifest."""
    lib_dir = Path(lib_dir)
    manifest = read_manifest(lib_dir)
    for name, digest in manifest["files"].items():
        path = lib_dir / name
        if not path.exists():
            raise LibraryError(f"{path}: missing (the library is incomplete)")
        if sha256_file(path) != digest:
            raise LibraryError(f"{path}: content does not match {MANIFEST_FILE} (truncated or modified)")
    return manifest


def load_library(
    lib_dir: str | Path,
    splits: tuple[str, ...] | None = None,
    mirror: bool | None = None,
    verify: bool = True,
) -> list[MotionClip]:
    """Clips of a library (with their mirrors when the library says so), optionally one split."""
    lib_dir = Path(lib_dir)
    manifest = verify_library(lib_dir) if verify else read_manifest(lib_dir)
    table = pd.read_parquet(lib_dir / TABLE_FILE)
    qpos = np.load(lib_dir / QPOS_FILE, mmap_mode="r")
    expected = int(table["num_frames"].sum()) if len(table) else 0
    if qpos.shape != (expected, 76):
        raise LibraryError(f"{lib_dir / QPOS_FILE}: shape {qpos.shape}, expected ({expected}, 76)")
    mirror = manifest.get("mirror", False) if mirror is None else mirror
    clips = []
    for row in table.itertuples(index=False):
        if splits is not None and row.split not in splits:
            continue
        q = np.asarray(qpos[row.offset : row.offset + row.num_frames], dtype=np.float64)
        clip = MotionClip.from_qpos(
            row.clip_id, q, list(row.captions), source=row.source, family=row.family,
            params=json.loads(row.params), split=row.split, fps=row.fps,
        )  # fmt: skip
        clips.append(clip)
        if mirror:
            clips.append(clip.mirrored())
    return clips
