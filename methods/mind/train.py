"""Training MIND: the intent VAE first (then frozen, encoder kept), then HIP, IIP and ADiT
jointly on L = L_HIP + L_IIP + L_ADiT, with 10% of captions masked for classifier-free
guidance. Checkpoints every ``checkpoint_every`` iterations; a rerun resumes from the last.

Randomness is drawn per iteration from (seed, stage, iteration), so a resumed run draws the
same batches and noise as an uninterrupted one.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from harness.data.episodes import PhysDataset
from harness.data.windows import CaptionDraw, WindowDataset, WindowSpec, whole_sequences
from harness.device import autocast, here
from harness.text import load_backbone
from methods.common.checkpoint import FINAL, KIND, LAST
from methods.common.checkpoint import save as save_checkpoint
from methods.common.ema import EMA
from methods.common.text import TokenCache
from methods.common.workspace import Stage, Workspace, cosine_warmup
from methods.mind.actions import ActionCodec, fit_delta
from methods.mind.config import MINDConfig
from methods.mind.model import MINDModel
from methods.mind.vae import IntentVAE

METHOD = "mind"
__all__ = ["FINAL", "KIND", "LAST", "METHOD", "Trainer", "train"]
#: training windows whose chunks give the delta action space its statistics
DELTA_FIT_WINDOWS = 16384


def collected_segments(data: PhysDataset) -> dict:
    """The later segments of the composition clips of the motion library ``data`` was collected
    from (its manifest's ``motion_library``, checked against its ``motion_data_hash``)."""
    from harness.motion.segments import library_segments
    from harness.motion.store import read_manifest

    where = f"{data.root}/manifest.json"
    motions = data.manifest.get("motion_library")
    if not motions:
        raise ValueError(f"{where}: switch_captions > 0 needs the motion library the data was collected from "
                         "(field motion_library), and there is none")  # fmt: skip
    try:
        got = read_manifest(motions).get("data_hash")
    except (OSError, ValueError) as err:
        raise ValueError(f"{where}: its motion_library {motions} cannot be read ({err})") from None
    if got != data.manifest.get("motion_data_hash"):
        raise ValueError(f"{where}: motion_library {motions} holds data {got}, the data was collected from "
                         f"{data.manifest.get('motion_data_hash')} (field motion_data_hash)")  # fmt: skip
    return library_segments(motions) | joined_segments(data)


def joined_segments(data: PhysDataset) -> dict:
    """clip id -> the second part of every joined episode of ``data`` (``harness collect
    --joins``: ``extra["join"]``, harness.motion.joins), as a composition's later segment."""
    import json

    from harness.motion.segments import Segment

    out = {}
    for clip, extra in zip(data.episodes["clip_id"], data.episodes["extra"], strict=True):
        j = json.loads(extra).get("join")
        if j:
            out[clip] = [Segment(int(j["start"]), j["family"], tuple(j["captions"]))]
    return out


class Batches:
    """Random training windows of the train split as tensors."""

    def __init__(self, data: PhysDataset, cfg: MINDConfig, cache: TokenCache):
        clean_only = not cfg.include_noisy
        spec = WindowSpec(history=cfg.history, future=cfg.future, action_chunk=cfg.chunk)
        draw = CaptionDraw(cfg.paraphrase, cfg.paraphrases_per_caption, cfg.switch_captions)
        segments = collected_segments(data) if cfg.switch_captions > 0 else None
        self.windows = WindowDataset(data, "train", spec, clean_only=clean_only, seed=cfg.seed, captions=draw,
                                     segments=segments)  # fmt: skip
        if len(self.windows) == 0:
            raise ValueError(f"{data.root}: no successful train episodes to learn from")
        seqs = whole_sequences(data, "train", n_frames=cfg.hip_frames, clean_only=clean_only)
        self.whole_index: dict = {s["episode"]: i for i, s in enumerate(seqs)}
        self.whole = torch.from_numpy(np.stack([s["states"] for s in seqs]))
        # HIP's targets: the whole episodes (the VAE's sequences), then, for a window captioned
        # by its segment, that segment alone, keyed (episode, segment)
        self.hip_whole = self.whole
        if cfg.switch_captions > 0:
            parts = self.windows.segment_sequences(cfg.hip_frames)
            keys = sorted(parts)
            self.whole_index.update({key: len(seqs) + j for j, key in enumerate(keys)})
            if keys:
                self.hip_whole = torch.cat([self.whole, torch.from_numpy(np.stack([parts[k] for k in keys]))])
        self.cache = cache
        cache.add(sorted({c for s in seqs for c in s["captions"]}))
        if not draw.off:  # every caption the draw can give, once, so none is encoded mid-training
            cache.add(self.windows.texts())
        self.norm = self.windows.normalizer
        self.delta = None
        if cfg.action_space == "delta":
            rng = np.random.default_rng([cfg.seed, 7])
            some = [self.windows[int(i)] for i in rng.integers(len(self.windows), size=DELTA_FIT_WINDOWS)]
            acts, now = self._raw([it["actions"] for it in some], [it["history"][-1] for it in some])
            self.delta = fit_delta(acts, now, data.stats)
        self.codec = ActionCodec(cfg.action_space, self.norm, data.stats, self.delta)
        self.by_family = None
        if cfg.sampling == "family":  # windows grouped by family: (order, first, count)
            fam = data.episodes["family"].loc[self.windows.win_episode].to_numpy()
            order = np.argsort(fam, kind="stable")
            _, first, count = np.unique(fam[order], return_index=True, return_counts=True)
            self.by_family = (order, first, count)

    def _whole_row(self, item: dict) -> int:
        s = item.get("segment", 0)
        return self.whole_index[item["episode"] if s == 0 else (item["episode"], s)]

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` window indices as ``cfg.sampling`` says (MINDConfig)."""
        if self.by_family is None:
            return rng.integers(len(self.windows), size=n)
        order, first, count = self.by_family
        f = rng.integers(len(count), size=n)
        return order[first[f] + (rng.random(n) * count[f]).astype(np.int64)]

    def _raw(
        self, actions: list[torch.Tensor], states_now: list[torch.Tensor]
    ) -> tuple[np.ndarray, np.ndarray]:
        return (self.norm.denorm_action(torch.stack(actions).numpy().astype(np.float64)),
                self.norm.denorm_state(torch.stack(states_now).numpy().astype(np.float64)))  # fmt: skip

    def sample(self, rng: np.random.Generator, n: int, epoch: int) -> dict:
        self.windows.set_epoch(epoch)  # another caption draw per iteration
        items = [self.windows[int(i)] for i in self.draw(rng, n)]
        tokens, mask = self.cache.batch([it["text"] for it in items])
        out = {
            k: torch.stack([it[k] for it in items])
            for k in ("history", "future", "future_mask", "actions", "action_mask")
        }
        out["whole"] = self.hip_whole[[self._whole_row(it) for it in items]]
        out["frame"] = torch.tensor([it["t"] for it in items], dtype=torch.long)
        if self.codec.space != "absolute":
            acts, now = self._raw([it["actions"] for it in items], [it["history"][-1] for it in items])
            out["actions"] = torch.from_numpy(self.codec.encode(acts, now))
        out["text_tokens"], out["text_mask"] = tokens, mask
        return out


class Trainer:
    """MIND's training on the shared workspace (``methods.common.workspace``): stage 0 the
    intent VAE, stage 1 HIP, IIP and ADiT jointly."""

    def __init__(
        self, data: PhysDataset, cfg: MINDConfig, out: Path, progress: bool, provenance: dict | None
    ):
        self.data, self.cfg, self.out = data, cfg, Path(out)
        self.backbone = load_backbone(cfg.text_encoder)
        self.cache = TokenCache(self.backbone)
        self.batches = Batches(data, cfg, self.cache)
        torch.manual_seed(cfg.seed)
        self.vae = (
            IntentVAE(cfg.latent_dim, cfg.downsample, cfg.vae_width, cfg.vae_blocks) if cfg.use_vae else None
        )
        self.model = MINDModel(cfg, self.backbone.width)
        self.ema = EMA(self.model, cfg.ema_decay)
        self.extra = {d: EMA(self.model, d) for d in cfg.ema_extra}
        self.opt = torch.optim.AdamW(
            self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, foreach=True
        )
        self.vae_opt = (
            torch.optim.AdamW(self.vae.parameters(), lr=cfg.vae_lr, foreach=True)
            if self.vae is not None
            else None
        )
        self.latent_mean = torch.zeros(cfg.latent_dim if cfg.use_vae else 358)
        self.latent_std = torch.ones_like(self.latent_mean)
        self.workspace = Workspace.of_run(self.out, METHOD, cfg, data.data_hash, progress, provenance)

    # -------------------------------------------------------------- checkpoints (Trainable)
    def trained_modules(self) -> list:
        """The modules whose gradients a distributed run averages."""
        return [m for m in (self.model, self.vae) if m is not None]

    def payload(self, final: bool) -> dict:
        out = {
            "config": self.cfg.to_dict(), "data_hash": self.data.data_hash, "stats": self.data.stats,
            "text_width": self.backbone.width, "vae": self.vae.state_dict() if self.vae is not None else None,
            "ema": self.ema.model.state_dict(), "latent_mean": self.latent_mean, "latent_std": self.latent_std,
            "action_delta": self.batches.delta,
        }  # fmt: skip
        if not final:
            out["resume"] = {
                "model": self.model.state_dict(), "opt": self.opt.state_dict(),
                "ema_extra": {str(d): e.model.state_dict() for d, e in self.extra.items()},
                "vae_opt": self.vae_opt.state_dict() if self.vae_opt is not None else None,
            }  # fmt: skip
        return out

    def restore(self, ckpt: dict) -> None:
        state = ckpt["resume"]
        if self.vae is not None:
            self.vae.load_state_dict(ckpt["vae"])
            self.vae_opt.load_state_dict(state["vae_opt"])
        self.model.load_state_dict(state["model"])
        self.ema.model.load_state_dict(ckpt["ema"])
        for d, e in self.extra.items():
            e.model.load_state_dict(state["ema_extra"][str(d)])
        self.opt.load_state_dict(state["opt"])
        self.latent_mean, self.latent_std = here(ckpt["latent_mean"]), here(ckpt["latent_std"])

    def _save_extra(self, final: dict) -> None:
        """``model_ema<d>.pt`` per extra decay: the final checkpoint as if trained with
        ``ema_decay = d`` and no extras (same config and key otherwise)."""
        for d, e in self.extra.items():
            cfg = replace(self.cfg, ema_decay=d, ema_extra=())
            ckpt = {**final, "config": cfg.to_dict(), "key": {**self.workspace.key, "config": cfg.to_dict()},
                    "ema": e.model.state_dict()}  # fmt: skip
            save_checkpoint(self.out / f"model_ema{d:g}.pt", ckpt)

    # -------------------------------------------------------------- stages
    def _vae_step(self, it: int, rng: np.random.Generator) -> dict[str, float]:
        cfg = self.cfg
        n_whole = int(round(cfg.vae_whole_fraction * cfg.vae_batch))
        b = self.batches.sample(rng, cfg.vae_batch - n_whole, it)
        x = b["future"]
        if n_whole:
            x = torch.cat([x, self.batches.whole[rng.integers(len(self.batches.whole), size=n_whole)]])
        for g in self.vae_opt.param_groups:
            g["lr"] = _lr(it, cfg, cfg.vae_lr, cfg.vae_iters)
        with autocast():
            loss, info = self.vae.loss(here(x), cfg.kl_weight)
        self.vae_opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.vae.parameters(), cfg.grad_clip)
        self.vae_opt.step()
        return info

    @torch.no_grad()
    def _latent_stats(self) -> None:
        """Per-dimension mean and std of the VAE means over training windows and sequences,
        so that the diffusion models see unit-scale intents."""
        if self.vae is None:
            return
        rng = np.random.default_rng([self.cfg.seed, 99])
        b = here(self.batches.sample(rng, 2048, 0))
        z = torch.cat([self.vae.encode(b["future"])[0].reshape(-1, self.cfg.latent_dim),
                       self.vae.encode(here(self.batches.whole))[0].reshape(-1, self.cfg.latent_dim)])  # fmt: skip
        self.latent_mean, self.latent_std = z.mean(0), z.std(0).clamp_min(1e-4)

    @torch.no_grad()
    def _intent(self, states: torch.Tensor) -> torch.Tensor:
        if self.vae is None:
            return states
        return (self.vae.encode(states)[0] - self.latent_mean) / self.latent_std

    def _joint_step(self, it: int, rng: np.random.Generator) -> dict[str, float]:
        cfg = self.cfg
        if self.vae is not None:
            self.vae.eval().requires_grad_(False)  # frozen: only its encoder is used from here on
        b = here(self.batches.sample(rng, cfg.batch, it))
        if cfg.history_noise > 0:
            b["history"] = b["history"] + cfg.history_noise * torch.randn_like(b["history"])
        batch = {
            "text_tokens": b["text_tokens"], "text_mask": b["text_mask"],
            "text_on": torch.rand(cfg.batch) >= cfg.text_mask_prob,
            "history": b["history"], "actions": b["actions"], "action_mask": b["action_mask"],
        }  # fmt: skip
        if cfg.elapsed_time:
            batch["frame"] = b["frame"]
        if cfg.use_hip:
            batch["hip_x0"] = self._intent(b["whole"])
        if cfg.use_iip:
            batch["iip_x0"], batch["hist_latent"] = self._intent(b["future"]), self._intent(b["history"])
            if cfg.iip_future_mask:
                # an intent token counts when every frame it encodes is a real future frame
                d = cfg.downsample if cfg.use_vae else 1
                batch["iip_weight"] = b["future_mask"].view(len(b["future_mask"]), -1, d).all(-1).float()
        for g in self.opt.param_groups:
            g["lr"] = _lr(it, cfg, cfg.lr, cfg.iters)
        self.model.train()
        with autocast():
            losses = self.model.losses(batch)
        self.opt.zero_grad(set_to_none=True)
        losses["total"].backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.opt.step()
        for e in (self.ema, *self.extra.values()):
            e.update(self.model)
        return {k: v.item() for k, v in losses.items()}

    def run(self, stop_after: int | None = None) -> Path | None:
        """Train to the end (returns the final checkpoint), or, with ``stop_after``, only up
        to that joint iteration (returns None; a rerun continues from ``last.pt``)."""
        cfg = self.cfg
        stages = [
            Stage("vae", "intent VAE", cfg.vae_iters if self.vae is not None else 0, self._vae_step,
                  cfg.checkpoint_every, postfix_every=50, postfix=lambda info: {"mse": f"{info['mse']:.4f}"},
                  after=self._latent_stats),
            Stage("joint", "MIND (HIP+IIP+ADiT)", cfg.iters, self._joint_step, cfg.checkpoint_every),
        ]  # fmt: skip
        return self.workspace.run(stages, self, stop_after, final_extra=self._save_extra)


def _lr(it: int, cfg: MINDConfig, base: float, total: int) -> float:
    return cosine_warmup(it, cfg.warmup, total, base, floor=0.1)


def train(data: PhysDataset, cfg: MINDConfig, out: Path, progress: bool = True, provenance: dict | None = None,
          stop_after: int | None = None) -> Path | None:  # fmt: skip
    return Trainer(data, cfg, out, progress, provenance).run(stop_after)
