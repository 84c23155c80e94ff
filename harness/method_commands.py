"""``harness train``, ``harness run`` and ``harness replay``: the commands behind the CLI."""

from __future__ import annotations

import inspect
import time
from pathlib import Path

import numpy as np

from harness.io import write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
#: small checkpoints produced by the project's own commands (see checkpoints/README.md)
SHIPPED = ROOT / "checkpoints"


def config_path(method: str, config: str) -> Path:
    """``cpu`` / ``paper`` (or any name) -> configs/<method>/<name>.toml; else a file path."""
    if config.endswith(".toml") or "/" in config:
        return Path(config)
    path = CONFIGS / method / f"{config}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONFIGS / method).glob("*.toml"))
        raise ValueError(
            f"no config {config!r} for {method}: {path} does not exist; known: {', '.join(known)}"
        )
    return path


def _first_existing(*paths: Path) -> Path | None:
    return next((p for p in paths if p.exists()), None)


def default_evaluator() -> Path | None:
    return _first_existing(Path("runs/evaluator/evaluator.pt"), SHIPPED / "evaluator" / "evaluator.pt")


def default_checkpoint(method: str, config: str = "cpu") -> Path | None:
    return _first_existing(Path(f"runs/{method}/{config}/model.pt"), SHIPPED / method / config / "model.pt")


def run_train(method: str, config: str, data_dir: str, out: str | None, sets: dict, progress: bool = True,
              stop_after: int | None = None) -> dict:  # fmt: skip
    from dataclasses import asdict

    from harness.config import load
    from harness.data.episodes import load_dataset
    from harness.methods import load_method
    from harness.provenance import provenance

    cls = load_method(method)
    path = config_path(method, config)
    cfg = load(cls.config_class, path, sets)
    data = load_dataset(data_dir)
    out_dir = Path(out or f"runs/{method}/{Path(config).stem}")
    prov = provenance({"method": method, "config_file": str(path), "config": asdict(cfg), "data": str(data_dir)},
                      data.data_hash, getattr(cfg, "seed", None))  # fmt: skip
    t0 = time.perf_counter()
    ckpt = cls.train(data, cfg, out_dir, progress=progress, provenance=prov, stop_after=stop_after)
    summary = {
        "method": method, "checkpoint": str(ckpt) if ckpt else None, "finished": ckpt is not None, "config": asdict(cfg), "data_hash": data.data_hash,
        "wall_seconds_this_run": time.perf_counter() - t0, "provenance": prov,
    }  # fmt: skip
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def _caption_draws(items: list[dict], reps: int, seed: int):
    from harness.rollout.loop import Item

    out = []
    for r in range(reps):
        rng = np.random.default_rng([seed, 7, r])
        out.append([Item(it["captions"][rng.integers(len(it["captions"]))], it["frames"], it["clip_id"], it["family"])
                    for it in items])  # fmt: skip
    return out


def val_items(ev, data_dir: str) -> tuple[list[dict], np.ndarray]:
    """The Phys-GT validation episodes as run items, and their motion embeddings as the FID
    reference: for choosing inference settings (guidance, sampling steps) without looking
    at the test split."""
    from harness.data.episodes import load_dataset

    data = load_dataset(data_dir)
    if data.data_hash != ev.data_hash:
        raise ValueError(
            f"{data_dir}: dataset {data.data_hash}, but the evaluator was trained on {ev.data_hash}; "
            "a validation run needs the evaluator's own dataset (--data)"
        )
    items, states = [], []
    for r in data.split_episodes("val", clean_only=True).itertuples():
        items.append({"episode_id": r.episode_id, "clip_id": r.clip_id, "family": r.family,
                      "captions": list(r.captions), "frames": int(r.row_count)})  # fmt: skip
        states.append(data.states[data.episode_rows(r.episode_id)])
    return items, ev.embed_motions(states)


def run_method(
    method: str, ckpt: str | None, out: str, reps: int = 5, evaluator: str | None = None,
    guidance: float | None = None, batch: int = 64, seed: int = 0, max_items: int | None = None,
    mm_texts: int = 0, mm_gens: int = 30, rrd_rollouts: int = 16, progress: bool = True,
    action_guidance: float | None = None, split: str = "test", data: str = "runs/physgt",
    sample_steps: int | None = None, execute: int | None = None, temperature: float | None = None,
    overlap: int | None = None,
) -> dict:  # fmt: skip
    """Roll out the test captions (or, with ``split="val"``, the validation captions of
    ``data``) from the neutral pose, save the rollouts, evaluate them, and write
    OUT/summary.json, OUT/metrics.md and OUT/rollouts.rrd."""
    from evaluators.commands import run_eval
    from evaluators.evaluator import Evaluator
    from harness.methods import load_method
    from harness.provenance import provenance
    from harness.rollout.loop import rollout
    from harness.rollout.replay import log_rollout_set
    from harness.rollout.store import load_rollouts, write_rollouts

    if reps < 1:
        raise ValueError(f"--reps must be >= 1, got {reps}")
    if split not in ("test", "val"):
        raise ValueError(f"--split {split!r}: 'test' or 'val'")
    for flag, w in (("--guidance", guidance), ("--action-guidance", action_guidance)):
        if w is not None and w < 0:
            raise ValueError(f"{flag} {w}: a guidance scale must be >= 0 (0 masks the text, 1 is unguided)")
    t0 = time.perf_counter()
    cls = load_method(method)
    ckpt_path = Path(ckpt) if ckpt else default_checkpoint(method)
    if ckpt_path is None:
        raise ValueError(
            f"no {method} checkpoint: pass --ckpt, or train one with `harness train --method {method}`"
        )
    found = default_evaluator()
    ev_dir = Path(evaluator) if evaluator else (found.parent if found else None)
    if ev_dir is None:
        raise ValueError("no evaluator: pass --evaluator, or train one with `harness train-evaluator`")
    # method-specific inference settings are passed only when given, so a method without them still loads
    extra = {
        k: v
        for k, v in (
            ("action_guidance", action_guidance),
            ("sample_steps", sample_steps),
            ("execute", execute),
            ("temperature", temperature),
            ("overlap", overlap),
        )
        if v is not None
    }
    unsupported = sorted(set(extra) - set(inspect.signature(cls.load).parameters))
    if unsupported:
        raise ValueError(f"method {method} has no {', '.join(unsupported)} setting")
    policy = cls.load(ckpt_path, guidance=guidance, **extra)
    ev = Evaluator.load(ev_dir)
    reference = None
    if split == "val":
        items, reference = val_items(ev, data)
    else:
        items = ev.test_items()
    if max_items is not None and max_items < len(items):
        keep = np.sort(np.random.default_rng([seed, 5]).choice(len(items), max_items, replace=False))
        items = [items[i] for i in keep]
    prov = provenance(
        {"method": method, "checkpoint": str(ckpt_path), "evaluator": str(ev_dir), "reps": reps, "guidance": guidance,
         "action_guidance": action_guidance, "sample_steps": sample_steps, "execute": execute, "temperature": temperature, "overlap": overlap, "split": split, "data": data if split == "val" else None,
         "batch": batch, "max_items": max_items, "mm_texts": mm_texts, "mm_gens": mm_gens},
        policy.checkpoint.get("data_hash"), seed,
    )  # fmt: skip
    rolls = rollout(policy, _caption_draws(items, reps, seed), batch=batch, seed=seed, progress=progress)
    if mm_texts > 0:
        pick = np.random.default_rng([seed, 11]).choice(len(items), min(mm_texts, len(items)), replace=False)
        chosen = _caption_draws([items[i] for i in np.sort(pick)], 1, seed + 1)[0]
        rolls += rollout(
            policy, [chosen] * mm_gens, batch=batch, seed=seed, group="mmodality", progress=progress
        )
    out_dir = Path(out)
    write_rollouts(out_dir, rolls, {
        "method": method, "checkpoint": str(ckpt_path), "config": policy.checkpoint.get("config"),
        "data_hash": policy.checkpoint.get("data_hash"), "guidance": policy.guidance, "provenance": prov,
        "split": split,
    })  # fmt: skip
    rollout_seconds = time.perf_counter() - t0
    summary = run_eval(out_dir, ev_dir, out_dir, seed, progress, reference=reference)
    summary["rrd"] = str(
        log_rollout_set(load_rollouts(out_dir), out_dir / "rollouts.rrd", limit=rrd_rollouts)
    )
    summary["split"] = split
    summary["guidance"] = policy.guidance
    summary["action_guidance"] = getattr(policy, "action_guidance", policy.guidance)
    summary["sample_steps"] = getattr(policy, "sample_steps", None)
    summary["execute"] = int(policy.chunk)
    summary["temperature"] = getattr(policy, "temperature", None)
    summary["overlap"] = getattr(policy, "overlap", None)
    summary["checkpoint"] = str(ckpt_path)
    summary["rollout_seconds"] = rollout_seconds
    summary["wall_seconds"] = time.perf_counter() - t0
    summary["provenance"] = prov
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def run_replay(rollouts: str, out: str, limit: int, rep: int, group: str) -> Path:
    from harness.rollout.replay import log_rollout_set
    from harness.rollout.store import load_rollouts

    return log_rollout_set(load_rollouts(rollouts), out, limit=limit, group=group, rep=rep)
