"""UniPhys as a ``harness.methods`` plugin."""

from __future__ import annotations

from pathlib import Path

from harness.methods import SamplingOption
from methods.common.checkpoint import CheckpointError, read_final
from methods.uniphys.config import UniPhysConfig


class UniPhys:
    name = "uniphys"
    label = "UniPhys"
    config_class = UniPhysConfig
    sampling_options = (
        SamplingOption("guidance", float, "classifier-free guidance scale (default: the config's, 2.5)", "W", 0.0),
        SamplingOption("schedule", str, "pyramid: a frame starts denoising once the previous one is clean (the "
                       "public code); full: a chunk's frames together (default: the config's)", "pyramid|full"),
    )  # fmt: skip

    @classmethod
    def train(cls, data, cfg: UniPhysConfig, out: Path, progress: bool = True, provenance: dict | None = None,
              stop_after: int | None = None) -> Path | None:  # fmt: skip
        from methods.uniphys.train import train

        return train(data, cfg, out, progress, provenance, stop_after)

    @classmethod
    def load(cls, checkpoint: str | Path, guidance: float | None = None, schedule: str | None = None):
        from harness.text import load_backbone
        from methods.uniphys.action_vae import ActionVAE
        from methods.uniphys.model import UniPhysModel
        from methods.uniphys.policy import UniPhysPolicy
        from methods.uniphys.train import Norm

        ckpt = read_final(checkpoint, cls.name)
        cfg = UniPhysConfig(**ckpt["config"])
        vae = None
        if cfg.action_space == "latent":
            if ckpt.get("vae") is None or ckpt.get("latent_mean") is None:
                raise CheckpointError(f"{checkpoint}: a latent-action checkpoint without its action VAE")
            vae = ActionVAE(cfg.vae_latent, cfg.vae_width, cfg.vae_layers)
            vae.load_state_dict(ckpt["vae"])
            vae.eval()
        model = UniPhysModel(cfg, ckpt["text_width"])
        model.load_state_dict(ckpt["model"])
        norm = Norm(ckpt["stats"], ckpt.get("latent_mean"), ckpt.get("latent_std"))
        policy = UniPhysPolicy(cfg, model, vae, norm, load_backbone(cfg.text_encoder), guidance, schedule)
        policy.checkpoint = ckpt
        return policy
