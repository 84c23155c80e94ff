"""The ``harness`` command line."""

from __future__ import annotations

import argparse
import json
import sys

EPILOG = """\
examples:
  harness sim check --out runs/check        stand 3 s in the neutral pose, write rollout.rrd
  harness sim xml > humanoid.xml            print the generated MuJoCo model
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
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        parser.exit(2, f"harness: error: {err}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
