"""Simulator qpos <-> (root position, root orientation, local joint rotations),
and the standardised neutral standing pose every rollout starts from.

qpos layout (nq = 76): root position (3), root quaternion wxyz (4), then 69 hinge
angles in skeleton.JOINT_NAMES order (per body: x, y, z = intrinsic XYZ Euler of
the body's rotation relative to its parent).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from harness.sim import rotations as rot
from harness.sim import skeleton as sk
from harness.sim.ground import GeomExtent

NQ = 7 + sk.NUM_DOFS
NV = 6 + sk.NUM_DOFS

#: Shoulder abduction of the neutral pose (rad): arms hang by the sides, 10 degrees
#: away from the vertical so that hands and hips do not touch.
NEUTRAL_SHOULDER_ANGLE = math.radians(80.0)


def qpos_to_local_rotations(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 76) -> root position (..., 3), local rotations (..., 24, 3, 3).

    Entry 0 of the rotations is the root's world orientation; entry i > 0 is body i's
    rotation relative to its parent.
    """
    qpos = np.asarray(qpos, dtype=np.float64)
    root = rot.quat_to_mat(qpos[..., 3:7])
    angles = qpos[..., 7:].reshape(qpos.shape[:-1] + (sk.NUM_JOINTS, 3))
    local = rot.euler_xyz_to_mat(angles)
    return qpos[..., :3].copy(), np.concatenate([root[..., None, :, :], local], axis=-3)


def local_rotations_to_qpos(root_pos: np.ndarray, local_rot: np.ndarray) -> np.ndarray:
    """Inverse of qpos_to_local_rotations: (..., 3), (..., 24, 3, 3) -> (..., 76)."""
    quat = rot.mat_to_quat(local_rot[..., 0, :, :])
    angles = rot.mat_to_euler_xyz(local_rot[..., 1:, :, :])
    flat = angles.reshape(angles.shape[:-2] + (sk.NUM_DOFS,))
    return np.concatenate([root_pos, quat, flat], axis=-1)


def qvel_from_qpos(model: mujoco.MjModel, qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T, 76) positions sampled at ``fps`` -> (T, 75) velocities by ``mj_differentiatePos``.

    Frame t gets the central difference of frames t-1 and t+1 (one-sided at the ends).
    """
    t = len(qpos)
    qvel = np.zeros((t, model.nv))
    if t < 2:
        return qvel
    prev = np.r_[0, np.arange(t - 1)]
    nxt = np.r_[np.arange(1, t), t - 1]
    for i in range(t):
        mujoco.mj_differentiatePos(model, qvel[i], (nxt[i] - prev[i]) / fps, qpos[prev[i]], qpos[nxt[i]])
    return qvel


def neutral_joint_angles() -> np.ndarray:
    """(69,) hinge angles of the neutral pose: SMPL rest pose with the arms lowered."""
    angles = np.zeros((sk.NUM_JOINTS, 3))
    # body i's hinges are row i - 1; the left arm points along +y, so lowering it
    # is a negative rotation about x, and the mirror for the right arm
    angles[sk.BODY_INDEX["L_Shoulder"] - 1, 0] = -NEUTRAL_SHOULDER_ANGLE
    angles[sk.BODY_INDEX["R_Shoulder"] - 1, 0] = NEUTRAL_SHOULDER_ANGLE
    return angles.reshape(-1)


def _with_pelvis_roll(roll: float) -> np.ndarray:
    """Neutral qpos (at height 0) with the pelvis rolled and legs / trunk kept upright."""
    qpos = np.zeros(NQ)
    qpos[3:7] = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    angles = neutral_joint_angles().reshape(sk.NUM_JOINTS, 3)
    for name in ("L_Hip", "R_Hip", "Torso"):
        angles[sk.BODY_INDEX[name] - 1, 0] = -roll
    qpos[7:] = angles.reshape(-1)
    return qpos


def _sole_heights(model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray):
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    extent = GeomExtent(model)
    per_geom = extent.lowest_per_geom(data.geom_xpos, data.geom_xmat)
    body = model.geom_bodyid[extent.ids] - 1
    feet = {}
    for side in "LR":
        mask = np.isin(body, [sk.BODY_INDEX[f"{side}_Ankle"], sk.BODY_INDEX[f"{side}_Toe"]])
        feet[side] = per_geom[mask].min()
    return feet, per_geom.min()


def neutral_qpos(model: mujoco.MjModel) -> np.ndarray:
    """(76,) the neutral standing pose, identical for every method.

    SMPL rest pose with the arms lowered by the sides, root at x = y = 0 facing +x,
    both feet flat with their soles exactly at z = 0. On an asymmetric table (the raw
    mean-shape SMPL legs differ by about 2 mm in length) the pelvis is rolled by the
    small angle (< 1 degree) that levels both soles, with the hips and the lower trunk
    counter-rotated so that legs and upper body stay vertical; on the simulated,
    symmetrised body that roll is 0.
    """
    data = mujoco.MjData(model)

    def diff(roll: float) -> float:
        feet, _ = _sole_heights(model, data, _with_pelvis_roll(roll))
        return feet["L"] - feet["R"]

    # secant iterations: the sole height difference is almost linear in the roll
    r0, r1 = 0.0, 0.01
    f0, f1 = diff(r0), diff(r1)
    for _ in range(20):
        if abs(f1) < 1e-9 or f1 == f0:
            break
        r0, r1, f0 = r1, r1 - f1 * (r1 - r0) / (f1 - f0), f1
        f1 = diff(r1)
    qpos = _with_pelvis_roll(r1)
    _, lowest = _sole_heights(model, data, qpos)
    qpos[2] = -lowest  # lift so the soles rest exactly on z = 0
    return qpos
