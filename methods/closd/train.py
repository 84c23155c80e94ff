"""Training the planner on the shared workspace, on the motion library the Phys-GT dataset was
tracked from (its train clips: the references the expert tracked). A crop is ``prefix_s`` +
``horizon_s`` of a clip at 30 / frame_step fps, starting anywhere from ``prefix_s`` before the
clip (its first frame repeated: the body standing before it moves, as the rollouts start
from the neutral pose) to its last frame (its last frame repeated after it; those frames are
left out of the loss). Frames are relative to the prefix's newest frame (``frames.py``) and
z-scored with statistics of 4,096 crops. DDPM x0 prediction over ``train_steps`` levels, 10 %
of captions masked, AdamW, EMA."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from harness.data.episodes import PhysDataset
from harness.data.normalize import ZScore
from harness.device import autocast, here
from harness.text import load_backbone
from methods.closd.config import ClosdConfig
from methods.closd.frames import anchor_of, to_frames
from methods.closd.model import Planner
from methods.common.diffusion import Diffusion
from methods.common.ema import EMA
from methods.common.text import TokenCache
from methods.common.workspace import Stage, Workspace, cosine_warmup

METHOD = "closd"
STAT_CROPS = 4096


def motion_library(data: PhysDataset):
    """The train clips of the library ``data`` was collected from (its manifest names it and its hash)."""
    from harness.motion.store import load_library, verify_library

    path = data.manifest.get("motion_library")
    if not path:
        raise ValueError(
            f"{data.root}: its manifest names no motion library (it was not made by `harness collect`); "
            "the planner learns the clips the expert tracked"
        )
    if not Path(path).is_dir():
        raise ValueError(
            f"{data.root}: its motion library {path!r} is not on this machine (harness data makes it)"
        )
    manifest = verify_library(path)
    if manifest["data_hash"] != data.manifest.get("motion_data_hash"):
        raise ValueError(f"{path}: not the motion library {data.root} was collected from (its hash differs)")
    return [c for c in load_library(path) if c.split == "train"]


class Crops:
    def __init__(self, clips, cfg: ClosdConfig):
        self.cfg = cfg
        self.qpos = [c.to_qpos() for c in clips]
        self.captions = [list(c.captions) for c in clips]
        self.p, self.h, self.s = cfg.prefix_frames, cfg.horizon_frames, cfg.frame_step

    def draw(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """n crops: prefix (n, P, 78), horizon (n, H, 78), horizon mask (n, H), captions."""
        pre, hor, mask, caps = [], [], [], []
        span = (self.p + self.h) * self.s
        for _ in range(n):
            c = int(rng.integers(len(self.qpos)))
            q = self.qpos[c]
            start = int(rng.integers(-self.p * self.s, len(q)))
            idx = start + np.arange(0, span, self.s)
            frames = q[np.clip(idx, 0, len(q) - 1)]
            xy, yaw = anchor_of(frames[self.p - 1])
            f = to_frames(frames, xy, yaw)
            pre.append(f[: self.p])
            hor.append(f[self.p :])
            mask.append(idx[self.p :] < len(q))
            caps.append(self.captions[c][int(rng.integers(len(self.captions[c])))])
        return np.stack(pre), np.stack(hor), np.stack(mask), caps


class Trainer:
    def __init__(
        self, data: PhysDataset, cfg: ClosdConfig, out: Path, progress: bool, provenance: dict | None
    ):
        self.data, self.cfg, self.out = data, cfg, Path(out)
        clips = motion_library(data)
        if not clips:
            raise ValueError(f"{data.root}: its motion library has no train clips")
        self.crops = Crops(clips, cfg)
        rng = np.random.default_rng([cfg.seed, 17])
        pre, hor, mask, _ = self.crops.draw(rng, STAT_CROPS)
        allf = np.concatenate([pre.reshape(-1, pre.shape[-1]), hor[mask]])
        self.frames = ZScore(allf.mean(0), allf.std(0), floor=1e-3)
        self.backbone = load_backbone(cfg.text_encoder)
        self.tokens = TokenCache(self.backbone)
        self.tokens.add(sorted({c for caps in self.crops.captions for c in caps}))
        torch.manual_seed(cfg.seed)
        self.model = Planner(cfg, self.backbone.width)
        self.ema = EMA(self.model, cfg.ema_decay)
        self.opt = torch.optim.AdamW(
            self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, foreach=True
        )
        self.diffusion = Diffusion(cfg.train_steps, cfg.train_steps)
        self.workspace = Workspace.of_run(self.out, METHOD, cfg, data.data_hash, progress, provenance)

    def norm(self, f: np.ndarray) -> torch.Tensor:
        return here(torch.from_numpy(self.frames(f).astype(np.float32)))

    def trained_modules(self) -> list:
        """The modules whose gradients a distributed run averages."""
        return [self.model]

    def payload(self, final: bool) -> dict:
        out = {"config": self.cfg.to_dict(), "data_hash": self.data.data_hash, "text_width": self.backbone.width,
               "ema": self.ema.model.state_dict(), "frame_mean": self.frames.mean.tolist(), "frame_std": self.frames.std.tolist(),
               "motion_data_hash": self.data.manifest.get("motion_data_hash")}  # fmt: skip
        if not final:
            out["resume"] = {"model": self.model.state_dict(), "opt": self.opt.state_dict()}
        return out

    def restore(self, ckpt: dict) -> None:
        self.model.load_state_dict(ckpt["resume"]["model"])
        self.opt.load_state_dict(ckpt["resume"]["opt"])
        self.ema.model.load_state_dict(ckpt["ema"])

    def step(self, it: int, rng: np.random.Generator) -> dict[str, float]:
        cfg = self.cfg
        pre, hor, mask, caps = self.crops.draw(rng, cfg.batch)
        tokens, tmask = self.tokens.batch(caps)
        x0, prefix = self.norm(hor), self.norm(pre)
        k = self.diffusion.sample_k(cfg.batch)
        x_k = self.diffusion.q_sample(x0, k, torch.randn_like(x0))
        text_on = torch.rand(cfg.batch) >= cfg.text_dropout
        for g in self.opt.param_groups:
            g["lr"] = cosine_warmup(it, cfg.warmup, cfg.iters, cfg.lr)
        self.model.train()
        with autocast():
            pred = self.model(x_k, k, prefix, tokens, tmask, text_on)
        w = here(torch.from_numpy(mask)).float()
        loss = (((pred.float() - x0) ** 2).mean(-1) * w).sum() / w.sum().clamp_min(1.0)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.opt.step()
        self.ema.update(self.model)
        return {"loss": loss.item()}

    def run(self, stop_after: int | None = None) -> Path | None:
        stage = Stage("planner", "CLoSD planner (DiP)", self.cfg.iters, self.step, self.cfg.checkpoint_every)
        return self.workspace.run([stage], self, stop_after)


def train(data: PhysDataset, cfg: ClosdConfig, out: Path, progress: bool = True, provenance: dict | None = None,
          stop_after: int | None = None) -> Path | None:  # fmt: skip
    return Trainer(data, cfg, out, progress, provenance).run(stop_after)
