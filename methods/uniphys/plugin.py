"""UniPhys as a ``harness.methods`` plugin."""

from __future__ import annotations

from harness.methods import SamplingOption
from methods.common.checkpoint import CheckpointError
from methods.common.plugin import MethodPlugin
from methods.uniphys.config import UniPhysConfig


class UniPhys(MethodPlugin):
    name = "uniphys"
    label = "UniPhys"
    config_class = UniPhysConfig
    trainer = "methods.uniphys.train:train"
    sampling_options = (
        SamplingOption("guidance", float, "classifier-free guidance scale (default: the config's, 2.5)", "W", 0.0,
                       open=True),
        SamplingOption("schedule", str, "pyramid: a frame starts denoising once the previous one is clean (the "
                       "public code); full: a chunk's frames together (default: the config's)", "pyramid|full",
                       open=True),
    )  # fmt: skip

    @classmethod
    def build(
        cls, ckpt: dict, cfg: UniPhysConfig, guidance: float | None = None, schedule: str | None = None
    ):
        from harness.text import load_backbone
        from methods.uniphys.action_vae import ActionVAE
        from methods.uniphys.model import UniPhysModel
        from methods.uniphys.norm import Norm
        from methods.uniphys.policy import UniPhysPolicy

        vae = None
        if cfg.action_space == "latent":
            if ckpt.get("vae") is None or ckpt.get("latent_mean") is None:
                raise CheckpointError("a latent-action checkpoint without its action VAE")
            vae = ActionVAE(cfg.vae_latent, cfg.vae_width, cfg.vae_layers)
            vae.load_state_dict(ckpt["vae"])
            vae.eval()
        model = UniPhysModel(cfg, ckpt["text_width"])
        model.load_state_dict(ckpt["model"])
        norm = Norm(ckpt["stats"], ckpt.get("latent_mean"), ckpt.get("latent_std"))
        return UniPhysPolicy(cfg, model, vae, norm, load_backbone(cfg.text_encoder), guidance, schedule)
