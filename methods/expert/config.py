"""The expert row's config: which expert, its gains, and the motion library with the clips."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ExpertConfig:
    expert: str = "id_tracker"  # a harness.experts entry point
    expert_config: dict = field(
        default_factory=dict
    )  # its gains over its defaults (the collection's first try)
    motions: str = "runs/motions"  # the motion library holding the episodes' clips
    seed: int = 0
