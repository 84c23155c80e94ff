"""UniPhys's denoiser: one token per frame, [action part | state part]; a causal transformer
decoder (pre-LN) whose input is an MLP of the token and the sinusoidal embedding of its own
noise level, plus a sinusoidal position; the caption's pooled sentence embedding is one
cross-attention memory token (``text_cond = "token"``, the public code) or scales and shifts
every token's features (``"adaln"``); x0 prediction for every token."""

from __future__ import annotations

import math

import torch
from torch import nn

from harness.sim.state import STATE_DIM
from methods.uniphys.config import UniPhysConfig


def sinusoid(x: torch.Tensor, dim: int) -> torch.Tensor:
    """(...) integers -> (..., dim) sin / cos features."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    args = x.float()[..., None] * freqs
    return torch.cat([args.sin(), args.cos()], dim=-1)


class UniPhysModel(nn.Module):
    def __init__(self, cfg: UniPhysConfig, text_dim: int):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.token_dim = cfg.action_width + STATE_DIM
        self.inp = nn.Sequential(nn.Linear(self.token_dim + cfg.k_emb, w), nn.SiLU(), nn.Linear(w, w))
        self.register_buffer("pos", sinusoid(torch.arange(cfg.window + cfg.horizon), w), persistent=False)
        layer = nn.TransformerDecoderLayer(w, cfg.heads, cfg.ffn, cfg.dropout, activation="gelu", batch_first=True,
                                           norm_first=True)  # fmt: skip
        self.decoder = nn.TransformerDecoder(layer, cfg.layers)
        self.text = nn.Linear(text_dim, w)
        self.null = nn.Parameter(torch.zeros(w))  # the masked caption (classifier-free guidance)
        self.film = nn.Linear(w, 2 * w) if cfg.text_cond == "adaln" else None
        if self.film is not None:
            nn.init.zeros_(self.film.weight)
            nn.init.zeros_(self.film.bias)
        self.out = nn.Linear(w, self.token_dim)

    def forward(self, x: torch.Tensor, levels: torch.Tensor, sentence: torch.Tensor,
                text_on: torch.Tensor) -> torch.Tensor:  # fmt: skip
        """x (B, T, token_dim) noisy tokens, levels (B, T) their noise levels, sentence
        (B, text_dim), text_on (B,) bool -> x0 (B, T, token_dim)."""
        b, t, _ = x.shape
        h = self.inp(torch.cat([x, sinusoid(levels, self.cfg.k_emb)], -1)) + self.pos[:t]
        cond = torch.where(text_on[:, None], self.text(sentence), self.null.expand(b, -1))
        if self.film is not None:
            scale, shift = self.film(cond).chunk(2, dim=-1)
            h = h * (1 + scale[:, None]) + shift[:, None]
            memory = self.null.expand(b, 1, -1)  # nothing to attend to but a constant
        else:
            memory = cond[:, None]
        causal = torch.triu(torch.ones(t, t, dtype=torch.bool), diagonal=1)
        return self.out(self.decoder(h, memory, tgt_mask=causal))
