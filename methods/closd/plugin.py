"""CLoSD (ID tracker) and plan-then-track (the Kimodo++ analogue) as ``harness.methods``
plugins: one trained planner (``harness train --method closd``), two loops."""

from __future__ import annotations

from dataclasses import replace

from harness.methods import SamplingOption
from methods.closd.config import ClosdConfig
from methods.common.plugin import MethodPlugin


class CLoSD(MethodPlugin):
    name = "closd"
    label = "CLoSD (ID tracker)"
    loop = "closed"
    config_class = ClosdConfig
    trainer = "methods.closd.train:train"
    #: both loops run the CLoSD planner's checkpoints
    checkpoint_method = "closd"
    sampling_options = (
        SamplingOption("guidance", float, "the planner's classifier-free guidance scale (default: the config's, 5)",
                       "W", 0.0, open=True),
        SamplingOption("tracker", str, "the tracking expert's one gain set, as JSON fields over its defaults, "
                       "e.g. '{\"mu\": 0.7}' (default: the config's expert_config); with an \"expert\" field, "
                       "another harness.experts plugin and its config, e.g. '{\"expert\": \"learned_tracker\", "
                       "\"checkpoint\": \"runs/tracker/cpu\"}' (docs/tracker.md)", "JSON"),
    )  # fmt: skip

    @classmethod
    def build(cls, ckpt: dict, cfg: ClosdConfig, guidance: float | None = None, tracker: str | None = None):
        from harness.text import load_backbone
        from methods.closd.model import Planner
        from methods.closd.policy import ClosdPolicy

        if tracker is not None:  # a gain set (or another tracker) chosen at rollout, the planner unchanged
            expert, gains = _gain_set(tracker, cfg.expert)
            cfg = replace(cfg, expert=expert, expert_config=gains)
        planner = Planner(cfg, ckpt["text_width"])
        planner.load_state_dict(ckpt["ema"])
        return ClosdPolicy(cfg, planner, ckpt["frame_mean"], ckpt["frame_std"], load_backbone(cfg.text_encoder),
                           cls.loop, guidance)  # fmt: skip


def _gain_set(text: str, expert: str) -> tuple[str, dict]:
    """(expert, its config) from ``--tracker``'s JSON: the config's expert with these fields, or,
    with an ``"expert"`` field, that expert (e.g. ``learned_tracker``) with the others."""
    from harness.config import json_object
    from harness.expert.base import load_expert
    from harness.sim.model import build_model

    gains = json_object(
        text, "--tracker", "a JSON object of the expert's config fields, e.g. '{\"mu\": 0.7}'"
    )
    expert = gains.pop("expert", expert)
    if not isinstance(expert, str):
        raise ValueError(f"--tracker {text!r}: field expert must name a harness.experts plugin")
    try:
        load_expert(expert, build_model(), gains)  # unknown fields and bad values fail here, by name
    except (TypeError, ValueError) as err:
        raise ValueError(f"--tracker {text!r}: {err}") from None
    return expert, gains


class PlanTrack(CLoSD):
    """The same planner open loop: the whole episode planned from the caption alone, each 2 s
    from the planner's own previous plan, and tracked by the expert from the neutral pose.
    Its checkpoint is the CLoSD planner's (``harness train --method closd``)."""

    name = "plan_track"
    label = "plan-then-track (Kimodo++ analogue)"
    loop = "open"

    @classmethod
    def train(cls, data, cfg, out, progress=True, provenance=None, stop_after=None):
        raise ValueError("plan_track uses the CLoSD planner: train it with `harness train --method closd`")
