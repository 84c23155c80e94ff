"""MIND as a ``harness.methods`` plugin."""

from __future__ import annotations

from pathlib import Path

from harness.methods import SamplingOption
from methods.common.checkpoint import CheckpointError
from methods.common.plugin import MethodPlugin
from methods.mind.config import MINDConfig

__all__ = ["MIND", "CheckpointError", "read_checkpoint"]


def read_checkpoint(path: str | Path, method: str = "mind") -> dict:
    """A final checkpoint of ``method``, read without running code from it."""
    from methods.common.checkpoint import read_final

    return read_final(path, method)


class MIND(MethodPlugin):
    name = "mind"
    label = "MIND"
    config_class = MINDConfig
    trainer = "methods.mind.train:train"
    sampling_options = (
        SamplingOption("guidance", float, "classifier-free guidance scale of HIP, IIP and ADiT (default: the "
                       "config's); 0 masks the text everywhere, 1 is unguided", "W", 0.0, open=True),
        SamplingOption("action_guidance", float, "ADiT's own guidance scale (default: the config's "
                       "action_guidance, else --guidance)", "W", 0.0),
        SamplingOption("sample_steps", int, "DDIM sampling steps (default: the config's)", "N", 1),
        SamplingOption("execute", int, "actions of each predicted chunk executed before the policy is asked "
                       "again (default: the config's, else the whole chunk)", "N", 1),
        SamplingOption("overlap", int, "leading actions of each chunk fixed to those the previous chunk "
                       "predicted but did not execute, the rest inpainted (needs execute + N <= chunk; default: "
                       "the config's, 0 = independent chunks)", "N", 0),
        SamplingOption("temperature", float, "std of the noise sampling starts from (default: the config's, "
                       "1 = the trained distribution, 0 = deterministic)", "T", 0.0),
    )  # fmt: skip

    @classmethod
    def build(cls, ckpt: dict, cfg: MINDConfig, guidance: float | None = None, sample_steps: int | None = None,
              action_guidance: float | None = None, execute: int | None = None,
              temperature: float | None = None, overlap: int | None = None):  # fmt: skip
        from harness.data.windows import Normalizer
        from harness.device import here
        from harness.text import load_backbone
        from methods.common.text import TokenCache
        from methods.mind.actions import ActionCodec
        from methods.mind.model import MINDModel
        from methods.mind.policy import MINDPolicy
        from methods.mind.vae import IntentVAE

        model = MINDModel(cfg, ckpt["text_width"])
        model.load_state_dict(ckpt["ema"])
        vae = None
        if cfg.use_vae:
            vae = IntentVAE(cfg.latent_dim, cfg.downsample, cfg.vae_width, cfg.vae_blocks)
            vae.load_state_dict(ckpt["vae"])
            vae.eval()
        norm = Normalizer.from_stats(ckpt["stats"])
        return MINDPolicy(
            cfg, model, vae, norm, here(ckpt["latent_mean"]), here(ckpt["latent_std"]),
            TokenCache(load_backbone(cfg.text_encoder)), guidance, sample_steps, action_guidance,
            ActionCodec(cfg.action_space, norm, ckpt["stats"], ckpt.get("action_delta")), execute,
            temperature, overlap,
        )  # fmt: skip
