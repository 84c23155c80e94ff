"""Diffusion transformer (DiT, Peebles & Xie) with cross-attention conditioning.

Each block: adaLN-Zero-modulated self-attention over the noisy tokens, cross-attention to a
memory of condition tokens (text, states, other modules' hidden states), and an MLP. The
diffusion step (and, in the AdaLN text-conditioning variant, a pooled text vector) enters
through the adaptive layer norms; everything else through cross-attention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


def timestep_features(k: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """(B,) integer steps -> (B, dim) sinusoidal features."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=k.device) / half)
    args = k.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


def _modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale[:, None]) + shift[:, None]


def _heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """(B, T, E) -> (B, heads, T, E / heads)."""
    b, t, e = x.shape
    return x.view(b, t, heads, e // heads).transpose(1, 2)


def _merge(x: torch.Tensor) -> torch.Tensor:
    """(B, heads, T, d) -> (B, T, heads * d)."""
    b, h, t, d = x.shape
    return x.transpose(1, 2).reshape(b, t, h * d)


@dataclass
class CrossMemory:
    """A memory's cross-attention keys and values for every block, (B, heads, M, d) each, and
    its mask (B, 1, 1, M) (True: attend) or None. A diffusion sampler asks a denoiser many
    times with the same memory; projecting it once per sample instead of once per pass is
    most of a small DiT's work when the memory is longer than the tokens it denoises."""

    kv: list[tuple[torch.Tensor, torch.Tensor]]
    mask: torch.Tensor | None


class DiTBlock(nn.Module):
    def __init__(self, width: int, heads: int, dropout: float = 0.0, mlp_ratio: int = 4):
        super().__init__()
        self.norm1 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.attn = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.norm2 = nn.LayerNorm(width, eps=1e-6)
        self.cross = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.norm3 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.mlp = nn.Sequential(
            nn.Linear(width, mlp_ratio * width),
            nn.GELU(approximate="tanh"),
            nn.Linear(mlp_ratio * width, width),
        )
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(width, 6 * width))
        # adaLN-Zero: the self-attention and MLP branches start gated shut; the cross-attention
        # residual has no gate (conditions reach the tokens from the first step)
        nn.init.zeros_(self.ada[1].weight)
        nn.init.zeros_(self.ada[1].bias)

    def memory_kv(self, memory: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, M, W) memory -> its cross-attention keys and values, (B, heads, M, W / heads) each."""
        w = self.cross.embed_dim
        kv = F.linear(memory, self.cross.in_proj_weight[w:], self.cross.in_proj_bias[w:])
        k, v = kv.chunk(2, dim=-1)
        return _heads(k, self.cross.num_heads), _heads(v, self.cross.num_heads)

    def forward(self, x: torch.Tensor, c: torch.Tensor, memory: torch.Tensor | None,
                memory_pad: torch.Tensor | None) -> torch.Tensor:  # fmt: skip
        s1, sc1, g1, s3, sc3, g3 = self.ada(c).chunk(6, dim=-1)
        h = _modulate(self.norm1(x), s1, sc1)
        x = x + g1[:, None] * self.attn(h, h, h, need_weights=False)[0]
        if memory is not None:
            h = self.norm2(x)
            x = x + self.cross(h, memory, memory, key_padding_mask=memory_pad, need_weights=False)[0]
        h = _modulate(self.norm3(x), s3, sc3)
        return x + g3[:, None] * self.mlp(h)

    @torch.no_grad()
    def forward_prepared(self, x: torch.Tensor, c: torch.Tensor, kv: tuple[torch.Tensor, torch.Tensor],
                         mask: torch.Tensor | None) -> torch.Tensor:  # fmt: skip
        """``forward`` with the memory's keys and values already projected (``memory_kv``),
        for sampling: the products of ``nn.MultiheadAttention``'s general path, spelt out, so
        the values are those training's ``forward`` computes, bit for bit (tested; the
        module's inference fast path can differ from it in the last bits). Training keeps
        ``forward``: its gradients sum over rows in the module's own order."""
        heads = self.attn.num_heads
        s1, sc1, g1, s3, sc3, g3 = self.ada(c).chunk(6, dim=-1)
        h = _modulate(self.norm1(x), s1, sc1)
        q, k, v = (
            _heads(t, heads)
            for t in F.linear(h, self.attn.in_proj_weight, self.attn.in_proj_bias).chunk(3, -1)
        )
        x = x + g1[:, None] * self.attn.out_proj(_merge(F.scaled_dot_product_attention(q, k, v)))
        w = self.cross.embed_dim
        q = _heads(F.linear(self.norm2(x), self.cross.in_proj_weight[:w], self.cross.in_proj_bias[:w]), heads)
        x = x + self.cross.out_proj(_merge(F.scaled_dot_product_attention(q, kv[0], kv[1], attn_mask=mask)))
        h = _modulate(self.norm3(x), s3, sc3)
        return x + g3[:, None] * self.mlp(h)


class DiT(nn.Module):
    """Denoiser over ``tokens`` tokens of ``in_dim`` features: (x_k (B, N, in_dim), k (B,),
    memory (B, M, width) or None, memory_pad (B, M) bool True = ignore, cond (B, width) or
    None) -> (x0_hat (B, N, in_dim), final-layer hidden states (B, N, width))."""

    def __init__(self, in_dim: int, tokens: int, width: int, depth: int, heads: int, dropout: float = 0.0):
        super().__init__()
        self.width = width
        self.inp = nn.Linear(in_dim, width)
        self.pos = nn.Parameter(torch.randn(1, tokens, width) * 0.02)
        self.t_mlp = nn.Sequential(nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width))
        self.blocks = nn.ModuleList([DiTBlock(width, heads, dropout) for _ in range(depth)])
        self.final_norm = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.final_ada = nn.Sequential(nn.SiLU(), nn.Linear(width, 2 * width))
        self.out = nn.Linear(width, in_dim)
        for layer in (self.final_ada[1], self.out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def prepare(
        self, memory: torch.Tensor | None, memory_pad: torch.Tensor | None = None
    ) -> CrossMemory | None:
        """The cross-attention keys and values of ``memory`` (B, M, width) for every block,
        to pass as ``prepared`` to many passes over the same memory."""
        if memory is None:
            return None
        mask = None if memory_pad is None else ~memory_pad[:, None, None, :]
        return CrossMemory([block.memory_kv(memory) for block in self.blocks], mask)

    def forward(self, x: torch.Tensor, k: torch.Tensor, memory: torch.Tensor | None = None,
                memory_pad: torch.Tensor | None = None, cond: torch.Tensor | None = None,
                prepared: CrossMemory | None = None):  # fmt: skip
        """``prepared`` (from ``prepare``, for sampling) replaces ``memory`` and ``memory_pad``."""
        c = self.t_mlp(timestep_features(k, self.width))
        if cond is not None:
            c = c + cond
        h = self.inp(x) + self.pos[:, : x.shape[1]]
        for i, block in enumerate(self.blocks):
            if prepared is None:
                h = block(h, c, memory, memory_pad)
            else:
                h = block.forward_prepared(h, c, prepared.kv[i], prepared.mask)
        shift, scale = self.final_ada(c).chunk(2, dim=-1)
        return self.out(_modulate(self.final_norm(h), shift, scale)), h
