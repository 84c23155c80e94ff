"""Logs humanoid rollouts to rerun ``.rrd`` files; ``rerun FILE.rrd`` replays them.

Layout of a recording: ``world/floor`` (static), and per rollout ``world/env_<k>``
with one entity per body (``.../bodies/<name>``) whose Transform3D changes every
frame on the ``frame`` and ``time`` timelines, the body's geom logged once (static)
in the body frame, and the caption as a static TextDocument plus a label.
Rollouts are laid side by side ``spacing`` metres apart along y for viewing (a
static offset of ``world/env_<k>``; the body transforms are the true world poses).
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from harness.sim import skeleton as sk

_COLOR = (204, 153, 102)


def _z_to(direction: np.ndarray) -> np.ndarray:
    """xyzw quaternion rotating +z onto the unit vector ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    s = np.linalg.norm(axis)
    c = float(np.dot(z, direction))
    if s < 1e-9:
        return np.array([0.0, 0.0, 0.0, 1.0]) if c > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    half = np.arctan2(s, c) / 2
    return np.concatenate([axis / s * np.sin(half), [np.cos(half)]])


def _log_geoms(rec: rr.RecordingStream, root: str) -> None:
    for body in sk.BODIES:
        path = f"{root}/bodies/{body.name}/geom"
        if body.geom[0] == "capsule":
            _, radius, fromto = body.geom
            a, b = np.array(fromto[:3]), np.array(fromto[3:])
            length = float(np.linalg.norm(b - a))
            arch = rr.Capsules3D(
                lengths=[length], radii=[radius], translations=[a],
                quaternions=[_z_to((b - a) / max(length, 1e-12))], colors=[_COLOR],
            )  # fmt: skip
        else:
            _, half, centre = body.geom
            arch = rr.Boxes3D(half_sizes=[half], centers=[centre], colors=[_COLOR])
        rec.log(path, arch, static=True)


def log_rollouts(
    path: str | os.PathLike,
    body_pos: np.ndarray,
    body_quat: np.ndarray,
    captions: str | list[str],
    fps: float = 30.0,
    spacing: float = 1.5,
    application_id: str = "harness",
    segments: list[list[tuple[int, str]]] | None = None,
    fall_frames: list[int] | None = None,
    root_path: bool = False,
    pushes: list[list[tuple[int, float, float]]] | None = None,
    push_dv: float = 0.0,
) -> Path:
    """Write rollouts to ``path`` (.rrd), atomically. Returns the path.

    Args:
        body_pos: (T, 24, 3) or (E, T, 24, 3) global body origins.
        body_quat: same leading shape, (..., 24, 4) wxyz body orientations.
        captions: one caption, or one per rollout (E).
        fps: frames per second of the rollout (30 for the harness's control rate).
        segments: per rollout, [(first frame, caption), ...] when the caption changes during
            it: ``world/env_<k>/caption`` then holds the caption in force at each frame.
        fall_frames: per rollout, the frame it fell at (-1: it did not), logged as
            ``world/env_<k>/fall`` (a text entry and a red marker at the pelvis from then on).
        root_path: also log the pelvis's path over the floor (``world/env_<k>/root_path``).
        pushes: per rollout, [(frame, dx, dy), ...] its pushes (``harness run --perturb``) of
            ``push_dv`` m/s, logged as ``world/env_<k>/push`` (a text entry and an arrow at the
            pelvis at each push frame).
    """
    body_pos = np.asarray(body_pos, dtype=np.float64)
    body_quat = np.asarray(body_quat, dtype=np.float64)
    if body_pos.ndim == 3:
        body_pos, body_quat = body_pos[None], body_quat[None]
    if body_pos.ndim != 4 or body_pos.shape[2:] != (sk.NUM_BODIES, 3):
        raise ValueError(f"body_pos must be (T, 24, 3) or (E, T, 24, 3), got {body_pos.shape}")
    if body_quat.shape != body_pos.shape[:3] + (4,):
        raise ValueError(f"body_quat must be {body_pos.shape[:3] + (4,)}, got {body_quat.shape}")
    n_env, n_frames = body_pos.shape[:2]
    if isinstance(captions, str):
        captions = [captions] * n_env
    if len(captions) != n_env:
        raise ValueError(f"got {len(captions)} captions for {n_env} rollouts")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    # a deterministic recording id: the same rollout gives the same recording
    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid5(uuid.NAMESPACE_URL, str(path)))
    rec.save(tmp)
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        half = spacing * n_env / 2 + 2.0
        rec.log(
            "world/floor",
            rr.Boxes3D(half_sizes=[[half, half, 0.005]], centers=[[0.0, spacing * (n_env - 1) / 2, -0.005]],
                       colors=[(128, 128, 128)]),
            static=True,
        )  # fmt: skip
        frames = np.arange(n_frames)
        times = rr.TimeColumn("frame", sequence=frames)
        seconds = rr.TimeColumn("time", duration=frames / fps)
        xyzw = body_quat[..., [1, 2, 3, 0]]
        for e in range(n_env):
            root = f"world/env_{e}"
            rec.log(root, rr.Transform3D(translation=[0.0, spacing * e, 0.0]), static=True)
            if segments is not None and len(segments[e]) > 1:
                for start, text in segments[e]:
                    rec.set_time("frame", sequence=int(start))
                    rec.set_time("time", duration=start / fps)
                    rec.log(f"{root}/caption", rr.TextDocument(text))
            else:
                rec.log(f"{root}/caption", rr.TextDocument(captions[e]), static=True)
            if root_path:
                path_xy = np.c_[body_pos[e, :, 0, :2], np.full(n_frames, 0.01)]
                rec.log(f"{root}/root_path", rr.LineStrips3D([path_xy], colors=[(60, 120, 220)]), static=True)
            if fall_frames is not None and fall_frames[e] >= 0:
                f = int(fall_frames[e])
                rec.set_time("frame", sequence=f)
                rec.set_time("time", duration=f / fps)
                rec.log(f"{root}/fall", rr.TextLog(f"fell at {f / fps:.2f} s", level="WARN"))
                rec.log(
                    f"{root}/fall_marker",
                    rr.Points3D([body_pos[e, f, 0]], colors=[(220, 30, 30)], radii=[0.08]),
                )
            for f, dx, dy in pushes[e] if pushes is not None else []:
                rec.set_time("frame", sequence=int(f))
                rec.set_time("time", duration=f / fps)
                angle = float(np.degrees(np.arctan2(dy, dx)))
                rec.log(
                    f"{root}/push",
                    rr.TextLog(f"push {push_dv:g} m/s toward {angle:.0f} deg at {f / fps:.2f} s"),
                )
                rec.log(f"{root}/push_arrow", rr.Arrows3D(origins=[body_pos[e, int(f), 0]],
                        vectors=[[0.6 * dx, 0.6 * dy, 0.0]], colors=[(240, 160, 20)]))  # fmt: skip
            _log_geoms(rec, root)
            for b, name in enumerate(sk.BODY_NAMES):
                rec.send_columns(
                    f"{root}/bodies/{name}",
                    indexes=[times, seconds],
                    columns=rr.Transform3D.columns(translation=body_pos[e, :, b], quaternion=xyzw[e, :, b]),
                )
            label = rr.Points3D([[0.0, 0.0, 0.35]], labels=[captions[e]], radii=[0.0])
            rec.log(f"{root}/bodies/Pelvis/label", label, static=True)
        rec.flush()
    finally:
        rec.disconnect()
    os.replace(tmp, path)
    return path
