"""Rollouts to a rerun recording, each with its caption."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.rollout.store import RolloutSet


def log_rollout_set(
    rs: RolloutSet, path: str | Path, limit: int = 16, group: str = "main", rep: int | None = 0,
    segments: dict[str, list] | None = None, root_path: bool = False,
) -> Path:  # fmt: skip
    """The first ``limit`` rollouts of (group, rep) side by side (``rep`` None: every
    replication); shorter ones hold their last frame. Body orientations come from the stored
    qpos by forward kinematics; falls are marked. ``segments`` (rollout id -> [(first frame,
    caption), ...]) logs the caption in force at each frame."""
    from harness.motion.kinematics import Kinematics
    from harness.sim import rotations as rot
    from harness.sim.model import build_model
    from harness.sim.pose import qpos_to_local_rotations
    from harness.viz.rerun_log import log_rollouts

    sel = rs.table["group"] == group
    if rep is not None:
        sel &= rs.table["rep"] == rep
    rows = rs.table[sel].sort_values(["rep", "item"]).head(limit)
    if rows.empty:
        raise ValueError(
            f"{rs.root}: no rollouts in group {group!r}" + (f", rep {rep}" if rep is not None else "")
        )
    kin = Kinematics(build_model())
    n = int(rows["frames"].max())
    pos = np.zeros((len(rows), n, 24, 3))
    quat = np.zeros((len(rows), n, 24, 4))
    captions = []
    for i, row in enumerate(rows.itertuples()):
        p, m = kin.forward(*qpos_to_local_rotations(rs.frames_of("qpos", row)))
        pad = n - len(p)
        pos[i] = np.concatenate([p, np.repeat(p[-1:], pad, 0)])
        q = rot.mat_to_quat(m)
        quat[i] = np.concatenate([q, np.repeat(q[-1:], pad, 0)])
        captions.append(f"[{row.rollout_id}{' FELL' if row.fallen else ''}] {row.caption}")
    segs = (
        [segments.get(r, [(0, c)]) for r, c in zip(rows["rollout_id"], rows["caption"], strict=True)]
        if segments
        else None
    )
    pushes, dv = None, 0.0
    if "pushes" in rows.columns:  # a run with --perturb: each push a text entry and an arrow
        import json

        pushes = [json.loads(p) for p in rows["pushes"]]
        dv = float(
            ((rs.manifest.get("provenance") or {}).get("config") or {}).get("perturb", {}).get("dv", 0.0)
        )
    return log_rollouts(path, pos, quat, captions, segments=segs, fall_frames=[int(f) for f in rows["fall_frame"]],
                        root_path=root_path, pushes=pushes, push_dv=dv)  # fmt: skip
