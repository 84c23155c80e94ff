"""The trained tracker as a function: (states, qpos, reference frames) of N steps -> (N, 69) PD
targets. Shared by the DAgger rollouts of training and by the ``learned_tracker`` expert."""

from __future__ import annotations

import numpy as np
import torch

from harness.data.normalize import ZScore
from methods.tracker.config import LearnedTrackerConfig
from methods.tracker.features import RefFrames, feature_dim, tracking_features
from methods.tracker.model import TrackerMLP

ACTION_DIM = 69
#: floor of the features' standard deviations: a flag that is (almost) never set in the data
#: (a short library's flights) must not be blown up by the z-score
FEATURE_STD_FLOOR = 1e-2
#: and of the targets' (PD-target residuals of a joint the expert barely moves)
TARGET_STD_FLOOR = 1e-3


class TrackerNet:
    """The MLP with its normalisers: features z-scored in, targets (residuals or PD targets)
    z-scored out."""

    def __init__(self, cfg: LearnedTrackerConfig, mlp: TrackerMLP, features: ZScore, targets: ZScore):
        self.cfg, self.mlp, self.features, self.targets = cfg, mlp, features, targets

    @classmethod
    def build(cls, cfg: LearnedTrackerConfig, features: ZScore, targets: ZScore) -> TrackerNet:
        return cls(
            cfg, TrackerMLP(feature_dim(cfg.future), ACTION_DIM, cfg.width, cfg.layers), features, targets
        )

    @classmethod
    def from_checkpoint(cls, ckpt: dict) -> TrackerNet:
        """From a final checkpoint of ``methods.tracker.train`` (read safely by the caller)."""
        cfg = LearnedTrackerConfig(**ckpt["config"])
        net = cls.build(cfg, ZScore.from_dict(ckpt["feature_norm"]), ZScore.from_dict(ckpt["target_norm"]))
        net.mlp.load_state_dict(ckpt["model"])
        net.mlp.eval()
        return net

    def base(self, ref: RefFrames) -> np.ndarray:
        """(N, 69) what the network's output is added to: the joint angles of reference frame
        k + residual_frame (residual actions), or 0 (absolute)."""
        if self.cfg.action == "residual":
            return np.asarray(ref.qpos[:, self.cfg.residual_frame, 7:], np.float64)
        return np.zeros((len(ref.qpos), ACTION_DIM))

    def inputs(self, state: np.ndarray, qpos: np.ndarray, ref: RefFrames) -> torch.Tensor:
        """(N, feature_dim) normalised float32 features."""
        return torch.from_numpy(self.features(tracking_features(state, qpos, ref)).astype(np.float32))

    def act(self, state: np.ndarray, qpos: np.ndarray, ref: RefFrames) -> np.ndarray:
        """(N, 358) states, (N, 76) qpos, their reference frames -> (N, 69) PD targets (rad)."""
        with torch.inference_mode():
            y = self.mlp(self.inputs(state, qpos, ref)).double().numpy()
        return np.clip(self.base(ref) + self.targets.inverse(y), -np.pi, np.pi)
