"""Saved rollouts: what ``harness run`` writes and ``harness eval`` reads.

Directory layout (all arrays float32, rollouts concatenated along the first axis):

* ``states.npy``    (N, 358) the 358-d state of every frame (``harness.sim.state``);
* ``body_pos.npy``  (N, 24, 3) global body origins (m);
* ``qpos.npy``      (N, 76) MuJoCo qpos, for geometry-based metrics and rerun replay;
* ``rollouts.parquet``  one row per rollout: rollout_id, group (``"main"``: the T2M
  replications; ``"mmodality"``: repeated generations of the same texts), rep, item (the test
  caption it answers), clip_id, family, caption, frames, row_offset, fallen, fall_frame (-1);
  in a run with pushes (``harness run --perturb``) also ``pushes``: the episode's pushes as
  JSON, ``[[frame, dx, dy], ...]`` (the unit horizontal direction of each; the size is the
  manifest's ``perturb.dv``);
* ``manifest.json`` written last: method, data_hash of the training data, file hashes,
  provenance. Its presence marks a complete directory.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from harness.io import atomic_path, frame_arrays, sha256_file, write_json_atomic
from harness.sim import skeleton as sk
from harness.sim.pose import NQ
from harness.sim.state import STATE_DIM

NUM_BODIES = sk.NUM_BODIES
GROUPS = ("main", "mmodality")
TABLE, MANIFEST = "rollouts.parquet", "manifest.json"
ARRAYS = {"states": (STATE_DIM,), "body_pos": (NUM_BODIES, 3), "qpos": (NQ,)}
SCHEMA = pa.schema(
    [
        ("rollout_id", pa.string()),
        ("group", pa.string()),
        ("rep", pa.int64()),
        ("item", pa.int64()),
        ("clip_id", pa.string()),
        ("family", pa.string()),
        ("caption", pa.string()),
        ("frames", pa.int64()),
        ("row_offset", pa.int64()),
        ("fallen", pa.bool_()),
        ("fall_frame", pa.int64()),
    ]
)


class RolloutError(ValueError):
    """A rollout directory that is incomplete, inconsistent or of the wrong shape."""


@dataclass
class Rollout:
    """One closed-loop episode at 30 Hz."""

    caption: str
    states: np.ndarray  # (T, 358)
    body_pos: np.ndarray  # (T, 24, 3)
    qpos: np.ndarray  # (T, 76)
    group: str = "main"
    rep: int = 0
    item: int = 0
    clip_id: str = ""
    family: str = ""
    fallen: bool = False
    fall_frame: int = -1
    #: [(first frame, caption), ...] when the caption changed during the episode (harness
    #: generate); not stored in the rollout table (generate's summary.json lists them)
    segments: list | None = None
    #: [(frame, dx, dy), ...] the pushes of a run with ``--perturb`` (None: a run without)
    pushes: list | None = None


def _check(i: int, r: Rollout) -> dict[str, np.ndarray]:
    if r.group not in GROUPS:
        raise RolloutError(f"rollout {i}: group {r.group!r} not in {GROUPS}")
    return frame_arrays(f"rollout {i}", r, ARRAYS, RolloutError)


def write_rollouts(directory: str | Path, rollouts: list[Rollout], manifest: dict) -> dict:
    """Write the directory atomically file by file, the manifest last; returns the manifest."""
    root = Path(directory)
    root.mkdir(parents=True, exist_ok=True)
    (root / MANIFEST).unlink(missing_ok=True)
    if not rollouts:
        raise RolloutError(f"{root}: no rollouts to write")
    checked = [_check(i, r) for i, r in enumerate(rollouts)]
    files = {}
    for name in ARRAYS:
        path = root / f"{name}.npy"
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.save(fh, np.concatenate([c[name] for c in checked]))
        files[path.name] = sha256_file(path)
    offsets = np.cumsum([0] + [len(c["states"]) for c in checked])[:-1]
    rows = {
        "rollout_id": [f"{r.group}_{r.rep:03d}_{r.item:05d}" for r in rollouts],
        "group": [r.group for r in rollouts],
        "rep": [int(r.rep) for r in rollouts],
        "item": [int(r.item) for r in rollouts],
        "clip_id": [r.clip_id for r in rollouts],
        "family": [r.family for r in rollouts],
        "caption": [r.caption for r in rollouts],
        "frames": [len(c["states"]) for c in checked],
        "row_offset": [int(o) for o in offsets],
        "fallen": [bool(r.fallen) for r in rollouts],
        "fall_frame": [int(r.fall_frame) for r in rollouts],
    }
    schema = SCHEMA
    if any(r.pushes is not None for r in rollouts):  # only then: a run without pushes is unchanged
        rows["pushes"] = [
            json.dumps([[int(f), float(x), float(y)] for f, x, y in (r.pushes or [])]) for r in rollouts
        ]
        schema = SCHEMA.append(pa.field("pushes", pa.string()))
    if len(set(rows["rollout_id"])) != len(rollouts):
        raise RolloutError(f"{root}: two rollouts share a (group, rep, item)")
    with atomic_path(root / TABLE) as tmp:
        pq.write_table(pa.Table.from_pydict(rows, schema=schema), tmp)
    files[TABLE] = sha256_file(root / TABLE)
    manifest = {**manifest, "rollouts": len(rollouts), "rows": int(sum(rows["frames"])), "files": files}
    write_json_atomic(root / MANIFEST, manifest)
    return manifest


class RolloutSet:
    """A loaded rollout directory: ``table`` (pandas) and memory-mapped arrays."""

    def __init__(self, root: Path, table, manifest: dict):
        self.root, self.table, self.manifest = root, table, manifest
        for name in ARRAYS:
            setattr(self, name, np.load(root / f"{name}.npy", mmap_mode="r", allow_pickle=False))

    def frames_of(self, name: str, row) -> np.ndarray:
        lo = int(row.row_offset)
        return np.asarray(getattr(self, name)[lo : lo + int(row.frames)])

    def group(self, group: str):
        return self.table[self.table["group"] == group]


def load_rollouts(directory: str | Path) -> RolloutSet:
    """Open and check a rollout directory; every problem names the file."""
    root = Path(directory)
    mpath = root / MANIFEST
    if not mpath.is_file():
        raise RolloutError(f"{root}: not a rollout directory (no {MANIFEST}; incomplete or never written)")
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise RolloutError(f"{mpath}: corrupt manifest ({err})") from err
    for name, digest in manifest.get("files", {}).items():
        if not (root / name).is_file():
            raise RolloutError(f"{root / name}: missing")
        if sha256_file(root / name) != digest:
            raise RolloutError(f"{root / name}: does not match {MANIFEST} (truncated or modified)")
    try:
        table = pq.read_table(root / TABLE).to_pandas()
    except Exception as err:
        raise RolloutError(f"{root / TABLE}: unreadable ({type(err).__name__}: {err})") from err
    missing = [c for c in SCHEMA.names if c not in table.columns]
    if missing:
        raise RolloutError(f"{root / TABLE}: missing columns {missing}")
    rs = RolloutSet(root, table, manifest)
    rows = int(table["frames"].sum())
    for name, tail in ARRAYS.items():
        a = getattr(rs, name)
        if a.shape != (rows, *tail):
            raise RolloutError(
                f"{root / (name + '.npy')}: shape {a.shape}, expected {(rows, *tail)} "
                f"(the {STATE_DIM}-d state, {NUM_BODIES} bodies, {NQ} qpos)"
            )
    return rs
