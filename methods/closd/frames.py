"""The planner's frame representation, and back to simulator positions.

A frame is 78 numbers relative to an anchor (the newest prefix frame's root position and
heading): the root's position (x, y in the anchor's heading frame, z as it is), its
orientation in the anchor's heading frame (6D: the rotated x and z axes), and the 69 hinge
angles. So a plan does not depend on where the body stands or which way it faces; the
clip format's joint angles need no inverse kinematics for the tracker.
"""

from __future__ import annotations

import numpy as np

from harness.sim import rotations as rot

FRAME_DIM = 3 + 6 + 69


def anchor_of(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 76) -> the root's (..., 2) ground position and (...) heading angle."""
    return qpos[..., :2], rot.heading_angle(qpos[..., 3:7])


def to_frames(qpos: np.ndarray, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(..., T, 76) positions -> (..., T, 78) frames relative to the anchor (..., 2), (...)."""
    inv = rot.yaw_mat(-yaw)[..., None, :, :]  # (..., 1, 3, 3)
    d = np.concatenate([qpos[..., :2] - xy[..., None, :], np.zeros(qpos.shape[:-1] + (1,))], -1)
    pos = np.einsum("...ij,...j->...i", inv, d)
    pos[..., 2] = qpos[..., 2]
    r = np.einsum("...ij,...jk->...ik", inv, rot.quat_to_mat(qpos[..., 3:7]))
    return np.concatenate([pos, rot.mat_to_tan_norm(r), qpos[..., 7:]], -1)


def to_qpos(frames: np.ndarray, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Inverse of ``to_frames``."""
    fwd = rot.yaw_mat(yaw)[..., None, :, :]
    d = np.concatenate([frames[..., :2], np.zeros(frames.shape[:-1] + (1,))], -1)
    pos = np.einsum("...ij,...j->...i", fwd, d)
    root = np.concatenate([pos[..., :2] + xy[..., None, :], frames[..., 2:3]], -1)
    r = np.einsum("...ij,...jk->...ik", fwd, rot.tan_norm_to_mat(frames[..., 3:9]))
    return np.concatenate([root, rot.mat_to_quat(r), frames[..., 9:]], -1)


def upsample(qpos: np.ndarray, step: int, start: np.ndarray | None = None) -> np.ndarray:
    """(T, 76) frames ``step`` control steps apart -> (T * step, 76) at every control step,
    linear in positions and angles, normalised-linear in the root quaternion (short arcs);
    ``start`` (76,), the frame before the first, is interpolated from too."""
    if step == 1:
        return qpos.copy()
    prev = np.concatenate([start[None] if start is not None else qpos[:1], qpos[:-1]])
    out = []
    for a, b in zip(prev, qpos, strict=True):
        qb = b[3:7] * (1.0 if np.dot(a[3:7], b[3:7]) >= 0 else -1.0)
        for j in range(1, step + 1):
            w = j / step
            f = (1 - w) * a + w * b
            q = (1 - w) * a[3:7] + w * qb
            f[3:7] = q / np.linalg.norm(q)
            out.append(f)
    return np.stack(out)
