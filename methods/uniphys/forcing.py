"""Diffusion forcing (Chen et al. 2024) as UniPhys uses it: every token its own noise level in
training; at inference a scheduling matrix of per-token levels, the clean context shown at a
small stabilising level, DDIM (eta 0) steps with the predicted noise clamped."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from harness.device import here
from methods.common.diffusion import cosine_alpha_bar


class Forcing:
    def __init__(
        self, train_steps: int, sample_steps: int, snr_clip: float, clip_noise: float, stabilization: int
    ):
        self.T, self.S = int(train_steps), int(sample_steps)
        self.ab = cosine_alpha_bar(self.T)
        snr = self.ab / (1 - self.ab)
        self.weight = snr.clamp(max=snr_clip)  # min(SNR, 5): x0 prediction's weight
        self.clip_noise, self.stab = float(clip_noise), int(stabilization)
        # sampling step index 0..S -> noise level: -1 (clean) .. T - 1 (pure noise)
        self.levels = torch.linspace(-1, self.T - 1, self.S + 1).long()

    def noised(self, x0: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        noise = torch.randn_like(x0).clamp(-self.clip_noise, self.clip_noise)
        ab = self.ab[k][..., None]
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def loss(self, model: Callable, x0: torch.Tensor, *cond) -> torch.Tensor:
        """Independent levels per token, uniform over [0, T); loss weight min(SNR, 5)."""
        k = torch.randint(0, self.T, x0.shape[:2])
        pred = model(self.noised(x0, k), k, *cond)
        err = ((pred - x0) ** 2).mean(-1)
        return (err * self.weight[k]).mean()

    def schedule(self, horizon: int, kind: str) -> np.ndarray:
        """(rows, horizon) sampling indices (S: pure noise .. 0: clean). ``pyramid``: frame t
        starts once frame t - 1 is clean (the public code's "autoregressive" matrix);
        ``full``: every frame at once."""
        if kind == "full":
            return np.repeat(np.arange(self.S, -1, -1)[:, None], horizon, axis=1)
        rows = self.S + (horizon - 1) * self.S + 1
        m = np.arange(rows)[:, None]
        t = np.arange(horizon)[None]
        return np.clip(self.S + t * self.S - m, 0, self.S)

    def sample(self, model: Callable, context: torch.Tensor, horizon: int, kind: str, guidance: float,
               generator: torch.Generator, cond_on: Callable[[bool], tuple]) -> torch.Tensor:  # fmt: skip
        """context (B, C, D) clean tokens -> (B, horizon, D) sampled. ``cond_on(text_on)`` gives
        the model's condition arguments; guidance combines the two branches' steps as the
        public code does: out = out_u + w (out_c - out_u)."""
        b, c, d = context.shape
        x = torch.cat([context, torch.randn((b, horizon, d), generator=generator).clamp(-self.clip_noise,
                                                                                          self.clip_noise)], 1)  # fmt: skip
        matrix = self.schedule(horizon, kind)
        ab_stab = self.ab[self.stab]
        for m in range(len(matrix) - 1):
            lv_from = torch.cat([torch.full((c,), -1), self.levels[here(torch.from_numpy(matrix[m]))]])
            lv_to = torch.cat([torch.full((c,), -1), self.levels[here(torch.from_numpy(matrix[m + 1]))]])
            clean = lv_from < 0
            shown = torch.where(clean, torch.full_like(lv_from, self.stab), lv_from)
            # a clean frame is shown at the stabilising level, scaled as if noised there (without noise)
            x_in = torch.where(clean[None, :, None], ab_stab.sqrt() * x, x)
            ab = self.ab[shown][None, :, None]
            ab_next = torch.where(lv_to < 0, torch.ones(()), self.ab[lv_to.clamp(min=0)])[None, :, None]
            args = (model, x, x_in, shown[None].expand(b, -1), clean[None, :, None], ab, ab_next)
            if guidance in (0.0, 1.0):
                x = self._step(*args, cond_on(guidance == 1.0))
            else:
                out_u = self._step(*args, cond_on(False))
                x = out_u + guidance * (self._step(*args, cond_on(True)) - out_u)
        return x[:, c:]

    def _step(self, model, x, x_in, shown, clean, ab, ab_next, cond) -> torch.Tensor:
        """One DDIM (eta 0) step of every non-clean token from its level to the next one."""
        x0 = model(x_in, shown, *cond)
        eps = ((x_in - ab.sqrt() * x0) / (1 - ab).sqrt()).clamp(-self.clip_noise, self.clip_noise)
        return torch.where(clean, x, ab_next.sqrt() * x0 + (1 - ab_next).sqrt() * eps)
