"""Height of the lowest point of the humanoid's geometry above the floor (z = 0).

Used by the neutral pose (feet exactly on the floor), Floating / Penetration metrics
and kinematic checks of motion clips. Exact for the capsules and boxes of the model.
"""

from __future__ import annotations

import mujoco
import numpy as np


class GeomExtent:
    """Per-geom constants of the humanoid's collision geometry (the floor excluded).

    ``lowest(geom_xpos, geom_xmat)`` maps (..., ngeom, 3) positions and
    (..., ngeom, 9) row-major rotation matrices of all model geoms to (...) heights.
    """

    def __init__(self, model: mujoco.MjModel):
        ids = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
        self.ids = np.array(ids)
        types = model.geom_type[self.ids]
        size = model.geom_size[self.ids]
        known = (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CAPSULE)
        if not np.isin(types, known).all():
            raise ValueError("GeomExtent handles boxes and capsules only")
        is_box = types == mujoco.mjtGeom.mjGEOM_BOX
        # lowest z = centre z - sum_k |R[2, k]| * extent_k - radius, where a capsule
        # extends half its length along its local z and a box its half-sizes on x, y, z
        self.extent = np.where(is_box[:, None], size, np.c_[0 * size[:, :2], size[:, 1]])
        self.radius = np.where(is_box, 0.0, size[:, 0])

    def lowest_per_geom(self, geom_xpos: np.ndarray, geom_xmat: np.ndarray) -> np.ndarray:
        """(..., ngeom_model, 3), (..., ngeom_model, 9) -> (..., ngeom_humanoid)."""
        z = geom_xpos[..., self.ids, 2]
        row2 = np.abs(geom_xmat[..., self.ids, 6:9])  # third row of R: world z of local axes
        return z - np.sum(row2 * self.extent, axis=-1) - self.radius

    def lowest(self, geom_xpos: np.ndarray, geom_xmat: np.ndarray) -> np.ndarray:
        return self.lowest_per_geom(geom_xpos, geom_xmat).min(axis=-1)
