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
    hidden = ("provenance", "family_names", "zmp_inside_by_family", "clips_by_family")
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
    )  # fmt: skip
    print(json.dumps({k: v for k, v in summary.items() if k != "provenance"}, indent=2))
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
        "--clips", type=_positive_int, default=None, metavar="N", help="only the first N clips (quick runs)"
    )
    col.add_argument("--quiet", action="store_true", help="no progress bar")
    col.set_defaults(func=_collect)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # bad input: a message, not a traceback
        parser.exit(2, f"harness: error: {err}\n")
    except KeyboardInterrupt:
        parser.exit(130, "harness: interrupted (nothing half-written was kept)\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
