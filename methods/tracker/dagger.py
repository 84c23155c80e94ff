"""DAgger rollouts of the learned tracker: the student drives, the expert labels every state
it visits (Ross et al. 2011).

Each episode tracks one train clip from the neutral standing pose (as the rollout loop starts
every method), for as many control steps as ``harness track`` runs it (the clip's frames - 1).
It is cut in segments of ``dagger_segment`` frames; the expert drives a segment with
probability beta (drawn from the round's seed), the student the others. The expert's action
is recorded at every step whoever drives; the episode stops at the first frame the root falls
below 0.3 m, the simulation turns unstable, or the mean body distance to the reference exceeds
``fail_distance``, and its rows up to then are kept. With ``push`` set the episodes are pushed
as ``harness run --perturb`` pushes them (``harness.rollout.perturb``, group ``"dagger"``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from harness.expert.base import load_expert
from harness.expert.collect import one_blas_thread
from harness.expert.reference import Reference
from harness.rollout.perturb import apply_pushes, parse_perturb
from harness.sim.env import HumanoidEnv
from methods.tracker.config import LearnedTrackerConfig
from methods.tracker.features import RefTable
from methods.tracker.net import TrackerNet


@dataclass
class Rows:
    """Labelled steps: states (N, 358), qpos (N, 76), clip (N,) rows of a ``RefTable``, k (N,)
    the step (= reference frame) of each, actions (N, 69) the expert's labels; all float32 /
    int32, the arrays a round's file holds."""

    states: np.ndarray
    qpos: np.ndarray
    clip: np.ndarray
    k: np.ndarray
    actions: np.ndarray

    FIELDS = ("states", "qpos", "clip", "k", "actions")

    @classmethod
    def empty(cls) -> Rows:
        return cls(np.zeros((0, 358), np.float32), np.zeros((0, 76), np.float32), np.zeros(0, np.int32),
                   np.zeros(0, np.int32), np.zeros((0, 69), np.float32))  # fmt: skip

    @classmethod
    def concat(cls, parts: list[Rows]) -> Rows:
        parts = [p for p in parts if len(p)] or [cls.empty()]
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in cls.FIELDS))

    def __len__(self) -> int:
        return len(self.k)

    def arrays(self) -> dict[str, np.ndarray]:
        return {f: getattr(self, f) for f in self.FIELDS}


def labelling_reference(ref: Reference, flights: str) -> Reference:
    """The reference the expert labels with: itself, or without its flights (``flights =
    "clock"``: id_tracker then follows every frame by the wall clock, no flight clock, no anchor)."""
    return ref if flights == "expert" else replace(ref, flights=())


def collect_round(net: TrackerNet, table: RefTable, refs: dict[int, Reference], clips: list[int],
                  cfg: LearnedTrackerConfig, round_index: int, progress: bool = True) -> tuple[Rows, dict]:  # fmt: skip
    """Roll out the student on the clips ``clips`` (rows of ``table``, their references in
    ``refs``), ``cfg.dagger_envs`` at a time; returns the labelled rows and the round's figures
    (episodes, tracked to the end, rows, beta, seconds)."""
    t0 = time.perf_counter()
    beta = cfg.round_beta(round_index)
    push = parse_perturb(cfg.push) if cfg.push else None
    parts, tracked = [], 0
    bar = tqdm(total=len(clips), desc=f"DAgger round {round_index + 1}", unit="episode", disable=not progress)
    for lo in range(0, len(clips), cfg.dagger_envs):
        batch = clips[lo : lo + cfg.dagger_envs]
        rows, done = _episodes(net, table, refs, batch, cfg, round_index, lo, beta, push)
        parts.append(rows)
        tracked += int(done.sum())
        bar.update(len(batch))
    bar.close()
    out = Rows.concat(parts)
    return out, {"round": round_index + 1, "beta": beta, "episodes": len(clips), "tracked": tracked,
                 "tracked_rate": tracked / max(1, len(clips)), "rows": len(out),
                 "seconds": time.perf_counter() - t0}  # fmt: skip


def _episodes(net, table, refs, batch, cfg, round_index, first, beta, push) -> tuple[Rows, np.ndarray]:
    """One batch of episodes stepped together; (rows, (B,) tracked to the end)."""
    n = len(batch)
    env = HumanoidEnv(n, nthread=1)
    experts = [load_expert(cfg.expert, env.model, cfg.expert_config) for _ in range(n)]
    label_refs = [labelling_reference(refs[c], cfg.flights) for c in batch]
    steps = np.array([refs[c].num_frames - 1 for c in batch])  # as harness track runs a clip
    clip_rows = np.asarray(batch, np.int64)
    seed = cfg.seed
    drives = []  # (B, segments): the expert drives that segment
    for e in range(n):
        rng = np.random.default_rng([seed, 17, round_index, first + e])
        drives.append(rng.random(int(np.ceil(steps[e] / cfg.dagger_segment))) < beta)
    pushes: dict[int, list] = {}
    for e in range(n):
        for p in push.schedule(int(steps[e]) + 1, seed, round_index, first + e, "dagger") if push else []:
            pushes.setdefault(p.frame, []).append((e, p))
    states = env.reset()
    alive = np.ones(n, bool)
    out = {f: [] for f in Rows.FIELDS}
    with one_blas_thread():  # the expert's sums as harness collect computes them
        for t in range(int(steps.max())):
            live = np.flatnonzero(alive & (t < steps))
            if live.size == 0:
                break
            qpos, qvel = env.qpos, env.qvel
            labels = np.stack([experts[e].act(label_refs[e], t, qpos[e], qvel[e]) for e in live])
            student = net.act(states[live], qpos[live], table.gather(clip_rows[live], np.full(live.size, t),
                                                                       cfg.future))  # fmt: skip
            expert_turn = np.array([drives[e][t // cfg.dagger_segment] for e in live])
            actions = np.tile(env.neutral_action, (n, 1))
            actions[live] = np.where(expert_turn[:, None], labels, student)
            for name, value in (("states", states[live]), ("qpos", qpos[live]), ("clip", clip_rows[live]),
                                ("k", np.full(live.size, t)), ("actions", labels)):  # fmt: skip
                out[name].append(value)
            step = env.step(np.clip(actions, -np.pi, np.pi))
            states = step.states
            if t + 1 in pushes and push is not None:  # between steps: frame t + 1 is the pushed state
                todo = [(e, p) for e, p in pushes[t + 1] if alive[e] and not env.unstable[e]]
                if todo:
                    states = apply_pushes(env, todo, push.dv)
            body = env.body_positions()
            ref_pos = np.stack([refs[c].body_pos[min(t + 1, refs[c].num_frames - 1)] for c in batch])
            err = np.linalg.norm(body - ref_pos, axis=-1).mean(-1)
            lost = step.fallen | step.unstable | (err > cfg.fail_distance)
            alive[live] &= ~lost[live]
    rows = Rows(
        np.concatenate(out["states"]).astype(np.float32), np.concatenate(out["qpos"]).astype(np.float32),
        np.concatenate(out["clip"]).astype(np.int32), np.concatenate(out["k"]).astype(np.int32),
        np.concatenate(out["actions"]).astype(np.float32),
    )  # fmt: skip
    return rows, alive
