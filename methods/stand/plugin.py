"""Stand still as a ``harness.methods`` plugin: a reference row with no training. Every other
row's top-3 reads against it: what a motion that ignores the caption scores."""

from __future__ import annotations

from methods.common.plugin import ReferenceRow
from methods.stand.config import StandConfig


class Stand(ReferenceRow):
    name = "stand"
    label = "Stand still (floor)"
    config_class = StandConfig
    no_training = "it holds the neutral pose"

    @classmethod
    def make(cls):
        from methods.stand.policy import StandPolicy

        return StandPolicy()
