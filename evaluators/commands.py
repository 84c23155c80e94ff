"""``harness train-evaluator`` and ``harness eval``: the commands behind the CLI."""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

from harness.cli_args import add_device_argument, parse_sets, positive_int, print_json, torch_threads
from harness.io import write_json_atomic, write_text_atomic

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "evaluator.toml"


def evaluator_config(path: str | Path | None, overrides: dict):
    from evaluators.contrastive import EvaluatorConfig
    from harness.config import load

    if path is None and DEFAULT_CONFIG.is_file():
        path = DEFAULT_CONFIG
    return load(EvaluatorConfig, path, overrides)


def run_train_evaluator(
    data_dir, out, config=None, overrides=None, reps=20, restart=False, progress=True, device: str = "cpu"
) -> dict:
    """Train (or resume) the evaluator of ``data_dir`` into ``out``; ``device``: harness.device."""
    from dataclasses import asdict

    from evaluators.training import train_evaluator
    from harness import device as devices
    from harness.data.episodes import load_dataset
    from harness.provenance import provenance

    if reps < 1:
        raise ValueError(f"--reps must be >= 1, got {reps}")
    cfg = evaluator_config(config, overrides or {})
    data = load_dataset(data_dir)
    recorded = {"evaluator": asdict(cfg), "data": str(data_dir), "reps": reps}
    if device != "cpu":  # recorded where it is not the default
        recorded["device"] = device
    prov = provenance(recorded, data.data_hash, cfg.seed)
    with devices.on(devices.resolve(device)):
        return train_evaluator(data, out, cfg, reps=reps, progress=progress, restart=restart, provenance=prov)


def run_eval(rollouts, evaluator=None, out=None, seed: int = 0, progress: bool = True,
             reference=None, protocol: dict | None = None) -> dict:  # fmt: skip
    """Metrics of a rollout directory; writes OUT/summary.json and OUT/metrics.md (OUT
    defaults to the rollout directory). ``reference`` (N, latent) replaces the evaluator's
    Phys-GT test embeddings as the FID reference (a validation run); ``protocol`` (the
    replications the rollouts were made under, from ``harness run``) is recorded."""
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
    method = rs.manifest.get("method", "unknown")
    summary: dict = {"method": method, "label": rs.manifest.get("label", method), "rollouts": str(rollouts)}
    protocol = protocol or rs.manifest.get("protocol")
    if protocol:
        summary["protocol"] = protocol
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
    write_text_atomic(out / "metrics.md", markdown(summary["label"], summary))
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


def _train_main(args: argparse.Namespace) -> int:
    torch_threads()
    summary = run_train_evaluator(
        args.data,
        args.out,
        args.config,
        parse_sets(args.set),
        args.reps,
        args.restart,
        not args.quiet,
        args.device,
    )
    keys = ("data_hash", "episodes", "selected_epoch", "phys_gt_test", "random_pairing_top1", "train_seconds")
    print_json(summary, keys)
    return 0


def _eval_main(args: argparse.Namespace) -> int:
    torch_threads()
    if args.physgt is not None:
        if args.evaluator is not None:
            raise ValueError("--physgt computes physics metrics only; drop --evaluator (its Phys-GT "
                             "T2M row is in the evaluator's summary.json)")  # fmt: skip
        summary = run_physgt_eval(args.physgt, args.split, args.out, not args.quiet)
    else:
        summary = run_eval(args.rollouts, args.evaluator, args.out, args.seed, not args.quiet)
    print_json(summary)
    return 0


def add_parsers(sub) -> None:
    tev = sub.add_parser(
        "train-evaluator",
        help="train the contrastive text-state evaluator on Phys-GT (the judge of every method)",
        description="Train a state-sequence encoder and a text encoder (own layers over frozen "
        "all-MiniLM-L6-v2 tokens) with symmetric InfoNCE on the train split's clean rollouts; select "
        "the epoch on val R-Precision; embed the test split as the FID reference. Writes "
        "DIR3/evaluator.pt, reference.npz and summary.json (Phys-GT test metrics with 95% CIs, "
        "random-pairing R-Precision). An interrupted run resumes from DIR3/last.pt.",
    )
    tev.add_argument("--data", required=True, metavar="DIR", help="dataset from `harness collect`")
    tev.add_argument("--out", required=True, metavar="DIR3", help="evaluator directory")
    tev.add_argument(
        "--config", metavar="FILE.toml", help="evaluator config (default configs/evaluator.toml)"
    )
    tev.add_argument("--set", action="append", metavar="KEY=VALUE", help="config override (repeatable)")
    tev.add_argument(
        "--reps", type=positive_int, default=20, help="test replications for the CIs (default 20)"
    )
    tev.add_argument(
        "--restart", action="store_true", help="ignore an interrupted run in DIR3 and start over"
    )
    add_device_argument(tev)
    tev.add_argument("--quiet", action="store_true", help="no progress bar")
    tev.set_defaults(func=_train_main)

    ev = sub.add_parser(
        "eval",
        help="compute T2M and physics metrics of saved rollouts",
        description="Read a rollout directory (from `harness run`), compute R-Precision top-1/2/3, "
        "FID, MM Dist, Diversity (and MModality when the rollouts hold repeated generations) with "
        "95% CIs over the replications, and Floating, penetration, foot skating, jerk, root and "
        "limb speed and the fall rate. Writes OUT/summary.json and OUT/metrics.md (OUT defaults to "
        "the rollout directory). With --physgt DATA instead: the physics metrics of Phys-GT itself "
        "(the successful clean episodes of --split), the Phys-GT row of the physics table.",
    )
    what = ev.add_mutually_exclusive_group(required=True)
    what.add_argument("--rollouts", metavar="DIR", help="rollout directory")
    what.add_argument(
        "--physgt", metavar="DATA", help="dataset directory (harness collect): Phys-GT's physics row"
    )
    ev.add_argument(
        "--split", default="test", choices=("train", "val", "test"), help="--physgt split (default test)"
    )
    ev.add_argument(
        "--evaluator", metavar="DIR3", help="trained evaluator (without it: physics metrics only)"
    )
    ev.add_argument(
        "--out", metavar="DIR",
        help="where to write summary.json and metrics.md (default the rollout directory, or DATA/physics_SPLIT)",
    )  # fmt: skip
    ev.add_argument("--seed", type=int, default=0, help="seed of the metric shuffles (default 0)")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(func=_eval_main)
