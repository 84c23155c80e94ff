"""Rig constants and analytic limb solvers for procedural motions, vectorised over frames.

Angles are the simulator's hinge angles (intrinsic XYZ Euler per body), so a pose is a
(T, 23, 3) array ``A`` with ``A[:, row(name)]`` the three hinges of that body.
Directions are given in the parent body's frame at rest (x forward, y left, z up).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from harness.motion.kinematics import Kinematics
from harness.sim import rotations as rot
from harness.sim import skeleton as sk
from harness.sim.model import build_model
from harness.sim.pose import neutral_qpos, qpos_to_local_rotations

SIDES = ("L", "R")


def row(name: str) -> int:
    """Row of body ``name`` in a (T, 23, 3) joint-angle array."""
    return sk.BODY_INDEX[name] - 1


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) scaled to unit length (zero vectors stay near zero)."""
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


@functools.lru_cache(maxsize=1)
def rig() -> Rig:
    return Rig()


class Rig:
    """Constants of the default humanoid needed to build poses."""

    def __init__(self):
        self.model = build_model()
        self.data = mujoco.MjData(self.model)  # scratch, for inverse dynamics
        self.kin = Kinematics(self.model)
        self.neutral_qpos = neutral_qpos(self.model)
        root, local = qpos_to_local_rotations(self.neutral_qpos[None])
        pos, mats = self.kin.forward(root, local)
        self.neutral_pos = pos[0]
        self.neutral_angles = self.neutral_qpos[7:].reshape(sk.NUM_JOINTS, 3).copy()
        off = self.kin.offsets
        self.hip_offset = {s: off[sk.BODY_INDEX[f"{s}_Hip"]] for s in SIDES}  # pelvis frame
        self.thigh = {s: off[sk.BODY_INDEX[f"{s}_Knee"]] for s in SIDES}  # hip frame
        self.shank = {s: off[sk.BODY_INDEX[f"{s}_Ankle"]] for s in SIDES}  # knee frame
        # height of the ankle origin above the sole when the foot is flat
        low = self.kin.lowest_per_body(pos, mats)[0]
        self.ankle_height = {
            s: float(pos[0, sk.BODY_INDEX[f"{s}_Ankle"], 2] - low[sk.BODY_INDEX[f"{s}_Ankle"]]) for s in SIDES
        }
        # sole centre relative to the ankle origin, foot frame (for ZMP / support)
        self.sole_centre = {}
        self.sole_half = {}
        for s in SIDES:
            a, t = sk.BODY_INDEX[f"{s}_Ankle"], sk.BODY_INDEX[f"{s}_Toe"]
            (_, ha, ca), (_, ht, ct) = sk.BODIES[a].geom, sk.BODIES[t].geom
            x_min = ca[0] - ha[0]
            x_max = off[t][0] + ct[0] + ht[0]
            self.sole_centre[s] = np.array([(x_min + x_max) / 2, ca[1], 0.0])
            self.sole_half[s] = np.array([(x_max - x_min) / 2, ha[1]])
        self.neutral_ankle = {s: pos[0, sk.BODY_INDEX[f"{s}_Ankle"]].copy() for s in SIDES}
        self.neutral_com = self.kin.center_of_mass(pos, mats)[0]
        self.pelvis_height = float(self.neutral_qpos[2])
        self.leg_reach = {
            s: float(np.linalg.norm(self.thigh[s]) + np.linalg.norm(self.shank[s])) for s in SIDES
        }


def leg_ik(
    side: str,
    pelvis_pos: np.ndarray,
    pelvis_mat: np.ndarray,
    ankle_pos: np.ndarray,
    foot_mat: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip, knee and ankle hinge angles that put the ankle at ``ankle_pos`` with ``foot_mat``.

    Args: pelvis (T, 3), (T, 3, 3); ankle target (T, 3) world; foot orientation (T, 3, 3).
    Returns (hip (T, 3), knee (T, 3), ankle (T, 3)) Euler XYZ angles. The knee bends
    about its y axis only; the swivel of the leg keeps the knee pointing along the
    foot's heading (tilted upward). Out-of-reach targets give a straight leg toward them.
    """
    r = rig()
    t, s = r.thigh[side], r.shank[side]
    hip_world = pelvis_pos + np.einsum("tij,j->ti", pelvis_mat, r.hip_offset[side])
    v = np.einsum("tji,tj->ti", pelvis_mat, ankle_pos - hip_world)  # pelvis frame
    d2 = np.sum(v * v, axis=-1)
    alpha = t[0] * s[0] + t[2] * s[2]
    beta = t[0] * s[2] - t[2] * s[0]
    gamma = t[1] * s[1]
    e = (d2 - t @ t - s @ s) / 2 - gamma
    rho = np.hypot(alpha, beta)
    knee = np.arctan2(beta, alpha) + np.arccos(np.clip(e / rho, -1.0, 1.0))
    knee = np.maximum(knee, 0.0)
    c, sn = np.cos(knee), np.sin(knee)
    shank_rot = np.stack([s[0] * c + s[2] * sn, np.full_like(c, s[1]), -s[0] * sn + s[2] * c], -1)
    v0 = t + shank_rot  # leg vector in the hip frame at zero hip rotation
    # knee direction: the foot's heading, tilted up so that it stays well defined when
    # the leg itself points forward (kicks); pelvis frame
    heading = foot_mat[..., :, 0] * np.array([1.0, 1.0, 0.0])
    heading = heading / np.maximum(np.linalg.norm(heading, axis=-1, keepdims=True), 1e-9)
    knee_dir = heading + np.array([0.0, 0.0, 0.5])
    fwd = np.einsum("tji,tj->ti", pelvis_mat, knee_dir)

    def frame(a, b):
        a = unit(a)
        b = unit(b - np.sum(b * a, -1, keepdims=True) * a)
        return np.stack([a, b, np.cross(a, b)], -1)

    f0 = frame(v0, np.broadcast_to([1.0, 0.0, 0.0], v0.shape))
    f1 = frame(v, fwd)
    hip_mat = f1 @ np.swapaxes(f0, -1, -2)
    knee_mat = rot.euler_xyz_to_mat(np.stack([np.zeros_like(knee), knee, np.zeros_like(knee)], -1))
    shin_world = pelvis_mat @ hip_mat @ knee_mat
    ankle_mat = np.swapaxes(shin_world, -1, -2) @ foot_mat
    zeros = np.zeros_like(knee)
    return (
        rot.mat_to_euler_xyz(hip_mat),
        np.stack([zeros, knee, zeros], -1),
        rot.mat_to_euler_xyz(ankle_mat),
    )


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) minimal rotations taking unit vectors a onto b (never antiparallel here)."""
    v = np.cross(a, b)
    c = np.sum(a * b, -1)
    vx = np.zeros(v.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2], vx[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    vx[..., 1, 0], vx[..., 2, 0], vx[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    k = 1.0 / np.maximum(1.0 + c, 1e-6)
    return np.eye(3) + vx + (vx @ vx) * k[..., None, None]


def arm_angles(side: str, upper: np.ndarray, fore: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder and elbow hinge angles pointing the upper arm along ``upper`` and the
    forearm along ``fore`` (both (T, 3), thorax frame, need not be unit).

    The shoulder rotation is the minimal swing of the rest (T-pose) arm onto ``upper``,
    then a twist about the upper arm that puts the elbow's flexion plane through
    ``fore``; a straight arm is not twisted. (The hanging neutral arm is exactly such a
    swing.) The three shoulder hinges lock when the elbow's flexion axis points
    forward or back (middle angle +-90 degrees), so gestures keep the flexion axis
    away from that: e.g. a wave is done with the upper arm forward of the shoulder.
    The elbow flexes about its local z axis (the left one negatively).
    Returns (shoulder, elbow) (T, 3).
    """
    u = unit(np.asarray(upper, dtype=np.float64))
    f = unit(np.asarray(fore, dtype=np.float64))
    rest = np.array([0.0, 1.0, 0.0]) if side == "L" else np.array([0.0, -1.0, 0.0])
    swing = _swing(np.broadcast_to(rest, u.shape), u)  # (T, 3, 3)
    default_bend = swing[..., :, 0]  # the neutral frame's flexion side (its local x)
    cosang = np.clip(np.sum(u * f, -1), -1.0, 1.0)
    f_perp = f - cosang[..., None] * u
    d_perp = default_bend - np.sum(default_bend * u, -1, keepdims=True) * u
    # the bend direction follows the forearm when the elbow is bent, the swing otherwise
    w = unit(f_perp + 0.02 * unit(d_perp))
    y_axis = u if side == "L" else -u
    shoulder = np.stack([w, y_axis, np.cross(w, y_axis)], -1)
    angle = np.arccos(cosang)
    flex = -angle if side == "L" else angle
    zeros = np.zeros_like(flex)
    return rot.mat_to_euler_xyz(shoulder), np.stack([zeros, zeros, flex], -1)


def rpy_to_mat(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World rotation = Rz(yaw) Ry(pitch) Rx(roll), (T,) each -> (T, 3, 3)."""
    zeros = np.zeros_like(roll)
    rx = rot.euler_xyz_to_mat(np.stack([roll, zeros, zeros], -1))
    ry = rot.euler_xyz_to_mat(np.stack([zeros, pitch, zeros], -1))
    return rot.yaw_mat(yaw) @ ry @ rx
