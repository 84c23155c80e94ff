"""Physics metrics of body trajectories, defined once (mm unless said otherwise).

Inputs are per-frame arrays in metres from the humanoid model: the lowest point of the
geometry (``lowest``, (T,)), per-body lowest points (``lowest_per_body``, (T, 24)) and
global body origins (``body_pos``, (T, 24, 3)). Frames are 1/30 s apart. Floating,
penetration and foot skating are defined in ``harness.sim.ground`` and re-exported here.

``root_speed`` and ``limb_speed`` measure how much a rollout moves, not how well: read a
fall rate next to them, since a policy that stands still never falls.
"""

from __future__ import annotations

import numpy as np

from harness.motion.clip import FPS  # every trajectory runs at the clips' rate (the control rate)

# the floor-contact measures are shared with the motion library's checks of its clips, so
# they live with the floor geometry, below both
from harness.sim.ground import CONTACT_TOL, floating, foot_skate, max_penetration, penetration

__all__ = ["CONTACT_TOL", "fall_rate_ci", "floating", "floating_joints", "foot_skate", "jerk", "limb_speed",
           "max_penetration", "penetration", "root_excursion", "root_speed"]  # fmt: skip


def fall_rate_ci(rate: float, rollouts: int) -> float:
    """Half-width of the 95 % interval of a fall rate over ``rollouts`` rollouts (a proportion's
    normal interval, 1.96 sqrt(p (1 - p) / n))."""
    return 1.96 * float(np.sqrt(rate * (1 - rate) / rollouts))


def floating_joints(body_pos: np.ndarray, tol: float = CONTACT_TOL) -> float:
    """Floating by joint centres (mm), the definition of CLoSD's metric code (PhysDiff-style):
    per frame max(h - tol, 0) of the lowest body origin's height h (joint centres, not the
    geometry), mean over frames. Our toe origins stand about 16 mm above the soles, so a body
    standing flat floats by about 11 mm here; ``floating`` (lowest geometry point) is the
    physically meaningful one beside it."""
    lowest = np.asarray(body_pos)[:, :, 2].min(axis=1)
    return float(np.mean(np.maximum(lowest - tol, 0.0)) * 1000)


def jerk(body_pos: np.ndarray) -> float:
    """Jerk: third per-frame difference of global body positions, L2 over xyz, mean over
    bodies and frames. Unit: mm/frame^3 (the paper's values look like m/frame^3)."""
    d3 = np.diff(np.asarray(body_pos), n=3, axis=0)
    if d3.shape[0] == 0:
        return 0.0
    return float(np.linalg.norm(d3, axis=-1).mean() * 1000)


def root_speed(body_pos: np.ndarray, fps: float = FPS) -> float:
    """Mean horizontal speed of the pelvis (m/s): how far the body travels."""
    root = np.asarray(body_pos)[:, 0, :2]
    if len(root) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(root, axis=0), axis=-1).mean() * fps)


def root_excursion(body_pos: np.ndarray) -> float:
    """The pelvis's largest horizontal distance from where it started (m): how far out a
    motion goes, which a lunge or a step that comes back keeps small and a walk does not."""
    root = np.asarray(body_pos)[:, 0, :2]
    if len(root) == 0:
        return 0.0
    return float(np.linalg.norm(root - root[0], axis=-1).max())


def limb_speed(body_pos: np.ndarray, fps: float = FPS) -> float:
    """Mean speed of the 23 non-pelvis body origins relative to the pelvis (m/s), over bodies
    and frames: how much the pose changes, travel excluded."""
    pos = np.asarray(body_pos)
    if len(pos) < 2:
        return 0.0
    rel = pos[:, 1:] - pos[:, :1]
    return float(np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean() * fps)
