"""The closed-loop rollout, identical for every method.

Every episode starts from the standardised neutral standing pose at rest and lasts as many
control steps as its test clip has frames. The policy sees a FIFO of the last ``h`` states,
filled with the initial state at reset, and returns ``chunk`` actions per call, all of which
are executed before it is called again. A policy with ``needs_sim_state`` (one that drives
the tracking expert, which needs the full simulator state) is also given the current qpos
(B, 76) and qvel (B, 75); the others see only the 358-d states. A fall (root below 0.3 m, ``harness.sim.env``) is
recorded with its frame; the episode runs on to its length so that every method is measured
over the same horizon. With ``perturb`` (a ``harness.rollout.perturb.PushSpec``) every episode
is pushed at the frames and in the directions its schedule draws from (seed, group, rep,
item), the same for every method and every batching; without it nothing changes.
A policy with ``needs_items`` (the expert tracking an episode's own clip, ``methods.expert``)
is told the batch's items (``begin_items(items)``) before ``begin``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from harness.methods import Policy, capable
from harness.rollout.perturb import PushSpec, apply_pushes
from harness.rollout.store import Rollout
from harness.sim.env import HumanoidEnv
from harness.sim.state import ACTION_DIM, STATE_DIM


@dataclass(frozen=True)
class Item:
    """One test caption to answer, with the length of its clip; ``switches`` ((frame,
    caption), ...) change the caption during the episode (``harness generate``): at the first
    chunk boundary at or after the frame, without resetting the body."""

    caption: str
    frames: int
    clip_id: str = ""
    family: str = ""
    switches: tuple[tuple[int, str], ...] = ()

    def segments(self) -> list[tuple[int, str]]:
        """[(first frame, caption), ...] as planned (a switch lands at a chunk boundary)."""
        return [(0, self.caption), *self.switches]


def caption_draws(items: list[dict], reps: int, seed: int) -> list[list[Item]]:
    """``reps`` replications of test items (dicts with captions, frames, clip_id, family):
    replication r answers one caption of each, drawn from (seed, r)."""
    out = []
    for r in range(reps):
        rng = np.random.default_rng([seed, 7, r])
        out.append([Item(it["captions"][rng.integers(len(it["captions"]))], it["frames"], it["clip_id"], it["family"])
                    for it in items])  # fmt: skip
    return out


def _batch_seed(seed: int, group: str, batch: int) -> int:
    return int(np.random.SeedSequence([seed, len(group), batch]).generate_state(1)[0])


def act(policy: Policy, hist: np.ndarray, env: HumanoidEnv) -> np.ndarray:
    """One policy call under the rollout contract: ``hist`` (B, h, 358) states, and for a policy
    with ``needs_sim_state`` (a tracker-based method) also ``env``'s qpos (B, 76) and qvel
    (B, 75); returns its actions as float64 (B, chunk, 69)."""
    if capable(policy, "needs_sim_state"):
        return np.asarray(policy.act(hist, env.qpos, env.qvel), dtype=np.float64)
    return np.asarray(policy.act(hist), dtype=np.float64)


def rollout(
    policy: Policy, reps: list[list[Item]], batch: int = 64, seed: int = 0, group: str = "main",
    progress: bool = True, nthread: int = 0, perturb: PushSpec | None = None,
) -> list[Rollout]:  # fmt: skip
    """Roll out every replication's items in batches of up to ``batch`` envs and return
    one rollout per (rep r, item i), answering ``reps[r][i].caption``, in that order.

    Batches are cut from all (rep, item) pairs sorted by episode length (longest first), so
    the envs of a batch end together and no env steps far past its own episode; the
    policy's randomness is seeded per batch from (seed, group, batch index). ``perturb``:
    pushes (``harness.rollout.perturb``), each episode's drawn from (seed, group, rep, item)."""
    if not reps or not all(reps):
        raise ValueError("no test items to roll out")
    if any(it.frames < 1 for items in reps for it in items):
        raise ValueError("every item needs frames >= 1")
    jobs = [(rep, i, it) for rep, items in enumerate(reps) for i, it in enumerate(items)]
    order = sorted(range(len(jobs)), key=lambda j: -jobs[j][2].frames)
    envs: dict[int, HumanoidEnv] = {}
    done: dict[int, Rollout] = {}
    bar = tqdm(
        total=sum(it.frames for _, _, it in jobs),
        desc=f"rollouts ({group})",
        unit="frame",
        disable=not progress,
    )
    h, chunk = int(policy.history), int(policy.chunk)
    for b, lo in enumerate(range(0, len(order), batch)):
        ids = order[lo : lo + batch]
        part = [jobs[j][2] for j in ids]
        n = len(part)
        if n not in envs:
            envs[n] = HumanoidEnv(n, nthread=nthread)
        env = envs[n]
        horizon = max(it.frames for it in part)
        states = np.zeros((n, horizon, STATE_DIM), np.float32)
        pos = np.zeros((n, horizon, 24, 3), np.float32)
        qpos = np.zeros((n, horizon, env.model.nq), np.float32)
        s0 = env.reset()
        states[:, 0], pos[:, 0], qpos[:, 0] = s0, env.body_positions(), env.qpos
        hist = np.repeat(s0[:, None], h, axis=1)
        fall = np.full(n, -1, np.int64)
        frames = np.array([it.frames for it in part])
        shown = 0
        texts = [it.caption for it in part]
        pending = [list(it.switches) for it in part]
        switched: list[list[tuple[int, str]]] = [[(0, it.caption)] for it in part]
        schedules = [perturb.schedule(it.frames, seed, jobs[j][0], jobs[j][1], group) if perturb else []
                     for j, it in zip(ids, part, strict=True)]  # fmt: skip
        due_pushes: dict[int, list] = {}
        pushed_at: list[list] = [[] for _ in part]  # the pushes applied (a frozen env is not pushed)
        for k, sched in enumerate(schedules):
            for p in sched:
                due_pushes.setdefault(p.frame, []).append((k, p))
        if any(pending) and not capable(policy, "can_change_text"):
            raise ValueError(f"method {getattr(policy, 'method', type(policy).__name__)} cannot change its text "
                             "mid-episode (a caption sequence needs a policy with change_text)")  # fmt: skip
        with torch.inference_mode():
            if capable(policy, "needs_items"):
                policy.begin_items(part)
            policy.begin(texts, s0, _batch_seed(seed, group, b))
            t = 1
            while t < horizon:
                # caption switches land here, at a chunk boundary: the state at frame t - 1 is
                # the newest the policy sees, and its next actions run from frame t on
                due = np.array([bool(p) and p[0][0] <= t - 1 for p in pending])
                if due.any():
                    for k in np.flatnonzero(due):
                        texts[k] = pending[k].pop(0)[1]
                        switched[k].append((t - 1, texts[k]))
                    policy.change_text(list(texts), due)
                actions = act(policy, hist, env)
                if actions.shape != (n, chunk, ACTION_DIM):
                    raise ValueError(
                        f"policy returned actions of shape {actions.shape}, expected {(n, chunk, ACTION_DIM)}"
                    )
                for j in range(chunk):
                    if t >= horizon:
                        break
                    step = env.step(actions[:, j])
                    now = step.states
                    if t in due_pushes:  # between control steps: the pushed state is frame t's
                        live = [(k, p) for k, p in due_pushes.pop(t) if not env.unstable[k]]
                        if live:
                            pushed = apply_pushes(env, live, perturb.dv)
                            now = now.copy()
                            rows = [k for k, _ in live]
                            now[rows] = pushed[rows]
                            for k, p in live:
                                pushed_at[k].append(p)
                    hist = np.concatenate([hist[:, 1:], now[:, None]], axis=1)
                    states[:, t], pos[:, t], qpos[:, t] = now, env.body_positions(), env.qpos
                    fall[(fall < 0) & step.fallen] = t
                    t += 1
                done_frames = int(np.minimum(frames, t).sum())
                bar.update(done_frames - shown)
                shown = done_frames
        for k, (j, it) in enumerate(zip(ids, part, strict=True)):
            rep, item, _ = jobs[j]
            f = it.frames
            fell = 0 <= fall[k] < f
            done[j] = Rollout(
                caption=it.caption, states=states[k, :f], body_pos=pos[k, :f], qpos=qpos[k, :f], group=group,
                rep=rep, item=item, clip_id=it.clip_id, family=it.family, fallen=bool(fell),
                fall_frame=int(fall[k]) if fell else -1, segments=switched[k],
            )  # fmt: skip
            if perturb is not None:
                done[j].pushes = [(p.frame, p.dx, p.dy) for p in pushed_at[k]]
    bar.close()
    return [done[j] for j in range(len(jobs))]
