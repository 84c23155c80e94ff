"""A motion clip as a tracking reference: qpos, qvel, qacc and body positions per frame."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from harness.motion.clip import MotionClip
from harness.motion.kinematics import Kinematics


@dataclass
class Reference:
    """Per-frame targets of one clip at its own fps (30).

    qpos (T, 76), qvel (T, 75) (central differences by mj_differentiatePos),
    qacc (T, 75) (central differences of qvel), qacc_next (T, 75) (forward differences:
    the constant acceleration that carries qvel[k] to qvel[k + 1]; the last frame
    repeats), body_pos (T, 24, 3) global.
    """

    clip: MotionClip
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    qacc_next: np.ndarray
    body_pos: np.ndarray

    @classmethod
    def from_clip(cls, clip: MotionClip, model: mujoco.MjModel, kin: Kinematics | None = None) -> Reference:
        kin = kin or Kinematics(model)
        qpos = clip.to_qpos()
        qvel = clip.to_qvel(model)
        qacc = np.gradient(qvel, 1.0 / clip.fps, axis=0)
        qacc_next = np.empty_like(qvel)
        qacc_next[:-1] = np.diff(qvel, axis=0) * clip.fps
        qacc_next[-1] = qacc_next[-2] if len(qvel) > 1 else 0.0
        pos, _ = kin.forward(clip.root_pos, clip.local_rotations())
        return cls(clip, qpos, qvel, qacc, qacc_next, pos)

    @property
    def num_frames(self) -> int:
        return len(self.qpos)

    def frame(self, k: int) -> int:
        return min(max(k, 0), self.num_frames - 1)
