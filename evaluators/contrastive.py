"""The contrastive text-state evaluator: a state-sequence encoder, a text encoder and the
TMR-style symmetric InfoNCE loss that puts both in one unit-norm embedding space.

Choices (each a field of ``EvaluatorConfig``):

* motion side: z-scored 358-d states (train statistics of the dataset), cut into patches of
  ``patch`` frames (linear patch embedding), a transformer encoder with a CLS token and a
  padding mask, so any length up to ``max_frames`` is encoded; longer sequences are
  resampled to ``max_frames``.
* text side: frozen all-MiniLM-L6-v2 token features (``harness.text``) followed by a text
  encoder of the evaluator's own, trained from scratch: a linear projection, a transformer
  encoder and a masked mean pool. The methods use the same frozen backbone with their own
  adapters, so no method shares a trainable weight with the judge.
* both sides end in a linear map to ``latent`` dimensions and an L2 normalisation, because
  the paper's MM Dist (1.28-2.47) and Diversity (about 1.2) are those of unit vectors.
* loss: symmetric InfoNCE at temperature ``temperature`` over a batch; an off-diagonal pair
  whose captions have MiniLM cosine similarity above ``dup_threshold`` (or that come from the
  same clip) is not used as a negative (TMR's filtering of near-duplicate texts). TMR's 0.8
  was set for MPNet; MiniLM puts semantically different captions far above it (measured:
  left/right hand swapped 0.98, "slowly"/"quickly" 0.93, walk forward/backward 0.86, while a
  paraphrase scores 0.94), so only (near-)identical captions are filtered: 0.99.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from harness.sim.state import STATE_DIM
from harness.text import WIDTH as TEXT_WIDTH


@dataclass
class EvaluatorConfig:
    latent: int = 256  # embedding size (unit norm)
    width: int = 256  # transformer width, both encoders
    motion_layers: int = 4
    text_layers: int = 1
    heads: int = 4
    dropout: float = 0.1
    patch: int = 4  # frames per motion token
    max_frames: int = 320  # longer sequences are resampled to this many frames
    temperature: float = 0.1
    dup_threshold: float = 0.99  # caption cosine above which a pair is no negative
    crop_min: float = 0.9  # training crops keep at least this fraction of an episode
    include_noisy: bool = False  # train on noisy rollouts too (they are not Phys-GT)
    batch: int = 64
    epochs: int = 12
    lr: float = 3e-4
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("latent", "width", "motion_layers", "text_layers", "heads", "patch", "batch", "epochs"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"evaluator config: {name} = {getattr(self, name)}, expected >= 1")
        if self.width % self.heads:
            raise ValueError(f"evaluator config: width {self.width} is not divisible by heads {self.heads}")
        if not 0 < self.temperature:
            raise ValueError(f"evaluator config: temperature = {self.temperature}, expected > 0")
        if not 0 < self.crop_min <= 1:
            raise ValueError(f"evaluator config: crop_min = {self.crop_min}, expected in (0, 1]")
        if self.max_frames % self.patch:
            raise ValueError(
                f"evaluator config: max_frames {self.max_frames} is not a multiple of patch {self.patch}"
            )


def _encoder(cfg: EvaluatorConfig, layers: int) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(
        cfg.width, cfg.heads, 4 * cfg.width, cfg.dropout, activation="gelu", batch_first=True, norm_first=True
    )
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


class MotionEncoder(nn.Module):
    """(B, T, 358) z-scored states with (B, T) validity mask -> (B, latent) unit vectors."""

    def __init__(self, cfg: EvaluatorConfig):
        super().__init__()
        self.patch = cfg.patch
        self.embed = nn.Linear(cfg.patch * STATE_DIM, cfg.width)
        self.cls = nn.Parameter(torch.zeros(1, 1, cfg.width))
        self.pos = nn.Parameter(torch.randn(1, cfg.max_frames // cfg.patch + 1, cfg.width) * 0.02)
        self.encoder = _encoder(cfg, cfg.motion_layers)
        self.norm = nn.LayerNorm(cfg.width)
        self.out = nn.Linear(cfg.width, cfg.latent)

    def forward(self, states: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b, t, d = states.shape
        pad = (-t) % self.patch
        if pad:
            states = F.pad(states, (0, 0, 0, pad))
            mask = F.pad(mask, (0, pad))
        n = states.shape[1] // self.patch
        x = states.masked_fill(~mask[..., None], 0.0).reshape(b, n, self.patch * d)
        tokens = mask.reshape(b, n, self.patch).any(-1)
        x = torch.cat([self.cls.expand(b, -1, -1), self.embed(x)], 1) + self.pos[:, : n + 1]
        keep = torch.cat([torch.ones(b, 1, dtype=torch.bool, device=mask.device), tokens], 1)
        h = self.encoder(x, src_key_padding_mask=~keep)
        return F.normalize(self.out(self.norm(h[:, 0])), dim=-1)


class TextEncoder(nn.Module):
    """Frozen-backbone token features (B, L, 384) with mask (B, L) -> (B, latent) unit vectors."""

    def __init__(self, cfg: EvaluatorConfig):
        super().__init__()
        self.proj = nn.Linear(TEXT_WIDTH, cfg.width)
        self.encoder = _encoder(cfg, cfg.text_layers)
        self.norm = nn.LayerNorm(cfg.width)
        self.out = nn.Linear(cfg.width, cfg.latent)

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = self.encoder(self.proj(tokens), src_key_padding_mask=~mask)
        m = mask[..., None].float()
        pooled = (h * m).sum(1) / m.sum(1).clamp_min(1.0)
        return F.normalize(self.out(self.norm(pooled)), dim=-1)


class ContrastiveEvaluator(nn.Module):
    def __init__(self, cfg: EvaluatorConfig):
        super().__init__()
        self.cfg = cfg
        self.motion = MotionEncoder(cfg)
        self.text = TextEncoder(cfg)


def info_nce(
    text: torch.Tensor, motion: torch.Tensor, no_negative: torch.Tensor, temperature: float
) -> torch.Tensor:
    """Symmetric InfoNCE of B paired unit vectors (B, D), (B, D).

    ``no_negative`` (B, B) bool marks off-diagonal pairs that must not act as negatives
    (near-duplicate captions, same clip); the diagonal is always the positive.
    loss = (CE(rows of S/T) + CE(columns of S/T)) / 2 with S = text @ motion^T."""
    logits = text @ motion.T / temperature
    eye = torch.eye(len(text), dtype=torch.bool, device=text.device)
    logits = logits.masked_fill(no_negative & ~eye, float("-inf"))
    target = torch.arange(len(text), device=text.device)
    return 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))
