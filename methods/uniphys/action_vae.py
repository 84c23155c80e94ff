"""A small state-conditioned action VAE: UniPhys's latent action space, trained on our data.

UniPhys diffuses 32-d latent actions that a frozen decoder conditioned on proprioception
(PULSE's) turns into PD targets. PULSE is not available here, so we train the same kind of
model first on the Phys-GT pairs (state, expert action) and freeze it: encoder MLP(state,
action) -> (mean, log variance) of z; decoder MLP(z, state) -> action. Loss: mean squared
error of the (z-scored) action plus ``kl`` times the KL divergence to N(0, I). Sizes are
config fields (``vae_*``); docs/uniphys.md gives the trained one's error.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from harness.sim.state import ACTION_DIM, STATE_DIM


def _mlp(d_in: int, width: int, layers: int, d_out: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    for i in range(layers):
        mods += [nn.Linear(d_in if i == 0 else width, width), nn.SiLU()]
    mods.append(nn.Linear(width, d_out))
    return nn.Sequential(*mods)


class ActionVAE(nn.Module):
    def __init__(self, latent: int, width: int, layers: int):
        super().__init__()
        self.latent = latent
        self.enc = _mlp(STATE_DIM + ACTION_DIM, width, layers, 2 * latent)
        self.dec = _mlp(latent + STATE_DIM, width, layers, ACTION_DIM)

    def encode(self, state: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z-scored state (..., 358) and action (..., 69) -> mean, log variance (..., latent)."""
        mean, logvar = self.enc(torch.cat([state, action], -1)).chunk(2, dim=-1)
        return mean, logvar.clamp(-10.0, 10.0)

    def decode(self, z: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """(..., latent) and the z-scored state the action runs in -> z-scored action (..., 69)."""
        return self.dec(torch.cat([z, state], -1))

    def loss(self, state: torch.Tensor, action: torch.Tensor, kl: float) -> tuple[torch.Tensor, dict]:
        mean, logvar = self.encode(state, action)
        z = mean + torch.randn_like(mean) * (0.5 * logvar).exp()
        rec = F.mse_loss(self.decode(z, state), action)
        kld = (-0.5 * (1 + logvar - mean**2 - logvar.exp())).sum(-1).mean()
        return rec + kl * kld, {"mse": rec.item(), "kl": kld.item()}
