"""MIND's three jointly trained diffusion modules (paper section 4) and their conditioning.

* HIP: DiT over the holistic intent I_H (the whole episode resampled to ``hip_frames`` and
  encoded by the frozen VAE), conditioned on text;
* IIP: DiT over the immediate intent I_I (the next ``future`` states, encoded), conditioned
  on text, the history intent I_h (the last ``history`` states, encoded) and HIP's
  final-layer hidden states;
* ADiT: DiT over the next ``chunk`` actions, conditioned on text, the raw state history and
  the final-layer hidden states of HIP and IIP.

All conditions reach a module by cross-attention to one memory of tokens, each kind tagged
with a learned type embedding; with ``text_cond = "adaln"`` the text is left out of the
memories and its pooled vector joins the diffusion-step embedding in the adaptive norms.
Two options of ours join it there too: ``state_adaln`` (ADiT: the newest state) and
``elapsed_time`` (IIP and ADiT: the episode's frame index).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from harness.sim.state import ACTION_DIM, STATE_DIM
from methods.common.diffusion import Diffusion
from methods.common.dit import DiT, timestep_features
from methods.common.text import TextAdapter
from methods.mind.config import MINDConfig

TEXT, HIST, HIP, IIP, STATES = range(5)


class Memory:
    """Condition tokens (B, M, W) and padding (B, M) (True: ignore), built by concatenation."""

    def __init__(self):
        self.tokens: list[torch.Tensor] = []
        self.pads: list[torch.Tensor] = []

    def add(self, tokens: torch.Tensor, pad: torch.Tensor | None = None) -> Memory:
        self.tokens.append(tokens)
        self.pads.append(pad if pad is not None else torch.zeros(tokens.shape[:2], dtype=torch.bool))
        return self

    def build(self) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        if not self.tokens:
            return None, None
        return torch.cat(self.tokens, 1), torch.cat(self.pads, 1)


def _plus(cond: torch.Tensor | None, extra: torch.Tensor) -> torch.Tensor:
    """An adaLN vector (or None: none yet) with one more embedding added."""
    return extra if cond is None else cond + extra


class MINDModel(nn.Module):
    def __init__(self, cfg: MINDConfig, text_dim: int):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        intent_dim = cfg.latent_dim if cfg.use_vae else STATE_DIM
        n_hip, n_iip, n_hist = cfg.intent_tokens
        self.text = TextAdapter(text_dim, w, cfg.text_layers, cfg.heads, cfg.dropout)
        self.pooled = nn.Linear(w, w) if cfg.text_cond == "adaln" else None
        self.kind_embed = nn.Parameter(torch.randn(5, w) * 0.02)
        self.hip = DiT(intent_dim, n_hip, w, cfg.depth, cfg.heads, cfg.dropout) if cfg.use_hip else None
        if cfg.use_iip:
            self.iip = DiT(intent_dim, n_iip, w, cfg.depth, cfg.heads, cfg.dropout)
            self.hist_proj = nn.Linear(intent_dim, w)
            self.hist_pos = nn.Parameter(torch.randn(1, n_hist, w) * 0.02)
        else:
            self.iip = None
        self.adit = DiT(ACTION_DIM, cfg.chunk, w, cfg.depth, cfg.heads, cfg.dropout)
        self.state_proj = nn.Linear(STATE_DIM, w)
        self.state_pos = nn.Parameter(torch.randn(1, cfg.history, w) * 0.02)
        self.state_ada = (
            nn.Sequential(nn.Linear(STATE_DIM, 2 * w), nn.SiLU(), nn.Linear(2 * w, w))
            if cfg.state_adaln
            else None
        )
        self.clock = nn.Sequential(nn.Linear(w, w), nn.SiLU(), nn.Linear(w, w)) if cfg.elapsed_time else None
        self.diffusion = Diffusion(cfg.train_steps, cfg.sample_steps)

    # ------------------------------------------------------------ conditioning
    def encode_text(self, tokens, mask, text_on):
        """-> (text memory tokens, pad, adaln vector or None)."""
        mem, pad, pooled = self.text(tokens, mask, text_on)
        return mem + self.kind_embed[TEXT], pad, (self.pooled(pooled) if self.pooled is not None else None)

    def _memory(self, text, extra: list[tuple[torch.Tensor, int]]):
        m = Memory()
        if self.cfg.text_cond == "crossattn":
            m.add(text[0], text[1])
        for tokens, kind in extra:
            m.add(tokens + self.kind_embed[kind])
        return m.build()

    # Each module's condition (``*_condition``: its memory, padding and adaLN vector) is built
    # once per sample when sampling (and its memory projected once, ``DiT.prepare``); for
    # training, ``*_forward`` builds it for a single pass.
    def hip_condition(self, text):
        mem, pad = self._memory(text, [])
        return mem, pad, text[2]

    def hip_forward(self, x, k, text):
        mem, pad, cond = self.hip_condition(text)
        return self.hip(x, k, mem, pad, cond)

    def _with_clock(self, cond, frame):
        """The adaLN vector plus the elapsed-time embedding of ``frame`` (B,) (``elapsed_time``)."""
        if self.clock is None:
            return cond
        if frame is None:
            raise ValueError("elapsed_time: the frame index of the newest history state is needed")
        return _plus(cond, self.clock(timestep_features(frame, self.cfg.width)))

    def iip_condition(self, text, hist_latent, hip_hidden, frame=None):
        extra = [(self.hist_proj(hist_latent) + self.hist_pos, HIST)]
        if hip_hidden is not None:
            extra.append((hip_hidden, HIP))
        mem, pad = self._memory(text, extra)
        return mem, pad, self._with_clock(text[2], frame)

    def iip_forward(self, x, k, text, hist_latent, hip_hidden, frame=None):
        mem, pad, cond = self.iip_condition(text, hist_latent, hip_hidden, frame)
        return self.iip(x, k, mem, pad, cond)

    def adit_condition(self, text, states, hip_hidden, iip_hidden, frame=None):
        extra = [(self.state_proj(states) + self.state_pos, STATES)]
        if hip_hidden is not None:
            extra.append((hip_hidden, HIP))
        if iip_hidden is not None:
            extra.append((iip_hidden, IIP))
        mem, pad = self._memory(text, extra)
        cond = text[2]
        if self.state_ada is not None:
            cond = _plus(cond, self.state_ada(states[:, -1]))
        return mem, pad, self._with_clock(cond, frame)

    def adit_forward(self, x, k, text, states, hip_hidden, iip_hidden, frame=None):
        mem, pad, cond = self.adit_condition(text, states, hip_hidden, iip_hidden, frame)
        return self.adit(x, k, mem, pad, cond)

    # ------------------------------------------------------------ training
    def _denoise_loss(self, fn, x0, *cond, weight=None, need_hidden=True):
        """x0-prediction loss at a random step; returns (loss, hidden for the next module)."""
        b = len(x0)
        k = self.diffusion.sample_k(b)
        noise = torch.randn_like(x0)
        pred, hidden = fn(self.diffusion.q_sample(x0, k, noise), k, *cond)
        err = F.mse_loss(pred, x0, reduction="none").mean(-1)  # (B, N)
        loss = (err * weight).sum() / weight.sum().clamp_min(1.0) if weight is not None else err.mean()
        if need_hidden and self.cfg.hip_hidden == "clean":
            # the hidden states that sampling hands on are those of the last, nearly clean
            # DDIM pass (k = 0): take them from a pass at k = 0 on the clean target
            zero = torch.zeros(b, dtype=torch.long)
            _, hidden = fn(self.diffusion.q_sample(x0, zero, noise), zero, *cond)
        return loss, hidden

    def losses(self, batch: dict) -> dict[str, torch.Tensor]:
        """batch: text_tokens (B, L, D), text_mask (B, L), text_on (B,), history (B, h, 358)
        z-scored, actions (B, chunk, 69) in [-1, 1], action_mask (B, chunk), and, with HIP /
        IIP, hip_x0 (B, n_hip, d), iip_x0 (B, n_iip, d), hist_latent (B, n_hist, d), and
        optionally iip_weight (B, n_iip) (0: a token of frames past the episode's end); with
        ``elapsed_time``, frame (B,) long: the index in its episode of the newest history state."""
        text = self.encode_text(batch["text_tokens"], batch["text_mask"], batch["text_on"])
        out = {}
        hip_hidden = iip_hidden = None
        if self.hip is not None:
            out["hip"], hip_hidden = self._denoise_loss(self.hip_forward, batch["hip_x0"], text)
        if self.iip is not None:
            out["iip"], iip_hidden = self._denoise_loss(
                self.iip_forward,
                batch["iip_x0"],
                text,
                batch["hist_latent"],
                hip_hidden,
                batch.get("frame"),
                weight=batch.get("iip_weight"),
            )
        out["adit"], _ = self._denoise_loss(
            self.adit_forward, batch["actions"], text, batch["history"], hip_hidden, iip_hidden,
            batch.get("frame"), weight=batch["action_mask"].float(), need_hidden=False,
        )  # fmt: skip
        out["total"] = sum(out.values())
        return out
