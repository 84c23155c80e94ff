"""Stand still as a ``harness.methods`` plugin: a reference row with no training. Every other
row's top-3 reads against it: what a motion that ignores the caption scores."""

from __future__ import annotations

from pathlib import Path

from methods.stand.config import StandConfig


class Stand:
    name = "stand"
    label = "Stand still (floor)"
    config_class = StandConfig
    sampling_options = ()
    #: ``harness run --method stand`` needs no ``--ckpt``
    needs_checkpoint = False

    @classmethod
    def train(cls, data, cfg: StandConfig, out: Path, progress: bool = True, provenance: dict | None = None,
              stop_after: int | None = None) -> Path | None:  # fmt: skip
        raise ValueError(
            "method stand needs no training: it holds the neutral pose (harness run --method stand)"
        )

    @classmethod
    def load(cls, checkpoint: str | Path | None = None):
        from methods.stand.policy import StandPolicy

        if checkpoint is not None:
            raise ValueError(f"method stand takes no checkpoint, got {checkpoint}")
        return StandPolicy()
