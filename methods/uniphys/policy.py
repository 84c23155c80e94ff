"""UniPhys at inference. The policy keeps the tokens of the frames it has executed,
[action executed before the frame, state]; every ``horizon`` steps it samples the next
``horizon`` tokens by diffusion forcing from the last ``context`` of them, and it executes
the actions of all of them, one per control step: a latent action is decoded by the frozen
action decoder with the state it actually runs in (as UniPhys decodes through PULSE at every
step). The first ``warmup_steps`` steps hold the neutral pose (the zero latent, or the
neutral targets)."""

from __future__ import annotations

import numpy as np
import torch

from harness.device import generator
from methods.common.text import Sentences
from methods.uniphys.action_vae import ActionVAE
from methods.uniphys.config import UniPhysConfig
from methods.uniphys.forcing import Forcing
from methods.uniphys.model import UniPhysModel
from methods.uniphys.norm import Norm, neutral_action


class UniPhysPolicy:
    history = 1
    chunk = 1  # one action per call: a latent is decoded with the state it runs in
    can_change_text = True
    method = "uniphys"

    def __init__(self, cfg: UniPhysConfig, model: UniPhysModel, vae: ActionVAE | None, norm: Norm, backbone,
                 guidance: float | None = None, schedule: str | None = None):  # fmt: skip
        self.cfg, self.model, self.vae, self.norm = cfg, model.eval(), vae, norm
        self.sentences = Sentences(backbone)
        self.guidance = float(cfg.guidance if guidance is None else guidance)
        self.schedule = schedule or cfg.schedule
        if self.schedule not in ("pyramid", "full"):
            raise ValueError(f"schedule {self.schedule!r}: 'pyramid' or 'full'")
        self.forcing = Forcing(
            cfg.train_steps, cfg.sample_steps, cfg.snr_clip, cfg.clip_noise, cfg.stabilization
        )
        self.neutral = norm.action(neutral_action())
        self.checkpoint: dict = {}

    @property
    def options(self) -> dict:
        return {"guidance": self.guidance, "schedule": self.schedule}

    @torch.inference_mode()
    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        self._b = len(texts)
        self.gen = generator(seed)
        self.sentence = self.sentences.batch(list(texts))
        self.tokens: list[torch.Tensor] = []  # executed frames' tokens (B, token_dim)
        self.prev = self._hold()  # the action part of the first frame's token
        self.queue: list[torch.Tensor] = []
        self.steps = 0

    def change_text(self, texts: list[str], which: np.ndarray) -> None:
        self.sentence = self.sentences.batch(list(texts))
        self.queue = []  # what was planned under the old caption is dropped: replan now

    def _hold(self) -> torch.Tensor:
        if self.vae is not None:
            return torch.zeros(self._b, self.cfg.vae_latent)
        return self.neutral.expand(self._b, -1).clone()

    def _plan(self) -> None:
        context = torch.stack(self.tokens[-self.cfg.context :], 1)
        x = self.forcing.sample(
            self.model, context, self.cfg.horizon, self.schedule, self.guidance, self.gen,
            lambda on: (self.sentence, torch.full((self._b,), on)),
        )  # fmt: skip
        self.queue = list(x[:, :, : self.cfg.action_width].unbind(1))

    @torch.inference_mode()
    def act(self, state_history: np.ndarray) -> np.ndarray:
        s = self.norm.state(np.asarray(state_history[:, -1], np.float32))
        self.tokens.append(torch.cat([self.prev, s], -1))
        if self.steps < self.cfg.warmup_steps:
            rep = self._hold()
        else:
            if not self.queue:
                self._plan()
            rep = self.queue.pop(0)
        self.prev = rep
        self.steps += 1
        if self.vae is not None:
            z = self.norm.z.inverse(rep)
            a_n = self.vae.decode(z, s)
        else:
            a_n = rep
        return self.norm.action_raw(a_n).cpu().numpy().astype(np.float64)[:, None]
