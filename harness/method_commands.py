"""``harness train``, ``harness run`` and ``harness replay``: their options, parsers and the
commands behind them."""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from harness.cli_args import (
    add_device_argument,
    non_negative_int,
    parse_sets,
    positive_int,
    print_json,
    torch_threads,
)
from harness.io import write_json_atomic
from harness.resolve import add_sampling_flags, config_path, default_evaluator, resolve_policy, sampling_given


@dataclass(frozen=True)
class TrainOptions:
    """What ``harness train`` is asked to do."""

    method: str = "mind"
    config: str = "cpu"
    data: str = "runs/physgt"
    out: str | None = None  # default runs/<method>/<config>
    sets: dict = field(default_factory=dict)
    progress: bool = True
    stop_after: int | None = None
    device: str = "cpu"  # harness.device: cpu | cuda | cuda:N | auto
    amp: bool = False  # bfloat16 autocast of the forward passes (CUDA only)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> TrainOptions:
        return cls(args.method, args.config, args.data, args.out, parse_sets(args.set), not args.quiet,
                   args.stop_after, args.device, args.amp)  # fmt: skip

    @property
    def out_dir(self) -> Path:
        return Path(self.out or f"runs/{self.method}/{Path(self.config).stem}")


def run_train(opts: TrainOptions) -> dict:
    from harness import device

    with device.on(device.resolve(opts.device), opts.amp):
        return _run_train(opts)


def _run_train(opts: TrainOptions) -> dict:
    from harness.config import load
    from harness.data.episodes import load_dataset
    from harness.methods import load_method
    from harness.provenance import provenance

    cls = load_method(opts.method)
    path = config_path(opts.method, opts.config)
    cfg = load(cls.config_class, path, opts.sets)
    data = load_dataset(opts.data)
    out_dir = opts.out_dir
    recorded = {
        "method": opts.method,
        "config_file": str(path),
        "config": asdict(cfg),
        "data": str(opts.data),
    }
    if opts.device != "cpu" or opts.amp:  # recorded where it is not the default
        recorded.update(device=opts.device, amp=opts.amp)
    prov = provenance(recorded, data.data_hash, getattr(cfg, "seed", None))
    t0 = time.perf_counter()
    ckpt = cls.train(data, cfg, out_dir, progress=opts.progress, provenance=prov, stop_after=opts.stop_after)
    summary = {
        "method": opts.method, "checkpoint": str(ckpt) if ckpt else None, "finished": ckpt is not None,
        "config": asdict(cfg), "data_hash": data.data_hash, "wall_seconds_this_run": time.perf_counter() - t0,
        "provenance": prov,
    }  # fmt: skip
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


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


@dataclass(frozen=True)
class Protocol:
    """How many rollouts ``harness run`` makes: replications of every caption (each one row of
    the T2M table's mean and interval) and the MModality set."""

    name: str
    reps: int
    mm_texts: int
    mm_gens: int
    description: str

    def to_dict(self) -> dict:
        return {"name": self.name, "reps": self.reps, "mm_texts": self.mm_texts, "mm_gens": self.mm_gens}


#: ``quick`` is the default: two replications of every test caption, a tenth of the paper's
#: rollouts (its intervals come from 2 replications, so they are wide). ``paper`` is the
#: HumanML3D protocol the paper follows: 20 replications and MModality over 100 texts x 30
#: generations.
PROTOCOLS = {
    "quick": Protocol("quick", 2, 0, 30, "2 replications, no MModality (default)"),
    "paper": Protocol("paper", 20, 100, 30, "20 replications, MModality 100 texts x 30 generations"),
}


@dataclass(frozen=True)
class RunOptions:
    """What ``harness run`` is asked to do. ``reps``, ``mm_texts`` and ``mm_gens`` None take the
    protocol's; the sampling settings None take the checkpoint config's."""

    method: str = "mind"
    ckpt: str | None = None
    out: str | None = None  # default runs/run/<method>
    protocol: str = "quick"
    reps: int | None = None
    evaluator: str | None = None
    #: the method's own sampling options that were given (``Method.sampling_options``)
    sampling: dict = field(default_factory=dict)
    batch: int = 128
    seed: int = 0
    max_items: int | None = None
    mm_texts: int | None = None
    mm_gens: int | None = None
    split: str = "test"
    data: str = "runs/physgt"
    rrd_rollouts: int = 16
    progress: bool = True
    device: str = "cpu"  # harness.device: cpu | cuda | cuda:N | auto
    perturb: str | None = None  # pushes, harness.rollout.perturb: "push:dv=0.5,every=2" (None: none)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RunOptions:
        return cls(
            method=args.method, ckpt=args.ckpt, out=args.out, protocol=args.protocol, reps=args.reps,
            evaluator=args.evaluator, sampling=sampling_given(args), batch=args.batch,
            seed=args.seed, max_items=args.max_items, mm_texts=args.mm_texts, mm_gens=args.mm_gens,
            split=args.split, data=args.data, progress=not args.quiet, device=args.device,
            perturb=getattr(args, "perturb", None),
        )  # fmt: skip

    @property
    def out_dir(self) -> Path:
        return Path(self.out or f"runs/run/{self.method}")

    def resolved_protocol(self) -> Protocol:
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"--protocol {self.protocol!r}: one of {', '.join(PROTOCOLS)}")
        base = PROTOCOLS[self.protocol]
        reps = base.reps if self.reps is None else self.reps
        mm_texts = base.mm_texts if self.mm_texts is None else self.mm_texts
        mm_gens = base.mm_gens if self.mm_gens is None else self.mm_gens
        if (reps, mm_texts, mm_gens) == (base.reps, base.mm_texts, base.mm_gens):
            return base
        return Protocol(f"{base.name} (modified)", reps, mm_texts, mm_gens, "")


def run_method(opts: RunOptions) -> dict:
    """Roll out the test captions (or, with ``split="val"``, the validation captions of
    ``data``) from the neutral pose, save the rollouts, evaluate them, and write
    OUT/summary.json, OUT/metrics.md and OUT/rollouts.rrd; the policy and the evaluator on
    ``opts.device``."""
    from harness import device

    with device.on(device.resolve(opts.device)):
        return _run_method(opts)


def _run_method(opts: RunOptions) -> dict:
    from evaluators.commands import run_eval
    from evaluators.evaluator import Evaluator
    from harness.io import sha256_file, sha256_path
    from harness.provenance import provenance
    from harness.rollout.loop import caption_draws, rollout
    from harness.rollout.replay import log_rollout_set
    from harness.rollout.store import load_rollouts, write_rollouts

    protocol = opts.resolved_protocol()
    if protocol.reps < 1:
        raise ValueError(f"--reps must be >= 1, got {protocol.reps}")
    if protocol.mm_texts < 0:
        raise ValueError(f"--mm-texts must be >= 0, got {protocol.mm_texts}")
    if opts.split not in ("test", "val"):
        raise ValueError(f"--split {opts.split!r}: 'test' or 'val'")
    from harness.rollout.perturb import parse_perturb

    push = parse_perturb(opts.perturb)  # a bad spec fails here, naming its field
    t0 = time.perf_counter()
    method = opts.method
    found = default_evaluator()
    ev_dir = Path(opts.evaluator) if opts.evaluator else (found.parent if found else None)
    if ev_dir is None:
        raise ValueError("no evaluator: pass --evaluator, or train one with `harness train-evaluator`")
    resolved = resolve_policy(method, opts.ckpt, opts.sampling)
    policy, ckpt_path = resolved.policy, resolved.checkpoint
    ev = Evaluator.load(ev_dir)
    # the files rolled out, by content, taken before the rollouts: what `harness sweep --reuse
    # OUT` checks before adopting this run as a sweep job's (harness/pipeline/sweep_reuse.py)
    inputs = {"checkpoint": sha256_path(ckpt_path)[:16] if ckpt_path else None,
              "evaluator": sha256_file(ev_dir / "evaluator.pt")[:16]}  # fmt: skip
    reference = None
    if opts.split == "val":
        items, reference = val_items(ev, opts.data)
    else:
        items = ev.test_items()
    if opts.max_items is not None and opts.max_items < len(items):
        keep = np.sort(
            np.random.default_rng([opts.seed, 5]).choice(len(items), opts.max_items, replace=False)
        )
        items = [items[i] for i in keep]
    recorded = {k: v for k, v in asdict(opts).items() if k not in ("progress", "rrd_rollouts")}
    if opts.device == "cpu":  # recorded where it is not the default
        recorded.pop("device")
    if push is None:  # likewise: a run without pushes records what it always did
        recorded.pop("perturb")
    else:
        recorded["perturb"] = push.to_dict()
    recorded.update(checkpoint=str(ckpt_path) if ckpt_path else None, evaluator=str(ev_dir), protocol=protocol.to_dict(),
                    data=opts.data if opts.split == "val" else None)  # fmt: skip
    prov = provenance(recorded, policy.checkpoint.get("data_hash"), opts.seed)
    rolls = rollout(policy, caption_draws(items, protocol.reps, opts.seed), batch=opts.batch, seed=opts.seed,
                    progress=opts.progress, perturb=push)  # fmt: skip
    if protocol.mm_texts > 0:
        pick = np.random.default_rng([opts.seed, 11]).choice(len(items), min(protocol.mm_texts, len(items)),
                                                              replace=False)  # fmt: skip
        chosen = caption_draws([items[i] for i in np.sort(pick)], 1, opts.seed + 1)[0]
        rolls += rollout(policy, [chosen] * protocol.mm_gens, batch=opts.batch, seed=opts.seed, group="mmodality",
                         progress=opts.progress, perturb=push)  # fmt: skip
    out_dir = opts.out_dir
    write_rollouts(out_dir, rolls, {
        "method": method, "label": resolved.label, "checkpoint": str(ckpt_path) if ckpt_path else None, "config": policy.checkpoint.get("config"),
        "data_hash": policy.checkpoint.get("data_hash"), "sampling": dict(policy.options), "provenance": prov,
        "split": opts.split, "protocol": protocol.to_dict(),
    })  # fmt: skip
    rollout_seconds = time.perf_counter() - t0
    summary = run_eval(out_dir, ev_dir, out_dir, opts.seed, opts.progress, reference=reference,
                       protocol=protocol.to_dict())  # fmt: skip
    summary["rrd"] = str(
        log_rollout_set(load_rollouts(out_dir), out_dir / "rollouts.rrd", limit=opts.rrd_rollouts)
    )
    summary["split"] = opts.split
    summary["sampling"] = dict(policy.options)  # every option in force, defaults filled in
    summary["checkpoint"] = str(ckpt_path) if ckpt_path else None
    if ckpt_path is not None and policy.checkpoint.get("history") is not None:
        from harness.budget import of_checkpoint

        summary["budget"] = of_checkpoint(policy.checkpoint)  # what the rolled-out model's training cost
    summary["rollout_seconds"] = rollout_seconds
    # all envs' simulated time: with rollout_seconds, the real-time factor of the whole run
    summary["simulated_seconds"] = sum(len(r.states) for r in rolls) / 30.0
    summary["wall_seconds"] = time.perf_counter() - t0
    summary["provenance"] = prov
    summary["inputs"] = inputs
    if push is not None:
        summary["perturb"] = {**push.to_dict(), "pushes": sum(len(r.pushes or []) for r in rolls)}
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def run_replay(rollouts: str, out: str, limit: int, rep: int, group: str) -> Path:
    from harness.rollout.replay import log_rollout_set
    from harness.rollout.store import load_rollouts

    return log_rollout_set(load_rollouts(rollouts), out, limit=limit, group=group, rep=rep)


def _train_main(args: argparse.Namespace) -> int:
    torch_threads()
    summary = run_train(TrainOptions.from_args(args))
    print_json(summary, ("method", "checkpoint", "data_hash", "wall_seconds_this_run"))
    return 0


def _run_main(args: argparse.Namespace) -> int:
    torch_threads()
    summary = run_method(RunOptions.from_args(args))
    print_json(
        summary, ("method", "protocol", "sampling", "metrics", "physics", "fall_rate", "rrd", "wall_seconds")
    )
    return 0


def _replay_main(args: argparse.Namespace) -> int:
    print(run_replay(args.rollouts, args.out, args.limit, args.rep, args.group))
    return 0


def add_parsers(sub, argv: list[str] | None = None) -> None:
    from harness.methods import method_help

    tr = sub.add_parser(
        "train",
        help="train a method (behaviour cloning on the Phys-GT dataset)",
        description="Train a method plugin (entry-point group harness.methods) with a config from "
        "configs/<method>/<name>.toml (or a TOML path) and --set overrides. Checkpoints go to OUT "
        "(default runs/<method>/<config>); an interrupted run resumes from OUT/last.pt.",
    )
    tr.add_argument("--method", default="mind", help=method_help())
    tr.add_argument("--config", default="cpu", help="cpu | paper | FILE.toml (default cpu)")
    tr.add_argument("--data", default="runs/physgt", metavar="DIR", help="dataset (default runs/physgt)")
    tr.add_argument("--out", metavar="DIR", help="checkpoint directory (default runs/<method>/<config>)")
    tr.add_argument("--set", action="append", metavar="KEY=VALUE", help="config override (repeatable)")
    tr.add_argument(
        "--stop-after", type=positive_int, metavar="N",
        help="stop at joint iteration N with a resume point (preemptible jobs); rerun to continue",
    )  # fmt: skip
    add_device_argument(tr)
    tr.add_argument("--amp", action="store_true", help="mixed precision (bfloat16 forward passes; CUDA only)")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(func=_train_main)

    run = sub.add_parser(
        "run",
        help="roll out a trained method on the test captions and compute every metric",
        description="Every Phys-GT test episode's caption (one drawn per replication) is rolled out "
        "in physics from the neutral standing pose for the length of its clip. Writes OUT/rollouts "
        "(states, body positions, qpos, table), OUT/summary.json (method, protocol, metrics with mean "
        "and 95% CI, physics, fall_rate with falls and rollouts by family, rrd), OUT/metrics.md and "
        "OUT/rollouts.rrd (rerun, with captions). Without --ckpt / --evaluator it uses runs/<method>/cpu "
        "and runs/evaluator, else the small checkpoints shipped in checkpoints/. Protocols: "
        + "; ".join(f"{p.name}: {p.description}" for p in PROTOCOLS.values()) + ".",
    )  # fmt: skip
    run.add_argument("--method", default="mind", help=method_help())
    run.add_argument("--ckpt", metavar="PATH", help="checkpoint (model.pt or its directory)")
    run.add_argument("--evaluator", metavar="DIR3", help="trained evaluator directory")
    run.add_argument("--out", metavar="DIR", help="output directory (default runs/run/<method>)")
    run.add_argument(
        "--protocol", choices=tuple(PROTOCOLS), default="quick",
        help="quick (default): 2 replications; paper: the paper's 20 replications and MModality",
    )  # fmt: skip
    run.add_argument(
        "--reps",
        type=positive_int,
        help="replications for the CIs (default: the protocol's, quick 2, paper 20)",
    )
    run.add_argument(
        "--split", choices=("test", "val"), default="test",
        help="test: the evaluator's Phys-GT test captions (the reported numbers); val: the validation "
        "captions of --data, with their Phys-GT as the FID reference, for choosing settings",
    )  # fmt: skip
    run.add_argument(
        "--data", default="runs/physgt", metavar="DIR",
        help="dataset of a --split val run (default runs/physgt; must be the evaluator's)",
    )  # fmt: skip
    run.add_argument("--batch", type=positive_int, default=128, help="parallel environments (default 128)")
    run.add_argument("--seed", type=int, default=0, help="seed of captions and sampling (default 0)")
    run.add_argument("--max-items", type=positive_int, metavar="N", help="only N test captions (quick runs)")
    run.add_argument(
        "--mm-texts", type=non_negative_int, metavar="N",
        help="MModality texts (default: the protocol's, quick 0 = skip, paper 100)",
    )  # fmt: skip
    run.add_argument(
        "--mm-gens", type=positive_int, metavar="N", help="generations per MModality text (default 30)"
    )
    add_device_argument(run)
    run.add_argument(
        "--perturb", metavar="SPEC",
        help="push every episode: 'push:dv=M_S,every=S' (or its JSON), random horizontal pushes of dv m/s "
        "on the root, one per EVERY s, drawn from (seed, rep, item): the same for every method (docs/evaluation.md)",
    )  # fmt: skip
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    add_sampling_flags(run, argv)
    run.set_defaults(func=_run_main)

    rp = sub.add_parser("replay", help="write saved rollouts to a rerun recording with their captions")
    rp.add_argument("--rollouts", required=True, metavar="DIR", help="rollout directory")
    rp.add_argument("--out", required=True, metavar="FILE.rrd", help="recording to write")
    rp.add_argument("--limit", type=positive_int, default=16, help="rollouts side by side (default 16)")
    rp.add_argument("--rep", type=int, default=0, help="which replication (default 0)")
    rp.add_argument("--group", default="main", choices=("main", "mmodality"), help="rollout group")
    rp.set_defaults(func=_replay_main)
