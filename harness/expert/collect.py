"""``harness collect``: track every clip of a motion library in physics (Phys-GT).

Per clip: one clean rollout (episode ``<clip>_0``, the Phys-GT trajectory) and K noisy
ones (``<clip>_1..K``, PDP-style): Gaussian noise is added to the *executed* PD
targets while the *recorded* action is the expert's clean one, so the data shows how
the expert recovers from perturbed states. Every rollout starts at the clip's first
frame (as PHC) and fails as soon as the mean body-position error exceeds 0.5 m.

An episode whose rollout fails is searched on (``Tracker.run``): with ``CollectConfig.rewind``
the rollout backs up to a checkpoint before the failure and goes on with the next of the
expert-config overrides in ``CollectConfig.retries``; without it, it starts over from frame 0
with the next one. The tracker is a one-step greedy controller on a knife edge in jumps and
brisk walks, and which clips it loses changes with its gains: no single gain set beats the
defaults, but together, and taking turns within an episode, they track many more clips (the
defaults are ``InverseDynamicsTracker.default_retries`` and ``.default_search``, measured in the
README, "Retries and rewinds"). It is the cheapest form of PHC's progressive primitives (more
capacity for the sequences the first one fails): every kept episode is one continuous
physical rollout from the clip's first frame, no force is ever added, and the collection
speed counts the wall time of every attempt.

Each finished episode is written atomically to ``OUT/episodes/``; an interrupted
collection resumes by skipping finished episodes, and the final consolidation
(``harness.data.episodes.finalize``) is deterministic, so interrupted + resumed equals
uninterrupted (same hashes). Workers are processes, each with its own 1-world env.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from harness.data.episodes import Episode, done_episodes, finalize, write_episode
from harness.expert.base import load_expert
from harness.expert.reference import Reference
from harness.motion.clip import MotionClip
from harness.motion.joins import Partners

#: PHC's tracking failure criterion: mean body-position error above this (m)
FAIL_DISTANCE = 0.5
#: rows a failed DAgger episode's prefix needs to be kept (``CollectConfig.dagger_keep_prefix``):
#: one state history and one future of the methods' windows
DAGGER_MIN_PREFIX = 32


@dataclass(frozen=True)
class CollectConfig:
    noisy: int = 2  # noisy rollouts per clip
    noise_std: float = 0.01  # rad, Gaussian noise on executed PD targets (0.05 loses most episodes)
    seed: int = 0
    expert: str = "id_tracker"
    expert_config: dict = field(default_factory=dict)
    fail_distance: float = FAIL_DISTANCE
    #: expert-config overrides tried in order after a failed rollout (each over expert_config)
    retries: tuple[dict, ...] = ()
    #: frames a failed rollout backs up before trying the next config (0: start over)
    rewind: int = 0
    #: rollouts per episode at most, the first included (0: one per config)
    max_attempts: int = 0
    #: DAgger rounds (``harness.expert.dagger``): per train clip, episode ``<clip>_d<j>`` is
    #: driven in segments by the policy of checkpoint j (1-based), the expert's action is
    #: recorded at every frame; the hashes name the job an episode belongs to
    dagger_checkpoints: tuple[str, ...] = ()
    dagger_checkpoint_hashes: tuple[str, ...] = ()
    dagger_method: str = "mind"
    dagger_share: float = 0.25  # probability that the policy drives a segment
    dagger_segment: int = 8  # frames per segment (two MIND chunks)
    #: rollouts per DAgger episode at most: the search re-draws the policy's segments too, and
    #: an unbounded one spends most of the collection on states the expert cannot save
    dagger_max_attempts: int = 4
    #: a DAgger episode the search cannot save keeps its rows up to this many frames before
    #: the failure (0: dropped, as any failed episode); kept only if that leaves
    #: ``DAGGER_MIN_PREFIX`` rows or more
    dagger_keep_prefix: int = 0
    #: joined episodes (``harness.motion.joins``): per train clip, episode ``<clip>_j<k>``
    #: tracks the clip, a ``join_blend``-frame transition and a clip of another family
    #: re-anchored where it ended, clean; 0: none (a collection as before them)
    joins: int = 0
    join_blend: int = 15
    #: more noisy episodes per train clip, ``<clip>_n<k>``, under their own noise std: recovery
    #: data where the expert still holds a larger noise, while the val and test episodes (what
    #: every method is judged on) stay those of ``noise_std``; 0: none (a collection as before)
    noisy_train: int = 0
    noise_train_std: float = 0.0

    def attempts(self, configs: int) -> int:
        return self.max_attempts or configs

    def to_dict(self) -> dict:
        out = asdict(self)
        out["retries"] = [dict(r) for r in self.retries]  # as JSON reads it back
        for key in ("rewind", "max_attempts", "dagger_keep_prefix"):  # older collections keep their manifests
            if not out[key]:
                del out[key]
        if self.dagger_checkpoints:
            for key in ("dagger_checkpoints", "dagger_checkpoint_hashes"):
                out[key] = list(out[key])  # as JSON reads it back
        else:
            for key in [k for k in out if k.startswith("dagger")]:
                del out[key]
        if not self.joins:  # a collection without joins keeps its config (and its job) as before them
            del out["joins"], out["join_blend"]
        if not self.noisy_train:  # likewise without the train split's noisier episodes
            del out["noisy_train"], out["noise_train_std"]
        return out


def episode_plan(clip: MotionClip, cfg: CollectConfig) -> list[tuple[str, bool, bool]]:
    """(episode id, noisy, dagger) of every episode of ``clip``: ``<clip>_0`` clean,
    ``<clip>_1..K`` noisy, and for a train clip ``<clip>_d1..D`` DAgger episodes, one per
    checkpoint in ``cfg.dagger_checkpoints``, ``<clip>_j<k>`` joined ones and ``<clip>_n<k>``
    noisy ones under ``cfg.noise_train_std``."""
    plan = [(f"{clip.clip_id}_{k}", k > 0, False) for k in range(cfg.noisy + 1)]
    if clip.split == "train":
        plan += [(f"{clip.clip_id}_d{j}", True, True) for j in range(1, len(cfg.dagger_checkpoints) + 1)]
        plan += [(f"{clip.clip_id}_j{k}", False, False) for k in range(1, cfg.joins + 1)]
        plan += [(f"{clip.clip_id}_n{k}", True, False) for k in range(1, cfg.noisy_train + 1)]
    return plan


def join_index(episode_id: str) -> int | None:
    """k of a joined episode ``<clip>_j<k>``; None for any other episode."""
    head, sep, k = episode_id.rpartition("_j")
    return int(k) if sep and head and k.isdigit() else None


def noise_train_index(episode_id: str) -> int | None:
    """k of a train-only noisy episode ``<clip>_n<k>``; None for any other episode."""
    head, sep, k = episode_id.rpartition("_n")
    return int(k) if sep and head and k.isdigit() else None


def dagger_round(episode_id: str) -> int:
    """The 1-based DAgger round (checkpoint index) of episode ``<clip>_d<j>``."""
    return int(episode_id.rsplit("_d", 1)[1])


def _noise_seed(cfg: CollectConfig, episode_id: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{cfg.seed}|{episode_id}".encode()).digest()[:8], "little")


def one_blas_thread():
    """Context: BLAS and OpenMP on one thread, whatever the process was started with.

    The expert's least squares go through numpy's BLAS, whose sums (and so the episodes'
    last bits and the data hash) depend on its thread count; a Ray actor, a local worker
    and a test's own rollout would otherwise each start with their own.
    """
    return threadpool_limits(1)


class Tracker:
    """One worker's simulator and expert; tracks clips episode by episode."""

    def __init__(self, cfg: CollectConfig):
        from harness.motion.kinematics import Kinematics
        from harness.sim.env import HumanoidEnv

        self.cfg = cfg
        self.env = HumanoidEnv(1, nthread=1)
        self.kin = Kinematics(self.env.model)
        self.experts = [
            load_expert(cfg.expert, self.env.model, {**cfg.expert_config, **override})
            for override in ({}, *cfg.retries)
        ]
        from harness.expert.dagger import PolicyDriver

        self.drivers = [
            PolicyDriver(cfg.dagger_method, ckpt, cfg.dagger_share, cfg.dagger_segment)
            for ckpt in cfg.dagger_checkpoints
        ]

    def run(
        self, clip: MotionClip, episode_id: str, noisy: bool, dagger: bool = False
    ) -> tuple[Episode, float, float, float]:
        with one_blas_thread():
            return self._run(clip, episode_id, noisy, dagger)

    def _run(
        self, clip: MotionClip, episode_id: str, noisy: bool, dagger: bool = False
    ) -> tuple[Episode, float, float, float]:
        """Roll out one episode, searching over the expert configs after a failure.

        Without ``cfg.rewind`` a failed attempt is rolled out again from frame 0 with the
        next config. With it, the rollout backs up to a checkpoint ``rewind``..``2 rewind``
        frames before the failure (a multiple of ``rewind``) and goes on from there with
        the first config not yet started at that checkpoint; when every config has been
        started there, it backs up ``rewind`` frames more. At most ``cfg.attempts()``
        rollouts (the first included). The kept trajectory is one continuous physical
        rollout: the state at a checkpoint is restored exactly (``HumanoidEnv.restore``),
        the noise of frame k is the same draw in every attempt, and ``extra["schedule"]``
        records which config drove which frames. A ``dagger`` episode ``<clip>_d<j>`` has no
        noise: the policy of ``cfg.dagger_checkpoints[j - 1]`` drives some segments instead
        (``PolicyDriver``).

        Returns (episode, wall seconds of every attempt, simulated seconds of every
        attempt, max external force)."""
        env, cfg = self.env, self.cfg
        ref = Reference.from_clip(clip, env.model, self.kin)
        n = ref.num_frames - 1
        seed = _noise_seed(cfg, episode_id)
        train_noise = noise_train_index(episode_id)
        std = cfg.noise_train_std if train_noise is not None else cfg.noise_std
        # drawn at once, the same numbers the per-step draws of earlier versions gave
        noise = std * np.random.default_rng(seed).standard_normal((n, 69)) if noisy and not dagger else None
        driver = None
        if dagger:
            j = dagger_round(episode_id)
            if not 1 <= j <= len(self.drivers):
                raise ValueError(f"{episode_id}: no DAgger checkpoint {j} (CollectConfig.dagger_checkpoints)")
            driver = self.drivers[j - 1]
        t0 = time.perf_counter()
        states = [env.set_state(ref.qpos[:1], ref.qvel[:1])[0]]
        if driver is not None:
            driver.begin(list(clip.captions), states[0], seed, n)
        body_pos, lowest, qpos = [env.body_positions()[0]], [env.lowest_point()[0]], [env.qpos[0].copy()]
        snaps = [env.snapshot()[0]] if cfg.rewind else []
        actions, errors, active = [], [], []
        tried: dict[int, set[int]] = defaultdict(set)
        schedule, expert, start, attempt, frames = [[0, 0]], 0, 0, 0, 0
        tried[0].add(0)
        success = False
        while True:
            failed = False
            for k in range(start, n):
                action = self.experts[expert].act(ref, k, env.qpos[0], env.qvel[0])
                executed = action + noise[k] if noise is not None else action
                if driver is not None:
                    own = driver.action(k, states)
                    executed = own if own is not None else executed
                out = env.step(np.clip(executed, -np.pi, np.pi)[None])
                frames += 1
                actions.append(action)
                active.append(expert)
                pos = env.body_positions()[0]
                err = float(np.linalg.norm(pos - ref.body_pos[k + 1], axis=-1).mean())
                errors.append(err)
                if out.unstable[0] or err > cfg.fail_distance:
                    failed = True
                    break
                states.append(out.states[0])
                body_pos.append(pos)
                lowest.append(env.lowest_point()[0])
                qpos.append(env.qpos[0].copy())
                if cfg.rewind:
                    snaps.append(env.snapshot()[0])
            if not failed:
                success = True
                break
            nxt = self._next(len(errors) - 1, active, tried)
            limit = cfg.attempts(len(self.experts))
            if nxt is None or attempt + 1 >= (min(limit, cfg.dagger_max_attempts) if dagger else limit):
                break
            start, expert = nxt
            attempt += 1
            tried[start].add(expert)
            schedule = [s for s in schedule if s[0] < start] + [[start, expert]]
            # keep the trajectory up to frame ``start``: its states, and the actions before it
            del states[start + 1 :], body_pos[start + 1 :], lowest[start + 1 :], qpos[start + 1 :]
            del actions[start:], errors[start:], active[start:], snaps[start + 1 :]
            if start == 0:
                env.set_state(ref.qpos[:1], ref.qvel[:1])
            else:
                env.restore(snaps[start][None])
            if driver is not None:
                driver.reset()
        wall = time.perf_counter() - t0
        # rows pair each state with the clean action taken in it: the final state of a
        # successful episode has no action, the state a failing action led to is not kept
        m = min(len(states), len(actions))
        failed_at = None
        if driver is not None and not success and cfg.dagger_keep_prefix:
            # DAgger labels every state the rollout visits (Ross et al. 2011), whether or not
            # the expert then saves the episode: the policy's drifts that end in a fall are
            # the states the data lacks most. The last frames before the failure, where the
            # body is already going down, are left out.
            if m - cfg.dagger_keep_prefix >= DAGGER_MIN_PREFIX:
                failed_at, m = len(errors) - 1, m - cfg.dagger_keep_prefix
                del errors[m:]
                success = True  # every kept row was tracked within the failure distance
        ep = Episode(
            episode_id=episode_id, clip_id=clip.clip_id, split=clip.split, family=clip.family,
            captions=list(clip.captions), noisy=noisy, noise_std=std if noise is not None else 0.0,
            success=success, gmpjpe_mm=float(np.mean(errors) * 1000) if errors else 0.0,
            max_error_mm=float(np.max(errors) * 1000) if errors else 0.0, seconds=len(errors) / clip.fps,
            states=np.asarray(states[:m], dtype=np.float32), actions=np.asarray(actions[:m], dtype=np.float32),
            body_pos=np.asarray(body_pos[:m], dtype=np.float32),
            lowest=np.asarray(lowest[:m], dtype=np.float32), qpos=np.asarray(qpos[:m], dtype=np.float32),
            extra={"frames_tracked": len(errors), "clip_frames": clip.num_frames, "noise_seed": seed},
        )  # fmt: skip
        if cfg.retries:  # without retries, episodes stay byte-identical to those before retries existed
            ep.extra["attempt"] = attempt
        if cfg.rewind:
            ep.extra["schedule"] = schedule
        if "join" in clip.params:  # where the second clip's part starts, and its words
            ep.extra["join"] = clip.params["join"]
        if train_noise is not None:
            ep.extra["noise_train"] = train_noise
        if driver is not None:
            ep.extra["dagger"] = {"policy_frames": driver.frames_driven(len(errors))}
            if failed_at is not None:
                ep.extra["dagger"]["failed_at"] = failed_at  # a prefix: frames 0..m-1 kept
        return ep, wall, frames / clip.fps, self.env.external_force()

    def _next(self, fail: int, active: list[int], tried: dict[int, set[int]]) -> tuple[int, int] | None:
        """(checkpoint frame, config) to go on from after a failure at frame ``fail``."""
        step = self.cfg.rewind
        at = max(0, (fail - step) // step * step) if step else 0
        while True:
            # the config that drove the failed run from this checkpoint on counts as tried
            # (at <= fail, and the failed run acted at every frame up to it)
            tried[at].add(active[at])
            untried = [e for e in range(len(self.experts)) if e not in tried[at]]
            if untried:
                return at, untried[0]
            if at == 0:
                return None
            at -= step  # a multiple of step, so never below 0


_WORKER: Tracker | None = None


def _init_worker(cfg: CollectConfig) -> None:
    global _WORKER
    _WORKER = Tracker(cfg)


def _track_clip(args) -> list[dict]:
    out_dir, clip, todo = args
    assert _WORKER is not None
    results = []
    for episode_id, noisy, dagger in todo:
        ep, wall, sim, force = _WORKER.run(clip, episode_id, noisy, dagger)
        write_episode(out_dir, ep)
        results.append(
            {
                "episode_id": episode_id,
                "wall": wall,
                "sim": sim,
                "kept": ep.seconds,
                "force": force,
                "success": ep.success,
            }
        )
    return results


class _RayTracker:
    """A Ray actor: one worker's tracker; returns the episodes for the driver to write (the
    cluster's nodes need not share a file system)."""

    def __init__(self, cfg: CollectConfig):
        self.tracker = Tracker(cfg)

    def track(self, job) -> list[tuple[Episode, dict]]:
        _, clip, todo = job
        out = []
        for episode_id, noisy, dagger in todo:
            ep, wall, sim, force = self.tracker.run(clip, episode_id, noisy, dagger)
            out.append((ep, {"episode_id": episode_id, "wall": wall, "sim": sim, "kept": ep.seconds, "force": force,
                             "success": ep.success}))  # fmt: skip
        return out


def collect(
    clips: list[MotionClip],
    out_dir: str | Path,
    cfg: CollectConfig,
    workers: int = 2,
    progress: bool = True,
    manifest_extra: dict | None = None,
    executor: str = "local",
    address: str | None = None,
) -> dict:
    """Collect (or resume) the dataset of ``clips`` into ``out_dir``; returns the run figures.
    ``executor="ray"``: on ``workers`` Ray actors (a cluster at ``address`` / RAY_ADDRESS,
    else a local instance); the driver writes every episode, so the result is the same."""
    out_dir = Path(out_dir)
    (out_dir / "episodes").mkdir(parents=True, exist_ok=True)
    done = done_episodes(out_dir)
    order, jobs = [], []
    partners = None  # made at the first joined episode to collect
    for clip in clips:
        plan = episode_plan(clip, cfg)
        order += [eid for eid, _, _ in plan]
        todo = [p for p in plan if p[0] not in done]
        own = [p for p in todo if join_index(p[0]) is None]
        if own:
            jobs.append((out_dir, clip, own))
        for p in todo:  # a joined episode tracks its own reference: a job of its own
            k = join_index(p[0])
            if k is not None:
                partners = partners or Partners(clips)
                jobs.append((out_dir, joined(partners, clip, k, cfg), [p]))
    n_todo = sum(len(j[2]) for j in jobs)
    totals = {"wall": 0.0, "sim": 0.0, "kept": 0.0, "force": 0.0}
    bar = tqdm(
        total=len(order), initial=len(order) - n_todo, desc="collect", unit="episode", disable=not progress
    )

    def add(res: list[dict]) -> None:
        for r in res:
            for key in ("wall", "sim", "kept"):
                totals[key] += r[key]
            totals["force"] = max(totals["force"], r["force"])
        bar.update(len(res))

    if jobs and executor == "ray":
        from harness.executors import ray_map_actors

        for res in ray_map_actors(_RayTracker, (cfg,), "track", jobs, workers, address):
            for ep, _ in res:
                write_episode(out_dir, ep)
            add([r for _, r in res])
    elif jobs:
        if workers <= 1:
            _init_worker(cfg)
            for res in map(_track_clip, jobs):
                add(res)
        else:
            with ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(cfg,)) as pool:
                for res in pool.map(_track_clip, jobs, chunksize=1):
                    add(res)
    bar.close()
    manifest = {"collect_config": cfg.to_dict(), **(manifest_extra or {})}
    manifest = finalize(out_dir, order, manifest)
    return {
        "manifest": manifest,
        "new_episodes": n_todo,
        "sim_seconds": totals["sim"],  # every attempt's simulated seconds
        "episode_seconds": totals["kept"],  # the seconds of the episodes kept (last attempts)
        "wall_seconds_in_rollouts": totals["wall"],  # every attempt's
        "max_external_force": totals["force"],
    }


def joined(partners: Partners, clip: MotionClip, k: int, cfg: CollectConfig) -> MotionClip:
    """The reference of episode ``<clip>_j<k>``: ``clip`` joined with its partner."""
    from harness.motion.joins import join_clips

    other = partners.of(clip, k, cfg.seed)
    if other is None:
        raise ValueError(f"--joins: no {clip.split} clip of a family other than {clip.family} to join "
                         f"{clip.clip_id} with (select more families)")  # fmt: skip
    return join_clips(clip, other, cfg.join_blend)


def summarise(data, run: dict, seconds: float, workers: int) -> dict:
    """The figures of ``harness collect``'s summary.json, from the finalized dataset."""
    everything = data.episodes
    # DAgger episodes are policy-driven training data, not the expert's: they get figures of
    # their own, and the expert's figures (the bars of Phys-GT) are over the others
    extras = everything["extra"].map(json.loads)
    is_dagger = extras.map(lambda e: "dagger" in e)
    # joined episodes track references made of two clips, not the library's: figures of their own too
    is_join = extras.map(lambda e: "join" in e)
    # and the train split's noisier episodes, under another noise than the Phys-GT bars'
    is_noise = extras.map(lambda e: "noise_train" in e)
    table = everything[~is_dagger & ~is_join & ~is_noise]
    dagger, joins, noised = everything[is_dagger], everything[is_join], everything[is_noise]
    clean = table[~table["noisy"]]
    by_family = defaultdict(dict)
    for fam, grp in table.groupby("family"):
        by_family[fam] = round(float(grp["success"].mean()), 4)
    clean_by_family = {fam: round(float(g["success"].mean()), 4) for fam, g in clean.groupby("family")}
    ok_clean = clean[clean["success"]]
    # datasets collected before retries existed have no "attempt": their only one was 0
    attempt = extras[table.index].map(lambda e: e.get("attempt", 0))
    first = table["success"] & (attempt == 0)
    wall = run["wall_seconds_in_rollouts"]
    return {
        "episodes": int(len(table)),
        "clean_episodes": int(len(clean)),
        "noisy_episodes": int(len(table) - len(clean)),
        "success_rate": round(float(table["success"].mean()), 4),
        "clean_success_rate": round(float(clean["success"].mean()), 4) if len(clean) else 0.0,
        "success_rate_by_family": dict(sorted(by_family.items())),
        "clean_success_rate_by_family": dict(sorted(clean_by_family.items())),
        "gmpjpe_mm": round(float(ok_clean["gmpjpe_mm"].mean()), 2) if len(ok_clean) else None,
        "rows": int(data.manifest["rows"]),
        "first_attempt_success_rate": round(float(first.mean()), 4),
        "first_attempt_clean_success_rate": round(float(first[~table["noisy"]].mean()), 4)
        if len(clean)
        else 0.0,
        "successes_by_attempt": {
            int(a): int(n) for a, n in sorted(attempt[table["success"]].value_counts().items())
        },
        # simulator throughput over every attempt, and the rate the kept episodes grow at
        "sim_seconds_per_wall_second_per_worker": round(run["sim_seconds"] / wall, 2) if wall > 0 else None,
        "episode_seconds_per_wall_second_per_worker": round(run["episode_seconds"] / wall, 2)
        if wall > 0
        else None,
        "new_episodes_this_run": run["new_episodes"],
        **(_dagger_figures(dagger) if len(dagger) else {}),
        **(_join_figures(joins) if len(joins) else {}),
        **(_noise_train_figures(noised, extras[noised.index]) if len(noised) else {}),
        "max_external_force": run["max_external_force"],
        "wall_seconds": round(seconds, 1),
        "workers": workers,
        "data_hash": data.data_hash,
    }


def _dagger_figures(dagger) -> dict:
    extra = dagger["extra"].map(lambda e: json.loads(e)["dagger"])
    driven = extra.map(lambda d: d["policy_frames"])
    prefix = extra.map(lambda d: "failed_at" in d).to_numpy(bool)
    kept = dagger["success"].to_numpy(bool)
    # success: tracked to the clip's end; a kept prefix of a failed episode is not one
    tracked = dagger.assign(success=kept & ~prefix)
    out = {
        "dagger_episodes": int(len(dagger)),
        "dagger_success_rate": round(float(tracked["success"].mean()), 4),
        "dagger_success_rate_by_round": {
            int(j): round(float(g["success"].mean()), 4)
            for j, g in tracked.groupby(tracked["episode_id"].map(dagger_round))
        },
        "dagger_success_rate_by_family": {
            fam: round(float(g["success"].mean()), 4) for fam, g in sorted(tracked.groupby("family"))
        },
        # share of the kept episodes' frames the policy drove
        "dagger_policy_frame_share": round(
            float(driven[kept].sum() / max(dagger["frames"][kept].sum(), 1)), 4
        ),
    }
    if prefix.any():
        out["dagger_prefix_episodes"] = int(prefix.sum())
        out["dagger_kept_rate"] = round(float(kept.mean()), 4)
    return out


def _join_figures(joins) -> dict:
    pair = joins["extra"].map(lambda e: json.loads(e)["join"]["family"])
    return {
        "join_episodes": int(len(joins)),
        "join_success_rate": round(float(joins["success"].mean()), 4),
        "join_success_rate_by_second_family": {
            fam: round(float(g["success"].mean()), 4) for fam, g in sorted(joins.groupby(pair))
        },
    }


def _noise_train_figures(noised, extras) -> dict:
    """The train split's noisier episodes: how many the expert tracked to the end under that
    noise, on the first attempt and after its search (the size rule reads these)."""
    attempt = extras.map(lambda e: e.get("attempt", 0))
    return {
        "noise_train_episodes": int(len(noised)),
        "noise_train_std": float(noised["noise_std"].iloc[0]),
        "noise_train_success_rate": round(float(noised["success"].mean()), 4),
        "noise_train_first_attempt_success_rate": round(
            float((noised["success"] & (attempt == 0)).mean()), 4
        ),
        "noise_train_success_rate_by_family": {
            fam: round(float(g["success"].mean()), 4) for fam, g in sorted(noised.groupby("family"))
        },
    }
