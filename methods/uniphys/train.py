"""Training UniPhys on the shared workspace: stage 0 the action VAE (latent action space only;
then frozen, every training row's latent computed once), stage 1 the diffusion-forcing
transformer on random windows of ``window`` frames. Token of frame t: [action executed
before it (its latent, or the z-scored PD targets), z-scored state s_t]; the first frame of
an episode gets the neutral-hold action (the zero latent, or the neutral pose's targets),
as the policy's warm-up steps give it. AdamW, linear warm-up then cosine to 0, gradient
clipping 1, no EMA (the public code's)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from harness.data.episodes import PhysDataset
from harness.data.normalize import ZScore
from harness.device import autocast, here
from harness.text import load_backbone
from methods.common.text import Sentences
from methods.common.workspace import Stage, Workspace, cosine_warmup
from methods.uniphys.action_vae import ActionVAE
from methods.uniphys.config import UniPhysConfig
from methods.uniphys.forcing import Forcing
from methods.uniphys.model import UniPhysModel
from methods.uniphys.norm import Norm, neutral_action

METHOD = "uniphys"


class Trainer:
    def __init__(
        self, data: PhysDataset, cfg: UniPhysConfig, out: Path, progress: bool, provenance: dict | None
    ):
        self.data, self.cfg, self.out = data, cfg, Path(out)
        eps = data.split_episodes("train", clean_only=not cfg.include_noisy)
        eps = eps[eps["row_count"] >= cfg.window]
        if eps.empty:
            raise ValueError(f"{data.root}: no train episode of {cfg.window} frames or more to learn from")
        self.offsets = eps["row_offset"].to_numpy(np.int64)
        self.counts = eps["row_count"].to_numpy(np.int64)
        self.captions = [list(c) for c in eps["captions"]]
        self.norm = Norm(data.stats)
        self.neutral = self.norm.action(neutral_action())
        self.backbone = load_backbone(cfg.text_encoder)
        self.sentences = Sentences(self.backbone)
        self.sentences.add(sorted({c for caps in self.captions for c in caps}))
        torch.manual_seed(cfg.seed)
        self.vae = (
            ActionVAE(cfg.vae_latent, cfg.vae_width, cfg.vae_layers) if cfg.action_space == "latent" else None
        )
        self.model = UniPhysModel(cfg, self.backbone.width)
        self.opt = torch.optim.AdamW(
            self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, foreach=True
        )
        self.vae_opt = (
            torch.optim.AdamW(self.vae.parameters(), lr=cfg.vae_lr) if self.vae is not None else None
        )
        self.forcing = Forcing(
            cfg.train_steps, cfg.sample_steps, cfg.snr_clip, cfg.clip_noise, cfg.stabilization
        )
        self.latent_mean = self.latent_std = None
        self._latents: torch.Tensor | None = None  # every train row's latent action (frozen VAE)
        self.workspace = Workspace.of_run(self.out, METHOD, cfg, data.data_hash, progress, provenance)

    # -------------------------------------------------------------- checkpoints
    def trained_modules(self) -> list:
        """The modules whose gradients a distributed run averages."""
        return [m for m in (self.model, self.vae) if m is not None]

    def payload(self, final: bool) -> dict:
        out = {
            "config": self.cfg.to_dict(), "data_hash": self.data.data_hash, "text_width": self.backbone.width,
            "stats": self.data.stats, "model": self.model.state_dict(),
            "vae": self.vae.state_dict() if self.vae is not None else None,
            "latent_mean": self.latent_mean, "latent_std": self.latent_std,
        }  # fmt: skip
        if not final:
            out["resume"] = {"opt": self.opt.state_dict(),
                             "vae_opt": self.vae_opt.state_dict() if self.vae_opt is not None else None}  # fmt: skip
        return out

    def restore(self, ckpt: dict) -> None:
        self.model.load_state_dict(ckpt["model"])
        self.opt.load_state_dict(ckpt["resume"]["opt"])
        if self.vae is not None:
            self.vae.load_state_dict(ckpt["vae"])
            self.vae_opt.load_state_dict(ckpt["resume"]["vae_opt"])
        self.latent_mean = None if ckpt["latent_mean"] is None else here(ckpt["latent_mean"])
        self.latent_std = None if ckpt["latent_std"] is None else here(ckpt["latent_std"])

    # -------------------------------------------------------------- data
    def _rows(self, rng: np.random.Generator, n: int) -> np.ndarray:
        e = rng.integers(len(self.offsets), size=n)
        return self.offsets[e] + (rng.random(n) * self.counts[e]).astype(np.int64)

    def _vae_step(self, it: int, rng: np.random.Generator) -> dict[str, float]:
        cfg = self.cfg
        rows = np.sort(self._rows(rng, cfg.vae_batch))
        s, a = self.norm.state(self.data.states[rows]), self.norm.action(self.data.actions[rows])
        for g in self.vae_opt.param_groups:
            g["lr"] = cosine_warmup(it, min(500, cfg.vae_iters // 10 + 1), cfg.vae_iters, cfg.vae_lr)
        with autocast():
            loss, info = self.vae.loss(s, a, cfg.vae_kl)
        self.vae_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.vae_opt.step()
        return info

    @torch.no_grad()
    def _latent_table(self) -> None:
        """The frozen VAE's mean latent of every train row, and their statistics."""
        if self.vae is None:
            return
        self.vae.eval().requires_grad_(False)
        n = int(self.data.states.shape[0])
        table = torch.zeros(n, self.cfg.vae_latent)
        for off, cnt in zip(self.offsets, self.counts, strict=True):
            s, a = (
                self.norm.state(self.data.states[off : off + cnt]),
                self.norm.action(self.data.actions[off : off + cnt]),
            )
            table[off : off + cnt] = self.vae.encode(s, a)[0]
        used = torch.cat([table[o : o + c] for o, c in zip(self.offsets, self.counts, strict=True)])
        if self.latent_mean is None:
            self.latent_mean, self.latent_std = used.mean(0), used.std(0).clamp_min(1e-4)
        self._latents = ZScore(self.latent_mean.cpu(), self.latent_std.cpu())(table)

    def tokens(self, rng: np.random.Generator, n: int) -> tuple[torch.Tensor, list[str]]:
        """n random windows -> tokens (n, window, token_dim) and one caption per window."""
        w = self.cfg.window
        e = rng.integers(len(self.offsets), size=n)
        start = (rng.random(n) * (self.counts[e] - w + 1)).astype(np.int64)
        rows = self.offsets[e][:, None] + start[:, None] + np.arange(w)[None]  # (n, w)
        flat = rows.reshape(-1)
        order = np.argsort(flat)
        s = torch.empty(len(flat), self.data.states.shape[1])
        s[order] = self.norm.state(self.data.states[flat[order]])
        s = s.view(n, w, -1)
        prev = rows - 1  # the action executed before each frame
        first = start[:, None] + np.arange(w)[None] == 0
        if self.vae is not None:
            if self._latents is None:
                self._latent_table()
            act = self._latents[np.maximum(prev, 0)]
            act[here(torch.from_numpy(first))] = 0.0  # the zero latent: the neutral hold of the warm-up
        else:
            pf = np.maximum(prev, 0).reshape(-1)
            po = np.argsort(pf)
            act = torch.empty(len(pf), 69)
            act[po] = self.norm.action(self.data.actions[pf[po]])
            act = act.view(n, w, 69)
            act[here(torch.from_numpy(first))] = self.neutral
        caps = [self.captions[k][int(rng.integers(len(self.captions[k])))] for k in e]
        return torch.cat([act, s], -1), caps

    def _step(self, it: int, rng: np.random.Generator) -> dict[str, float]:
        cfg = self.cfg
        x0, caps = self.tokens(rng, cfg.batch)
        sentence = self.sentences.batch(caps)
        text_on = torch.rand(cfg.batch) >= cfg.cond_dropout
        for g in self.opt.param_groups:
            g["lr"] = cosine_warmup(it, cfg.warmup, cfg.iters, cfg.lr)
        self.model.train()
        with autocast():
            loss = self.forcing.loss(self.model, x0, sentence, text_on)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.opt.step()
        return {"loss": loss.item()}

    def run(self, stop_after: int | None = None) -> Path | None:
        cfg = self.cfg
        stages = [
            Stage("action_vae", "UniPhys action VAE", cfg.vae_iters if self.vae is not None else 0, self._vae_step,
                  cfg.checkpoint_every, postfix_every=50, after=self._latent_table),
            Stage("forcing", "UniPhys (diffusion forcing)", cfg.iters, self._step, cfg.checkpoint_every),
        ]  # fmt: skip
        return self.workspace.run(stages, self, stop_after)


def train(data: PhysDataset, cfg: UniPhysConfig, out: Path, progress: bool = True, provenance: dict | None = None,
          stop_after: int | None = None) -> Path | None:  # fmt: skip
    return Trainer(data, cfg, out, progress, provenance).run(stop_after)
