"""MIND as a ``harness.methods`` plugin."""

from __future__ import annotations

from pathlib import Path

import torch

from methods.mind.config import MINDConfig


class CheckpointError(ValueError):
    pass


def read_checkpoint(path: str | Path, method: str) -> dict:
    """Load a final method checkpoint, refusing one of another method or an unfinished run."""
    from methods.mind.train import KIND

    path = Path(path)
    if path.is_dir():
        path = path / "model.pt"
    if not path.is_file():
        raise CheckpointError(
            f"{path}: no checkpoint here (train one with `harness train --method {method}`)"
        )
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(err).__name__}: {err})") from err
    if not isinstance(ckpt, dict) or ckpt.get("kind") != KIND:
        raise CheckpointError(f"{path}: not a harness method checkpoint")
    if ckpt.get("method") != method:
        raise CheckpointError(f"{path}: a checkpoint of method {ckpt.get('method')!r}, not {method!r}")
    if "model" in ckpt and "opt" in ckpt:
        raise CheckpointError(f"{path}: an unfinished training run (resume it with `harness train`)")
    return ckpt


class MIND:
    name = "mind"
    config_class = MINDConfig

    @classmethod
    def train(cls, data, cfg: MINDConfig, out: Path, progress: bool = True, provenance: dict | None = None,
              stop_after: int | None = None) -> Path | None:  # fmt: skip
        from methods.mind.train import train

        return train(data, cfg, out, progress, provenance, stop_after)

    @classmethod
    def load(cls, checkpoint: str | Path, guidance: float | None = None, sample_steps: int | None = None,
             action_guidance: float | None = None, execute: int | None = None,
             temperature: float | None = None, overlap: int | None = None):  # fmt: skip
        from harness.data.windows import Normalizer
        from harness.text import load_backbone
        from methods.common.text import TokenCache
        from methods.mind.actions import ActionCodec
        from methods.mind.model import MINDModel
        from methods.mind.policy import MINDPolicy
        from methods.mind.vae import IntentVAE

        ckpt = read_checkpoint(checkpoint, cls.name)
        cfg = MINDConfig(**ckpt["config"])
        model = MINDModel(cfg, ckpt["text_width"])
        model.load_state_dict(ckpt["ema"])
        vae = None
        if cfg.use_vae:
            vae = IntentVAE(cfg.latent_dim, cfg.downsample, cfg.vae_width, cfg.vae_blocks)
            vae.load_state_dict(ckpt["vae"])
            vae.eval()
        norm = Normalizer.from_stats(ckpt["stats"])
        policy = MINDPolicy(
            cfg, model, vae, norm, ckpt["latent_mean"], ckpt["latent_std"],
            TokenCache(load_backbone(cfg.text_encoder)), guidance, sample_steps, action_guidance,
            ActionCodec(cfg.action_space, norm, ckpt["stats"], ckpt.get("action_delta")), execute,
            temperature, overlap,
        )  # fmt: skip
        policy.checkpoint = ckpt
        return policy
