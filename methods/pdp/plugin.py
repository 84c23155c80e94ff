"""PDP as a ``harness.methods`` plugin."""

from __future__ import annotations

from pathlib import Path

from harness.methods import SamplingOption
from methods.common.checkpoint import read_final
from methods.pdp.config import PDPConfig


class PDP:
    name = "pdp"
    label = "PDP"
    config_class = PDPConfig
    sampling_options = (
        SamplingOption("guidance", float, "classifier-free guidance scale (default: the config's, 1: conditional "
                       "only; other values need a checkpoint trained with text_dropout > 0)", "W", 0.0),
    )  # fmt: skip

    @classmethod
    def train(cls, data, cfg: PDPConfig, out: Path, progress: bool = True, provenance: dict | None = None,
              stop_after: int | None = None) -> Path | None:  # fmt: skip
        from methods.pdp.train import train

        return train(data, cfg, out, progress, provenance, stop_after)

    @classmethod
    def load(cls, checkpoint: str | Path, guidance: float | None = None):
        from harness.text import load_backbone
        from methods.common.normalize import MinMax
        from methods.pdp.model import PDPModel
        from methods.pdp.policy import PDPPolicy

        ckpt = read_final(checkpoint, cls.name)
        cfg = PDPConfig(**ckpt["config"])
        if guidance is not None and guidance != 1.0 and cfg.text_dropout == 0:
            raise ValueError(
                f"{checkpoint}: --guidance {guidance} needs a checkpoint trained with text masking "
                "(text_dropout > 0); this one never saw a masked caption"
            )
        model = PDPModel(cfg, ckpt["text_width"])
        model.load_state_dict(ckpt["ema"])
        policy = PDPPolicy(cfg, model, MinMax.from_dict(ckpt["state_norm"]), MinMax.from_dict(ckpt["action_norm"]),
                           load_backbone(cfg.text_encoder), guidance)  # fmt: skip
        policy.checkpoint = ckpt
        return policy
