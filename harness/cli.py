"""The ``harness`` command line."""

from __future__ import annotations

import argparse
import json
import sys

EPILOG = """\
examples:
  harness sim check --out runs/check        stand 3 s in the neutral pose, write rollout.rrd
  harness sim xml > humanoid.xml            print the generated MuJoCo model
  harness data --source procedural --out runs/motions
                                            build the built-in motion library (cached)
  harness data --source humanml3d --humanml3d H3D --amass AMASS --out runs/h3d
                                            convert HumanML3D + AMASS
  harness data show runs/motions --clips 8 --out runs/motions.rrd
  harness collect --motions runs/motions --out runs/physgt
                                            track the library in physics (Phys-GT dataset)
  harness train-evaluator --data runs/physgt --out runs/evaluator
                                            train the contrastive text-state evaluator
  harness eval --rollouts DIR --evaluator runs/evaluator
                                            T2M + physics metrics of saved rollouts
  harness train --method mind --config cpu  train MIND on runs/physgt (about 30 min on 2 cores)
  harness run --method mind                 roll out the test captions, metrics, rerun recording
  harness run --method mind --split val --guidance 3.5 --out runs/val35
                                            the same on the val captions (to choose settings)
  harness replay --rollouts runs/run/mind --out mind.rrd
  rerun runs/check/rollout.rrd              replay a recording
"""


def _sim_check(args: argparse.Namespace) -> int:
    from harness.sim.check import run_check

    summary = run_check(
        args.out, seconds=args.seconds, num_envs=args.envs,
        action_noise=args.action_noise, seed=args.seed, progress=not args.quiet,
    )  # fmt: skip
    shown = {k: v for k, v in summary.items() if k != "provenance"}
    print(json.dumps(shown, indent=2))
    bad = any(summary["fallen"]) or any(summary["unstable"])
    return 1 if bad else 0


def _summary_view(summary: dict) -> dict:
    hidden = ("provenance", "family_names", "zmp_inside_by_family", "clips_by_family", "clips_by_split_and_family",
              "max_hinge_speed_by_family")
    view = {k: v for k, v in summary.items() if k not in hidden}
    if "skipped" in view:
        view["skipped"] = {k: v for k, v in view["skipped"].items() if k != "items"}
    return view


def _data(args: argparse.Namespace) -> int:
    from harness.motion import commands

    if args.data_command == "show":
        path = commands.show(args.library, args.out, args.clips, args.split, args.seed)
        print(f"wrote {path} ({args.clips} clips); replay with: rerun {path}")
        return 0
    if args.source is None or args.out is None:
        raise ValueError(
            "harness data needs --source {procedural,humanml3d} and --out DIR (or: harness data show DIR)"
        )
    if args.source == "procedural":
        summary, reused = commands.build_procedural(
            args.out, args.seed, args.clips, args.workers, not args.no_mirror, not args.quiet, args.force
        )
        if reused:
            print(f"{args.out}: up to date (config hash {summary['config_hash']}), nothing to do")
    else:
        if not args.humanml3d or not args.amass:
            raise ValueError("--source humanml3d needs --humanml3d PATH and --amass PATH")
        summary = commands.build_humanml3d(
            args.out, args.humanml3d, args.amass, args.strict, args.workers, not args.quiet
        )
    print(json.dumps(_summary_view(summary), indent=2))
    return 0


def _parse_sets(items: list[str]) -> dict:
    """``key=value`` overrides; values parsed as JSON when they can be (numbers, booleans)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def _collect(args: argparse.Namespace) -> int:
    # one BLAS thread per process: the worker processes already use every core
    import os

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from harness.expert.commands import run_collect

    summary = run_collect(
        args.motions, args.out, workers=args.workers, noisy=args.noisy, noise_std=args.noise_std, seed=args.seed,
        expert=args.expert, expert_config=_parse_sets(args.set), limit=args.clips, progress=not args.quiet,
        families=args.families.split(",") if args.families else None, per_family=args.per_family, split=args.split,
        retries=[] if args.no_retries else [_parse_sets(r.split(",")) for r in args.retry] if args.retry else None,
        rewind=args.rewind, max_attempts=args.max_attempts, dagger_checkpoints=args.dagger_ckpt,
        dagger_method=args.dagger_method, dagger_share=args.dagger_share, dagger_segment=args.dagger_segment,
        dagger_max_attempts=args.dagger_attempts, dagger_keep_prefix=args.dagger_keep_prefix, base=args.base,
    )  # fmt: skip
    print(json.dumps({k: v for k, v in summary.items() if k != "provenance"}, indent=2))
    return 0


def _torch_threads() -> None:
    # every core this process may run on for its matrix products (torch's default may count
    # only one), unless OMP_NUM_THREADS says otherwise (several jobs sharing the cores)
    import os

    import torch

    cores = max(1, len(os.sched_getaffinity(0)))
    want = os.environ.get("OMP_NUM_THREADS", "")
    torch.set_num_threads(int(want) if want.isdigit() and int(want) > 0 else cores)


def _train_evaluator(args: argparse.Namespace) -> int:
    _torch_threads()
    from evaluators.commands import run_train_evaluator

    summary = run_train_evaluator(
        args.data, args.out, args.config, _parse_sets(args.set), args.reps, args.restart, not args.quiet
    )
    view = {
        k: summary[k]
        for k in (
            "data_hash",
            "episodes",
            "selected_epoch",
            "phys_gt_test",
            "random_pairing_top1",
            "train_seconds",
        )
    }
    print(json.dumps(view, indent=2))
    return 0


def _eval(args: argparse.Namespace) -> int:
    _torch_threads()
    from evaluators.commands import run_eval, run_physgt_eval

    if args.physgt is not None:
        if args.evaluator is not None:
            raise ValueError("--physgt computes physics metrics only; drop --evaluator (its Phys-GT "
                             "T2M row is in the evaluator's summary.json)")  # fmt: skip
        summary = run_physgt_eval(args.physgt, args.split, args.out, not args.quiet)
    else:
        summary = run_eval(args.rollouts, args.evaluator, args.out, args.seed, not args.quiet)
    print(json.dumps({k: v for k, v in summary.items() if k != "provenance"}, indent=2))
    return 0


def _train(args: argparse.Namespace) -> int:
    _torch_threads()
    from harness.method_commands import run_train

    summary = run_train(
        args.method, args.config, args.data, args.out, _parse_sets(args.set), not args.quiet, args.stop_after
    )
    print(
        json.dumps(
            {k: summary[k] for k in ("method", "checkpoint", "data_hash", "wall_seconds_this_run")}, indent=2
        )
    )
    return 0


def _run(args: argparse.Namespace) -> int:
    _torch_threads()
    from harness.method_commands import run_method

    summary = run_method(
        args.method, args.ckpt, args.out or f"runs/run/{args.method}", args.reps, args.evaluator, args.guidance,
        args.batch, args.seed, args.max_items, args.mm_texts, args.mm_gens, progress=not args.quiet,
        action_guidance=args.action_guidance, split=args.split, data=args.data, sample_steps=args.sample_steps,
        execute=args.execute, temperature=args.temperature, overlap=args.overlap,
    )  # fmt: skip
    view = {
        k: summary[k]
        for k in ("method", "metrics", "physics", "fall_rate", "rrd", "wall_seconds")
        if k in summary
    }
    print(json.dumps(view, indent=2))
    return 0


def _replay(args: argparse.Namespace) -> int:
    from harness.method_commands import run_replay

    print(run_replay(args.rollouts, args.out, args.limit, args.rep, args.group))
    return 0


def _sim_xml(args: argparse.Namespace) -> int:
    from harness.sim.model import SimConfig, humanoid_xml

    sys.stdout.write(humanoid_xml(SimConfig()))
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="harness",
        description="Benchmark harness for text-driven, physics-based humanoid control "
        "(MIND, PDP, UniPhys, CLoSD) on a shared MuJoCo SMPL humanoid.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("sim", help="the simulated humanoid: checks and model export")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True, metavar="SUBCOMMAND")
    check = sim_sub.add_parser(
        "check",
        help="hold the neutral pose under PD control, write rollout.rrd and summary.json",
        description="Reset to the standardised neutral standing pose, hold the neutral "
        "PD targets, and write DIR/rollout.rrd (rerun) and DIR/summary.json (state/action "
        "dims, rates, mass, speed, penetration, falls). Exits 1 if any env fell or "
        "became unstable.",
    )
    check.add_argument("--out", required=True, metavar="DIR", help="output directory")
    check.add_argument("--seconds", type=float, default=3.0, help="simulated seconds (default 3)")
    check.add_argument("--envs", type=_positive_int, default=1, help="parallel environments (default 1)")
    check.add_argument(
        "--action-noise", type=float, default=0.0, metavar="RAD",
        help="std of Gaussian noise added to the PD targets each step (default 0)",
    )  # fmt: skip
    check.add_argument("--seed", type=int, default=0, help="seed of the action noise (default 0)")
    check.add_argument("--quiet", action="store_true", help="no progress bar")
    check.set_defaults(func=_sim_check)

    xml = sim_sub.add_parser("xml", help="print the generated MJCF model")
    xml.set_defaults(func=_sim_xml)

    data = sub.add_parser(
        "data",
        help="build a text-annotated motion library (procedural or HumanML3D + AMASS), or show one",
        description="Build a motion library in DIR: qpos.npy, clips.parquet, manifest.json and "
        "summary.json (clips, families, captions, splits, foot skate, penetration, ZMP support). "
        "The procedural library is deterministic from --seed and cached: re-running with the "
        "same config does nothing. `harness data show DIR` logs clips to rerun.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    data.add_argument("--source", choices=("procedural", "humanml3d"), help="where the motions come from")
    data.add_argument("--out", metavar="DIR", help="library directory to write")
    data.add_argument("--seed", type=int, default=0, help="generator seed (procedural; default 0)")
    data.add_argument(
        "--clips",
        type=_positive_int,
        default=2000,
        help="procedural source clips before mirroring (default 2000)",
    )
    data.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    data.add_argument("--no-mirror", action="store_true", help="procedural: do not add left/right mirrors")
    data.add_argument("--force", action="store_true", help="procedural: regenerate even if DIR is up to date")
    data.add_argument("--humanml3d", metavar="PATH", help="HumanML3D directory (texts/, splits, index.csv)")
    data.add_argument("--amass", metavar="PATH", help="AMASS root holding the .npz files index.csv points at")
    data.add_argument(
        "--strict", action="store_true", help="humanml3d: stop at the first bad item instead of skipping it"
    )
    data.add_argument("--quiet", action="store_true", help="no progress bar")
    data.set_defaults(func=_data, data_command=None)
    data_sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    show = data_sub.add_parser("show", help="log clips of a library to a rerun .rrd file with their captions")
    show.add_argument("library", metavar="DIR", help="library directory")
    show.add_argument("--clips", type=_positive_int, default=8, help="how many clips (default 8)")
    show.add_argument("--out", required=True, metavar="FILE.rrd", help="recording to write")
    show.add_argument("--split", choices=("train", "val", "test"), help="only clips of this split")
    show.add_argument("--seed", type=int, default=0, help="which clips are drawn (default 0)")

    col = sub.add_parser(
        "collect",
        help="track a motion library in physics: the state-action-text dataset (Phys-GT)",
        description="Roll out every clip of a motion library with the tracking expert: one clean "
        "rollout (Phys-GT) and K noisy ones per clip (noise on the executed PD targets, the clean "
        "action recorded). Finished episodes are kept on disk, so an interrupted run resumes where "
        "it stopped; the consolidated dataset (states/actions/body positions as .npy, episodes.parquet, "
        "stats.json, manifest.json) and summary.json are written at the end.",
    )
    col.add_argument("--motions", required=True, metavar="DIR", help="motion library (from `harness data`)")
    col.add_argument("--out", required=True, metavar="DIR2", help="dataset directory")
    col.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    col.add_argument("--noisy", type=int, default=2, metavar="K", help="noisy rollouts per clip (default 2)")
    col.add_argument(
        "--noise-std", type=float, default=0.01, metavar="RAD", help="action noise std (default 0.01 rad)"
    )
    col.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    col.add_argument(
        "--expert", default="id_tracker", help="expert plugin (entry-point group harness.experts)"
    )
    col.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="expert config override (repeatable)"
    )
    col.add_argument(
        "--retry",
        action="append",
        metavar="KEY=VALUE[,KEY=VALUE]",
        help="expert config override to roll a failed episode out again with (repeatable, tried in "
        "order); replaces the expert's default retries (id_tracker: eight gain sets, see README)",
    )
    col.add_argument("--no-retries", action="store_true", help="one attempt per episode")
    col.add_argument(
        "--rewind",
        type=int,
        default=None,
        metavar="FRAMES",
        help="after a failure, back up to a checkpoint FRAMES..2 FRAMES frames before it and go on with "
        "the next retry config; 0: start over from frame 0 (default: the expert's; id_tracker: see README)",
    )
    col.add_argument(
        "--max-attempts",
        type=int,
        default=None,
        metavar="N",
        help="rollouts per episode at most, the first included; 0: one per expert config "
        "(default: the expert's)",
    )
    col.add_argument(
        "--clips", type=_positive_int, default=None, metavar="N", help="only the first N clips (quick runs)"
    )
    col.add_argument(
        "--families", metavar="F1,F2", help="only clips of these families (quick runs of an expert change)"
    )
    col.add_argument(
        "--per-family",
        type=_positive_int,
        metavar="N",
        help="only N clips of each family, spread evenly over it in library order",
    )
    col.add_argument("--split", choices=("train", "val", "test"), help="only clips of this split")
    col.add_argument(
        "--dagger-ckpt",
        action="append",
        metavar="PATH",
        help="DAgger round (repeatable, in order): one more episode per train clip, <clip>_d<j>, in which "
        "the policy of the j-th checkpoint drives segments of the rollout and the expert's action is "
        "recorded at every frame (README, DAgger data)",
    )
    col.add_argument(
        "--base",
        metavar="DIR",
        help="a finished collection of the same job with fewer DAgger rounds (e.g. the one without "
        "--dagger-ckpt): its episodes are hard-linked into --out, only the new rounds are collected",
    )
    col.add_argument("--dagger-method", default="mind", help="method of --dagger-ckpt (default mind)")
    col.add_argument(
        "--dagger-share",
        type=float,
        default=0.25,
        metavar="P",
        help="probability that the policy drives a segment (default 0.25)",
    )
    col.add_argument(
        "--dagger-segment", type=int, default=8, metavar="FRAMES", help="frames per segment (default 8)"
    )
    col.add_argument(
        "--dagger-attempts",
        type=int,
        default=4,
        metavar="N",
        help="rollouts per DAgger episode at most (default 4)",
    )
    col.add_argument(
        "--dagger-keep-prefix",
        type=int,
        default=0,
        metavar="FRAMES",
        help="keep a DAgger episode the expert cannot save up to FRAMES frames before its failure "
        "(its rows are DAgger labels too; kept if 32 rows or more remain); default 0: dropped",
    )
    col.add_argument("--quiet", action="store_true", help="no progress bar")
    col.set_defaults(func=_collect)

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
        "--reps", type=_positive_int, default=20, help="test replications for the CIs (default 20)"
    )
    tev.add_argument(
        "--restart", action="store_true", help="ignore an interrupted run in DIR3 and start over"
    )
    tev.add_argument("--quiet", action="store_true", help="no progress bar")
    tev.set_defaults(func=_train_evaluator)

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
        "--out",
        metavar="DIR",
        help="where to write summary.json and metrics.md (default the rollout directory, or DATA/physics_SPLIT)",
    )
    ev.add_argument("--seed", type=int, default=0, help="seed of the metric shuffles (default 0)")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(func=_eval)

    tr = sub.add_parser(
        "train",
        help="train a method (behaviour cloning on the Phys-GT dataset)",
        description="Train a method plugin (entry-point group harness.methods) with a config from "
        "configs/<method>/<name>.toml (or a TOML path) and --set overrides. Checkpoints go to OUT "
        "(default runs/<method>/<config>); an interrupted run resumes from OUT/last.pt.",
    )
    tr.add_argument("--method", default="mind", help="method name (default mind)")
    tr.add_argument("--config", default="cpu", help="cpu | paper | FILE.toml (default cpu)")
    tr.add_argument("--data", default="runs/physgt", metavar="DIR", help="dataset (default runs/physgt)")
    tr.add_argument("--out", metavar="DIR", help="checkpoint directory (default runs/<method>/<config>)")
    tr.add_argument("--set", action="append", metavar="KEY=VALUE", help="config override (repeatable)")
    tr.add_argument(
        "--stop-after", type=_positive_int, metavar="N",
        help="stop at joint iteration N with a resume point (preemptible jobs); rerun to continue",
    )  # fmt: skip
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(func=_train)

    run = sub.add_parser(
        "run",
        help="roll out a trained method on the test captions and compute every metric",
        description="Every Phys-GT test episode's caption (one drawn per replication) is rolled out "
        "in physics from the neutral standing pose for the length of its clip. Writes OUT/rollouts "
        "(states, body positions, qpos, table), OUT/summary.json (method, metrics with mean and 95% "
        "CI, physics, fall_rate, rrd), OUT/metrics.md and OUT/rollouts.rrd (rerun, with captions). "
        "Without --ckpt / --evaluator it uses runs/<method>/cpu and runs/evaluator, else the small "
        "checkpoints shipped in checkpoints/.",
    )
    run.add_argument("--method", default="mind", help="method name (default mind)")
    run.add_argument("--ckpt", metavar="PATH", help="checkpoint (model.pt or its directory)")
    run.add_argument("--evaluator", metavar="DIR3", help="trained evaluator directory")
    run.add_argument("--out", metavar="DIR", help="output directory (default runs/run/<method>)")
    run.add_argument(
        "--reps", type=_positive_int, default=5, help="replications for the CIs (default 5; paper 20)"
    )
    run.add_argument(
        "--guidance", type=float,
        help="classifier-free guidance scale (default: the config's); 0 masks the text everywhere",
    )  # fmt: skip
    run.add_argument(
        "--action-guidance", type=float, metavar="W",
        help="guidance scale of the action model only, where a method has one (MIND's ADiT; default: "
        "the config's action_guidance, else --guidance)",
    )  # fmt: skip
    run.add_argument(
        "--sample-steps", type=_positive_int, metavar="N",
        help="diffusion sampling (DDIM) steps, where a method has them (default: the config's)",
    )  # fmt: skip
    run.add_argument(
        "--execute", type=_positive_int, metavar="N",
        help="actions of each predicted chunk executed before the policy is asked again, where a "
        "method predicts chunks (MIND; default: the config's, else the whole chunk)",
    )  # fmt: skip
    run.add_argument(
        "--overlap", type=_non_negative_int, metavar="N",
        help="leading actions of each new chunk fixed to those the previous chunk predicted but did not "
        "execute, the rest sampled to agree with them (MIND, inpainting; needs --execute + N <= chunk; "
        "default: the config's, 0 = independent chunks)",
    )  # fmt: skip
    run.add_argument(
        "--temperature", type=_non_negative_float, metavar="T",
        help="std of the noise diffusion sampling starts from, where a method samples by diffusion "
        "(MIND; default: the config's, 1 = the trained distribution; 0 = deterministic)",
    )  # fmt: skip
    run.add_argument(
        "--split", choices=("test", "val"), default="test",
        help="test: the evaluator's Phys-GT test captions (the reported numbers); val: the validation "
        "captions of --data, with their Phys-GT as the FID reference, for choosing inference settings",
    )  # fmt: skip
    run.add_argument(
        "--data", default="runs/physgt", metavar="DIR",
        help="dataset of a --split val run (default runs/physgt; must be the evaluator's)",
    )  # fmt: skip
    run.add_argument("--batch", type=_positive_int, default=64, help="parallel environments (default 64)")
    run.add_argument("--seed", type=int, default=0, help="seed of captions and sampling (default 0)")
    run.add_argument("--max-items", type=_positive_int, metavar="N", help="only N test captions (quick runs)")
    run.add_argument(
        "--mm-texts", type=int, default=0, metavar="N", help="MModality texts (default 0: skip; paper 100)"
    )
    run.add_argument(
        "--mm-gens", type=_positive_int, default=30, metavar="N", help="generations per MModality text (30)"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)

    rp = sub.add_parser("replay", help="write saved rollouts to a rerun recording with their captions")
    rp.add_argument("--rollouts", required=True, metavar="DIR", help="rollout directory")
    rp.add_argument("--out", required=True, metavar="FILE.rrd", help="recording to write")
    rp.add_argument("--limit", type=_positive_int, default=16, help="rollouts side by side (default 16)")
    rp.add_argument("--rep", type=int, default=0, help="which replication (default 0)")
    rp.add_argument("--group", default="main", choices=("main", "mmodality"), help="rollout group")
    rp.set_defaults(func=_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    from harness.provenance import set_command

    parser = build_parser()
    args = parser.parse_args(argv)
    set_command(sys.argv[1:] if argv is None else argv)
    try:
        return args.func(args)
    except ValueError as err:  # bad input: a message, not a traceback
        parser.exit(2, f"harness: error: {err}\n")
    except KeyboardInterrupt:
        parser.exit(130, "harness: interrupted (nothing half-written was kept)\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
