"""HumanML3D captions + AMASS motions -> 30 fps ``MotionClip`` objects.

Reads the HumanML3D repository layout (``texts/<id>.txt``, ``train.txt`` / ``val.txt`` /
``test.txt``, ``index.csv``) and the AMASS ``.npz`` files it points to, and rebuilds each
HumanML3D clip from the original AMASS sequence instead of HumanML3D's 20 fps joint
positions:

* ``index.csv`` gives the AMASS source and a ``[start_frame, end_frame)`` window in
  HumanML3D's 20 fps ``pose_data`` frames, counted after HumanML3D's per-dataset trims
  (``TRIMS``). The clip is seconds ``[trim + start_frame / 20, trim + end_frame / 20)`` of
  the AMASS sequence, cut at the end of the sequence.
* Each caption line ``caption#tokens#start#end`` carries a span in seconds relative to that
  clip: ``0.0#0.0`` is the whole clip (id ``<id>``); captions sharing any other span form one
  sub-clip ``<id>_<k>``, k = 0, 1, ... in order of the span's first appearance. A ``nan``
  span bound reads as 0.0, as in HumanML3D's own loader.
* ``M<id>`` is the left/right mirror of ``<id>``: the base motion is built and passed
  through ``MotionClip.mirrored`` with the (already mirrored) captions and spans of
  ``texts/M<id>.txt``; when that file is absent, those of ``texts/<id>.txt`` with their side
  words swapped.
* AMASS poses: SMPL-H ``(T, 156)`` keeps ``poses[:, :66]`` and appends 6 zeros for SMPL's
  two hand joints (as PHC); SMPL ``(T, 72)`` is used as is. The body shape is the mean
  shape (``SMPL_PELVIS_OFFSET``), whatever the subject's betas.
* 30 fps: when the AMASS rate is an integer multiple k of 30 and the clip starts on a
  source frame, every k-th frame is taken (PHC's striding); otherwise translation is
  interpolated linearly and every joint rotation by quaternion slerp at the 30 fps times.
  A clip has the frames ``start + j / 30`` inside its window.
* Grounding: after conversion each clip is shifted vertically so that the minimum over
  all its frames of the lowest point of the humanoid's collision geometry
  (``Kinematics.lowest_point``) is exactly 0: the clip touches the floor at least once and
  never goes through it. The applied shift is recorded in ``params["ground_shift"]``.
* HumanML3D's length filter (40..200 frames at 20 fps) is ``min_seconds`` / ``max_seconds``
  on the clip window's length.

Nothing is dropped silently: every id, sub-clip, caption line or index row that does
not become a clip is listed in ``LoadResult.skipped`` with a short reason key
(``REASONS``) and a message naming the file (and line); ``strict=True`` raises
``HumanML3DError`` with that message at the first one instead.
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from tqdm import tqdm

from harness.motion.clip import FPS, MotionClip
from harness.motion.kinematics import Kinematics
from harness.sim import rotations as rot

#: Rest-pose pelvis joint J_0 of the mean-shape (betas = 0) SMPL model, in SMPL
#: coordinates (canonical frame, y up), metres. SMPL poses the body about J_0, so the
#: pelvis is at ``trans + SMPL_PELVIS_OFFSET`` (the Pelvis body position of PHC's
#: ``smpl_humanoid.xml``).
SMPL_PELVIS_OFFSET = np.array([-0.0018, -0.2233, 0.0282])

#: HumanML3D's pose_data rate: index.csv frames and caption spans refer to it.
HUMANML3D_FPS = 20.0

SPLITS = ("train", "val", "test")

#: Seconds HumanML3D drops from the start of sequences whose source path contains the
#: key (raw_pose_processing.ipynb; cumulative if several match).
TRIMS: tuple[tuple[str, float], ...] = (
    ("Eyes_Japan_Dataset", 3.0),
    ("MPI_HDM05", 3.0),
    ("TotalCapture", 1.0),
    ("MPI_Limits", 1.0),
    ("Transitions_mocap", 0.5),
)

INDEX_HEADER = ("source_path", "start_frame", "end_frame", "new_name")

#: Skip reason keys.
REASONS = (
    "malformed_caption",  # a caption line of texts/<id>.txt (file + line)
    "no_captions",  # texts/<id>.txt has no valid caption line
    "missing_text",  # no texts/<id>.txt for an id of a split file
    "duplicate_id",  # an id listed twice (the first listing is used)
    "malformed_index",  # an index.csv row that cannot be read (file + line)
    "not_in_index",  # an id (or the base of an M id) with no index.csv row
    "not_amass",  # humanact12 sources
    "missing_amass",  # the AMASS .npz does not exist
    "bad_amass_file",  # unreadable .npz or no poses / trans array
    "bad_pose_shape",  # poses not (T, 156) / (T, 72), trans not (T, 3), T < 2
    "unknown_framerate",  # no / non-finite / non-positive mocap_framerate
    "nan_pose",  # NaN or inf in poses or trans
    "out_of_range",  # the clip (or sub-clip) starts after its data ends
    "too_short",  # shorter than min_seconds (or under 2 frames at 30 fps)
    "too_long",  # longer than max_seconds
)

_EPS = 1e-9


class HumanML3DError(ValueError):
    """A bad HumanML3D / AMASS input; the message names the file (and line)."""


@dataclass
class LoadResult:
    """Clips (30 fps, in split-file order, sub-clips after their whole clip) and skipped items."""

    clips: list[MotionClip]
    skipped: list[dict] = field(default_factory=list)

    def skipped_counts(self) -> dict[str, int]:
        """Reason key -> number of skipped items."""
        return dict(Counter(s["reason"] for s in self.skipped))


# ------------------------------------------------------------------ internals
class _Bad(Exception):
    """One bad item: reason key, file, line and full message."""

    def __init__(self, reason: str, file: Path | str, line: int | None, message: str):
        super().__init__(message)
        self.reason, self.file, self.line, self.message = reason, str(file), line, message


def _where(file: Path | str, line: int | None = None) -> str:
    return f"{file}:{line}" if line is not None else str(file)


class _Recorder:
    def __init__(self, strict: bool):
        self.strict = strict
        self.records: list[tuple[tuple, int, dict]] = []

    def skip(self, order: tuple, item: str, bad: _Bad) -> None:
        if self.strict:
            raise HumanML3DError(bad.message)
        rec = {"item": item, "file": bad.file, "line": bad.line, "reason": bad.reason, "message": bad.message}
        self.records.append((order, len(self.records), rec))

    def sorted(self) -> list[dict]:
        return [r for _, _, r in sorted(self.records, key=lambda x: (x[0], x[1]))]


@dataclass
class _Span:
    start: float
    end: float
    captions: list[str]
    line: int  # first caption line with this span

    @property
    def whole(self) -> bool:
        return self.start == 0.0 and self.end == 0.0


@dataclass
class _IndexRow:
    source_path: str
    start_frame: int
    end_frame: int
    line: int


@dataclass
class _Job:
    """One clip to build from one AMASS file."""

    order: tuple[int, int]
    clip_id: str  # final id
    base_id: str  # id of the un-mirrored clip
    entry_id: str  # the split-file id it came from
    split: str
    captions: list[str]
    mirror: bool
    captions_mirrored: bool  # captions already describe the mirrored motion
    span: tuple[float, float]
    row: _IndexRow
    amass_rel: str
    t_start: float  # seconds in the AMASS sequence
    t_end: float  # nominal end (before cutting at the sequence end)
    where: tuple[str, int | None]  # file, line that defined the window (for length skips)


@dataclass
class _Amass:
    poses: np.ndarray  # (N, 24, 3) SMPL axis-angle
    trans: np.ndarray  # (N, 3)
    fps: float


def _read_split(path: Path) -> list[tuple[str, int]]:
    if not path.is_file():
        raise HumanML3DError(f"{path}: split file not found")
    out = []
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        name = raw.strip()
        if name:
            out.append((name, n))
    return out


def _read_index(path: Path, rec: _Recorder) -> dict[str, _IndexRow | _Bad]:
    """new_name (without .npy) -> row, or the problem with that row."""
    if not path.is_file():
        raise HumanML3DError(f"{path}: index.csv not found")
    rows: dict[str, _IndexRow | _Bad] = {}
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != INDEX_HEADER:
            raise HumanML3DError(f"{path}:1: header must be {','.join(INDEX_HEADER)}, got {header!r}")
        for row in reader:
            line = reader.line_num
            if not any(c.strip() for c in row):
                continue
            if len(row) != 4:
                msg = f"{_where(path, line)}: malformed index row: expected 4 fields, got {len(row)}"
                rec.skip((-1, line), f"index.csv:{line}", _Bad("malformed_index", path, line, msg))
                continue
            src, a, b, name = (c.strip() for c in row)
            name = name[:-4] if name.endswith(".npy") else name
            if name in rows:
                msg = f"{_where(path, line)}: duplicate new_name {name!r} (first at line {rows[name].line})"
                rec.skip((-1, line), f"index.csv:{line}", _Bad("malformed_index", path, line, msg))
                continue
            try:
                start, end = int(a), int(b)
                if start < 0 or end <= start:
                    raise ValueError
            except ValueError:
                msg = (
                    f"{_where(path, line)}: malformed index row for {name!r}: start_frame / end_frame "
                    f"must be integers with 0 <= start < end, got {a!r}, {b!r}"
                )
                rows[name] = _Bad("malformed_index", path, line, msg)
                continue
            rows[name] = _IndexRow(src, start, end, line)
    return rows


def _parse_float(text: str) -> float:
    v = float(text.strip())
    return 0.0 if math.isnan(v) else v  # HumanML3D: nan -> 0.0


def _read_captions(path: Path, item: str, order: int, rec: _Recorder) -> list[_Span]:
    """Spans (first-appearance order) with their captions; bad lines are skipped."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        rec.skip((order, -1), item, _Bad("malformed_caption", path, None, f"{path}: not UTF-8 text ({e})"))
        return []
    spans: dict[tuple[float, float], _Span] = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        fields = line.split("#")
        problem = None
        if len(fields) != 4:
            problem = f"expected 4 '#'-separated fields (caption#tokens#start#end), got {len(fields)}"
        elif not fields[0].strip():
            problem = "empty caption"
        else:
            try:
                s, e = _parse_float(fields[2]), _parse_float(fields[3])
            except ValueError:
                problem = f"non-numeric span {fields[2]!r}, {fields[3]!r}"
            else:
                if not (math.isfinite(s) and math.isfinite(e)):
                    problem = f"non-finite span {s}, {e}"
                elif s < 0 or e < 0:
                    problem = f"negative span {s:g}, {e:g}"
                elif not (s == 0.0 and e == 0.0) and e < s:
                    problem = f"span end {e:g} before start {s:g}"
        if problem is not None:
            msg = f"{_where(path, n)}: malformed caption line: {problem}"
            rec.skip((order, -1), item, _Bad("malformed_caption", path, n, msg))
            continue
        key = (s, e)
        if key not in spans:
            spans[key] = _Span(s, e, [], n)
        spans[key].captions.append(fields[0].strip())
    return list(spans.values())


def _amass_rel(source_path: str) -> str:
    """'./pose_data/KIT/3/x_poses.npy' -> 'KIT/3/x_poses.npz'."""
    p = source_path.strip().replace("\\", "/")
    while p.startswith("./"):
        p = p[2:]
    if p.startswith("pose_data/"):
        p = p[len("pose_data/") :]
    if p.endswith(".npy"):
        p = p[:-4] + ".npz"
    return p


def _trim_seconds(source_path: str) -> float:
    return sum(sec for key, sec in TRIMS if key in source_path)


def _load_amass(path: Path) -> _Amass:
    """Read one AMASS file; raises _Bad with the reason."""

    def bad(reason: str, what: str) -> _Bad:
        return _Bad(reason, path, None, f"{path}: {what}")

    if not path.is_file():
        raise bad("missing_amass", "AMASS file not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            keys = set(data.files)
            missing = [k for k in ("poses", "trans") if k not in keys]
            if missing:
                raise bad("bad_amass_file", f"no {' / '.join(missing)} array (has {sorted(keys)})")
            poses = np.asarray(data["poses"], dtype=np.float64)
            trans = np.asarray(data["trans"], dtype=np.float64)
            rate_key = next((k for k in ("mocap_framerate", "mocap_frame_rate") if k in keys), None)
            rate = None if rate_key is None else np.asarray(data[rate_key])
    except _Bad:
        raise
    except Exception as e:  # corrupt zip, pickled arrays, non-numeric dtype
        raise bad("bad_amass_file", f"cannot read AMASS arrays: {type(e).__name__}: {e}") from None
    if poses.ndim != 2 or poses.shape[1] not in (156, 72):
        raise bad("bad_pose_shape", f"poses must be (T, 156) SMPL-H or (T, 72) SMPL, got {poses.shape}")
    t = poses.shape[0]
    if trans.shape != (t, 3):
        raise bad("bad_pose_shape", f"trans must be ({t}, 3) to match poses, got {trans.shape}")
    if t < 2:
        raise bad("bad_pose_shape", f"needs at least 2 frames, got {t}")
    if rate is None:
        raise bad("unknown_framerate", "no mocap_framerate / mocap_frame_rate")
    try:
        fps = float(np.asarray(rate, dtype=np.float64).reshape(-1)[0]) if rate.size == 1 else None
    except (TypeError, ValueError):
        fps = None
    if fps is None or not math.isfinite(fps) or fps <= 0:
        raise bad("unknown_framerate", f"{rate_key} must be one finite number > 0, got {rate!r}")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise bad("nan_pose", "poses or trans contain NaN or inf")
    if poses.shape[1] == 156:  # SMPL-H: 22 body joints + 2 zero SMPL hand joints, as PHC
        poses = np.concatenate([poses[:, :66], np.zeros((t, 6))], axis=1)
    return _Amass(poses.reshape(t, 24, 3), trans, fps)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs along axis 0 so consecutive ones lie in the same hemisphere."""
    q = q.copy()
    flips = np.sum(q[1:] * q[:-1], axis=-1) < 0
    q[1:] *= np.cumprod(np.where(flips, -1.0, 1.0), axis=0)[..., None]
    return q


def _slerp(q0: np.ndarray, q1: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit wxyz quaternions, shortest arc.

    q0, q1: (..., 4); f: fractions broadcastable to (...). f = 0 gives q0, f = 1 gives q1
    (or -q1 when q0 . q1 < 0, the same rotation).
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    # angle between the two unit 4-vectors, accurate for small angles too
    theta = 2.0 * np.arctan2(np.linalg.norm(q0 - q1, axis=-1), np.linalg.norm(q0 + q1, axis=-1))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-12
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) / safe)
    w1 = np.where(small, f, np.sin(f * theta) / safe)
    q = w0[..., None] * q0 + w1[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _resample(
    poses: np.ndarray, trans: np.ndarray, src_fps: float, t_start: float, n: int, fps: float = FPS
) -> tuple[np.ndarray, np.ndarray, str]:
    """Sample (N, 24, 3) axis-angle poses and (N, 3) trans at times t_start + j / fps, j < n.

    Returns (n, 24, 3) poses, (n, 3) trans and the method ("stride" or "interp"). Times
    must lie within [0, (N - 1) / src_fps].
    """
    num = poses.shape[0]
    k = src_fps / fps
    u0 = t_start * src_fps
    if abs(k - round(k)) < 1e-9 and round(k) >= 1 and abs(u0 - round(u0)) < 1e-6:
        idx = round(u0) + round(k) * np.arange(n)
        if idx[-1] > num - 1:
            raise ValueError(f"sample {idx[-1]} beyond the last frame {num - 1}")
        return poses[idx].copy(), trans[idx].copy(), "stride"
    u = (t_start + np.arange(n) / fps) * src_fps
    if u[0] < -1e-6 or u[-1] > num - 1 + 1e-6:
        raise ValueError(f"sample times {u[0] / src_fps}..{u[-1] / src_fps} s outside the sequence")
    i = np.clip(np.floor(u + 1e-9).astype(np.int64), 0, num - 2)
    f = np.clip(u - i, 0.0, 1.0)
    trans_out = trans[i] * (1.0 - f)[:, None] + trans[i + 1] * f[:, None]
    lo, hi = int(i[0]), int(i[-1]) + 2  # only the source frames that are used
    q = _continuous(rot.mat_to_quat(rot.axis_angle_to_mat(poses[lo:hi])))
    qi = _slerp(q[i - lo], q[i + 1 - lo], f[:, None])
    return rot.mat_to_axis_angle(rot.quat_to_mat(qi)), trans_out, "interp"


def _check_length(job: _Job, length: float, min_seconds: float, max_seconds: float, note: str = "") -> None:
    file, line = job.where
    if length <= _EPS:
        raise _Bad(
            "out_of_range", file, line,
            f"{_where(file, line)}: clip {job.clip_id!r} is empty: its window starts at "
            f"{job.t_start:.4g} s, after its data ends{note}",
        )  # fmt: skip
    if length < min_seconds - _EPS:
        raise _Bad(
            "too_short", file, line,
            f"{_where(file, line)}: clip {job.clip_id!r} lasts {length:.4g} s < min_seconds={min_seconds:g}{note}",
        )  # fmt: skip
    if length > max_seconds + _EPS:
        raise _Bad(
            "too_long", file, line,
            f"{_where(file, line)}: clip {job.clip_id!r} lasts {length:.4g} s > max_seconds={max_seconds:g}{note}",
        )  # fmt: skip


def _build(
    job: _Job, amass: _Amass, kin: Kinematics, amass_path: Path, min_s: float, max_s: float
) -> MotionClip:
    num = amass.poses.shape[0]
    last = (num - 1) / amass.fps  # time of the last source frame
    t_end = min(job.t_end, num / amass.fps)
    note = f" (AMASS sequence {amass_path} lasts {num / amass.fps:.4g} s)" if t_end < job.t_end - _EPS else ""
    if job.t_start > last + _EPS:
        file, line = job.where
        raise _Bad(
            "out_of_range", file, line,
            f"{_where(file, line)}: clip {job.clip_id!r} starts at {job.t_start:.4g} s of {amass_path}, "
            f"which ends at {last:.4g} s",
        )  # fmt: skip
    length = t_end - job.t_start
    _check_length(job, length, min_s, max_s, note)
    n = min(math.ceil(length * FPS - 1e-6), math.floor((last - job.t_start) * FPS + 1e-6) + 1)
    if n < 2:
        file, line = job.where
        raise _Bad(
            "too_short", file, line, f"{_where(file, line)}: clip {job.clip_id!r} has {n} frame(s) at 30 fps"
        )
    poses, trans, method = _resample(amass.poses, amass.trans, amass.fps, job.t_start, n)
    params = {
        "source_path": job.row.source_path,
        "amass_file": job.amass_rel,
        "start_frame": job.row.start_frame,
        "end_frame": job.row.end_frame,
        "span": [job.span[0], job.span[1]],
        "amass_fps": amass.fps,
        "amass_seconds": [job.t_start, job.t_start + n / FPS],
        "resampling": method,
        "mirrored": False,
    }
    clip = MotionClip.from_smpl(
        job.base_id, poses.reshape(n, 72), trans, job.captions, pelvis_offset=SMPL_PELVIS_OFFSET,
        source="humanml3d", family="", params=params, split=job.split,
    )  # fmt: skip
    if job.mirror:
        clip = clip.mirrored(captions=list(job.captions) if job.captions_mirrored else None)
    if clip.clip_id != job.clip_id:  # MotionClip.mirrored's id rule must match HumanML3D's
        raise HumanML3DError(f"internal: built {clip.clip_id!r}, expected {job.clip_id!r}")
    pos, mats = kin.forward(clip.root_pos, clip.local_rotations())
    shift = float(kin.lowest_point(pos, mats).min())
    clip.root_pos[:, 2] -= shift
    clip.params["ground_shift"] = -shift
    return clip


# ------------------------------------------------------------------ public API
def load_humanml3d(
    humanml3d_dir,
    amass_dir,
    *,
    strict: bool = False,
    splits=SPLITS,
    min_seconds: float = 2.0,
    max_seconds: float = 10.0,
    progress: bool = True,
    model: mujoco.MjModel | None = None,
) -> LoadResult:
    """Load the HumanML3D clips of ``splits`` from their AMASS sources (see module docstring).

    Raises HumanML3DError for a missing directory, split file or index.csv, a bad
    index.csv header, an unknown split name, and (strict=True) the first bad item.
    """
    hdir, adir = Path(humanml3d_dir), Path(amass_dir)
    for d, what in ((hdir, "HumanML3D"), (adir, "AMASS")):
        if not d.is_dir():
            raise HumanML3DError(f"{d}: {what} directory not found")
    splits = (splits,) if isinstance(splits, str) else tuple(splits)
    for s in splits:
        if s not in SPLITS:
            raise HumanML3DError(f"unknown split {s!r}; expected some of {SPLITS}")
    if not (0 <= min_seconds <= max_seconds):
        raise ValueError(f"need 0 <= min_seconds <= max_seconds, got {min_seconds}, {max_seconds}")
    if model is None:
        from harness.sim.model import build_model

        model = build_model()
    kin = Kinematics(model)
    rec = _Recorder(strict)

    entries = [
        (s, name, hdir / f"{s}.txt", line) for s in splits for name, line in _read_split(hdir / f"{s}.txt")
    ]
    index_path = hdir / "index.csv"
    index = _read_index(index_path, rec)
    texts = hdir / "texts"

    bar = tqdm(total=len(entries), desc="HumanML3D", unit="id", disable=not progress)
    try:
        # pass 1: captions, index rows and clip windows; no AMASS file is read yet
        groups: dict[str, list[tuple[int, list[_Job]]]] = {}
        seen: dict[str, tuple[Path, int]] = {}
        for i, (split, name, split_file, split_line) in enumerate(entries):
            try:
                jobs = _plan(i, split, name, split_file, split_line, seen, texts, index, index_path, rec)
                jobs = [j for j in jobs if _precheck(j, rec, min_seconds, max_seconds)]
            except _Bad as bad:
                rec.skip((i, -1), name, bad)
                jobs = []
            if jobs:
                groups.setdefault(jobs[0].amass_rel, []).append((i, jobs))
            else:
                bar.update(1)

        # pass 2: each AMASS file read once, all its clips built, then released
        clips: list[tuple[tuple[int, int], MotionClip]] = []
        for rel, users in groups.items():
            path = adir / rel
            try:
                amass = _load_amass(path)
            except _Bad as bad:
                for i, jobs in users:
                    rec.skip((i, -1), jobs[0].entry_id, _with_item(bad, jobs[0].entry_id))
                    bar.update(1)
                continue
            for _, jobs in users:
                for job in jobs:
                    try:
                        clips.append((job.order, _build(job, amass, kin, path, min_seconds, max_seconds)))
                    except _Bad as bad:
                        rec.skip(job.order, job.clip_id, bad)
                bar.update(1)
            del amass
    finally:
        bar.close()
    clips.sort(key=lambda c: c[0])
    return LoadResult(clips=[c for _, c in clips], skipped=rec.sorted())


def _with_item(bad: _Bad, item: str) -> _Bad:
    return _Bad(bad.reason, bad.file, bad.line, f"{bad.message} (clip {item!r})")


def _precheck(job: _Job, rec: _Recorder, min_seconds: float, max_seconds: float) -> bool:
    """Length filter on the nominal window, before any AMASS file is read."""
    try:
        _check_length(job, job.t_end - job.t_start, min_seconds, max_seconds)
    except _Bad as bad:
        rec.skip(job.order, job.clip_id, bad)
        return False
    return True


def _plan(
    i: int,
    split: str,
    name: str,
    split_file: Path,
    split_line: int,
    seen: dict[str, tuple[Path, int]],
    texts: Path,
    index: dict[str, _IndexRow | _Bad],
    index_path: Path,
    rec: _Recorder,
) -> list[_Job]:
    """The clips of one split-file id (raises _Bad for id-level problems)."""
    if name in seen:
        f, ln = seen[name]
        raise _Bad(
            "duplicate_id", split_file, split_line,
            f"{_where(split_file, split_line)}: id {name!r} already listed at {_where(f, ln)}",
        )  # fmt: skip
    seen[name] = (split_file, split_line)
    mirror = name.startswith("M")
    base = name[1:] if mirror else name
    text_path = texts / f"{name}.txt"
    captions_mirrored = mirror
    if not text_path.is_file() and mirror and (texts / f"{base}.txt").is_file():
        text_path, captions_mirrored = texts / f"{base}.txt", False  # swap side words instead
    if not text_path.is_file():
        raise _Bad(
            "missing_text", text_path, None,
            f"{text_path}: caption file not found (id {name!r} of {_where(split_file, split_line)})",
        )  # fmt: skip
    spans = _read_captions(text_path, name, i, rec)
    if not spans:
        raise _Bad("no_captions", text_path, None, f"{text_path}: no valid caption line (id {name!r})")
    row = index.get(base)
    if row is None:
        of = f" (base of {name!r})" if mirror else ""
        raise _Bad("not_in_index", index_path, None, f"{index_path}: no row for {base!r}{of}")
    if isinstance(row, _Bad):
        raise row
    if "humanact12" in row.source_path:
        raise _Bad(
            "not_amass", index_path, row.line,
            f"{_where(index_path, row.line)}: {base!r} comes from humanact12, not AMASS ({row.source_path})",
        )  # fmt: skip
    trim = _trim_seconds(row.source_path)
    t0 = trim + row.start_frame / HUMANML3D_FPS
    t1 = trim + row.end_frame / HUMANML3D_FPS
    rel = _amass_rel(row.source_path)
    jobs, k = [], 0
    for j, sp in enumerate(spans):
        if sp.whole:
            base_id, start, end, where = base, t0, t1, (str(index_path), row.line)
        else:
            base_id, start, end = f"{base}_{k}", t0 + sp.start, min(t0 + sp.end, t1)
            where = (str(text_path), sp.line)
            k += 1
        clip_id = "M" + base_id if mirror else base_id
        jobs.append(
            _Job(
                order=(i, j),
                clip_id=clip_id,
                base_id=base_id,
                entry_id=name,
                split=split,
                captions=sp.captions,
                mirror=mirror,
                captions_mirrored=captions_mirrored,
                span=(sp.start, sp.end),
                row=row,
                amass_rel=rel,
                t_start=start,
                t_end=end,
                where=where,
            )  # fmt: skip
        )
    return jobs
