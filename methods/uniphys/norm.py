"""UniPhys's normalisation, used in training and at inference: z-scores of states and actions
(the dataset's train statistics) and of the action VAE's latents, and the neutral PD targets
its episodes start from."""

from __future__ import annotations

import numpy as np
import torch

from harness.data.normalize import ZScore
from harness.device import here
from harness.sim.model import build_model
from harness.sim.pose import neutral_qpos


class Norm:
    """z-scores of states and actions (the dataset's train statistics, the actions' std
    floored at 1e-4) and of latents, in float32 on the device."""

    def __init__(self, stats: dict, latent_mean=None, latent_std=None):
        self.s = ZScore(stats["state_mean"], stats["state_std"])
        self.a = ZScore(stats["action_mean"], stats["action_std"], floor=1e-4)
        self.z = None if latent_mean is None else ZScore(latent_mean, latent_std)

    def state(self, s):
        return self.s(here(torch.from_numpy(np.array(s, np.float32))))

    def action(self, a):
        return self.a(here(torch.from_numpy(np.array(a, np.float32))))

    def action_raw(self, a_n: torch.Tensor) -> torch.Tensor:
        return self.a.inverse(a_n)


def neutral_action() -> np.ndarray:
    """The PD targets that hold the neutral pose (69,)."""
    return neutral_qpos(build_model())[7:].astype(np.float32)
