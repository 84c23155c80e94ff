"""Kinematic plausibility of a motion clip, measured on the humanoid model.

Foot skating and penetration (``evaluators.physics``), whether the true multibody ZMP
(the contact wrench the motion needs, by inverse dynamics) lies inside the support
polygon of the feet touching the floor, and whether joint angles stay in human ranges.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from harness.motion.clip import MotionClip
from harness.motion.kinematics import Kinematics
from harness.motion.procedural.balance import multibody_zmp
from harness.sim import skeleton as sk
from harness.sim.ground import CONTACT_TOL, foot_skate, max_penetration, penetration

#: Plausible hinge ranges (rad) for the joints a generator is most likely to break.
#: Sign conventions: knee flexion is +y; the left elbow flexes to -z, the right to +z.
HUMAN_RANGES: dict[str, tuple[float, float]] = {
    "L_Knee_y": (-0.05, 2.6),
    "R_Knee_y": (-0.05, 2.6),
    "L_Elbow_z": (-2.7, 0.05),
    "R_Elbow_z": (-0.05, 2.7),
    "L_Hip_y": (-2.3, 0.7),
    "R_Hip_y": (-2.3, 0.7),
    "L_Ankle_y": (-0.9, 0.9),
    "R_Ankle_y": (-0.9, 0.9),
}
_RANGE_IDX = np.array([sk.JOINT_NAMES.index(n) for n in HUMAN_RANGES])
_RANGE_LO = np.array([v[0] for v in HUMAN_RANGES.values()])
_RANGE_HI = np.array([v[1] for v in HUMAN_RANGES.values()])

_BOX_CORNERS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64
)


class ClipMeter:
    """Measures clips on one model (constants built once)."""

    def __init__(self, model: mujoco.MjModel):
        self.kin = Kinematics(model)
        self.data = mujoco.MjData(model)
        foot_bodies = {sk.BODY_INDEX[n] for n in sk.FOOT_BODIES}
        self.foot_geoms = np.array(
            [
                g
                for g in self.kin.extent.ids
                if model.geom_bodyid[g] - 1 in foot_bodies and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
            ]
        )
        self.foot_half = model.geom_size[self.foot_geoms]

    def measure(self, clip: MotionClip, zmp_stride: int = 3) -> dict:
        pos, mats = self.kin.forward(clip.root_pos, clip.local_rotations())
        gx, gm = self.kin.geom_poses(pos, mats)
        lowest = self.kin.extent.lowest(gx, gm)
        per_body = self.kin.lowest_per_body(pos, mats, geoms=(gx, gm))
        skate, skate_frames = foot_skate(per_body, pos)
        qpos = clip.to_qpos()
        # hinge speeds: large values flag Euler-angle flips or gimbal lock of three hinges
        hinge_speed = np.abs(np.diff(qpos[:, 7:], axis=0)).max() * clip.fps if clip.num_frames > 1 else 0.0
        angles = qpos[:, 7 + _RANGE_IDX]
        out_of_range = (angles < _RANGE_LO) | (angles > _RANGE_HI)
        inside, evaluated, margins = self._zmp(qpos, gx, gm, clip.fps, zmp_stride)
        return {
            "frames": clip.num_frames,
            "foot_skate_mm": skate,
            "skate_frames": skate_frames,
            "penetration_mm": penetration(lowest),
            "max_penetration_mm": max_penetration(lowest),
            "range_violation_frames": int(out_of_range.any(axis=1).sum()),
            "max_hinge_speed": float(hinge_speed),
            "zmp_inside": inside,
            "zmp_frames": evaluated,
            "zmp_margin_mm": float(np.mean(margins) * 1000) if margins else 0.0,
        }

    def _zmp(self, qpos, gx, gm, fps, stride):
        """Is the true (multibody) ZMP inside the support polygon of the touching feet?"""
        zmp, fz = multibody_zmp(self.kin.model, qpos, fps, self.data)
        weight = self.kin.total_mass * 9.81
        centres = gx[:, self.foot_geoms]  # (T, nbox, 3)
        rots = gm[:, self.foot_geoms].reshape(len(gx), len(self.foot_geoms), 3, 3)
        local = _BOX_CORNERS[None] * self.foot_half[:, None]  # (nbox, 8, 3)
        corners = centres[:, :, None] + np.einsum("tbij,bcj->tbci", rots, local)  # (T, nbox, 8, 3)
        low = corners[..., 2].min(axis=-1)
        touching = low < CONTACT_TOL
        inside, evaluated, margins = 0, 0, []
        for t in range(1, len(gx) - 1, stride):
            if not touching[t].any() or fz[t] < 0.3 * weight:
                continue  # flight or take-off / landing: no support polygon to speak of
            pts = corners[t, touching[t]][..., :2].reshape(-1, 2)
            try:
                hull = ConvexHull(pts)
            except QhullError:
                continue
            margin = -np.max(hull.equations[:, :2] @ zmp[t] + hull.equations[:, 2])
            evaluated += 1
            inside += int(margin >= 0)
            margins.append(margin)
        return inside, evaluated, margins
