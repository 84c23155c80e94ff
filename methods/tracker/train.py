"""Training the learned tracker on the shared workspace: behaviour cloning on Phys-GT, then
DAgger rounds on its own rollouts.

Stages (``methods.common.workspace``): ``bc`` (``iters`` iterations on the Phys-GT train
episodes: every row pairs a state with the expert's clean action, and row t of an episode with
frame t of its clip, since a collection starts each episode at the clip's first frame), then
``dagger1`` .. ``daggerR`` (``dagger_iters`` each). Before each DAgger stage the current tracker
rolls out ``dagger_episodes`` train clips from the neutral pose (``methods.tracker.dagger``) and
the expert labels every state it visits; the rows are written to ``OUT/dagger/round_<j>.npz``
and join the data, and from then on ``dagger_share`` of every batch is drawn from the DAgger
rows of all rounds so far (aggregation, as in DAgger). A resume point lists the round files
with their hashes; a resumed run reloads them, so it trains on what an uninterrupted one did.
Interrupted while a round was being collected, it collects that round again (the same rows:
the rollouts are deterministic).

The normalisers are fitted once, on ``stats_rows`` Phys-GT rows drawn from the seed: the
features' z-score and the targets' (PD targets minus the reference angles they are a residual
over, or the PD targets themselves).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from harness.data.episodes import PhysDataset
from harness.data.normalize import ZScore
from harness.expert.id_tracker import TrackerConfig
from harness.expert.reference import Reference
from harness.io import atomic_path, sha256_file
from harness.motion.kinematics import Kinematics
from harness.sim.model import build_model
from methods.common.workspace import Stage, Workspace, cosine_warmup
from methods.tracker.config import LearnedTrackerConfig
from methods.tracker.dagger import Rows, collect_round
from methods.tracker.features import RefTable
from methods.tracker.net import FEATURE_STD_FLOOR, TARGET_STD_FLOOR, TrackerNet

METHOD = "tracker"


def library_for(data: PhysDataset, motions: str | Path | None) -> tuple[Path, str]:
    """The motion library the dataset was collected from (its manifest's, or ``motions``),
    checked against the dataset's record of it: (path, motion data hash)."""
    from harness.motion.store import read_manifest

    want = data.manifest.get("motion_data_hash")
    path = Path(motions or data.manifest.get("motion_library") or "")
    if not (path / "manifest.json").is_file():
        raise ValueError(f"{data.root}: its motion library {str(path)!r} is not there; pass --motions DIR")
    got = read_manifest(path).get("data_hash")
    if want is not None and got != want:
        raise ValueError(f"{path}: motion library {got}, but {data.root} was collected from {want}")
    return path, str(got)


def flight_rows(flights: tuple[tuple[int, int], ...], frames: int) -> np.ndarray:
    """(frames,) bool: the steps of a clip with reference ``flights`` whose id_tracker label its
    flight logic shapes (within the sync
    or anchor window of a flight of ``sync_min_frames`` or more), which ``flights = "clock"``
    leaves out of behaviour cloning."""
    d = TrackerConfig()
    window = max(d.sync_window, d.anchor_window)
    k = np.arange(frames)
    out = np.zeros(frames, bool)
    for a, b in flights:
        if b - a >= d.sync_min_frames:
            out |= (k >= a - window) & (k <= b + window)
    return out


class Trainer:
    def __init__(self, data: PhysDataset, cfg: LearnedTrackerConfig, out: Path, progress: bool,
                 provenance: dict | None, motions: str | Path | None = None):  # fmt: skip
        from harness.motion.store import load_library

        self.data, self.cfg, self.out, self.progress = data, cfg, Path(out), progress
        lib, self.motion_hash = library_for(data, motions)
        eps = data.split_episodes("train", clean_only=not cfg.include_noisy)
        if len(eps) == 0:
            raise ValueError(f"{data.root}: no successful train episodes to learn from")
        clips = {c.clip_id: c for c in load_library(lib, splits=("train",))}
        missing = sorted(set(eps["clip_id"]) - set(clips))
        if missing:
            raise ValueError(f"{data.root}: train clips {missing[:4]} are not in the library {lib}")
        self.model = build_model()
        self.kin = Kinematics(self.model)
        ids = sorted(clips)
        self.clips = [clips[c] for c in ids]
        self.train_clips = np.arange(len(ids))  # the library's rows; the planner's plans after them
        plans = self._plans(cfg) if cfg.plans_from else []  # (round, plan) pairs
        ids += [c.clip_id for _, c in plans]
        self.clips += [c for _, c in plans]
        self.plan_rows = np.arange(len(self.train_clips), len(ids))
        self.plan_round = np.array([r for r, _ in plans], np.int64)  # the DAgger round of each plan row
        refs = [self._reference(i) for i in tqdm(range(len(ids)), desc="references", disable=not progress)]
        self.table = RefTable(ids, refs)
        # only the table's float32 frames are kept: the references of a round's clips are made again
        flights = {i: r.flights for i, r in enumerate(refs)}
        del refs
        # behaviour-cloning rows: dataset row, clip row, step
        rows, clip_of, step_of = [], [], []
        for r in eps.itertuples():
            n, c = int(r.row_count), self.table.index[r.clip_id]
            keep = np.ones(n, bool)
            if cfg.flights == "clock":
                keep = ~flight_rows(flights[c], n)
            rows.append(int(r.row_offset) + np.flatnonzero(keep))
            clip_of.append(np.full(int(keep.sum()), c, np.int32))
            step_of.append(np.flatnonzero(keep).astype(np.int32))
        self.bc_rows, self.bc_clip, self.bc_k = (
            np.concatenate(rows),
            np.concatenate(clip_of),
            np.concatenate(step_of),
        )
        self.dagger = Rows.empty()
        self.dagger_files: list[dict] = []
        self.rounds: list[dict] = []
        features, targets = self._fit_normalisers()
        torch.manual_seed(cfg.seed)
        self.net = TrackerNet.build(cfg, features, targets)
        self.opt = torch.optim.AdamW(self.net.mlp.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        key_hash = f"{data.data_hash}+{self.motion_hash}"
        if cfg.plans_from:  # the plans are the planner's: its weights are part of the job
            key_hash += f"+{sha256_file(Path(cfg.plans_from))[:16]}"
        self.workspace = Workspace.of_run(self.out, METHOD, cfg, key_hash, progress, provenance)

    # ------------------------------------------------------------------ data
    def _plans(self, cfg: LearnedTrackerConfig) -> list[tuple[int, object]]:
        """(round, plan) for the planner's open-loop plans the DAgger rounds track: for each round, as many
        as its share of the round's episodes, each for a train clip drawn from the seed, with
        one of that clip's captions and its length, from the neutral pose (MotionClips
        ``plan<round>_<i>``; the same plans every time on the same machine, so a resumed
        training tracks what the first run did)."""
        from harness.motion.clip import MotionClip
        from harness.resolve import resolve_policy
        from harness.sim.pose import neutral_qpos

        if not Path(cfg.plans_from).is_file():
            raise ValueError(f"plans_from {cfg.plans_from}: no such planner checkpoint")
        policy = resolve_policy("plan_track", cfg.plans_from, {"guidance": cfg.plan_guidance}).policy
        per_round = int(round(min(cfg.dagger_episodes, len(self.train_clips)) * cfg.plan_share))
        start = neutral_qpos(self.model)
        out = []
        for r in range(cfg.dagger_rounds):
            rng = np.random.default_rng([cfg.seed, 29, r])
            rows = [
                int(c)
                for c in rng.choice(self.train_clips, per_round, replace=len(self.train_clips) < per_round)
            ]
            caps = [self.clips[c].captions[int(rng.integers(len(self.clips[c].captions)))] for c in rows]
            for lo in range(0, len(rows), 32):
                batch = rows[lo : lo + 32]
                policy.begin(caps[lo : lo + 32], None, cfg.seed * 1000 + r * 100 + lo // 32)
                frames = max(self.clips[c].num_frames for c in batch)
                qpos = policy.open_loop(np.tile(start, (len(batch), 1)), frames)
                for i, c in enumerate(batch):
                    clip = self.clips[c]
                    out.append((r, MotionClip.from_qpos(f"plan{r}_{lo + i}", qpos[i, : clip.num_frames],
                                                        [caps[lo + i]], split="train", family=clip.family)))  # fmt: skip
        return out

    def _reference(self, row: int) -> Reference:
        return Reference.from_clip(self.clips[row], self.model, self.kin)

    def _bc_batch(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, object, np.ndarray]:
        """Behaviour-cloning rows ``idx`` (positions in ``bc_rows``) -> (states, qpos, ref frames,
        actions)."""
        order = np.argsort(self.bc_rows[idx], kind="stable")  # memory-mapped reads in file order
        idx = idx[order]
        r = self.bc_rows[idx]
        ref = self.table.gather(self.bc_clip[idx], self.bc_k[idx], self.cfg.future)
        return (np.asarray(self.data.states[r]), np.asarray(self.data.qpos[r]), ref,
                np.asarray(self.data.actions[r]))  # fmt: skip

    def _dagger_batch(self, idx: np.ndarray):
        d = self.dagger
        ref = self.table.gather(d.clip[idx], d.k[idx], self.cfg.future)
        return d.states[idx], d.qpos[idx], ref, d.actions[idx]

    def _fit_normalisers(self) -> tuple[ZScore, ZScore]:
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, 3])
        n = min(cfg.stats_rows, len(self.bc_rows))
        pick = np.sort(rng.choice(len(self.bc_rows), n, replace=False))
        feats, targets = [], []
        probe = TrackerNet.build(cfg, ZScore(0.0, 1.0), ZScore(0.0, 1.0))  # for its feature and base maps
        for lo in range(0, n, 8192):
            s, q, ref, a = self._bc_batch(pick[lo : lo + 8192])
            feats.append(probe.inputs(s, q, ref).numpy().astype(np.float64))
            targets.append(np.asarray(a, np.float64) - probe.base(ref))
        f, t = np.concatenate(feats), np.concatenate(targets)
        return (ZScore(f.mean(0), f.std(0), floor=FEATURE_STD_FLOOR),
                ZScore(t.mean(0), t.std(0), floor=TARGET_STD_FLOOR))  # fmt: skip

    # ------------------------------------------------------------------ workspace
    def payload(self, final: bool) -> dict:
        out = {
            "config": self.cfg.to_dict(), "data_hash": self.data.data_hash, "motion_data_hash": self.motion_hash,
            "model": self.net.mlp.state_dict(), "feature_norm": self.net.features.to_dict(),
            "target_norm": self.net.targets.to_dict(), "rounds": list(self.rounds),
            "dagger_files": list(self.dagger_files),
        }  # fmt: skip
        if not final:
            out["resume"] = {"opt": self.opt.state_dict()}
        return out

    def restore(self, ckpt: dict) -> None:
        self.net.mlp.load_state_dict(ckpt["model"])
        self.opt.load_state_dict(ckpt["resume"]["opt"])
        self.net.features = ZScore.from_dict(ckpt["feature_norm"])
        self.net.targets = ZScore.from_dict(ckpt["target_norm"])
        self.rounds = list(ckpt["rounds"])
        self.dagger_files = list(ckpt["dagger_files"])
        parts = []
        for entry in self.dagger_files:
            path = self.out / entry["file"]
            if not path.is_file() or sha256_file(path) != entry["sha256"]:
                raise ValueError(f"{path}: missing or changed since the resume point {self.out / 'last.pt'} "
                                 "listed it; delete the run directory to train from the start")  # fmt: skip
            with np.load(path) as z:
                parts.append(Rows(*(z[f] for f in Rows.FIELDS)))
        self.dagger = Rows.concat(parts)

    def trained_modules(self) -> list:
        return [self.net.mlp]

    # ------------------------------------------------------------------ training
    def _step(self, rng: np.random.Generator, lr: float) -> dict[str, float]:
        cfg = self.cfg
        n_d = int(round(cfg.batch * cfg.dagger_share)) if len(self.dagger) else 0
        parts = [self._bc_batch(rng.integers(len(self.bc_rows), size=cfg.batch - n_d))]
        if n_d:
            parts.append(self._dagger_batch(rng.integers(len(self.dagger), size=n_d)))
        x = torch.cat([self.net.inputs(s, q, ref) for s, q, ref, _ in parts])
        y = torch.from_numpy(np.concatenate([
            self.net.targets(np.asarray(a, np.float64) - self.net.base(ref)) for _, _, ref, a in parts
        ]).astype(np.float32))  # fmt: skip
        for g in self.opt.param_groups:
            g["lr"] = lr
        self.net.mlp.train()
        loss = ((self.net.mlp(x) - y) ** 2).mean()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.net.mlp.parameters(), cfg.grad_clip)
        self.opt.step()
        return {"loss": loss.item()}

    def _collect(self, round_index: int) -> None:
        """Roll out the current tracker for DAgger round ``round_index`` (0-based), save its rows
        and add them to the data."""
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, 23, round_index])
        n = min(cfg.dagger_episodes, len(self.train_clips))
        # this round's plans (``_plans``) take their share of the episodes, library clips the rest
        plans = [int(p) for p in self.plan_rows[self.plan_round == round_index]]
        clips = [int(c) for c in rng.choice(self.train_clips, n - len(plans), replace=False)] + plans
        self.net.mlp.eval()
        refs = {c: self._reference(c) for c in clips}
        rows, figures = collect_round(self.net, self.table, refs, clips, cfg, round_index, self.progress)
        path = self.out / "dagger" / f"round_{round_index + 1}.npz"
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **rows.arrays())
        self.dagger_files = [e for e in self.dagger_files if e["file"] != f"dagger/{path.name}"]
        self.dagger_files.append(
            {"file": f"dagger/{path.name}", "sha256": sha256_file(path), "rows": len(rows)}
        )
        self.dagger = Rows.concat([self.dagger, rows])
        self.rounds = [r for r in self.rounds if r["round"] != round_index + 1] + [figures]
        if self.progress:
            tqdm.write(f"DAgger round {round_index + 1}: {figures['tracked']}/{figures['episodes']} episodes "
                       f"tracked to the end, {figures['rows']} rows, {figures['seconds']:.0f} s")  # fmt: skip

    def stages(self) -> list[Stage]:
        cfg = self.cfg

        def bc(it, rng):
            return self._step(rng, cosine_warmup(it, cfg.warmup, cfg.iters, cfg.lr))

        def dagger(it, rng):
            return self._step(rng, cosine_warmup(it, 0, cfg.dagger_iters, cfg.dagger_lr))

        out = [Stage("bc", "tracker BC", cfg.iters, bc, cfg.checkpoint_every,
                     after=(lambda: self._collect(0)) if cfg.dagger_rounds else None)]  # fmt: skip
        for j in range(1, cfg.dagger_rounds + 1):
            after = (lambda j=j: self._collect(j)) if j < cfg.dagger_rounds else None
            out.append(Stage(f"dagger{j}", f"tracker DAgger {j}", cfg.dagger_iters, dagger,
                             cfg.checkpoint_every, after=after))  # fmt: skip
        return out

    def run(self, stop_after: int | None = None) -> Path | None:
        return self.workspace.run(self.stages(), self, stop_after)


def train(data: PhysDataset, cfg: LearnedTrackerConfig, out: Path, progress: bool = True,
          provenance: dict | None = None, stop_after: int | None = None,
          motions: str | Path | None = None) -> Path | None:  # fmt: skip
    """Train on ``data`` (its motion library: the manifest's, or ``motions``) into ``out``;
    the final checkpoint, or None when ``stop_after`` stopped this run early."""
    return Trainer(data, cfg, out, progress, provenance, motions).run(stop_after)
