"""DDPM training and DDIM sampling with x0 prediction and classifier-free guidance.

The denoiser is any callable ``model(x_k, k, text_on) -> (x0_hat, hidden)`` (``text_on``: (B,)
bool, False where the text is masked): it predicts the
clean sample directly (x0 prediction, as MIND's losses ||x0 - M(x_k, k, c)||^2 and PDP's
code), and returns its final-layer hidden states, which MIND passes to the next module.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch


def cosine_alpha_bar(steps: int, s: float = 0.008) -> torch.Tensor:
    """Squared-cosine schedule (Nichol & Dhariwal): cumulative alpha at k = 0 .. steps-1,
    betas clipped at 0.999."""
    t = torch.arange(steps + 1, dtype=torch.float64) / steps
    f = torch.cos((t + s) / (1 + s) * math.pi / 2) ** 2
    betas = (1 - f[1:] / f[:-1]).clamp(max=0.999)
    return torch.cumprod(1 - betas, 0).float()


class Diffusion:
    """``train_steps`` DDPM noise levels; DDIM (eta = 0) over ``sample_steps`` of them."""

    def __init__(self, train_steps: int, sample_steps: int):
        if not 1 <= sample_steps <= train_steps:
            raise ValueError(f"sample_steps {sample_steps} must be in [1, train_steps={train_steps}]")
        self.train_steps, self.sample_steps = int(train_steps), int(sample_steps)
        self.alpha_bar = cosine_alpha_bar(train_steps)
        # evenly spaced, ending at k = 0 (the last pass sees an almost clean input)
        self.timesteps = torch.linspace(train_steps - 1, 0, sample_steps).round().long()

    def sample_k(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return torch.randint(0, self.train_steps, (n,), generator=generator)

    def q_sample(self, x0: torch.Tensor, k: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_k = sqrt(abar_k) x0 + sqrt(1 - abar_k) eps."""
        ab = self.alpha_bar.to(x0.device)[k].view(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def sample(
        self,
        denoise: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]],
        shape: tuple[int, ...],
        guidance: float,
        generator: torch.Generator | None = None,
        clip: float | None = None,
        temperature: float = 1.0,
        known: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """DDIM from Gaussian noise of std ``temperature`` (1: the trained distribution).
        Guidance: x0 = x0_u + w (x0_c - x0_u) (w = 1: conditional only, w = 0: text masked);
        both passes run as one batch of 2B. Returns (x0, hidden,
        hidden_uncond): the final-layer hidden states of the last pass with text (of the
        text-masked pass when w = 0) and, when both ran, of the last text-masked pass (else None).

        ``known`` (B, n, ...): the first n positions along dim 1 are given, and the rest is
        sampled to agree with them (inpainting by replacement, as Diffuser and Diffusion
        Policy's inpainting: before every pass those positions of x_k are the known values
        noised to level k with one fixed draw, and the returned x0 holds them exactly)."""
        b = shape[0]
        x = torch.randn(shape, generator=generator) * temperature
        n_known = 0 if known is None else known.shape[1]
        if n_known:
            known_noise = torch.randn(known.shape, generator=generator)
        x0 = hidden = hidden_u = None
        for i, k_val in enumerate(self.timesteps.tolist()):
            if n_known:
                x = x.clone()
                x[:, :n_known] = self.q_sample(known, torch.full((b,), k_val, dtype=torch.long), known_noise)
            if guidance in (0.0, 1.0):
                on = torch.full((b,), guidance == 1.0)
                x0, hidden = denoise(x, torch.full((b,), k_val, dtype=torch.long), on)
            else:
                on = torch.cat([torch.ones(b, dtype=torch.bool), torch.zeros(b, dtype=torch.bool)])
                both, h = denoise(torch.cat([x, x]), torch.full((2 * b,), k_val, dtype=torch.long), on)
                x0_c, x0_u = both[:b], both[b:]
                hidden, hidden_u = h[:b], h[b:]
                x0 = x0_u + guidance * (x0_c - x0_u)
            if clip is not None:
                x0 = x0.clamp(-clip, clip)
            if n_known:
                x0 = torch.cat([known, x0[:, n_known:]], 1)
            ab = self.alpha_bar[k_val]
            if i + 1 < len(self.timesteps):
                ab_next = self.alpha_bar[int(self.timesteps[i + 1])]
                eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt().clamp_min(1e-8)
                x = ab_next.sqrt() * x0 + (1 - ab_next).sqrt() * eps
        return x0, hidden, hidden_u

    def ddpm_sample(
        self,
        denoise: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor],
        shape: tuple[int, ...],
        guidance: float,
        generator: torch.Generator | None = None,
        clip: float | None = None,
    ) -> torch.Tensor:
        """Ancestral DDPM over every one of the ``train_steps`` levels, as diffusers'
        DDPMScheduler with ``prediction_type="sample"`` and ``variance_type="fixed_small"``
        (Diffusion Policy's and PDP's sampler): at level k, x0 = denoise(x_k, k, text_on)
        (clipped to ``clip``), x_{k-1} ~ N(posterior mean of (x0, x_k), beta~_k). ``denoise``
        returns x0 only. Guidance as in ``sample``."""
        b = shape[0]
        x = torch.randn(shape, generator=generator)
        x0 = x
        for k in range(self.train_steps - 1, -1, -1):
            ks = torch.full((b,), k, dtype=torch.long)
            if guidance in (0.0, 1.0):
                x0 = denoise(x, ks, torch.full((b,), guidance == 1.0))
            else:
                on = torch.cat([torch.ones(b, dtype=torch.bool), torch.zeros(b, dtype=torch.bool)])
                both = denoise(torch.cat([x, x]), torch.cat([ks, ks]), on)
                x0 = both[b:] + guidance * (both[:b] - both[b:])
            if clip is not None:
                x0 = x0.clamp(-clip, clip)
            ab = self.alpha_bar[k]
            ab_prev = self.alpha_bar[k - 1] if k > 0 else torch.tensor(1.0)
            beta = 1 - ab / ab_prev
            mean = (ab_prev.sqrt() * beta / (1 - ab)) * x0 + (
                (1 - beta).sqrt() * (1 - ab_prev) / (1 - ab)
            ) * x
            if k > 0:
                var = ((1 - ab_prev) / (1 - ab) * beta).clamp_min(1e-20)
                x = mean + var.sqrt() * torch.randn(shape, generator=generator)
            else:
                x = mean
        return x
