"""Exponential moving average of a model's weights (sampling uses the averaged copy)."""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    def __init__(self, model: nn.Module, decay: float):
        self.decay = float(decay)
        self.model = copy.deepcopy(model).eval().requires_grad_(False)

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        torch._foreach_lerp_(
            list(self.model.parameters()), [p.detach() for p in model.parameters()], 1.0 - self.decay
        )
        for e, b in zip(self.model.buffers(), model.buffers(), strict=True):
            e.copy_(b)
