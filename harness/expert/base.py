"""The expert interface and its registry (the ``harness.experts`` entry-point group).

An expert maps (reference clip, current simulator state) to the env's 69 PD targets.
The default is the model-based ``id_tracker``; a learned tracker (e.g. a PHC-style RL
policy) registers under another name and is chosen with ``harness collect --expert``.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Protocol

import mujoco
import numpy as np

from harness.expert.reference import Reference

GROUP = "harness.experts"


class Expert(Protocol):
    name: str

    def act(self, ref: Reference, k: int, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """PD targets (69,) for control step k (reference frame k) at state (qpos (76,), qvel (75,))."""


def available_experts() -> dict[str, object]:
    found = {ep.name: ep for ep in entry_points(group=GROUP)}
    if "id_tracker" not in found:  # running from a source tree that was never installed
        from harness.expert.id_tracker import InverseDynamicsTracker

        found["id_tracker"] = InverseDynamicsTracker
    return found


def expert_class(name: str) -> type:
    """The class registered as ``name``."""
    experts = available_experts()
    if name not in experts:
        raise ValueError(f"unknown expert {name!r}; known: {', '.join(sorted(experts))}")
    cls = experts[name]
    return cls.load() if hasattr(cls, "load") else cls


def default_retries(name: str) -> list[dict]:
    """The config overrides ``harness collect`` retries a failed episode with, by default:
    the expert class's ``default_retries`` (none if it has none)."""
    return [dict(r) for r in getattr(expert_class(name), "default_retries", ())]


def default_search(name: str) -> dict:
    """How ``harness collect`` searches over those retries by default: the expert class's
    ``default_search`` (``rewind``, ``max_attempts``; none: start over once per config)."""
    return dict(getattr(expert_class(name), "default_search", {}))


def load_expert(name: str, model: mujoco.MjModel, config: dict | None = None) -> Expert:
    """Instantiate the expert registered as ``name`` (config: its dataclass fields)."""
    cls = expert_class(name)
    if name == "id_tracker":
        from dataclasses import fields

        from harness.expert.id_tracker import TrackerConfig

        known = {f.name for f in fields(TrackerConfig)}
        unknown = sorted(set(config or {}) - known)
        if unknown:
            raise ValueError(
                f"unknown id_tracker config field(s) {unknown}; known: {', '.join(sorted(known))}"
            )
        return cls(model, TrackerConfig(**(config or {})))
    try:
        return cls(model, **(config or {}))
    except TypeError as err:
        raise ValueError(f"expert {name!r}: bad config {config}: {err}") from err
