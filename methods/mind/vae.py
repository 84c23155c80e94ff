"""MIND's intent VAE: a 1D causal ResNet encoder/decoder over state sequences (MotionStreamer
style), temporal downsampling ``downsample``, ``latent_dim`` latents, sigma-VAE loss.

Causality: every convolution is padded on the left only and normalised per frame (LayerNorm
over channels), so latent j depends on frames up to its own window and never on later ones.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from harness.sim.state import STATE_DIM


class CausalConv(nn.Module):
    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1):
        super().__init__()
        self.pad = kernel - stride if stride > 1 else kernel - 1
        self.conv = nn.Conv1d(cin, cout, kernel, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, C, T)
        return self.conv(F.pad(x, (self.pad, 0)))


class FrameNorm(nn.Module):
    """LayerNorm over channels at each frame (no mixing across time)."""

    def __init__(self, c: int):
        super().__init__()
        self.norm = nn.LayerNorm(c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x.transpose(1, 2)).transpose(1, 2)


class ResBlock(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.body = nn.Sequential(
            FrameNorm(c), nn.SiLU(), CausalConv(c, c), FrameNorm(c), nn.SiLU(), CausalConv(c, c)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class Upsample(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.conv = CausalConv(c, c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(torch.repeat_interleave(x, 2, dim=-1))


class IntentVAE(nn.Module):
    """encode: (B, T, 358) z-scored states -> mean, log-variance (B, T / downsample, latent);
    decode: (B, T / downsample, latent) -> (B, T, 358)."""

    def __init__(self, latent: int, downsample: int, width: int, blocks: int = 1):
        super().__init__()
        levels = int(math.log2(downsample))
        enc = [CausalConv(STATE_DIM, width)]
        for _ in range(levels):
            enc += [ResBlock(width) for _ in range(blocks)] + [CausalConv(width, width, kernel=4, stride=2)]
        enc += [ResBlock(width) for _ in range(blocks)] + [
            FrameNorm(width),
            nn.SiLU(),
            CausalConv(width, 2 * latent),
        ]
        self.encoder = nn.Sequential(*enc)
        dec = [CausalConv(latent, width)]
        for _ in range(levels):
            dec += [ResBlock(width) for _ in range(blocks)] + [Upsample(width)]
        dec += [ResBlock(width) for _ in range(blocks)] + [
            FrameNorm(width),
            nn.SiLU(),
            CausalConv(width, STATE_DIM),
        ]
        self.decoder = nn.Sequential(*dec)
        self.downsample = downsample

    def encode(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoder(states.transpose(1, 2)).transpose(1, 2)
        mean, logvar = h.chunk(2, dim=-1)
        return mean, logvar.clamp(-30.0, 20.0)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z.transpose(1, 2)).transpose(1, 2)

    def loss(self, states: torch.Tensor, kl_weight: float) -> tuple[torch.Tensor, dict]:
        """sigma-VAE (Rybkin et al.) with the optimal shared sigma: the Gaussian NLL with
        sigma^2 = MSE is 0.5 log(MSE) per element (+ const); plus kl_weight * KL, the KL
        summed over latents and divided by the number of state elements to stay per element."""
        mean, logvar = self.encode(states)
        z = mean + torch.randn_like(mean) * (0.5 * logvar).exp()
        rec = self.decode(z)
        mse = F.mse_loss(rec, states)
        kl = 0.5 * (mean.pow(2) + logvar.exp() - 1.0 - logvar).sum() / states.numel()
        loss = 0.5 * torch.log(mse + 1e-8) + kl_weight * kl
        return loss, {"mse": mse.item(), "kl": kl.item()}
