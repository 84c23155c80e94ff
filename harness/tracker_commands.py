"""``harness track`` and ``harness train-tracker``: a tracking expert (the learned tracker, or
any ``harness.experts`` plugin) tracking a motion library's clips in physics, and the training
of a learned one.

Both reach the expert through the ``harness.experts`` registry only (``harness.expert.base``),
never a module of ``methods/``: a learned expert declares its ``trainer`` ("module:function"),
``config_class`` and ``config_dir`` on its class (``learned_tracker``: ``methods.tracker``).
"""

from __future__ import annotations

import argparse
import importlib
import time
from collections import Counter
from dataclasses import asdict
from pathlib import Path

import numpy as np

from harness.cli_args import non_negative_int, parse_sets, positive_int, print_json, torch_threads
from harness.io import sha256_file, write_json_atomic

DEFAULT_EXPERT = "learned_tracker"


class TrackPolicy:
    """An expert tracking each episode's own clip in the rollout loop (as ``methods.expert`` does
    for the expert row): one expert per env, reference frame k at control step k."""

    history = 1
    chunk = 1
    needs_sim_state = True
    needs_items = True

    def __init__(self, expert: str, config: dict, clips: dict):
        from harness.motion.kinematics import Kinematics
        from harness.sim.model import build_model

        self.method = f"track:{expert}"
        self.expert, self.config, self.clips = expert, dict(config), clips
        self.model = build_model()
        self.kin = Kinematics(self.model)
        self.refs: dict = {}
        self.items: list = []
        self.checkpoint = {"config": {"expert": expert, "expert_config": dict(config)}, "data_hash": None}
        self.options = {"expert": expert, **self.config}

    def reference(self, clip_id: str):
        from harness.expert.reference import Reference

        if clip_id not in self.refs:
            self.refs[clip_id] = Reference.from_clip(self.clips[clip_id], self.model, self.kin)
        return self.refs[clip_id]

    def begin_items(self, items: list) -> None:
        self.items = list(items)

    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        from harness.expert.base import load_expert

        self._refs = [self.reference(it.clip_id) for it in self.items]
        self._experts = [load_expert(self.expert, self.model, self.config) for _ in texts]
        self.k = 0

    def act(self, state_history: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        from harness.expert.collect import one_blas_thread

        with one_blas_thread():  # as harness collect computes
            out = np.stack([e.act(r, self.k, qpos[i], qvel[i])
                            for i, (e, r) in enumerate(zip(self._experts, self._refs, strict=True))])  # fmt: skip
        self.k += 1
        return np.clip(out, -np.pi, np.pi)[:, None]


def pick_clips(motions: str, split: str, per_family: int, clip_ids: list[str] | None) -> list:
    """The clips to track: ``clip_ids`` (any split) if given, else the first ``per_family`` clips of
    every family of ``split`` by clip id (0: all), the episodes ``studies.plan_tracking.val_items``
    and ``studies.push_survival`` take."""
    from harness.motion.store import load_library

    if clip_ids:
        clips = {c.clip_id: c for c in load_library(motions)}
        unknown = [c for c in clip_ids if c not in clips]
        if unknown:
            raise ValueError(f"--clips: {', '.join(unknown)} not in the motion library {motions}")
        return [clips[c] for c in clip_ids]
    taken: Counter = Counter()
    out = []
    for c in sorted(load_library(motions, splits=(split,)), key=lambda c: c.clip_id):
        if per_family == 0 or taken[c.family] < per_family:
            taken[c.family] += 1
            out.append(c)
    if not out:
        raise ValueError(f"{motions}: no {split} clips")
    return out


def proportion(hits: int, n: int) -> dict:
    from evaluators.physics import fall_rate_ci

    p = hits / n if n else 0.0
    return {"count": int(hits), "rollouts": int(n), "rate": p, "ci95": fall_rate_ci(p, n) if n else 0.0}


def run_track(motions: str, expert: str = DEFAULT_EXPERT, ckpt: str | None = None, sets: dict | None = None,
              clip_ids: list[str] | None = None, split: str = "val", per_family: int = 4, out: str | None = None,
              seed: int = 0, batch: int = 128, perturb: str | None = None, progress: bool = True,
              fail_distance: float = 0.5) -> dict:  # fmt: skip
    """Track the chosen clips once each from the neutral pose; write OUT (a rollout directory:
    ``harness replay --rollouts OUT``) and OUT/summary.json; return the summary."""
    from harness.expert.base import expert_class
    from harness.provenance import provenance
    from harness.rollout.loop import Item, rollout
    from harness.rollout.perturb import parse_perturb
    from harness.rollout.store import write_rollouts

    if not Path(motions, "manifest.json").is_file():
        raise ValueError(f"--motions {motions}: no motion library there (harness data --out {motions})")
    expert_class(expert)  # an unknown name fails here, listing the known ones
    config = dict(sets or {})
    if ckpt is not None:
        config["checkpoint"] = str(ckpt)
    if expert == DEFAULT_EXPERT and "checkpoint" not in config:
        raise ValueError("harness track: the learned tracker needs --ckpt PATH (or --expert id_tracker)")
    push = parse_perturb(perturb)
    t0 = time.perf_counter()
    clips = pick_clips(motions, split, per_family, clip_ids)
    policy = TrackPolicy(expert, config, {c.clip_id: c for c in clips})
    from harness.expert.base import load_expert

    load_expert(expert, policy.model, config)  # a bad config or checkpoint fails before any rollout
    items = [Item(c.captions[0], c.num_frames - 1, c.clip_id, c.family) for c in clips]
    rolls = rollout(policy, [items], batch=batch, seed=seed, group="main", progress=progress, perturb=push)
    out_dir = Path(out or f"runs/track/{expert}")
    recorded = {"motions": motions, "expert": expert, "expert_config": config, "clips": clip_ids, "split": split,
                "per_family": per_family, "batch": batch, "perturb": push.to_dict() if push else None,
                "fail_distance": fail_distance}  # fmt: skip
    if "checkpoint" in config and Path(config["checkpoint"]).exists():
        path = Path(config["checkpoint"])
        recorded["checkpoint_sha256"] = sha256_file(path / "model.pt" if path.is_dir() else path)
    from harness.motion.store import read_manifest

    prov = provenance(recorded, read_manifest(motions).get("data_hash"), seed)
    write_rollouts(out_dir, rolls, {"method": policy.method, "label": f"{expert} tracking the clips",
                                    "checkpoint": config.get("checkpoint"), "config": policy.checkpoint["config"],
                                    "data_hash": None, "sampling": dict(policy.options), "provenance": prov,
                                    "split": split})  # fmt: skip
    per = []
    for r in rolls:
        ref = policy.reference(r.clip_id).body_pos
        t = min(len(r.body_pos), len(ref))
        err = np.linalg.norm(np.asarray(r.body_pos[1:t], np.float64) - ref[1:t], axis=-1).mean(-1)
        tracked = not r.fallen and (err.size == 0 or float(err.max()) <= fail_distance)
        per.append({"clip_id": r.clip_id, "family": r.family, "fallen": bool(r.fallen), "fall_frame": r.fall_frame,
                    "tracked": tracked, "gmpjpe_mm": float(err.mean() * 1000) if err.size else 0.0})  # fmt: skip
    families = sorted({p["family"] for p in per})

    def figures(rows: list[dict]) -> dict:
        ok = [p["gmpjpe_mm"] for p in rows if p["tracked"]]
        return {"fall": proportion(sum(p["fallen"] for p in rows), len(rows)),
                "success": proportion(sum(p["tracked"] for p in rows), len(rows)),
                "gmpjpe_mm_tracked": float(np.mean(ok)) if ok else None}  # fmt: skip

    summary = {
        "expert": expert, "checkpoint": config.get("checkpoint"), "motions": motions,
        "split": split if not clip_ids else None,
        "per_family": per_family if not clip_ids else None, "seed": seed, "episodes": len(rolls),
        **figures(per), "by_family": {f: figures([p for p in per if p["family"] == f]) for f in families},
        "episodes_detail": per, "rollouts": str(out_dir), "simulated_seconds": sum(len(r.states) for r in rolls) / 30.0,
        "wall_seconds": time.perf_counter() - t0, "provenance": prov,
    }  # fmt: skip
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def run_train_tracker(data: str, expert: str = DEFAULT_EXPERT, config: str = "cpu", sets: dict | None = None,
                      out: str | None = None, motions: str | None = None, seed: int | None = None,
                      stop_after: int | None = None, progress: bool = True) -> dict:  # fmt: skip
    """Train the learned expert ``expert`` with its config ``config`` (a name in its config_dir,
    or a TOML path) on the dataset ``data``; write OUT/summary.json beside its checkpoints."""
    from harness.config import load
    from harness.data.episodes import load_dataset
    from harness.expert.base import expert_class
    from harness.provenance import provenance
    from harness.resolve import named_config

    cls = expert_class(expert)
    if not hasattr(cls, "trainer"):
        raise ValueError(f"expert {expert!r} is not trained (it declares no trainer)")
    path = named_config(expert, Path(cls.config_dir), config)
    overrides = dict(sets or {})
    if seed is not None:
        overrides["seed"] = seed
    cfg = load(cls.config_class, path, overrides)
    dataset = load_dataset(data)
    out_dir = Path(out or f"runs/tracker/{Path(config).stem}")
    prov = provenance({"expert": expert, "config_file": str(path), "config": asdict(cfg), "data": data,
                       "motions": motions}, dataset.data_hash, cfg.seed)  # fmt: skip
    module, attr = cls.trainer.split(":")
    t0 = time.perf_counter()
    ckpt = getattr(importlib.import_module(module), attr)(dataset, cfg, out_dir, progress, prov, stop_after,
                                                          motions=motions)  # fmt: skip
    summary = {"expert": expert, "checkpoint": str(ckpt) if ckpt else None, "finished": ckpt is not None,
               "config": asdict(cfg), "data_hash": dataset.data_hash,
               "wall_seconds_this_run": time.perf_counter() - t0, "provenance": prov}  # fmt: skip
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def _track_main(args: argparse.Namespace) -> int:
    torch_threads()
    summary = run_track(args.motions, args.expert, args.ckpt, parse_sets(args.set), args.clips, args.split,
                        args.per_family, args.out, args.seed, args.batch, args.perturb, not args.quiet)  # fmt: skip
    print_json(summary, ("expert", "checkpoint", "split", "episodes", "fall", "success", "gmpjpe_mm_tracked",
                         "rollouts", "wall_seconds"))  # fmt: skip
    return 0


def _train_main(args: argparse.Namespace) -> int:
    torch_threads()
    summary = run_train_tracker(args.data, args.expert, args.config, parse_sets(args.set), args.out, args.motions,
                                args.seed, args.stop_after, not args.quiet)  # fmt: skip
    print_json(summary, ("expert", "checkpoint", "finished", "data_hash", "wall_seconds_this_run"))
    return 0


def add_parsers(sub) -> None:
    tr = sub.add_parser(
        "track",
        help="track a motion library's clips in physics with a tracking expert (the learned tracker)",
        description="Every chosen clip is tracked once from the neutral standing pose (one attempt, no "
        "rewinds) through the rollout loop. Writes OUT (a rollout directory: harness replay --rollouts OUT) "
        "and OUT/summary.json: fall and success rates (success: no fall and the mean body distance to the "
        "clip never above 0.5 m) overall and per family with 95 % intervals, G-MPJPE of the tracked ones "
        "(docs/tracker.md).",
    )  # fmt: skip
    tr.add_argument("--motions", required=True, metavar="DIR", help="motion library (from `harness data`)")
    tr.add_argument(
        "--ckpt", metavar="PATH", help="the learned tracker's checkpoint (model.pt or its directory)"
    )
    tr.add_argument("--expert", default=DEFAULT_EXPERT,
                    help=f"expert plugin (harness.experts; default {DEFAULT_EXPERT}, or id_tracker to compare)")  # fmt: skip
    tr.add_argument("--set", action="append", metavar="KEY=VALUE", help="expert config field (repeatable)")
    tr.add_argument("--clips", nargs="+", metavar="ID", help="these clips (any split) instead of --split's")
    tr.add_argument(
        "--split", choices=("train", "val", "test"), default="val", help="split of the clips (default val)"
    )
    tr.add_argument("--per-family", type=non_negative_int, default=4, metavar="N",
                    help="first N clips of each family by clip id (default 4; 0: all)")  # fmt: skip
    tr.add_argument("--out", metavar="DIR", help="output directory (default runs/track/<expert>)")
    tr.add_argument("--seed", type=int, default=0, help="seed of the rollout loop and its pushes (default 0)")
    tr.add_argument("--batch", type=positive_int, default=128, help="parallel environments (default 128)")
    tr.add_argument("--perturb", metavar="SPEC", help="pushes, as harness run --perturb (default none)")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(func=_track_main)

    tt = sub.add_parser(
        "train-tracker",
        help="train the learned tracker (behaviour cloning on Phys-GT, then DAgger rounds)",
        description="Distil the tracking expert into the learned tracker (docs/tracker.md): behaviour "
        "cloning on the dataset's train episodes, then DAgger rounds in which it drives from the neutral "
        "pose and the expert labels what it visits. Config from configs/tracker/<name>.toml (or a TOML "
        "path) and --set overrides. Checkpoints go to OUT (default runs/tracker/<config>); an interrupted "
        "run resumes from OUT/last.pt.",
    )  # fmt: skip
    tt.add_argument("--data", default="runs/physgt", metavar="DIR", help="dataset (default runs/physgt)")
    tt.add_argument(
        "--motions", metavar="DIR", help="its motion library (default: the one its manifest names)"
    )
    tt.add_argument(
        "--expert", default=DEFAULT_EXPERT, help=f"the learned expert to train (default {DEFAULT_EXPERT})"
    )
    tt.add_argument("--config", default="cpu", help="cpu | FILE.toml (default cpu)")
    tt.add_argument("--set", action="append", metavar="KEY=VALUE", help="config override (repeatable)")
    tt.add_argument("--out", metavar="DIR", help="checkpoint directory (default runs/tracker/<config>)")
    tt.add_argument("--seed", type=int, help="training seed (default: the config's)")
    tt.add_argument("--stop-after", type=positive_int, metavar="N",
                    help="stop at iteration N of the last stage with a resume point; rerun to continue")  # fmt: skip
    tt.add_argument("--quiet", action="store_true", help="no progress bar")
    tt.set_defaults(func=_train_main)
