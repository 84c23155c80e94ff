"""Height of the lowest point of the humanoid's geometry above the floor (z = 0).

Used by the neutral pose (feet exactly on the floor), Floating / Penetration metrics
and kinematic checks of motion clips. Exact for the capsules and boxes of the model.
The floor-contact measures of trajectories (floating, penetration, foot skating) are
defined here once: the motion library checks its clips with them and the evaluators
report them (``evaluators.physics``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from harness.sim import skeleton as sk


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


#: contact tolerance (m): CLoSD's 5 mm
CONTACT_TOL = 0.005

_FEET = {side: [sk.BODY_INDEX[f"{side}_Ankle"], sk.BODY_INDEX[f"{side}_Toe"]] for side in ("L", "R")}


def floating(lowest: np.ndarray, tol: float = CONTACT_TOL) -> float:
    """Floating (mm): per frame max(h - tol, 0) of the lowest point's height h, mean over frames."""
    return float(np.mean(np.maximum(np.asarray(lowest) - tol, 0.0)) * 1000)


def penetration(lowest: np.ndarray, tol: float = CONTACT_TOL) -> float:
    """Penetration (mm): per frame max(-(h + tol), 0), mean over frames (CLoSD's definition)."""
    return float(np.mean(np.maximum(-(np.asarray(lowest) + tol), 0.0)) * 1000)


def max_penetration(lowest: np.ndarray) -> float:
    """Deepest point below the floor over the trajectory (mm, no tolerance)."""
    return float(max(0.0, -np.min(lowest)) * 1000)


def foot_skate(
    lowest_per_body: np.ndarray, body_pos: np.ndarray, tol: float = CONTACT_TOL
) -> tuple[float, int]:
    """Foot skating: mean horizontal displacement (mm per frame) of a foot in contact.

    A foot (ankle + toe bodies) is in contact at frames t and t+1 when its lowest
    point is within ``tol`` of the floor at both; its skate for that pair is the
    horizontal displacement of the ankle origin. Returns (mean over all such foot
    frames, their count); (0.0, 0) when no foot is ever in contact.
    """
    total, count = 0.0, 0
    for bodies in _FEET.values():
        low = np.min(lowest_per_body[:, bodies], axis=1)
        touch = low < tol
        both = touch[1:] & touch[:-1]
        ankle = body_pos[:, bodies[0], :2]
        disp = np.linalg.norm(ankle[1:] - ankle[:-1], axis=-1)
        total += float(disp[both].sum())
        count += int(both.sum())
    return (total / count * 1000 if count else 0.0), count
