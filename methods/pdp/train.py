"""Training PDP on the shared workspace: one stage of DDPM x0-prediction on Phys-GT windows
(T_obs states in, the current and next actions out), AdamW with Diffusion Policy's weight
decay groups, cosine schedule with warm-up, EMA with PDP's power warm-up. No gradient
clipping (PDP's workspace has none)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

from harness.data.episodes import PhysDataset
from harness.data.normalize import MinMax
from harness.data.windows import WindowDataset, WindowSpec
from harness.device import autocast, here
from harness.text import load_backbone
from methods.common.diffusion import Diffusion
from methods.common.ema import EMA
from methods.common.text import Sentences, TokenCache
from methods.common.workspace import Stage, Workspace, cosine_warmup
from methods.pdp.config import PDPConfig
from methods.pdp.model import PDPModel

METHOD = "pdp"


def fit_normalisers(data: PhysDataset, episodes) -> tuple[MinMax, MinMax]:
    """Min-max of the states and actions of ``episodes`` (rows of ``data.episodes``)."""
    s_low = np.full(data.states.shape[1], np.inf)
    s_high = -s_low
    a_low = np.full(data.actions.shape[1], np.inf)
    a_high = -a_low
    for off, n in zip(episodes["row_offset"].to_numpy(), episodes["row_count"].to_numpy(), strict=True):
        s = np.asarray(data.states[off : off + n], np.float64)
        a = np.asarray(data.actions[off : off + n], np.float64)
        s_low, s_high = np.minimum(s_low, s.min(0)), np.maximum(s_high, s.max(0))
        a_low, a_high = np.minimum(a_low, a.min(0)), np.maximum(a_high, a.max(0))
    return MinMax(s_low, s_high), MinMax(a_low, a_high)


class Trainer:
    def __init__(self, data: PhysDataset, cfg: PDPConfig, out: Path, progress: bool, provenance: dict | None):
        self.data, self.cfg, self.out = data, cfg, Path(out)
        spec = WindowSpec(history=cfg.obs_history, future=0, action_chunk=cfg.action_horizon)
        self.windows = WindowDataset(data, "train", spec, normalize=False, clean_only=not cfg.include_noisy,
                                     seed=cfg.seed)  # fmt: skip
        if len(self.windows) == 0:
            raise ValueError(f"{data.root}: no successful train episodes to learn from")
        if cfg.include_noisy and not bool(self.windows.episodes["noisy"].any()):
            warnings.warn(
                f"{data.root}: no noisy-execution episodes in the train split; PDP is trained on them "
                "(its data regime: `harness collect --noisy K`)",
                stacklevel=2,
            )
        self.state_norm, self.action_norm = fit_normalisers(data, self.windows.episodes)
        self.backbone = load_backbone(cfg.text_encoder)
        self.sentences = Sentences(self.backbone)
        self.tokens = TokenCache(self.backbone) if cfg.text_cond == "crossattn" else None
        # every training caption embedded at once, in one order: a caption's features do not
        # depend on which others shared its backbone batch, so a resumed run sees the same ones
        captions = sorted({c for caps in self.windows.episodes["captions"] for c in caps})
        self.sentences.add(captions)
        if self.tokens is not None:
            self.tokens.add(captions)
        torch.manual_seed(cfg.seed)
        self.model = PDPModel(cfg, self.backbone.width)
        self.ema = EMA(self.model, cfg.ema_max, power=cfg.ema_power)
        self.opt = torch.optim.AdamW(self.model.param_groups(cfg.weight_decay), lr=cfg.lr,
                                     betas=(cfg.beta1, cfg.beta2), foreach=True)  # fmt: skip
        self.diffusion = Diffusion(cfg.train_steps, cfg.train_steps)
        self.workspace = Workspace.of_run(self.out, METHOD, cfg, data.data_hash, progress, provenance)

    def trained_modules(self) -> list:
        """The modules whose gradients a distributed run averages."""
        return [self.model]

    def payload(self, final: bool) -> dict:
        out = {
            "config": self.cfg.to_dict(), "data_hash": self.data.data_hash, "text_width": self.backbone.width,
            "ema": self.ema.model.state_dict(), "state_norm": self.state_norm.to_dict(),
            "action_norm": self.action_norm.to_dict(),
        }  # fmt: skip
        if not final:
            out["resume"] = {"model": self.model.state_dict(), "opt": self.opt.state_dict(),
                             "ema_updates": self.ema.updates}  # fmt: skip
        return out

    def restore(self, ckpt: dict) -> None:
        self.model.load_state_dict(ckpt["resume"]["model"])
        self.opt.load_state_dict(ckpt["resume"]["opt"])
        self.ema.model.load_state_dict(ckpt["ema"])
        self.ema.updates = int(ckpt["resume"]["ema_updates"])

    def batch(self, rng: np.random.Generator, n: int, epoch: int) -> dict:
        self.windows.set_epoch(epoch)  # another caption draw per iteration
        items = [self.windows[int(i)] for i in rng.integers(len(self.windows), size=n)]
        captions = [it["text"] for it in items]
        out = {
            "obs": self.state_norm(torch.stack([it["history"] for it in items])),
            "actions": self.action_norm(torch.stack([it["actions"] for it in items])),
            "mask": torch.stack([it["action_mask"] for it in items]),
            "sentence": self.sentences.batch(captions),
        }
        if self.tokens is not None:
            out["tokens"], out["token_mask"] = self.tokens.batch(captions)
        return here(out)

    def step(self, it: int, rng: np.random.Generator) -> dict[str, float]:
        cfg = self.cfg
        b = self.batch(rng, cfg.batch, it)
        n = len(b["obs"])
        text_on = (
            torch.rand(n) >= cfg.text_dropout if cfg.text_dropout > 0 else torch.ones(n, dtype=torch.bool)
        )
        x0 = b["actions"]
        k = self.diffusion.sample_k(n)
        x_k = self.diffusion.q_sample(x0, k, torch.randn_like(x0))
        for g in self.opt.param_groups:
            g["lr"] = cosine_warmup(it, cfg.warmup, cfg.iters, cfg.lr)
        self.model.train()
        with autocast():
            pred = self.model(x_k, k, b["obs"], b["sentence"], text_on, b.get("tokens"), b.get("token_mask"))
        err = ((pred.float() - x0) ** 2).mean(
            -1
        )  # (B, T_action); past an episode's end the padding is masked
        w = b["mask"].float()
        loss = (err * w).sum() / w.sum().clamp_min(1.0)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.ema.update(self.model)
        return {"loss": loss.item()}

    def run(self, stop_after: int | None = None) -> Path | None:
        stage = Stage("denoiser", "PDP", self.cfg.iters, self.step, self.cfg.checkpoint_every)
        return self.workspace.run([stage], self, stop_after)


def train(data: PhysDataset, cfg: PDPConfig, out: Path, progress: bool = True, provenance: dict | None = None,
          stop_after: int | None = None) -> Path | None:  # fmt: skip
    return Trainer(data, cfg, out, progress, provenance).run(stop_after)
