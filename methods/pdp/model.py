"""PDP's denoiser: Diffusion Policy's TransformerForDiffusion as PDP configures it, with the
text variant of the MIND paper's comparison.

Encoder: [sinusoidal diffusion-step token, Linear(state) per history frame] + learned
positions, ``enc_layers`` pre-LN transformer layers. Decoder: Linear(action) per action
token + learned positions, ``dec_layers`` pre-LN layers with causal self-attention and
cross-attention to the encoder's output, then LayerNorm and a linear head (x0 prediction).
Text (``text_cond``): the pooled sentence embedding gives a FiLM scale and shift of the
history tokens (``film_obs``); with ``crossattn`` the caption's token features are also
appended to the decoder's memory. A masked caption (classifier-free guidance) is a learned
null sentence and no tokens.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from harness.sim.state import ACTION_DIM, STATE_DIM
from methods.pdp.config import PDPConfig


def step_embedding(k: torch.Tensor, dim: int) -> torch.Tensor:
    """(B,) diffusion steps -> (B, dim): Diffusion Policy's SinusoidalPosEmb (sin, then cos)."""
    half = dim // 2
    scale = math.log(10000) / (half - 1)
    freqs = torch.exp(torch.arange(half, dtype=torch.float32) * -scale)
    args = k.float()[:, None] * freqs[None]
    return torch.cat([args.sin(), args.cos()], dim=-1)


class PDPModel(nn.Module):
    def __init__(self, cfg: PDPConfig, text_dim: int):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.obs_emb = nn.Linear(STATE_DIM, w)
        self.cond_pos = nn.Parameter(torch.zeros(1, 1 + cfg.obs_history, w))
        self.encoder = nn.TransformerEncoder(
            nn.TransformerEncoderLayer(w, cfg.heads, 4 * w, cfg.p_drop_attn, activation="gelu", batch_first=True,
                                       norm_first=True),
            cfg.enc_layers, enable_nested_tensor=False,
        )  # fmt: skip
        self.act_emb = nn.Linear(ACTION_DIM, w)
        self.pos = nn.Parameter(torch.zeros(1, cfg.action_horizon, w))
        self.drop = nn.Dropout(cfg.p_drop_emb)
        self.decoder = nn.TransformerDecoder(
            nn.TransformerDecoderLayer(w, cfg.heads, 4 * w, cfg.p_drop_attn, activation="gelu", batch_first=True,
                                       norm_first=True),
            cfg.dec_layers,
        )  # fmt: skip
        self.ln_f = nn.LayerNorm(w)
        self.head = nn.Linear(w, ACTION_DIM)
        # True: may not attend (a later action token)
        causal = torch.triu(torch.ones(cfg.action_horizon, cfg.action_horizon, dtype=torch.bool), diagonal=1)
        self.register_buffer("causal", causal, persistent=False)
        self.film = nn.Linear(text_dim, 2 * w)
        self.null_sentence = nn.Parameter(torch.zeros(text_dim))
        self.text_proj = nn.Linear(text_dim, w) if cfg.text_cond == "crossattn" else None
        self.apply(self._init)
        nn.init.normal_(self.pos, std=0.02)

    @staticmethod
    def _init(m: nn.Module) -> None:
        # Diffusion Policy's initialisation: linear and attention weights N(0, 0.02), biases 0
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.MultiheadAttention):
            nn.init.normal_(m.in_proj_weight, std=0.02)
            nn.init.zeros_(m.in_proj_bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)

    def param_groups(self, weight_decay: float) -> list[dict]:
        """Weight decay on the weights of linear and attention layers; none on biases,
        norms, positions and the null sentence (Diffusion Policy's optimiser groups)."""
        decay, rest = [], []
        for name, p in self.named_parameters():
            leaf = name.rsplit(".", 1)[-1]
            is_weight = (
                leaf in ("weight", "in_proj_weight") and ".norm" not in name and not name.startswith("ln_f")
            )
            (decay if is_weight else rest).append(p)
        return [{"params": decay, "weight_decay": weight_decay}, {"params": rest, "weight_decay": 0.0}]

    def forward(self, x: torch.Tensor, k: torch.Tensor, obs: torch.Tensor, sentence: torch.Tensor,
                text_on: torch.Tensor, tokens: torch.Tensor | None = None,
                token_mask: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
        """x (B, T_action, 69) noisy normalised actions, k (B,), obs (B, T_obs, 358) normalised
        states, sentence (B, text_dim), text_on (B,) bool, tokens (B, L, text_dim) and
        token_mask (B, L) (True: a real token) with ``crossattn`` -> x0 (B, T_action, 69)."""
        s = torch.where(text_on[:, None], sentence, self.null_sentence.expand_as(sentence))
        scale, shift = self.film(s).chunk(2, dim=-1)
        obs_tok = self.obs_emb(obs) * (1 + scale[:, None]) + shift[:, None]
        cond = torch.cat([step_embedding(k, self.cfg.width)[:, None], obs_tok], 1)
        memory = self.encoder(self.drop(cond + self.cond_pos))
        pad = None
        if self.text_proj is not None:
            if tokens is None or token_mask is None:
                raise ValueError("text_cond = 'crossattn' needs the caption's tokens")
            memory = torch.cat([memory, self.text_proj(tokens)], 1)
            keep = torch.cat([torch.ones(memory.shape[0], cond.shape[1], dtype=torch.bool),
                              token_mask & text_on[:, None]], 1)  # fmt: skip
            pad = ~keep
        h = self.drop(self.act_emb(x) + self.pos[:, : x.shape[1]])
        h = self.decoder(
            h, memory, tgt_mask=self.causal[: x.shape[1], : x.shape[1]], memory_key_padding_mask=pad
        )
        return self.head(self.ln_f(h))
