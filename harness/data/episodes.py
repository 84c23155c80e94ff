"""The on-disk state-action-text dataset ("Phys-GT"): per-episode files, then one
consolidated, memory-mappable, hash-verified directory.

Collection writes one file per episode as it goes (``write_episode``), so an interrupted
collection resumes from ``done_episodes``; ``finalize`` then consolidates them. Layout of a
dataset directory:

* ``episodes/<episode_id>.npz``  one per episode (states, actions, body_pos, lowest, and a
                                 ``meta`` JSON string); kept after ``finalize``;
* ``states.npy``    (N, 358) float32: the states of every *successful* episode, concatenated
                    in the finalize order;
* ``actions.npy``   (N, 69) float32: the expert's clean action at each of those states;
* ``body_pos.npy``  (N, 24, 3) float32: global body positions (for metrics);
* ``lowest.npy``    (N,) float32: lowest geometry point height (for metrics);
* ``qpos.npy``      (N, 76) float32: MuJoCo qpos (root xyz, root wxyz quaternion, 69 hinge
                    angles), so any kinematic quantity (per-geom floor heights, a rerun
                    replay) can be recomputed by forward kinematics;
* ``episodes.parquet``  one row per episode, failed ones included: episode_id, clip_id, split,
                    family, captions (list), noisy, noise_std, success, gmpjpe_mm,
                    max_error_mm, seconds, frames, row_offset (-1 if failed), row_count
                    (0 if failed), extra (JSON);
* ``stats.json``    normalisation statistics over the successful episodes of one split;
* ``manifest.json`` written last (its presence marks a complete dataset): the caller's
                    manifest, ``format_version``, the sha256 of every data file (``files``),
                    ``data_hash`` (sha256 of ``files``, 16 hex), ``episodes``, ``rows``.

No file that is hashed contains a timestamp, and the table is written by pyarrow with a fixed
schema, so finalizing the same episode files twice (or in another directory, or after a
resumed collection) gives byte-identical files and the same ``data_hash``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import uuid
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from harness.io import atomic_path, frame_arrays, sha256_file, write_json_atomic
from harness.sim.pose import NQ
from harness.sim.state import ACTION_DIM, STATE_DIM

FORMAT_VERSION = 2  # 2: qpos stored
NUM_BODIES = 24
SPLITS = ("train", "val", "test")
STD_FLOOR = 1e-6

EPISODES_DIR = "episodes"
STATES_FILE, ACTIONS_FILE, BODY_POS_FILE, LOWEST_FILE, QPOS_FILE = (
    "states.npy",
    "actions.npy",
    "body_pos.npy",
    "lowest.npy",
    "qpos.npy",
)
TABLE_FILE, STATS_FILE, MANIFEST_FILE = "episodes.parquet", "stats.json", "manifest.json"
ARRAY_FILES = (STATES_FILE, ACTIONS_FILE, BODY_POS_FILE, LOWEST_FILE, QPOS_FILE)
DATA_FILES = (*ARRAY_FILES, TABLE_FILE, STATS_FILE)

#: per-frame trailing shape of each array, keyed by its Episode field name
_ARRAYS = {
    "states": (STATE_DIM,),
    "actions": (ACTION_DIM,),
    "body_pos": (NUM_BODIES, 3),
    "lowest": (),
    "qpos": (NQ,),
}
_ARRAY_FILE = {
    "states": STATES_FILE,
    "actions": ACTIONS_FILE,
    "body_pos": BODY_POS_FILE,
    "lowest": LOWEST_FILE,
    "qpos": QPOS_FILE,
}
_ID_RE = re.compile(r"^[A-Za-z0-9_\-][A-Za-z0-9_.\-]*$")

#: the table's schema, fixed so that the parquet bytes do not depend on pandas' dtype inference
TABLE_SCHEMA = pa.schema(
    [
        ("episode_id", pa.string()),
        ("clip_id", pa.string()),
        ("split", pa.string()),
        ("family", pa.string()),
        ("captions", pa.list_(pa.string())),
        ("noisy", pa.bool_()),
        ("noise_std", pa.float64()),
        ("success", pa.bool_()),
        ("gmpjpe_mm", pa.float64()),
        ("max_error_mm", pa.float64()),
        ("seconds", pa.float64()),
        ("frames", pa.int64()),
        ("row_offset", pa.int64()),
        ("row_count", pa.int64()),
        ("extra", pa.string()),
    ]
)


class LoadError(ValueError):
    """An episode file or dataset directory is missing, truncated, corrupt or inconsistent."""


@dataclass
class Episode:
    """One expert rollout of one clip, at 30 Hz."""

    episode_id: str  # e.g. "P00012_0" (clean) / "P00012_1" (noisy); unique, used as file name
    clip_id: str
    split: str  # train | val | test
    family: str
    captions: list[str]
    noisy: bool  # False: clean rollout (Phys-GT); True: noise-injected (PDP-style)
    noise_std: float
    success: bool
    gmpjpe_mm: float  # mean global body position error over the episode (mm)
    max_error_mm: float
    seconds: float  # simulated seconds actually run
    states: np.ndarray  # (T, 358) float32, T = frames run (T >= 1)
    actions: np.ndarray  # (T, 69) float32, the expert's CLEAN action at each state
    body_pos: np.ndarray  # (T, 24, 3) float32 global body positions
    lowest: np.ndarray  # (T,) float32 lowest geometry point height
    qpos: np.ndarray  # (T, 76) float32 MuJoCo qpos
    extra: dict = field(default_factory=dict)  # JSON-serialisable (seed, expert info ...)

    @property
    def frames(self) -> int:
        return int(len(self.states))


# ---------------------------------------------------------------------------- helpers


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")


def _fsync(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


def _remove_tmp_files(directory: Path) -> int:
    removed = 0
    if directory.is_dir():
        for p in directory.iterdir():
            if p.name.endswith(".tmp") and p.is_file():
                p.unlink(missing_ok=True)
                removed += 1
    return removed


def episode_path(dataset_dir: str | Path, episode_id: str) -> Path:
    return Path(dataset_dir) / EPISODES_DIR / f"{episode_id}.npz"


def _meta(ep: Episode) -> dict:
    return {
        "format_version": FORMAT_VERSION,
        "episode_id": ep.episode_id,
        "clip_id": ep.clip_id,
        "split": ep.split,
        "family": ep.family,
        "captions": list(ep.captions),
        "noisy": bool(ep.noisy),
        "noise_std": float(ep.noise_std),
        "success": bool(ep.success),
        "gmpjpe_mm": float(ep.gmpjpe_mm),
        "max_error_mm": float(ep.max_error_mm),
        "seconds": float(ep.seconds),
        "frames": ep.frames,
        "extra": ep.extra,
    }


def _check_episode(ep: Episode) -> dict[str, np.ndarray]:
    """Validate an episode before writing; returns its arrays as contiguous float32."""
    if not isinstance(ep.episode_id, str) or not _ID_RE.match(ep.episode_id):
        raise ValueError(f"episode_id {ep.episode_id!r}: expected letters, digits, '_', '-', '.'")
    if ep.split not in SPLITS:
        raise ValueError(f"episode {ep.episode_id}: split {ep.split!r} not in {SPLITS}")
    if isinstance(ep.captions, str) or not ep.captions or not all(isinstance(c, str) for c in ep.captions):
        raise ValueError(f"episode {ep.episode_id}: captions must be a non-empty list of strings")
    try:
        json.dumps(ep.extra, sort_keys=True)
    except (TypeError, ValueError) as err:
        raise ValueError(f"episode {ep.episode_id}: extra is not JSON-serialisable ({err})") from err
    return frame_arrays(f"episode {ep.episode_id}", ep, _ARRAYS)


# ---------------------------------------------------------------------------- episodes


def write_episode(dataset_dir: str | Path, ep: Episode) -> Path:
    """Write ``DIR/episodes/<episode_id>.npz`` atomically (temporary file + ``os.replace``).

    Arrays are stored as float32; the scalar fields, captions and ``extra`` as one JSON
    string (key ``meta``). An existing file of the same id is replaced.
    """
    arrays = _check_episode(ep)
    path = episode_path(dataset_dir, ep.episode_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = np.array(json.dumps(_meta(ep), sort_keys=True))
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, meta=meta, **arrays)
    return path


def _load_meta(z, path: Path) -> dict:
    meta = json.loads(str(z["meta"][()]))
    if meta.get("format_version") != FORMAT_VERSION:
        raise LoadError(f"{path}: episode format version {meta.get('format_version')} != {FORMAT_VERSION}")
    return meta


def read_episode_meta(path: str | Path) -> dict:
    """The metadata of an episode file (reads only the ``meta`` member, not the arrays)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return _load_meta(z, path)
    except LoadError:
        raise
    except Exception as err:  # zipfile.BadZipFile, OSError, KeyError, ValueError, EOFError ...
        raise LoadError(f"{path}: unreadable episode file ({type(err).__name__}: {err})") from err


def read_episode(path: str | Path) -> Episode:
    """Read one episode file; raises ``LoadError`` naming the file if it is truncated or corrupt."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = _load_meta(z, path)
            arrays = {name: np.asarray(z[name]) for name in _ARRAYS}
    except LoadError:
        raise
    except Exception as err:
        raise LoadError(f"{path}: truncated or corrupt episode file ({type(err).__name__}: {err})") from err
    frames = int(meta["frames"])
    for name, tail in _ARRAYS.items():
        a = arrays[name]
        if a.dtype != np.float32 or a.shape != (frames, *tail):
            raise LoadError(f"{path}: {name} is {a.dtype} {a.shape}, expected float32 {(frames, *tail)}")
    if meta["episode_id"] != path.stem:
        raise LoadError(f"{path}: holds episode {meta['episode_id']!r}, not {path.stem!r}")
    return Episode(
        episode_id=meta["episode_id"], clip_id=meta["clip_id"], split=meta["split"], family=meta["family"],
        captions=list(meta["captions"]), noisy=bool(meta["noisy"]), noise_std=float(meta["noise_std"]),
        success=bool(meta["success"]), gmpjpe_mm=float(meta["gmpjpe_mm"]),
        max_error_mm=float(meta["max_error_mm"]), seconds=float(meta["seconds"]),
        extra=meta["extra"], **arrays,
    )  # fmt: skip


def done_episodes(dataset_dir: str | Path) -> set[str]:
    """Ids with a complete, readable episode file in ``DIR/episodes``.

    Leftover ``*.tmp`` files (a write interrupted by a crash) are deleted, so call this when
    (re)starting a collection, not while writers are running. Unreadable ``.npz`` files are
    left out of the set (and left on disk: writing that episode again replaces them).
    """
    ep_dir = Path(dataset_dir) / EPISODES_DIR
    if not ep_dir.is_dir():
        return set()
    _remove_tmp_files(ep_dir)
    done = set()
    for p in sorted(ep_dir.glob("*.npz")):
        try:
            read_episode(p)
        except LoadError:
            continue
        done.add(p.stem)
    return done


# ---------------------------------------------------------------------------- finalize


class _Moments:
    """Count, mean and sum of squared deviations over rows, merged episode by episode
    (Chan et al.'s pairwise update, float64), plus min / max."""

    def __init__(self, dim: int):
        self.n = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)
        self.min = np.full(dim, np.inf)
        self.max = np.full(dim, -np.inf)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        nb = len(x)
        mean_b = x.mean(axis=0)
        m2_b = ((x - mean_b) ** 2).sum(axis=0)
        n = self.n + nb
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (nb / n)
        self.m2 = self.m2 + m2_b + delta**2 * (self.n * nb / n)
        self.n = n
        self.min = np.minimum(self.min, x.min(axis=0))
        self.max = np.maximum(self.max, x.max(axis=0))

    def std(self) -> np.ndarray:
        return np.maximum(np.sqrt(self.m2 / max(self.n, 1)), STD_FLOOR)


def _stats(split: str, episodes: int, s: _Moments, a: _Moments) -> dict:
    if s.n == 0:  # no successful episode in that split: identity normalisation, flagged by rows == 0
        zs, os_, za, oa = np.zeros(STATE_DIM), np.ones(STATE_DIM), np.zeros(ACTION_DIM), np.ones(ACTION_DIM)
        s_mean, s_std, a_mean, a_std, a_min, a_max = zs, os_, za, oa, -oa, oa
    else:
        s_mean, s_std, a_mean, a_std, a_min, a_max = s.mean, s.std(), a.mean, a.std(), a.min, a.max
    return {
        "split": split,
        "episodes": episodes,
        "rows": int(s.n),
        "std_floor": STD_FLOOR,
        "state_mean": [float(v) for v in s_mean],
        "state_std": [float(v) for v in s_std],
        "action_min": [float(v) for v in a_min],
        "action_max": [float(v) for v in a_max],
        "action_mean": [float(v) for v in a_mean],
        "action_std": [float(v) for v in a_std],
    }


def _write_table(path: Path, rows: list[dict]) -> None:
    columns = {name: [r[name] for r in rows] for name in TABLE_SCHEMA.names}
    table = pa.Table.from_pydict(columns, schema=TABLE_SCHEMA)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def finalize(dataset_dir: str | Path, order: list[str], manifest: dict, stats_split: str = "train") -> dict:
    """Consolidate the episode files of ``order`` (in that order) into the dataset files.

    Only successful episodes go into the arrays; every episode gets a table row. Statistics
    use the successful episodes of ``stats_split`` (all of them, clean and noisy). An
    existing ``manifest.json`` is removed first, so the directory reads as incomplete until
    the new one is written (last). Episode files not named in ``order`` are ignored.
    Returns the manifest as written.
    """
    dataset_dir = Path(dataset_dir)
    order = [str(i) for i in order]
    dupes = sorted(i for i, n in Counter(order).items() if n > 1)
    if dupes:
        raise LoadError(f"{dataset_dir}: episode ids repeated in the order: {', '.join(dupes[:10])}")
    missing = [i for i in order if not episode_path(dataset_dir, i).is_file()]
    if missing:
        more = f" (and {len(missing) - 10} more)" if len(missing) > 10 else ""
        raise LoadError(
            f"{dataset_dir / EPISODES_DIR}: no episode file for {len(missing)} id(s): "
            f"{', '.join(missing[:10])}{more}"
        )
    (dataset_dir / MANIFEST_FILE).unlink(missing_ok=True)
    _remove_tmp_files(dataset_dir)  # leftovers of an interrupted finalize

    metas = [read_episode_meta(episode_path(dataset_dir, i)) for i in order]
    for i, m in zip(order, metas, strict=True):
        if m["episode_id"] != i:
            raise LoadError(f"{episode_path(dataset_dir, i)}: holds episode {m['episode_id']!r}")
    counts = [int(m["frames"]) if m["success"] else 0 for m in metas]
    offsets = np.cumsum([0, *counts])
    total = int(offsets[-1])

    tmps = {name: _tmp_name(dataset_dir / fname) for name, fname in _ARRAY_FILE.items()}
    try:
        if total:
            outs = {
                name: np.lib.format.open_memmap(tmps[name], "w+", np.float32, (total, *tail))
                for name, tail in _ARRAYS.items()
            }
        s_mom, a_mom = _Moments(STATE_DIM), _Moments(ACTION_DIM)
        stats_episodes = 0
        rows = []
        for k, (i, m) in enumerate(zip(order, metas, strict=True)):
            ok = bool(m["success"])
            if ok:
                ep = read_episode(episode_path(dataset_dir, i))
                lo, hi = int(offsets[k]), int(offsets[k + 1])
                for name in _ARRAYS:
                    outs[name][lo:hi] = getattr(ep, name)
                if ep.split == stats_split:
                    s_mom.add(ep.states)
                    a_mom.add(ep.actions)
                    stats_episodes += 1
            rows.append(
                {
                    **{key: m[key] for key in ("episode_id", "clip_id", "split", "family", "captions")},
                    **{key: m[key] for key in ("noisy", "noise_std", "success", "gmpjpe_mm")},
                    **{key: m[key] for key in ("max_error_mm", "seconds", "frames")},
                    "row_offset": int(offsets[k]) if ok else -1,
                    "row_count": counts[k],
                    "extra": json.dumps(m["extra"], sort_keys=True),
                }
            )
        for name, tail in _ARRAYS.items():
            if total:
                outs[name].flush()
                del outs[name]
            else:
                with open(tmps[name], "wb") as fh:
                    np.save(fh, np.zeros((0, *tail), np.float32))
            _fsync(tmps[name])
        for name, fname in _ARRAY_FILE.items():
            os.replace(tmps[name], dataset_dir / fname)
    finally:
        for tmp in tmps.values():
            if tmp.exists():
                tmp.unlink()

    _write_table(dataset_dir / TABLE_FILE, rows)
    write_json_atomic(dataset_dir / STATS_FILE, _stats(stats_split, stats_episodes, s_mom, a_mom))
    files = {name: sha256_file(dataset_dir / name) for name in DATA_FILES}
    data_hash = hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()[:16]
    manifest = dict(
        manifest,
        format_version=FORMAT_VERSION,
        files=files,
        data_hash=data_hash,
        episodes=len(order),
        successful_episodes=int(sum(bool(m["success"]) for m in metas)),
        rows=total,
        stats_split=stats_split,
    )
    write_json_atomic(dataset_dir / MANIFEST_FILE, manifest)  # last: its presence marks completion
    return manifest


# ---------------------------------------------------------------------------- loading


class PhysDataset:
    """A finalized dataset: memory-mapped arrays, the episode table, stats and manifest.

    ``episodes`` has a RangeIndex; that index is the "episode row index" used elsewhere
    (e.g. the ``"episode"`` field of window items). Pickling (DataLoader workers) sends the
    table and reopens the memory maps from ``root`` instead of copying the arrays.
    """

    def __init__(self, root: Path, episodes: pd.DataFrame, stats: dict, manifest: dict):
        self.root = Path(root)
        self.episodes = episodes
        self.stats = stats
        self.manifest = manifest
        self.data_hash: str = manifest["data_hash"]
        self._index = {eid: k for k, eid in enumerate(episodes["episode_id"])}
        self._open_arrays()

    def _open_arrays(self) -> None:
        for name, fname in _ARRAY_FILE.items():
            path = self.root / fname
            try:
                arr = np.load(path, mmap_mode="r", allow_pickle=False)
            except Exception as err:
                raise LoadError(f"{path}: unreadable array ({type(err).__name__}: {err})") from err
            setattr(self, name, arr)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for name in _ARRAYS:
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._open_arrays()

    def __repr__(self) -> str:
        return (
            f"PhysDataset({str(self.root)!r}, episodes={len(self.episodes)}, rows={len(self.states)}, "
            f"data_hash={self.data_hash})"
        )

    def episode_index(self, episode_id: str) -> int:
        try:
            return self._index[episode_id]
        except KeyError:
            raise KeyError(f"{self.root}: no episode {episode_id!r}") from None

    def episode_rows(self, episode_id: str) -> slice:
        """Rows of a successful episode in the arrays; ValueError for a failed one (no rows)."""
        row = self.episodes.iloc[self.episode_index(episode_id)]
        if not row["success"]:
            raise ValueError(f"{self.root}: episode {episode_id!r} failed; it has no rows in the arrays")
        return slice(int(row["row_offset"]), int(row["row_offset"]) + int(row["row_count"]))

    def split_episodes(self, split: str, clean_only: bool = False) -> pd.DataFrame:
        """Successful episodes of ``split`` (only the clean rollouts with ``clean_only``),
        in table order, keeping the table's index."""
        if split not in SPLITS:
            raise ValueError(f"split {split!r} not in {SPLITS}")
        t = self.episodes
        keep = (t["split"] == split) & t["success"]
        if clean_only:
            keep &= ~t["noisy"]
        return t[keep]


def _fail(path: Path, what: str) -> LoadError:
    return LoadError(f"{path}: {what}")


def load_dataset(dataset_dir: str | Path, verify: bool = True) -> PhysDataset:
    """Open a finalized dataset. With ``verify`` every file's sha256 is checked against the
    manifest (reads all data once); shapes and the table's row bookkeeping are always checked."""
    root = Path(dataset_dir)
    mpath = root / MANIFEST_FILE
    if not mpath.exists():
        hint = " (episode files exist: the collection is unfinished or was not finalized)"
        raise LoadError(
            f"{root}: not a dataset (no {MANIFEST_FILE}"
            f"{hint if (root / EPISODES_DIR).is_dir() else ''}; run `harness collect`)"
        )
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise _fail(mpath, f"corrupt manifest ({err})") from err
    if manifest.get("format_version") != FORMAT_VERSION:
        raise _fail(mpath, f"format version {manifest.get('format_version')} != {FORMAT_VERSION}")
    files = manifest.get("files", {})
    for name in DATA_FILES:
        if name not in files:
            raise _fail(mpath, f"lists no hash for {name}")
    for name, digest in files.items():
        path = root / name
        if not path.is_file():
            raise _fail(path, "missing (the dataset is incomplete)")
        if verify and sha256_file(path) != digest:
            raise _fail(path, f"content does not match {MANIFEST_FILE} (truncated or modified)")

    tpath = root / TABLE_FILE
    try:
        table = pq.read_table(tpath).to_pandas()
    except Exception as err:
        raise _fail(tpath, f"unreadable table ({type(err).__name__}: {err})") from err
    absent = [c for c in TABLE_SCHEMA.names if c not in table.columns]
    if absent:
        raise _fail(tpath, f"missing columns {absent}")
    table["captions"] = table["captions"].map(list)
    spath = root / STATS_FILE
    try:
        stats = json.loads(spath.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise _fail(spath, f"corrupt stats ({err})") from err
    for key, dim in (("state_mean", STATE_DIM), ("state_std", STATE_DIM), ("action_min", ACTION_DIM)):
        if len(stats.get(key, ())) != dim:
            raise _fail(spath, f"{key} has {len(stats.get(key, ()))} values, expected {dim}")
    for key in ("action_max", "action_mean", "action_std"):
        if len(stats.get(key, ())) != ACTION_DIM:
            raise _fail(spath, f"{key} has {len(stats.get(key, ()))} values, expected {ACTION_DIM}")

    data = PhysDataset(root, table, stats, manifest)

    ok = table["success"].to_numpy(bool)
    counts = table["row_count"].to_numpy(np.int64)
    offsets = table["row_offset"].to_numpy(np.int64)
    rows = int(counts[ok].sum())
    if len(table) != manifest.get("episodes"):
        raise _fail(tpath, f"{len(table)} episodes, the manifest says {manifest.get('episodes')}")
    if rows != manifest.get("rows"):
        raise _fail(tpath, f"successful episodes hold {rows} rows, the manifest says {manifest.get('rows')}")
    expect = np.cumsum(np.concatenate([[0], counts[ok]]))[:-1]
    bad = (
        np.any(offsets[ok] != expect)
        or np.any(counts[ok] != table["frames"].to_numpy(np.int64)[ok])
        or np.any(offsets[~ok] != -1)
        or np.any(counts[~ok] != 0)
    )
    if bad:
        raise _fail(tpath, "row_offset / row_count are inconsistent with frames and success")
    for name, tail in _ARRAYS.items():
        arr = getattr(data, name)
        if arr.shape != (rows, *tail) or arr.dtype != np.float32:
            raise _fail(
                root / _ARRAY_FILE[name], f"{arr.dtype} {arr.shape}, expected float32 {(rows, *tail)}"
            )
    return data
