"""PDP at inference: every control step, the last T_obs states (min-max normalised) condition
an ancestral DDPM sample of the current and next actions; the first ``execute`` run."""

from __future__ import annotations

import numpy as np
import torch

from harness.data.normalize import MinMax
from harness.device import generator, here
from methods.common.diffusion import Diffusion
from methods.common.text import Sentences, TokenCache
from methods.pdp.config import PDPConfig
from methods.pdp.model import PDPModel


class PDPPolicy:
    def __init__(self, cfg: PDPConfig, model: PDPModel, state_norm: MinMax, action_norm: MinMax, backbone,
                 guidance: float | None = None):  # fmt: skip
        self.cfg, self.model = cfg, model.eval()
        self.state_norm, self.action_norm = state_norm, action_norm
        self.sentences = Sentences(backbone)
        self.tokens = TokenCache(backbone) if cfg.text_cond == "crossattn" else None
        self.guidance = float(cfg.guidance if guidance is None else guidance)
        self.diffusion = Diffusion(cfg.train_steps, cfg.train_steps)
        self.history = cfg.obs_history
        self.chunk = cfg.execute
        self.checkpoint: dict = {}

    @property
    def options(self) -> dict:
        return {"guidance": self.guidance}

    @torch.inference_mode()
    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        self._b = len(texts)
        self.gen = generator(seed)
        self.sentence = self.sentences.batch(list(texts))
        self.tok = self.tokens.batch(list(texts)) if self.tokens is not None else (None, None)

    #: captions can change mid-episode (``harness generate``): the next step is conditioned on the new one
    can_change_text = True
    method = "pdp"

    @torch.inference_mode()
    def change_text(self, texts: list[str], which: np.ndarray) -> None:
        self.sentence = self.sentences.batch(list(texts))
        self.tok = self.tokens.batch(list(texts)) if self.tokens is not None else (None, None)

    def _denoise(self, obs: torch.Tensor):
        """The denoiser of one sample; guided passes run both branches as one batch of 2B."""

        def f(x, k, on):
            def rep(t):
                return t if t is None or len(on) == self._b else torch.cat([t, t])

            return self.model(x, k, rep(obs), rep(self.sentence), on, rep(self.tok[0]), rep(self.tok[1]))

        return f

    @torch.inference_mode()
    def act(self, state_history: np.ndarray) -> np.ndarray:
        obs = self.state_norm(here(torch.from_numpy(np.asarray(state_history, np.float32))))
        shape = (self._b, self.cfg.action_horizon, self.model.head.out_features)
        clip = 1.0 if self.cfg.clip_sample else None
        x = self.diffusion.ddpm_sample(self._denoise(obs), shape, self.guidance, self.gen, clip=clip)
        return self.action_norm.inverse(x[:, : self.chunk].cpu().numpy().astype(np.float64))
