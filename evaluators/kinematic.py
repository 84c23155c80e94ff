"""358-d states of a kinematic motion (a planned or reference qpos sequence), as if a body
tracked it perfectly: forward kinematics for body positions and orientations, central
differences for their linear and angular velocities (world frame), then the state of
``harness.sim.state.compute_state``. The evaluator can then judge a plan before physics
touches it."""

from __future__ import annotations

import numpy as np

from harness.sim import rotations as rot
from harness.sim.pose import qpos_to_local_rotations
from harness.sim.state import compute_state


def states_of_qpos(kin, qpos: np.ndarray, fps: float = 30.0) -> np.ndarray:
    """(T, 76) -> (T, 358) float32."""
    pos, mats = kin.forward(*qpos_to_local_rotations(np.asarray(qpos, np.float64)))
    t = len(pos)
    if t < 2:
        return compute_state(pos, mats, np.zeros_like(pos), np.zeros_like(pos)).astype(np.float32)
    lin = np.gradient(pos, 1.0 / fps, axis=0)
    # angular velocity from the rotation between neighbouring frames (world frame)
    ang = np.zeros_like(pos)
    rel = np.einsum("tbij,tbkj->tbik", mats[1:], mats[:-1])  # R_{t+1} R_t^T
    step = rot.mat_to_axis_angle(rel) * fps  # (T-1, 24, 3)
    ang[1:-1] = 0.5 * (step[1:] + step[:-1])
    ang[0], ang[-1] = step[0], step[-1]
    return compute_state(pos, mats, lin, ang).astype(np.float32)
