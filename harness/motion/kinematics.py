"""Forward kinematics of the humanoid in numpy, vectorised over frames.

Kinematic clips (thousands of frames) are measured here without stepping MuJoCo:
global body poses, geom poses, whole-body centre of mass and the lowest point of the
geometry. ``tests/test_motion_kinematics.py`` checks it against ``mj_kinematics``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from harness.sim import skeleton as sk
from harness.sim.ground import GeomExtent
from harness.sim.rotations import quat_to_mat


class Kinematics:
    """Constants of one MuJoCo humanoid model, and FK over (T, ...) arrays."""

    def __init__(self, model: mujoco.MjModel):
        if not np.allclose(model.body_quat[1:], [1.0, 0.0, 0.0, 0.0]):
            raise ValueError("Kinematics assumes body frames aligned with their parents at rest")
        self.model = model
        self.offsets = model.body_pos[1:].copy()  # (24, 3), parent frame
        self.parent = sk.PARENT_INDEX
        self.mass = model.body_mass[1:].copy()
        self.ipos = model.body_ipos[1:].copy()  # body com in body frame
        self.total_mass = float(self.mass.sum())
        self.ngeom = model.ngeom
        self.geom_body = model.geom_bodyid.copy() - 1  # -1: world
        self.geom_pos = model.geom_pos.copy()
        self.geom_mat = quat_to_mat(model.geom_quat)
        self.extent = GeomExtent(model)

    def forward(self, root_pos: np.ndarray, local_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T, 3), (T, 24, 3, 3) local rotations -> global positions (T, 24, 3), rotations (T, 24, 3, 3)."""
        t = root_pos.shape[0]
        pos = np.empty((t, sk.NUM_BODIES, 3))
        mats = np.empty((t, sk.NUM_BODIES, 3, 3))
        pos[:, 0] = root_pos
        mats[:, 0] = local_rot[:, 0]
        for i in range(1, sk.NUM_BODIES):  # parents precede children (depth-first)
            p = self.parent[i]
            pos[:, i] = pos[:, p] + mats[:, p] @ self.offsets[i]
            mats[:, i] = mats[:, p] @ local_rot[:, i]
        return pos, mats

    def geom_poses(self, pos: np.ndarray, mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body poses -> (T, ngeom, 3) positions, (T, ngeom, 9) row-major rotations (floor: identity)."""
        t = pos.shape[0]
        gx = np.zeros((t, self.ngeom, 3))
        gm = np.tile(np.eye(3).reshape(9), (t, self.ngeom, 1))
        ids = np.flatnonzero(self.geom_body >= 0)
        b = self.geom_body[ids]
        gx[:, ids] = pos[:, b] + np.einsum("tgij,gj->tgi", mats[:, b], self.geom_pos[ids])
        gm[:, ids] = (mats[:, b] @ self.geom_mat[ids]).reshape(t, len(ids), 9)
        return gx, gm

    def lowest_point(self, pos: np.ndarray, mats: np.ndarray) -> np.ndarray:
        """(T,) lowest point of the geometry above the floor (m)."""
        return self.extent.lowest(*self.geom_poses(pos, mats))

    def lowest_per_body(self, pos: np.ndarray, mats: np.ndarray, geoms=None) -> np.ndarray:
        """(T, 24) lowest point of each body's geom (``geoms``: ``geom_poses`` if already computed)."""
        per_geom = self.extent.lowest_per_geom(*(geoms or self.geom_poses(pos, mats)))
        out = np.full(per_geom.shape[:-1] + (sk.NUM_BODIES,), np.inf)
        out[..., self.geom_body[self.extent.ids]] = per_geom
        return out

    def center_of_mass(self, pos: np.ndarray, mats: np.ndarray) -> np.ndarray:
        """(T, 3) whole-body centre of mass."""
        com = pos + np.einsum("tbij,bj->tbi", mats, self.ipos)
        return np.einsum("tbi,b->ti", com, self.mass) / self.total_mass
