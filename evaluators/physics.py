"""Physics metrics of body trajectories, defined once (mm unless said otherwise).

Inputs are per-frame arrays in metres from the humanoid model: the lowest point of the
geometry (``lowest``, (T,)), per-body lowest points (``lowest_per_body``, (T, 24)) and
global body origins (``body_pos``, (T, 24, 3)). Frames are 1/30 s apart.

``root_speed`` and ``limb_speed`` measure how much a rollout moves, not how well: read a
fall rate next to them, since a policy that stands still never falls.
"""

from __future__ import annotations

import numpy as np

from harness.motion.clip import FPS  # every trajectory runs at the clips' rate (the control rate)
from harness.sim import skeleton as sk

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


def limb_speed(body_pos: np.ndarray, fps: float = FPS) -> float:
    """Mean speed of the 23 non-pelvis body origins relative to the pelvis (m/s), over bodies
    and frames: how much the pose changes, travel excluded."""
    pos = np.asarray(body_pos)
    if len(pos) < 2:
        return 0.0
    rel = pos[:, 1:] - pos[:, :1]
    return float(np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean() * fps)
