"""What ADiT diffuses: absolute PD targets, or targets relative to the current joint angles.

The expert's PD target is the current joint angle plus a torque offset (tau / kp) plus a
small lead, so most of an absolute target is the pose the policy already sees. In
"absolute" space (min-max scaled to [-1, 1], as every method's normaliser) the model has to
re-derive that pose from 6D body orientations to a few hundredths of a radian; in "delta"
space it predicts only target - q_now (z-scored: 0.12 rad std at the knees against 0.34 rad
for the targets themselves), and q_now is read back exactly from the state
(``harness.sim.state.joint_angles``). All ``chunk`` deltas of a chunk are taken from the
joint angles of the last state of the history, the state the chunk is chosen in.
"""

from __future__ import annotations

import numpy as np

from harness.data.normalize import ZScore
from harness.data.windows import Normalizer
from harness.sim.state import joint_angles

#: x0 clip (z units) of the delta space during sampling; the absolute space clips at its range, 1
DELTA_CLIP = 10.0
#: floor of a delta's std, rad: joints the expert never moves keep a finite scale
DELTA_STD_FLOOR = 1e-2


class ActionCodec:
    """Maps raw actions (B, c, 69) to the model's space and back, given the raw current
    states (B, 358) the chunks were chosen in (read only by "delta")."""

    def __init__(self, space: str, norm: Normalizer, stats: dict | None = None, delta: dict | None = None):
        self.space, self.norm, self.clip = space, norm, 1.0
        if space == "delta":
            if stats is None or delta is None:
                raise ValueError("a delta action space needs the data's statistics and its own (fit_delta)")
            self.prior = (np.asarray(stats["action_mean"]), np.asarray(stats["action_std"]))
            self.delta = ZScore(delta["mean"], delta["std"])
            self.clip = DELTA_CLIP

    def joints(self, states_now: np.ndarray) -> np.ndarray:
        return joint_angles(states_now, *self.prior)

    def encode(self, actions: np.ndarray, states_now: np.ndarray) -> np.ndarray:
        if self.space == "absolute":
            return self.norm.norm_action(actions).astype(np.float32)
        d = np.asarray(actions, np.float64) - self.joints(states_now)[:, None]
        return self.delta(d).astype(np.float32)

    def decode(self, x: np.ndarray, states_now: np.ndarray) -> np.ndarray:
        if self.space == "absolute":
            return np.asarray(self.norm.denorm_action(x), np.float64)
        d = self.delta.inverse(x)
        return d + self.joints(states_now)[:, None]


def fit_delta(actions: np.ndarray, states_now: np.ndarray, stats: dict) -> dict:
    """Per-DoF mean and std of target - q_now over training chunks (B, c, 69), (B, 358)."""
    d = (
        np.asarray(actions, np.float64)
        - joint_angles(states_now, stats["action_mean"], stats["action_std"])[:, None]
    )
    d = d.reshape(-1, d.shape[-1])
    return {"mean": d.mean(0).tolist(), "std": np.maximum(d.std(0), DELTA_STD_FLOOR).tolist()}
