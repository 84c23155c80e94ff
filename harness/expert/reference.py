"""A motion clip as a tracking reference: qpos, qvel, qacc and body positions per frame."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from harness.motion.clip import MotionClip
from harness.motion.kinematics import Kinematics

#: a reference frame whose lowest point is above this (m) is in flight
AIRBORNE_M = 0.01


@dataclass
class Reference:
    """Per-frame targets of one clip at its own fps (30).

    qpos (T, 76), qvel (T, 75) (central differences by mj_differentiatePos),
    qacc (T, 75) (central differences of qvel), qacc_next (T, 75) (forward differences:
    the constant acceleration that carries qvel[k] to qvel[k + 1]; the last frame
    repeats), body_pos (T, 24, 3) global, com (T, 3) whole-body centre of mass, and
    flights: the (first airborne frame, first frame back on the floor) of every run of
    frames whose geometry is all more than ``AIRBORNE_M`` above the floor, and lowest (T,)
    that geometry's lowest point.
    """

    clip: MotionClip
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    qacc_next: np.ndarray
    body_pos: np.ndarray
    com: np.ndarray | None = None
    flights: tuple[tuple[int, int], ...] = ()
    #: (T,) height (m) of the lowest point of the geometry above the floor, per frame
    lowest: np.ndarray | None = None

    @classmethod
    def from_clip(cls, clip: MotionClip, model: mujoco.MjModel, kin: Kinematics | None = None) -> Reference:
        kin = kin or Kinematics(model)
        qpos = clip.to_qpos()
        qvel = clip.to_qvel(model)
        qacc = np.gradient(qvel, 1.0 / clip.fps, axis=0)
        qacc_next = np.empty_like(qvel)
        qacc_next[:-1] = np.diff(qvel, axis=0) * clip.fps
        qacc_next[-1] = qacc_next[-2] if len(qvel) > 1 else 0.0
        pos, mats = kin.forward(clip.root_pos, clip.local_rotations())
        lowest = kin.lowest_point(pos, mats)
        airborne = lowest > AIRBORNE_M
        edges = np.flatnonzero(np.diff(airborne.astype(np.int8)))
        starts = [int(e) + 1 for e in edges if not airborne[e]]
        flights = tuple(
            (a, next((int(e) + 1 for e in edges if e + 1 > a and airborne[e]), len(pos))) for a in starts
        )
        return cls(clip, qpos, qvel, qacc, qacc_next, pos, kin.center_of_mass(pos, mats), flights, lowest)

    @property
    def num_frames(self) -> int:
        return len(self.qpos)

    def frame(self, k: int) -> int:
        return min(max(k, 0), self.num_frames - 1)
