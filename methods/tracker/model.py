"""The learned tracker's network: an MLP from normalised features to normalised PD-target
outputs (a residual over a reference frame's joint angles, or the targets themselves)."""

from __future__ import annotations

import torch
from torch import nn


class TrackerMLP(nn.Module):
    """(B, in_dim) -> (B, out_dim): ``layers`` hidden layers of ``width`` with SiLU (PHC's
    tracker is such an MLP). The last layer starts at zero, so an untrained tracker outputs the
    mean of its training targets: with residual actions, the reference's angles plus the mean
    residual."""

    def __init__(self, in_dim: int, out_dim: int, width: int, layers: int):
        super().__init__()
        dims = [in_dim] + [width] * layers
        blocks: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            blocks += [nn.Linear(a, b), nn.SiLU()]
        self.body = nn.Sequential(*blocks)
        self.head = nn.Linear(dims[-1], out_dim)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(x))
