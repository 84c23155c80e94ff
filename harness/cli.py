"""The ``harness`` command line: each command's parser is built beside the command itself."""

from __future__ import annotations

import argparse
import os
import sys

# MuJoCo chooses its OpenGL backend when it is imported: without a display, offscreen
# rendering (harness render) needs EGL
if "DISPLAY" not in os.environ:
    os.environ.setdefault("MUJOCO_GL", "egl")

EPILOG = """\
examples:
  harness reproduce                         the whole default pipeline into runs/ (cached, resumable)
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
  harness train --method mind --config cpu  train MIND on runs/physgt (about 2 h of one thread)
  harness run --method mind                 roll out the test captions, metrics, rerun recording
  harness run --method mind --protocol paper
                                            the same with the paper's 20 replications and MModality
  harness run --method mind --split val --guidance 3.5 --out runs/val35
                                            the same on the val captions (to choose settings)
  harness generate --text "a person waves with the right hand" --seconds 5
                                            a caption of your own, recorded and judged
  harness generate --text "a person walks forward" --text "a person waves" --at 3 --seconds 6
                                            a caption sequence (the body is not reset)
  harness vocabulary --data runs/physgt     the train captions generate --snap reads yours as
  harness sweep configs/sweeps/mind_ablation.toml --profile cpu
                                            train and roll out the ablation's cells (cached)
  harness tables configs/sweeps/*.toml --profile cpu
                                            the paper's tables from the cells' summaries
  harness tune configs/tuning/val.toml --jobs 2
                                            every method's open settings chosen on val, one rule
  harness replay --rollouts runs/run/mind --out mind.rrd
  harness render --rollouts runs/run/mind --out mind.png --families walk_forward,wave_one_hand
                                            a picture strip of saved rollouts
  rerun runs/check/rollout.rrd              replay a recording
"""


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; ``argv`` (the command line to parse) picks the method whose own
    sampling options ``harness run`` lists."""
    from evaluators import commands as evaluator_commands
    from harness import generate, method_commands, snap, tracker_commands
    from harness.expert import commands as expert_commands
    from harness.motion import commands as motion_commands
    from harness.pipeline import reproduce, sweep, tables, tune
    from harness.rollout import render, sim_commands

    parser = argparse.ArgumentParser(
        prog="harness",
        description="Benchmark harness for text-driven, physics-based humanoid control "
        "(MIND, PDP, UniPhys, CLoSD) on a shared MuJoCo SMPL humanoid.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    reproduce.add_parser(sub)
    sim_commands.add_parser(sub)
    motion_commands.add_parser(sub)
    expert_commands.add_parser(sub)
    evaluator_commands.add_parsers(sub)
    method_commands.add_parsers(sub, argv)
    generate.add_parser(sub, argv)
    snap.add_parser(sub)
    sweep.add_parser(sub)
    tables.add_parser(sub)
    tune.add_parser(sub)
    render.add_parser(sub)
    tracker_commands.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from harness.provenance import set_command

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    set_command(argv)
    try:
        return args.func(args)
    except ValueError as err:  # bad input: a message, not a traceback
        parser.exit(2, f"harness: error: {err}\n")
    except KeyboardInterrupt:
        parser.exit(130, "harness: interrupted (nothing half-written was kept)\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
