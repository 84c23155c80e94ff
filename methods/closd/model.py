"""The planner (DiP's structure): a transformer over the motion tokens of a clean prefix and a
noisy horizon, each frame a linear token plus a learned position (and a learned flag on prefix
tokens); every layer self-attends over all tokens (not causal) and cross-attends to a memory
of [the diffusion-step token, the caption's projected token features]; x0 prediction of the
horizon frames."""

from __future__ import annotations

import torch
from torch import nn

from methods.closd.config import ClosdConfig
from methods.closd.frames import FRAME_DIM
from methods.common.dit import timestep_features


class Planner(nn.Module):
    def __init__(self, cfg: ClosdConfig, text_dim: int):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        n = cfg.prefix_frames + cfg.horizon_frames
        self.inp = nn.Linear(FRAME_DIM, w)
        self.pos = nn.Parameter(torch.randn(1, n, w) * 0.02)
        self.prefix_flag = nn.Parameter(torch.randn(w) * 0.02)
        self.step = nn.Sequential(nn.Linear(w, w), nn.SiLU(), nn.Linear(w, w))
        self.text = nn.Linear(text_dim, w)
        layer = nn.TransformerDecoderLayer(
            w, cfg.heads, cfg.ffn, cfg.dropout, activation="gelu", batch_first=True
        )
        self.decoder = nn.TransformerDecoder(layer, cfg.layers)
        self.out = nn.Linear(w, FRAME_DIM)

    def forward(self, x: torch.Tensor, k: torch.Tensor, prefix: torch.Tensor, tokens: torch.Tensor,
                token_mask: torch.Tensor, text_on: torch.Tensor) -> torch.Tensor:  # fmt: skip
        """x (B, H, 78) noisy normalised horizon frames, k (B,), prefix (B, P, 78) clean
        normalised frames, tokens (B, L, text_dim), token_mask (B, L) (True: a real token),
        text_on (B,) -> x0 (B, H, 78)."""
        p = prefix.shape[1]
        h = self.inp(torch.cat([prefix, x], 1)) + self.pos[:, : p + x.shape[1]]
        h = torch.cat([h[:, :p] + self.prefix_flag, h[:, p:]], 1)
        step = self.step(timestep_features(k, self.cfg.width))[:, None]
        memory = torch.cat([step, self.text(tokens)], 1)
        keep = torch.cat([torch.ones(len(x), 1, dtype=torch.bool), token_mask & text_on[:, None]], 1)
        h = self.decoder(h, memory, memory_key_padding_mask=~keep)
        return self.out(h[:, p:])
