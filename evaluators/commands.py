"""``harness train-evaluator`` and ``harness eval``: the commands behind the CLI."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

from harness.io import write_json_atomic, write_text_atomic

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "evaluator.toml"


def evaluator_config(path: str | Path | None, overrides: dict):
    from evaluators.contrastive import EvaluatorConfig
    from harness.config import load

    if path is None and DEFAULT_CONFIG.is_file():
        path = DEFAULT_CONFIG
    return load(EvaluatorConfig, path, overrides)


def run_train_evaluator(
    data_dir, out, config=None, overrides=None, reps=20, restart=False, progress=True
) -> dict:
    from dataclasses import asdict

    from evaluators.training import train_evaluator
    from harness.data.episodes import load_dataset
    from harness.provenance import provenance

    if reps < 1:
        raise ValueError(f"--reps must be >= 1, got {reps}")
    cfg = evaluator_config(config, overrides or {})
    data = load_dataset(data_dir)
    prov = provenance(
        {"evaluator": asdict(cfg), "data": str(data_dir), "reps": reps}, data.data_hash, cfg.seed
    )
    return train_evaluator(data, out, cfg, reps=reps, progress=progress, restart=restart, provenance=prov)


def run_eval(rollouts, evaluator=None, out=None, seed: int = 0, progress: bool = True,
             reference=None) -> dict:  # fmt: skip
    """Metrics of a rollout directory; writes OUT/summary.json and OUT/metrics.md (OUT
    defaults to the rollout directory). ``reference`` (N, latent) replaces the evaluator's
    Phys-GT test embeddings as the FID reference (a validation run)."""
    from evaluators.evaluator import Evaluator
    from evaluators.report import markdown, physics_table, t2m_of
    from harness.motion.kinematics import Kinematics
    from harness.provenance import provenance
    from harness.rollout.store import load_rollouts
    from harness.sim.model import build_model

    t0 = time.perf_counter()
    rs = load_rollouts(rollouts)
    prov = provenance({"rollouts": str(rollouts), "evaluator": str(evaluator) if evaluator else None},
                      rs.manifest.get("data_hash"), seed)  # fmt: skip
    summary: dict = {"method": rs.manifest.get("method", "unknown"), "rollouts": str(rollouts)}
    if evaluator is not None:
        ev = Evaluator.load(evaluator)
        if reference is not None:
            ev.reference = reference
        elif rs.manifest.get("split", "test") != "test":
            raise ValueError(
                f"{rollouts}: rollouts of the {rs.manifest['split']} split; their FID reference is that "
                "split's Phys-GT, so evaluate them with `harness run --split val`"
            )
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            comparable = ev.check_data_hash(rs.manifest.get("data_hash"), f"rollouts {rollouts}")
        for w in caught:
            print(f"WARNING: {w.message}")
        summary["metrics"] = t2m_of(rs, ev, seed)
        summary["evaluator"] = {"dir": str(evaluator), "data_hash": ev.data_hash}
        summary["comparable"] = comparable
    else:
        print("no --evaluator: physics metrics only (train one with `harness train-evaluator`)")
    summary.update(physics_table(rs, Kinematics(build_model()), progress=progress))
    summary["seconds"] = time.perf_counter() - t0
    summary["provenance"] = prov
    out = Path(out or rollouts)
    write_json_atomic(out / "summary.json", summary)
    write_text_atomic(out / "metrics.md", markdown(summary["method"], summary))
    return summary


def run_physgt_eval(data_dir, split: str = "test", out=None, progress: bool = True) -> dict:
    """Physics metrics of Phys-GT itself (the successful clean episodes of ``split``), the
    Phys-GT row of the physics table; writes OUT/summary.json and OUT/metrics.md."""
    from evaluators.report import markdown, physgt_physics_table
    from harness.data.episodes import load_dataset
    from harness.motion.kinematics import Kinematics
    from harness.provenance import provenance
    from harness.sim.model import build_model

    t0 = time.perf_counter()
    data = load_dataset(data_dir)
    prov = provenance({"physgt": str(data_dir), "split": split}, data.data_hash, 0)
    summary: dict = {"method": "phys-gt", "data": str(data_dir), "split": split, "data_hash": data.data_hash}
    summary.update(physgt_physics_table(data, split, Kinematics(build_model()), progress=progress))
    summary["seconds"] = time.perf_counter() - t0
    summary["provenance"] = prov
    out = Path(out or Path(data_dir) / f"physics_{split}")
    write_json_atomic(out / "summary.json", summary)
    write_text_atomic(out / "metrics.md", markdown(f"Phys-GT ({split})", summary))
    return summary
