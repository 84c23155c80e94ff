"""What one control step of a humanoid environment returns, on either backend
(``harness.sim.env`` defines what fallen and unstable mean)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StepOutput:
    """Result of one control step. Arrays are indexed by environment."""

    states: np.ndarray  # (num_envs, 358) float64
    fallen: np.ndarray  # (num_envs,) bool
    unstable: np.ndarray  # (num_envs,) bool
