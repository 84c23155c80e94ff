"""Pitch angular momentum of a flight phase made (nearly) conserved.

In flight nothing but gravity acts on the body, so its angular momentum about the
centre of mass is constant; a tracker that pushes off with the reference's momentum
leaves the ground rotating and cannot correct it until it lands. A procedural jump
(crouch, arm swing, tuck) carries several kg m^2/s of pitch momentum at take-off and
swings through it in flight; simulated jumps left the ground pitching at ~40 deg/s and
fell on landing (0 % success on every jump family).

The fix is the classical one of momentum-consistent motion synthesis, reduced to one
degree of freedom: a pitch offset d(t) added to the pelvis pitch, chosen so that the
composite rigid-body momentum it adds, I_yy(t) d'(t), cancels the measured momentum
L_y(t) over a window around every flight, by regularised least squares in w = d':

    min  sum_t (I_eff(t) w(t) + L_y(t))^2 + lam sum_t (w'(t))^2
    s.t. sum_t w(t) = 0,  w(first) = w(last) = 0   (heavily weighted rows)

so the pelvis returns to its planned pitch at the window end and the reference has no
velocity kink at the window edges. Realising the offset (legs by IK, CoM re-placed)
changes the limbs' momentum too, so the motion is measured and the whole offset solved
again (Gauss-Newton passes, each re-realising the plan). I_eff = I_yy / gain is a damped
Jacobian estimate; on 8 clips of each jump family, gain 1 / 2 / 3 / 5 tracked 8 / 25 /
46 / 33 % of the 24 clips, against 0 % without the correction.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from harness.sim.pose import qvel_from_qpos


@dataclass(frozen=True)
class MomentumConfig:
    """Choices of the flight-momentum correction (ours, not from the literature; tuned on
    8 clips per jump family against the default tracker)."""

    window_s: float = 0.6  # half-width of the window around each flight frame
    gain: float = 3.0  # I_eff = I_yy / gain
    smoothness: float = 0.003  # lam, on the pitch-rate derivative
    iterations: int = 4  # measure -> solve -> re-realise passes


def pitch_momentum(model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray, fps: float):
    """(T, 76) qpos sampled at ``fps`` -> (L_y, I_yy), both (T,).

    L_y: world-y angular momentum about the whole-body CoM (kg m^2/s), from the central-
    difference velocities. I_yy: the same for a rigid rotation of the whole pose at 1 rad/s
    about world y, i.e. the composite inertia the pelvis-pitch offset acts through.
    Only the kinematic stages run: positions, CoM frames, then velocities per query.
    """
    qvel = qvel_from_qpos(model, qpos, fps)
    t = len(qpos)
    ly, iyy = np.zeros(t), np.zeros(t)
    unit = np.zeros(model.nv)
    for i in range(t):
        data.qpos[:] = qpos[i]
        data.qvel[:] = qvel[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_comVel(model, data)
        mujoco.mj_subtreeVel(model, data)
        ly[i] = data.subtree_angmom[1, 1]
        # same pose, new velocity: the free joint's angular velocity is in the pelvis frame
        unit[:] = 0.0
        unit[3:6] = data.xmat[1].reshape(3, 3).T @ np.array([0.0, 1.0, 0.0])
        data.qvel[:] = unit
        mujoco.mj_comVel(model, data)
        mujoco.mj_subtreeVel(model, data)
        iyy[i] = data.subtree_angmom[1, 1]
    return ly, iyy


def flight_windows(flight: np.ndarray, half_width_s: float, fps: float) -> list[np.ndarray]:
    """(T,) bool flight mask at ``fps`` -> frame indices of each window within
    ``half_width_s`` of a flight frame (overlapping windows merge)."""
    t = np.arange(len(flight)) / fps
    near = np.zeros(len(flight), bool)
    for i in np.flatnonzero(flight):
        near |= np.abs(t - t[i]) <= half_width_s
    edges = np.flatnonzero(np.diff(near.astype(int))) + 1
    return [seg for seg in np.split(np.arange(len(flight)), edges) if near[seg[0]]]


def pitch_offset(
    ly: np.ndarray,
    iyy: np.ndarray,
    windows: list[np.ndarray],
    cfg: MomentumConfig,
    fps: float,
    current: np.ndarray | None = None,
) -> np.ndarray:
    """(T,) pelvis-pitch offset (rad) cancelling the momentum inside ``windows``; 0 outside.

    ``ly`` was measured with the offset ``current`` already applied, so the momentum
    without it is estimated as ly - I_eff * current' and the whole offset is solved again
    (a Gauss-Newton step). Solving only for an increment would let the part of ``ly`` the
    constraints cannot cancel grow the offset pass after pass.
    """
    current = np.zeros(len(ly)) if current is None else current
    offset = np.zeros(len(ly))
    for seg in windows:
        n = len(seg)
        if n < 3:
            continue
        i_eff = iyy[seg] / cfg.gain
        rate_now = np.diff(np.r_[0.0, current[seg]]) * fps
        base = ly[seg] - i_eff * rate_now
        diff = (np.eye(n, k=1) - np.eye(n))[:-1] * fps
        # hard rows: the offset returns to zero (sum of rates) and enters / leaves the
        # window at zero rate, so the reference has no velocity kink at its edges
        hard = np.zeros((3, n))
        hard[0] = 1.0 / fps
        hard[1, 0] = hard[2, -1] = 1.0
        a = np.vstack([np.diag(i_eff), np.sqrt(cfg.smoothness) * diff, 100.0 * hard])
        b = np.concatenate([-base, np.zeros(n - 1), np.zeros(3)])
        rate = np.linalg.lstsq(a, b, rcond=None)[0]
        offset[seg] = np.cumsum(rate) / fps
    return offset
