"""PDP as a ``harness.methods`` plugin."""

from __future__ import annotations

from harness.methods import SamplingOption
from methods.common.plugin import MethodPlugin
from methods.pdp.config import PDPConfig


class PDP(MethodPlugin):
    name = "pdp"
    label = "PDP"
    config_class = PDPConfig
    trainer = "methods.pdp.train:train"
    sampling_options = (
        SamplingOption("guidance", float, "classifier-free guidance scale (default: the config's, 1: conditional "
                       "only; other values need a checkpoint trained with text_dropout > 0)", "W", 0.0),
    )  # fmt: skip

    @classmethod
    def build(cls, ckpt: dict, cfg: PDPConfig, guidance: float | None = None):
        from harness.data.normalize import MinMax
        from harness.text import load_backbone
        from methods.pdp.model import PDPModel
        from methods.pdp.policy import PDPPolicy

        if guidance is not None and guidance != 1.0 and cfg.text_dropout == 0:
            raise ValueError(
                f"--guidance {guidance} needs a checkpoint trained with text masking "
                "(text_dropout > 0); this one never saw a masked caption"
            )
        model = PDPModel(cfg, ckpt["text_width"])
        model.load_state_dict(ckpt["ema"])
        return PDPPolicy(cfg, model, MinMax.from_dict(ckpt["state_norm"]), MinMax.from_dict(ckpt["action_norm"]),
                         load_backbone(cfg.text_encoder), guidance)  # fmt: skip
