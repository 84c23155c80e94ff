"""``harness render``: saved rollouts drawn as picture strips with MuJoCo's offscreen renderer.

One row per rollout, ``frames`` frames evenly spaced over its length, its caption above the
row; the frames after a fall get a red border. Without a display MuJoCo needs
``MUJOCO_GL=egl``, which this command sets when ``DISPLAY`` is unset (before MuJoCo is
imported: the backend is chosen at import).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from harness.cli_args import positive_int

CAPTION_H = 22  # pixels of caption text above each row


def pick_rows(rs, group: str = "main", rep: int = 0, families: list[str] | None = None, limit: int = 8):
    """Rollouts to draw: the first of each family in ``families`` (in that order), else the
    first ``limit`` of (group, rep) by item."""
    rows = rs.table[(rs.table["group"] == group) & (rs.table["rep"] == rep)].sort_values("item")
    if rows.empty:
        raise ValueError(f"{rs.root}: no rollouts in group {group!r}, rep {rep}")
    if not families:
        return rows.head(limit)
    known = sorted(set(rows["family"]))
    unknown = [f for f in families if f not in known]
    if unknown:
        raise ValueError(f"{rs.root}: no rollouts of family {', '.join(unknown)}; known: {', '.join(known)}")
    return rows.loc[[rows.index[rows["family"] == f][0] for f in families]]


def render_strip(rollouts: str | Path, out: str | Path, families: list[str] | None = None, rep: int = 0,
                 frames: int = 6, limit: int = 8, size: tuple[int, int] = (240, 200)) -> Path:  # fmt: skip
    """Write a PNG strip of saved rollouts (see the module docstring); returns its path.
    ``size``: (height, width) of one frame in pixels."""
    if "DISPLAY" not in os.environ:
        os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco
    from PIL import Image, ImageDraw

    from harness.io import atomic_path
    from harness.rollout.store import load_rollouts
    from harness.sim.model import build_model

    if frames < 1:
        raise ValueError(f"--frames must be >= 1, got {frames}")
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ValueError(f"--out {out}: a .png file")
    rs = load_rollouts(rollouts)
    rows = pick_rows(rs, rep=rep, families=families, limit=limit)
    model = build_model()
    data = mujoco.MjData(model)
    h, w = size
    renderer = mujoco.Renderer(model, h, w)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = 3.2, 135.0, -12.0
    sheet = Image.new("RGB", (frames * w, len(rows) * (h + CAPTION_H)), "white")
    draw = ImageDraw.Draw(sheet)
    for r, row in enumerate(rows.itertuples()):
        qpos = rs.frames_of("qpos", row)
        top = r * (h + CAPTION_H)
        fell = f" (fell at {row.fall_frame / 30:.1f} s)" if row.fallen else ""
        draw.text((4, top + 4), f"{row.family}: {row.caption}{fell}"[: frames * w // 6], fill="black")
        for j, t in enumerate(np.linspace(0, len(qpos) - 1, frames).round().astype(int)):
            data.qpos[:] = qpos[t]
            mujoco.mj_forward(model, data)
            cam.lookat[:] = [data.qpos[0], data.qpos[1], 0.9]
            renderer.update_scene(data, camera=cam)
            frame = Image.fromarray(renderer.render())
            x, y = j * w, top + CAPTION_H
            sheet.paste(frame, (x, y))
            fd = ImageDraw.Draw(sheet)
            fd.text((x + 4, y + 4), f"{t / 30:.1f} s", fill="white")
            if row.fallen and t >= row.fall_frame:
                fd.rectangle([x, y, x + w - 1, y + h - 1], outline="red", width=3)
    renderer.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        sheet.save(tmp, format="PNG")
    return out


def _main(args: argparse.Namespace) -> int:
    families = args.families.split(",") if args.families else None
    path = render_strip(args.rollouts, args.out, families, args.rep, args.frames, args.limit)
    print(f"wrote {path}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "render",
        help="draw saved rollouts as a PNG strip (MuJoCo offscreen rendering)",
        description="One row per rollout (its caption above it; red borders after a fall), FRAMES frames "
        "evenly spaced over its length. Without a display it renders with EGL (MUJOCO_GL=egl).",
    )
    p.add_argument("--rollouts", required=True, metavar="DIR", help="rollout directory (harness run)")
    p.add_argument("--out", required=True, metavar="FILE.png", help="picture to write")
    p.add_argument("--families", metavar="F1,F2", help="one rollout of each of these families, in this order")
    p.add_argument("--rep", type=int, default=0, help="which replication (default 0)")
    p.add_argument("--frames", type=positive_int, default=6, help="frames per rollout (default 6)")
    p.add_argument("--limit", type=positive_int, default=8, help="rollouts without --families (default 8)")
    p.set_defaults(func=_main)
