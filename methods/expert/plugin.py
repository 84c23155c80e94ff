"""The Phys-GT expert row as a ``harness.methods`` plugin: no training, no checkpoint; it reads
the clip of every episode from the motion library (``--motions``, default runs/motions; build it
with ``harness data --source procedural --out runs/motions``). Not a text-to-motion method: it is
given the motion to make, so its T2M figures are Phys-GT's own; its falls are the expert's."""

from __future__ import annotations

from pathlib import Path

from harness.methods import SamplingOption
from methods.common.plugin import ReferenceRow
from methods.expert.config import ExpertConfig


class Expert(ReferenceRow):
    name = "expert"
    label = "Phys-GT expert (tracks the clip)"
    config_class = ExpertConfig
    sampling_options = (
        SamplingOption(
            "motions", str, "the motion library with the episodes' clips (default runs/motions)", "DIR"
        ),
    )
    no_training = "it is the tracking expert"

    @classmethod
    def make(cls, motions: str | None = None):
        from harness.motion.store import load_library
        from methods.expert.policy import ExpertPolicy

        cfg = ExpertConfig(motions=motions or ExpertConfig.motions)
        if not Path(cfg.motions, "manifest.json").is_file():
            raise ValueError(f"no motion library at {cfg.motions}: build it with "
                             f"`harness data --source procedural --out {cfg.motions}` (or pass --motions)")  # fmt: skip
        clips = {c.clip_id: c for c in load_library(cfg.motions)}
        return ExpertPolicy(cfg, clips)
