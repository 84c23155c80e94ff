"""``harness render``: saved rollouts drawn with MuJoCo's offscreen renderer, as a picture strip
(``.png``) or a video (``.mp4``).

A strip has one row per rollout, ``frames`` frames evenly spaced over its length and its
caption above the row. A video has one tile per rollout (its caption above it), all played
together at the control rate (30 frames per second: real time); a rollout that ended early
holds its last frame. In both, what comes after a fall gets a red border. Without a display
MuJoCo needs ``MUJOCO_GL=egl``, which this command sets when ``DISPLAY`` is unset (before
MuJoCo is imported: the backend is chosen at import).
"""

from __future__ import annotations

import argparse
import math
import os
import textwrap
from pathlib import Path

import numpy as np

from harness.cli_args import positive_int

CAPTION_H = 22  # pixels of one caption line
FRAME_SIZE = (240, 200)  # (height, width) of one rendered view
CONTROL_HZ = 30  # rollouts store one frame per control step
RED = (255, 0, 0)
SUFFIXES = (".png", ".mp4")


def pick_rows(rs, group: str = "main", rep: int = 0, families: list[str] | None = None, limit: int = 8):
    """Rollouts to draw: the first of each family in ``families`` (in that order; ``["all"]``:
    every family present, by name), else the first ``limit`` of (group, rep) by item."""
    rows = rs.table[(rs.table["group"] == group) & (rs.table["rep"] == rep)].sort_values("item")
    if rows.empty:
        raise ValueError(f"{rs.root}: no rollouts in group {group!r}, rep {rep}")
    if not families:
        return rows.head(limit)
    known = sorted(set(rows["family"]))
    if families == ["all"]:
        families = known
    unknown = [f for f in families if f not in known]
    if unknown:
        raise ValueError(f"{rs.root}: no rollouts of family {', '.join(unknown)}; known: {', '.join(known)}")
    return rows.loc[[rows.index[rows["family"] == f][0] for f in families]]


def odometry(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, nq) free-root poses -> (T,) horizontal distance from the first frame's root in m, (T,)
    heading change since the first frame in degrees (unwrapped, + is to the left). The camera
    follows the root, so travel and turns are printed on each view instead of seen."""
    dist = np.linalg.norm(qpos[:, :2] - qpos[0, :2], axis=1)
    w, x, y, z = qpos[:, 3:7].T
    yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return dist, np.degrees(yaw - yaw[0])


def _stamp(t: int, dist: np.ndarray, turn: np.ndarray) -> str:
    return f"{t / CONTROL_HZ:.1f} s  {dist[t]:.1f} m  {turn[t]:+.0f} deg"


def _label(row) -> str:
    fell = f" (fell at {row.fall_frame / CONTROL_HZ:.1f} s)" if row.fallen else ""
    return f"{row.family}: {row.caption}{fell}"


class _Views:
    """The humanoid drawn at one stored pose, from a camera that follows the root."""

    def __init__(self, size: tuple[int, int]):
        import mujoco

        from harness.sim.model import build_model

        self._mj = mujoco
        self.model = build_model()
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, *size)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.distance, self.cam.azimuth, self.cam.elevation = 3.2, 135.0, -12.0

    def draw(self, qpos: np.ndarray):
        """(nq,) pose -> PIL image of FRAME_SIZE."""
        from PIL import Image

        self.data.qpos[:] = qpos
        self._mj.mj_forward(self.model, self.data)
        self.cam.lookat[:] = [self.data.qpos[0], self.data.qpos[1], 0.9]
        self.renderer.update_scene(self.data, camera=self.cam)
        return Image.fromarray(self.renderer.render())

    def close(self) -> None:
        self.renderer.close()


def _strip(rs, rows, views: _Views, frames: int, size: tuple[int, int]):
    from PIL import Image, ImageDraw

    h, w = size
    sheet = Image.new("RGB", (frames * w, len(rows) * (h + CAPTION_H)), "white")
    draw = ImageDraw.Draw(sheet)
    for r, row in enumerate(rows.itertuples()):
        qpos = rs.frames_of("qpos", row)
        dist, turn = odometry(qpos)
        top = r * (h + CAPTION_H)
        draw.text((4, top + 4), _label(row)[: frames * w // 6], fill="black")
        for j, t in enumerate(np.linspace(0, len(qpos) - 1, frames).round().astype(int)):
            x, y = j * w, top + CAPTION_H
            sheet.paste(views.draw(qpos[t]), (x, y))
            draw.text((x + 4, y + 4), _stamp(t, dist, turn), fill="white")
            if row.fallen and t >= row.fall_frame:
                draw.rectangle([x, y, x + w - 1, y + h - 1], outline=RED, width=3)
    return sheet


def _video(rs, rows, views: _Views, size: tuple[int, int], tmp: Path, progress: bool) -> None:
    """Tiles of (2 caption lines + one view), at most 4 a row, one video frame per stored frame."""
    import av
    from PIL import Image, ImageDraw
    from tqdm import tqdm

    h, w = size
    cols = min(len(rows), 4)
    grid_rows = math.ceil(len(rows) / cols)
    tile_h = h + 2 * CAPTION_H
    width, height = cols * w, grid_rows * tile_h
    width, height = width + width % 2, height + height % 2  # yuv420p needs even sides
    qposes = [rs.frames_of("qpos", row) for row in rows.itertuples()]
    odo = [odometry(q) for q in qposes]
    labels = [textwrap.wrap(_label(row), w // 6)[:2] for row in rows.itertuples()]
    length = max(len(q) for q in qposes)
    shown: dict[int, tuple[int, object]] = {}  # tile -> (frame, view): an ended rollout is drawn once
    container = av.open(str(tmp), mode="w", format="mp4")
    try:
        stream = container.add_stream("libx264", rate=CONTROL_HZ)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for t in tqdm(range(length), desc="render", unit="frame", disable=not progress):
            sheet = Image.new("RGB", (width, height), "white")
            draw = ImageDraw.Draw(sheet)
            for k, row in enumerate(rows.itertuples()):
                x, y = (k % cols) * w, (k // cols) * tile_h
                for line_no, line in enumerate(labels[k]):
                    draw.text((x + 4, y + 4 + line_no * (CAPTION_H - 8)), line, fill="black")
                tf = min(t, len(qposes[k]) - 1)
                if shown.get(k, (None,))[0] != tf:
                    shown[k] = (tf, views.draw(qposes[k][tf]))
                sheet.paste(shown[k][1], (x, y + 2 * CAPTION_H))
                draw.text((x + 4, y + 2 * CAPTION_H + 4), _stamp(tf, *odo[k]), fill="white")
                if row.fallen and tf >= row.fall_frame:
                    draw.rectangle([x, y + 2 * CAPTION_H, x + w - 1, y + tile_h - 1], outline=RED, width=3)
            for packet in stream.encode(av.VideoFrame.from_ndarray(np.asarray(sheet), format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    finally:
        container.close()


def render(rollouts: str | Path, out: str | Path, families: list[str] | None = None, rep: int = 0,
           frames: int = 6, limit: int = 8, size: tuple[int, int] = FRAME_SIZE,
           progress: bool = False) -> Path:  # fmt: skip
    """Write a PNG strip or an MP4 video of saved rollouts (by ``out``'s suffix; see the module
    docstring); returns its path. ``size``: (height, width) of one view in pixels; ``frames``:
    views per rollout of a strip."""
    if "DISPLAY" not in os.environ:
        os.environ.setdefault("MUJOCO_GL", "egl")
    from harness.io import atomic_path
    from harness.rollout.store import load_rollouts

    if frames < 1:
        raise ValueError(f"--frames must be >= 1, got {frames}")
    out = Path(out)
    if out.suffix.lower() not in SUFFIXES:
        raise ValueError(f"--out {out}: a .png (strip) or .mp4 (video) file")
    rs = load_rollouts(rollouts)
    rows = pick_rows(rs, rep=rep, families=families, limit=limit)
    views = _Views(size)
    try:
        with atomic_path(out) as tmp:
            if out.suffix.lower() == ".png":
                _strip(rs, rows, views, frames, size).save(tmp, format="PNG")
            else:
                _video(rs, rows, views, size, tmp, progress)
    finally:
        views.close()
    return out


def _main(args: argparse.Namespace) -> int:
    families = args.families.split(",") if args.families else None
    path = render(
        args.rollouts, args.out, families, args.rep, args.frames, args.limit, progress=not args.quiet
    )
    print(f"wrote {path}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "render",
        help="draw saved rollouts as a PNG strip or an MP4 video (MuJoCo offscreen rendering)",
        description="FILE.png: one row per rollout (its caption above it), FRAMES frames evenly spaced "
        "over its length. FILE.mp4: one tile per rollout, all played together in real time (30 frames "
        "per second). Each view is stamped with the time, the root's travel and its turn since the start (the "
        "camera follows the root); after a fall, red borders. Without a display it renders with EGL (MUJOCO_GL=egl).",
    )
    p.add_argument("--rollouts", required=True, metavar="DIR", help="rollout directory (harness run)")
    p.add_argument("--out", required=True, metavar="FILE.png|FILE.mp4", help="picture or video to write")
    p.add_argument("--families", metavar="F1,F2",
                   help="one rollout of each of these families, in this order ('all': every family, by name)")  # fmt: skip
    p.add_argument("--rep", type=int, default=0, help="which replication (default 0)")
    p.add_argument("--frames", type=positive_int, default=6, help="frames per rollout of a strip (default 6)")
    p.add_argument("--limit", type=positive_int, default=8, help="rollouts without --families (default 8)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)
