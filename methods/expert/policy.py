"""The tracking expert driven by the rollout loop: per env, the reference of the episode's own
clip (``needs_items``), the expert's PD targets from the simulator's state (``needs_sim_state``)."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from harness.expert.base import load_expert
from harness.expert.collect import one_blas_thread
from harness.expert.reference import Reference
from harness.motion.kinematics import Kinematics
from harness.sim.model import build_model
from methods.expert.config import ExpertConfig


class ExpertPolicy:
    history = 1
    chunk = 1
    needs_sim_state = True
    needs_items = True
    method = "expert"

    def __init__(self, cfg: ExpertConfig, clips: dict):
        self.cfg = cfg
        self.clips = clips  # clip_id -> MotionClip
        self.model = build_model()
        self.kin = Kinematics(self.model)
        self._refs: dict[str, Reference] = {}
        self.checkpoint = {"config": asdict(cfg), "data_hash": None}
        self.options = {"motions": cfg.motions}
        self.items: list = []

    def _reference(self, clip_id: str) -> Reference:
        if clip_id not in self._refs:
            if clip_id not in self.clips:
                raise ValueError(f"clip {clip_id!r} is not in the motion library {self.cfg.motions}")
            self._refs[clip_id] = Reference.from_clip(self.clips[clip_id], self.model, self.kin)
        return self._refs[clip_id]

    def begin_items(self, items: list) -> None:
        self.items = list(items)

    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        if len(self.items) != len(texts):
            raise ValueError("the expert row needs the batch's items (the rollout loop's begin_items) first")
        self.refs = [self._reference(it.clip_id) for it in self.items]
        self.experts = [load_expert(self.cfg.expert, self.model, self.cfg.expert_config) for _ in texts]
        self.k = 0

    def act(self, state_history: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        with one_blas_thread():  # as harness collect computes (and 4x faster on small matrices)
            out = np.stack([e.act(r, self.k, qpos[i], qvel[i]) for i, (e, r) in enumerate(zip(self.experts, self.refs,
                            strict=True))])  # fmt: skip
        self.k += 1
        return np.clip(out, -np.pi, np.pi)[:, None]
