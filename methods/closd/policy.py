"""CLoSD's loops around the planner, with the harness's tracking expert.

Every ``replan_every`` control steps (2 s) the planner samples the next 2 s from a 1 s prefix
and a caption (CFG); the plan, interpolated to 30 fps and preceded by the frame it starts
from, is the expert's reference until the next plan. The expert returns the PD targets of
every step from the simulator's state (qpos, qvel), which the rollout loop hands to a policy
that asks for it (``needs_sim_state``). The expert gets no rewinds, retries or restored
states: the rollout loop owns the simulator, as for every method.

* ``loop = "closed"`` (CLoSD (ID tracker)): the prefix is the last 1 s of simulated frames;
  an episode starts from the neutral pose, its first prefix that pose held still.
* ``loop = "open"`` (plan-then-track, the Kimodo++ row's analogue): each 2 s piece continues
  the planner's own previous plan, never the simulation; the expert tracks the whole.
"""

from __future__ import annotations

import json

import numpy as np
import torch

from harness.data.normalize import ZScore
from harness.device import generator, here
from harness.expert.base import load_expert
from harness.expert.reference import Reference
from harness.motion.clip import MotionClip
from harness.sim.model import build_model
from methods.closd.config import ClosdConfig
from methods.closd.frames import anchor_of, to_frames, to_qpos, upsample
from methods.closd.model import Planner
from methods.common.diffusion import Diffusion
from methods.common.text import TokenCache


class ClosdPolicy:
    history = 1
    chunk = 1
    needs_sim_state = True
    can_change_text = True

    def __init__(self, cfg: ClosdConfig, planner: Planner, mean, std, backbone, loop: str = "closed",
                 guidance: float | None = None):  # fmt: skip
        if loop not in ("closed", "open"):
            raise ValueError(f"loop {loop!r}: 'closed' or 'open'")
        self.cfg, self.planner, self.loop = cfg, planner.eval(), loop
        self.method = "closd" if loop == "closed" else "plan_track"
        self.frames = ZScore(mean, std)
        self.tokens = TokenCache(backbone)
        self.guidance = float(cfg.guidance if guidance is None else guidance)
        self.diffusion = Diffusion(cfg.train_steps, cfg.train_steps)
        self.model = build_model()
        self.expert_name, self.expert_config = cfg.expert, dict(cfg.expert_config)
        self.checkpoint: dict = {}
        self.plans: list[np.ndarray] = []  # every plan's 30 fps frames (B, T, 76), in order

    @property
    def options(self) -> dict:
        # the config's own expert is recorded by its gains alone, as before another could be chosen
        tracker = (
            self.expert_config
            if self.expert_name == ClosdConfig.expert
            else {"expert": self.expert_name, **self.expert_config}
        )
        return {"loop": self.loop, "guidance": self.guidance,
                "tracker": json.dumps(tracker, sort_keys=True)}  # fmt: skip

    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        self._b = len(texts)
        self.gen = generator(seed)
        self.tok = self.tokens.batch(list(texts))
        self.experts = [load_expert(self.expert_name, self.model, self.expert_config) for _ in range(self._b)]
        self.sim: list[np.ndarray] = []  # simulated qpos of the episode, one (B, 76) per frame
        self.refs: list[Reference] | None = None
        self.t = 0
        self.plans = []

    def change_text(self, texts: list[str], which: np.ndarray) -> None:
        self.tok = self.tokens.batch(list(texts))  # the next plan answers the new captions

    def _norm(self, f: np.ndarray) -> torch.Tensor:
        return here(torch.from_numpy(self.frames(f).astype(np.float32)))

    @torch.inference_mode()
    def _plan(self, source: np.ndarray) -> np.ndarray:
        """(B, T, 76) frames at 30 fps ending where the plan starts -> the plan (B, 2 s, 76)."""
        cfg = self.cfg
        s = cfg.frame_step
        need = (cfg.prefix_frames - 1) * s + 1
        if source.shape[1] < need:  # before the episode's start: its first frame held still
            source = np.concatenate([np.repeat(source[:, :1], need - source.shape[1], 1), source], 1)
        prefix = source[:, -need::s]
        xy, yaw = anchor_of(prefix[:, -1])
        pre = self._norm(to_frames(prefix, xy, yaw))
        tokens, mask = self.tok

        def denoise(x, k, on):
            n = len(x)
            rep = (lambda t: torch.cat([t, t])) if n == 2 * self._b else (lambda t: t)  # noqa: E731
            return self.planner(x, k, rep(pre), rep(tokens), rep(mask), on)

        shape = (self._b, cfg.horizon_frames, pre.shape[-1])
        x = self.diffusion.ddpm_sample(denoise, shape, self.guidance, self.gen).cpu().numpy()
        plan = to_qpos(self.frames.inverse(x), xy, yaw)
        return np.stack([upsample(plan[i], s, prefix[i, -1]) for i in range(self._b)])

    def open_loop(self, start: np.ndarray, frames: int) -> np.ndarray:
        """(B, 76) start qpos -> (B, frames, 76): the planner continuing its own plans from
        ``start``, as plan-then-track's reference is made, without a simulator (after ``begin``)."""
        source = np.asarray(start, np.float64)[:, None]
        plans: list[np.ndarray] = []
        while 1 + sum(p.shape[1] for p in plans) < frames:
            plans.append(self._plan(source if not plans else np.concatenate(plans, 1)))
        return np.concatenate([source, *plans], 1)[:, :frames]

    def act(self, state_history: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        qpos, qvel = np.asarray(qpos, np.float64), np.asarray(qvel, np.float64)
        self.sim.append(qpos.copy())
        k = self.t % self.cfg.replan_every
        if k == 0:
            if self.loop == "closed" or not self.plans:
                source = np.stack(self.sim, 1)
            else:  # open loop: the planner continues its own previous plan
                source = np.concatenate(self.plans, 1)
            plan = self._plan(source)
            self.plans.append(plan)
            start = source[:, -1:]
            self.refs = [Reference.from_clip(MotionClip.from_qpos("plan", np.concatenate([start[i], plan[i]]), ["plan"]),
                                             self.model) for i in range(self._b)]  # fmt: skip
        self.t += 1
        actions = np.stack([self.experts[i].act(self.refs[i], k, qpos[i], qvel[i]) for i in range(self._b)])
        return actions[:, None]
