"""Exponential moving average of a model's weights (sampling uses the averaged copy)."""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    """A fixed ``decay``; or, with ``power``, the warm-up of Diffusion Policy's EMAModel
    (PDP's): at update n (1-based) the decay is 1 - (1 + (n - 1)) ** -power, 0 at the first
    update, clipped to ``decay`` (its ``max_value``)."""

    def __init__(self, model: nn.Module, decay: float, power: float | None = None):
        self.decay = float(decay)
        self.power = power
        self.updates = 0
        self.model = copy.deepcopy(model).eval().requires_grad_(False)

    def current_decay(self) -> float:
        if self.power is None:
            return self.decay
        step = self.updates - 1  # this update's optimisation step, counted from 0
        if step <= 0:
            return 0.0
        return min(1.0 - (1.0 + step) ** -self.power, self.decay)

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        torch._foreach_lerp_(
            list(self.model.parameters()),
            [p.detach() for p in model.parameters()],
            1.0 - self.current_decay(),
        )
        for e, b in zip(self.model.buffers(), model.buffers(), strict=True):
            e.copy_(b)
