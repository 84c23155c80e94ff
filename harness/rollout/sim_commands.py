"""``harness sim check`` and ``harness sim xml``: their parser and handlers."""

from __future__ import annotations

import argparse
import sys

from harness.cli_args import positive_int, print_json


def _check(args: argparse.Namespace) -> int:
    from harness.rollout.sim_check import run_check

    summary = run_check(
        args.out, seconds=args.seconds, num_envs=args.envs,
        action_noise=args.action_noise, seed=args.seed, progress=not args.quiet,
    )  # fmt: skip
    print_json(summary)
    bad = any(summary["fallen"]) or any(summary["unstable"])
    return 1 if bad else 0


def _xml(args: argparse.Namespace) -> int:
    from harness.sim.model import SimConfig, humanoid_xml

    sys.stdout.write(humanoid_xml(SimConfig()))
    return 0


def add_parser(sub) -> None:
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
    check.add_argument("--envs", type=positive_int, default=1, help="parallel environments (default 1)")
    check.add_argument(
        "--action-noise", type=float, default=0.0, metavar="RAD",
        help="std of Gaussian noise added to the PD targets each step (default 0)",
    )  # fmt: skip
    check.add_argument("--seed", type=int, default=0, help="seed of the action noise (default 0)")
    check.add_argument("--quiet", action="store_true", help="no progress bar")
    check.set_defaults(func=_check)

    xml = sim_sub.add_parser("xml", help="print the generated MJCF model")
    xml.set_defaults(func=_xml)
