"""The stand-still reference's config: nothing to train, nothing to choose."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class StandConfig:
    # the one field every config has (``harness sweep`` sets it); stand has no randomness
    seed: int = 0
