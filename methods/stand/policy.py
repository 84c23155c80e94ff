"""The stand-still policy: the neutral pose's PD targets at every step, for every caption."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from harness.sim.model import build_model
from harness.sim.pose import neutral_qpos
from methods.stand.config import StandConfig


class StandPolicy:
    """Holds ``neutral_qpos(model)[7:]`` (the joint angles every episode starts from)."""

    history = 1
    chunk = 1
    method = "stand"

    def __init__(self, cfg: StandConfig | None = None):
        self.cfg = cfg = cfg or StandConfig()
        self.target = neutral_qpos(build_model())[7:].astype(np.float64)
        self.checkpoint = {"config": asdict(cfg), "data_hash": None}
        self.options: dict = {}
        self._b = 0

    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        self._b = len(texts)

    def act(self, state_history: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.target, (len(state_history), 1, len(self.target))).copy()
