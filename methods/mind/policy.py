"""MIND at inference (paper, "Training and Inference"): HIP once per episode, then at every
chunk the history FIFO is encoded, IIP samples the immediate intent and ADiT the actions,
each with classifier-free guidance."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from harness.data.windows import Normalizer
from harness.device import generator, here
from methods.common.text import TokenCache
from methods.mind.actions import ActionCodec
from methods.mind.config import MINDConfig
from methods.mind.model import MINDModel
from methods.mind.vae import IntentVAE


class MINDPolicy:
    def __init__(self, cfg: MINDConfig, model: MINDModel, vae: IntentVAE | None, norm: Normalizer,
                 latent_mean: torch.Tensor, latent_std: torch.Tensor, cache: TokenCache,
                 guidance: float | None = None, sample_steps: int | None = None,
                 action_guidance: float | None = None, codec: ActionCodec | None = None,
                 execute: int | None = None, temperature: float | None = None,
                 overlap: int | None = None):  # fmt: skip
        from methods.common.diffusion import Diffusion

        self.cfg, self.model, self.vae, self.norm = cfg, model.eval(), vae, norm
        self.latent_mean, self.latent_std = latent_mean, latent_std
        self.cache = cache
        self.guidance = float(cfg.guidance if guidance is None else guidance)
        if action_guidance is None:  # an explicit ``guidance`` (e.g. 0: text masked) sets both
            own = guidance is None and cfg.action_guidance is not None
            action_guidance = cfg.action_guidance if own else self.guidance
        self.action_guidance = float(action_guidance)
        self.sample_steps = int(sample_steps or cfg.sample_steps)
        self.diffusion = Diffusion(cfg.train_steps, self.sample_steps)
        # overrides are checked by the config, as the config's own values
        if execute is not None:
            cfg = self.cfg = replace(cfg, execute=int(execute))
        if temperature is not None:
            cfg = self.cfg = replace(cfg, temperature=float(temperature))
        if overlap is not None:
            cfg = self.cfg = replace(cfg, overlap=int(overlap))
        self.temperature = cfg.temperature
        self.history = cfg.history
        # the harness runs ``chunk`` actions per call: the first ``execute`` of ADiT's chunk
        self.chunk = cfg.execute or cfg.chunk
        self.overlap = cfg.overlap
        self._tail = None  # raw actions (B, overlap, 69) the last chunk planned past its executed ones
        self.codec = codec if codec is not None else ActionCodec("absolute", norm)
        self._b = 0
        # per episode, the index of the newest history state at the next ``act`` (B,): 0 at
        # ``begin``, then advanced by the actions each call returns (the rollout loop runs
        # them all); tools that ask from other frames (teacher forcing, DAgger) set it
        self.frame = np.zeros(0, np.int64)

    @property
    def options(self) -> dict:
        """The sampling options in force (``MIND.sampling_options``)."""
        return {"guidance": self.guidance, "action_guidance": self.action_guidance,
                "sample_steps": self.sample_steps, "execute": int(self.chunk), "overlap": self.overlap,
                "temperature": self.temperature}  # fmt: skip

    # the guided passes run the text and text-masked branches as one batch of 2B
    def _pick(self, c, u, on: torch.Tensor):
        if c is None:
            return None
        if len(on) == 2 * self._b:
            return torch.cat([c, u])
        return c if bool(on.all()) else u

    def _text(self, on):
        return tuple(self._pick(c, u, on) for c, u in zip(self.text_c, self.text_u, strict=True))

    def _rep(self, x, on):
        if x is None:
            return None
        return torch.cat([x, x]) if len(on) == 2 * self._b else x

    def _denoiser(self, dit, condition):
        """``dit``'s denoiser for ``Diffusion.sample``, with ``condition(on) -> (memory, pad,
        adaLN vector)`` built and its memory projected once per text on/off pattern: every
        pass of one sample sees the same memory."""
        built: dict[tuple[int, bool], tuple] = {}

        def denoise(x, k, on):
            key = (len(on), bool(on.all()))
            if key not in built:
                mem, pad, cond = condition(on)
                built[key] = (dit.prepare(mem, pad), cond)
            prepared, cond = built[key]
            return dit(x, k, cond=cond, prepared=prepared)

        return denoise

    def intent(self, states: torch.Tensor) -> torch.Tensor:
        """z-scored states (B, T, 358) -> normalised intent tokens (B, T / downsample, d)."""
        if self.vae is None:
            return states
        return (self.vae.encode(states)[0] - self.latent_mean) / self.latent_std

    @torch.inference_mode()
    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        self._b = len(texts)
        self._tail = None
        self.frame = np.zeros(self._b, np.int64)
        self.gen = generator(seed)
        self._encode(texts)
        self.hip_c = self.hip_u = None
        if self.model.hip is not None:
            self.hip_c, self.hip_u = self._hip_plan(np.ones(self._b, bool))

    def _encode(self, texts: list[str]) -> None:
        tokens, mask = self.cache.batch(texts)
        self.text_c = self.model.encode_text(tokens, mask, torch.ones(len(texts), dtype=torch.bool))
        self.text_u = self.model.encode_text(tokens, mask, torch.zeros(len(texts), dtype=torch.bool))

    def _hip_plan(self, rows: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """HIP's whole-episode plan (hidden states with and without text) for the episodes
        ``rows`` (B,) bool, from their current text."""
        idx = here(torch.from_numpy(np.flatnonzero(rows)))
        b, full = len(idx), self._b
        text_c, text_u = self.text_c, self.text_u
        if b < full:
            self.text_c, self.text_u = (
                tuple(None if t is None else t[idx] for t in x) for x in (text_c, text_u)
            )
        self._b = b
        try:
            n, d = self.cfg.intent_tokens[0], self.model.hip.out.out_features

            def plan(w):
                return self.diffusion.sample(
                    self._denoiser(self.model.hip, lambda on: self.model.hip_condition(self._text(on))),
                    (b, n, d), w, self.gen, temperature=self.temperature,
                )  # fmt: skip

            _, hc, hu = plan(self.guidance)
            hu = self._text_free(hu, hc, lambda: plan(0.0)[1])
        finally:
            self.text_c, self.text_u, self._b = text_c, text_u, full
        return hc, hu

    def _text_free(self, hidden_u, hidden_c, masked):
        """The hidden states a module hands to the text-masked branch downstream. A guided
        sample (scale not 0 or 1) ran that branch itself; at scale 0 its only pass was text
        masked; at scale 1 it ran with text only, so when ADiT's scale asks for a masked
        branch, ``masked()`` samples the module again with the text masked: no text
        anywhere in the masked chain."""
        if hidden_u is not None:
            return hidden_u
        if self.guidance == 1.0 and self.action_guidance != 1.0:
            return masked()
        return hidden_c

    #: captions can change mid-episode (``harness generate``)
    can_change_text = True
    method = "mind"

    @torch.inference_mode()
    def change_text(self, texts: list[str], which: np.ndarray) -> None:
        """New captions ``texts`` (B,) in force from the next ``act``; ``which`` (B,) bool
        marks the episodes whose caption changed. Our choice: their HIP plan, made once per
        episode from the caption, is made again from the new one (the episode frame and the
        state history go on); the other episodes keep theirs."""
        which = np.asarray(which, bool)
        self._encode(list(texts))
        if self.model.hip is not None and which.any():
            hc, hu = self._hip_plan(which)
            idx = here(torch.from_numpy(np.flatnonzero(which)))
            self.hip_c, self.hip_u = self.hip_c.clone(), self.hip_u.clone()
            self.hip_c[idx], self.hip_u[idx] = hc, hu

    @torch.inference_mode()
    def act(self, state_history: np.ndarray) -> np.ndarray:
        b = self._b
        states = here(torch.from_numpy(np.asarray(self.norm.norm_state(state_history), np.float32)))
        frame = (
            here(torch.from_numpy(np.asarray(self.frame, np.int64).copy()))
            if self.model.clock is not None
            else None
        )
        iip_c = iip_u = None
        if self.model.iip is not None:
            hist = self.intent(states)
            n, d = self.cfg.intent_tokens[1], self.model.iip.out.out_features
            denoise = self._denoiser(self.model.iip, lambda on: self.model.iip_condition(
                self._text(on), self._rep(hist, on), self._pick(self.hip_c, self.hip_u, on), self._rep(frame, on),
            ))  # fmt: skip

            def iip(w):
                return self.diffusion.sample(denoise, (b, n, d), w, self.gen, temperature=self.temperature)

            _, iip_c, iip_u = iip(self.guidance)
            iip_u = self._text_free(iip_u, iip_c, lambda: iip(0.0)[1])
        now = np.asarray(state_history)[:, -1]
        known = None
        if self._tail is not None:  # re-encoded: a delta action is relative to the state it runs in
            known = here(torch.from_numpy(self.codec.encode(self._tail, now)))
        a, _, _ = self.diffusion.sample(
            self._denoiser(self.model.adit, lambda on: self.model.adit_condition(
                self._text(on), self._rep(states, on), self._pick(self.hip_c, self.hip_u, on),
                self._pick(iip_c, iip_u, on), self._rep(frame, on),
            )),
            (b, self.cfg.chunk, self.model.adit.out.out_features), self.action_guidance, self.gen,
            clip=self.codec.clip, temperature=self.temperature, known=known,
        )  # fmt: skip
        self.frame = np.asarray(self.frame, np.int64) + self.chunk
        if self.overlap:
            self._tail = self.codec.decode(a[:, self.chunk : self.chunk + self.overlap].cpu().numpy(), now)
        return self.codec.decode(a[:, : self.chunk].cpu().numpy(), now)
