"""Text conditioning shared by the methods: the frozen backbone's pooled sentence
embeddings and token features, each cached per caption, and the trainable text adapter (the
paper's two-layer transformer encoder), with the null text of classifier-free guidance."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from harness.device import here
from harness.text import TextBackbone, check_captions


class Sentences:
    """Pooled sentence embeddings of the frozen backbone, computed once per caption."""

    def __init__(self, backbone):
        self.backbone = backbone
        self._rows: dict[str, np.ndarray] = {}

    def add(self, captions) -> None:
        new = sorted(set(captions) - set(self._rows))
        if new:
            self._rows.update(zip(new, self.backbone.sentences(new), strict=True))

    def batch(self, captions: list[str]) -> torch.Tensor:
        self.add(captions)
        return here(torch.from_numpy(np.stack([self._rows[c] for c in captions]).astype(np.float32)))


class TokenCache:
    """Backbone token features per caption, computed once (the backbone is frozen)."""

    def __init__(self, backbone: TextBackbone):
        self.backbone = backbone
        self._rows: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def add(self, captions: Sequence[str]) -> None:
        new = sorted(set(check_captions(captions)) - set(self._rows))
        if new:
            table, mask = self.backbone.token_table(new)
            for c, t, m in zip(new, table, mask, strict=True):
                n = int(m.sum())
                self._rows[c] = (t[:n], m[:n])

    def batch(self, captions: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """Captions -> tokens (B, L, width) float32, mask (B, L) bool (True: a real token)."""
        captions = check_captions(captions)
        self.add(captions)
        rows = [self._rows[c] for c in captions]
        n = max(len(t) for t, _ in rows)
        out = np.zeros((len(rows), n, self.backbone.width), np.float32)
        mask = np.zeros((len(rows), n), bool)
        for i, (t, m) in enumerate(rows):
            out[i, : len(t)] = t
            mask[i, : len(m)] = m
        return here(torch.from_numpy(out)), here(torch.from_numpy(mask))


class TextAdapter(nn.Module):
    """Backbone tokens -> condition tokens of ``width``: a linear projection and a
    ``layers``-layer transformer encoder. A learned null token is always prepended; where
    the text is masked (classifier-free guidance) every other token is padded out, so the
    memory never is empty.

    forward(tokens (B, L, in), mask (B, L), text_on (B,)) -> memory (B, 1+L, width),
    pad (B, 1+L) bool (True: ignore), pooled (B, width) (mean of the unpadded tokens)."""

    def __init__(self, in_dim: int, width: int, layers: int = 2, heads: int = 8, dropout: float = 0.1):
        super().__init__()
        self.proj = nn.Linear(in_dim, width)
        layer = nn.TransformerEncoderLayer(width, heads, 4 * width, dropout, activation="gelu",
                                           batch_first=True, norm_first=True)  # fmt: skip
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.null = nn.Parameter(torch.randn(1, 1, width) * 0.02)

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor, text_on: torch.Tensor):
        h = self.encoder(self.proj(tokens), src_key_padding_mask=~mask)
        b = len(tokens)
        memory = torch.cat([self.null.expand(b, -1, -1), h], 1)
        keep = torch.cat([torch.ones(b, 1, dtype=torch.bool), mask & text_on[:, None]], 1)
        w = keep[..., None].float()
        pooled = (memory * w).sum(1) / w.sum(1)
        return memory, ~keep, pooled
