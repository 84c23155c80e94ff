"""``harness data``: build a motion library (procedural or HumanML3D + AMASS) and show it."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from harness.cli_args import positive_int, print_json
from harness.motion.clip import MotionClip


def build_procedural(
    out: str | Path, seed: int, clips: int, workers: int, mirror: bool, progress: bool, force: bool
):
    from harness.motion.library import LibraryConfig, build_procedural_library

    if clips < 1:
        raise ValueError(f"--clips must be >= 1, got {clips}")
    cfg = LibraryConfig(seed=seed, clips=clips, mirror=mirror)
    return build_procedural_library(out, cfg, workers=workers, progress=progress, force=force)


def build_humanml3d(out: str | Path, humanml3d: str, amass: str, strict: bool, workers: int, progress: bool):
    """Load HumanML3D + AMASS, measure the clips and write them as a library."""
    from harness.motion.humanml3d import load_humanml3d
    from harness.motion.library import summarise
    from harness.motion.quality import ClipMeter
    from harness.motion.store import write_library
    from harness.provenance import provenance
    from harness.sim.model import build_model

    t0 = time.perf_counter()
    result = load_humanml3d(humanml3d, amass, strict=strict, progress=progress)
    if not result.clips:
        raise ValueError(f"{humanml3d}: no usable clip (skipped: {result.skipped_counts()})")
    meter = ClipMeter(build_model())
    measures = [meter.measure(c) for c in result.clips]
    summary = summarise(result.clips, measures, mirror=False)  # M ids are explicit clips here
    summary["skipped"] = {"total": len(result.skipped), "by_reason": result.skipped_counts(),
                          "items": result.skipped[:200]}  # fmt: skip
    summary["generation_seconds"] = round(time.perf_counter() - t0, 2)
    config = {"source": "humanml3d", "humanml3d": str(Path(humanml3d).resolve()),
              "amass": str(Path(amass).resolve()), "strict": strict}  # fmt: skip
    summary["provenance"] = provenance(config)
    manifest = {"source": "humanml3d", "config": config, "config_hash": None, "mirror": False}
    manifest = write_library(out, result.clips, manifest, summary)
    summary["data_hash"] = manifest["data_hash"]
    return summary


def show(lib_dir: str | Path, out: str | Path, clips: int, split: str | None, seed: int) -> Path:
    """Log ``clips`` clips of a library (random with ``seed``) to a rerun recording."""
    from harness.motion.kinematics import Kinematics
    from harness.motion.store import load_library
    from harness.sim import rotations as rot
    from harness.sim.model import build_model
    from harness.viz.rerun_log import log_rollouts

    if clips < 1:
        raise ValueError(f"--clips must be >= 1, got {clips}")
    library = load_library(lib_dir, splits=(split,) if split else None)
    if not library:
        raise ValueError(f"{lib_dir}: no clips" + (f" in split {split!r}" if split else ""))
    rng = np.random.default_rng(seed)
    chosen: list[MotionClip] = [
        library[i] for i in sorted(rng.choice(len(library), min(clips, len(library)), replace=False))
    ]
    kin = Kinematics(build_model())
    n = max(c.num_frames for c in chosen)
    pos = np.zeros((len(chosen), n, 24, 3))
    quat = np.zeros((len(chosen), n, 24, 4))
    for i, c in enumerate(chosen):
        p, m = kin.forward(c.root_pos, c.local_rotations())
        pad = n - c.num_frames  # shorter clips hold their last frame
        pos[i] = np.concatenate([p, np.repeat(p[-1:], pad, 0)])
        q = rot.mat_to_quat(m)
        quat[i] = np.concatenate([q, np.repeat(q[-1:], pad, 0)])
    captions = [f"[{c.clip_id} {c.family} {c.split}] " + " | ".join(c.captions) for c in chosen]
    return log_rollouts(out, pos, quat, captions, fps=chosen[0].fps)


def _summary_view(summary: dict) -> dict:
    hidden = ("provenance", "family_names", "zmp_inside_by_family", "clips_by_family",
              "clips_by_split_and_family", "max_hinge_speed_by_family")  # fmt: skip
    view = {k: v for k, v in summary.items() if k not in hidden}
    if "skipped" in view:
        view["skipped"] = {k: v for k, v in view["skipped"].items() if k != "items"}
    return view


def _main(args: argparse.Namespace) -> int:
    if args.data_command == "show":
        path = show(args.library, args.out, args.clips, args.split, args.seed)
        print(f"wrote {path} ({args.clips} clips); replay with: rerun {path}")
        return 0
    if args.source is None or args.out is None:
        raise ValueError(
            "harness data needs --source {procedural,humanml3d} and --out DIR (or: harness data show DIR)"
        )
    if args.source == "procedural":
        summary, reused = build_procedural(
            args.out, args.seed, args.clips, args.workers, not args.no_mirror, not args.quiet, args.force
        )
        if reused:
            print(f"{args.out}: up to date (config hash {summary['config_hash']}), nothing to do")
    else:
        if not args.humanml3d or not args.amass:
            raise ValueError("--source humanml3d needs --humanml3d PATH and --amass PATH")
        summary = build_humanml3d(
            args.out, args.humanml3d, args.amass, args.strict, args.workers, not args.quiet
        )
    print_json(_summary_view(summary))
    return 0


def add_parser(sub) -> None:
    data = sub.add_parser(
        "data",
        help="build a text-annotated motion library (procedural or HumanML3D + AMASS), or show one",
        description="Build a motion library in DIR: qpos.npy, clips.parquet, manifest.json and "
        "summary.json (clips, families, captions, clips per split and family, foot skate, penetration, "
        "ZMP support). The procedural library is deterministic from --seed and cached: re-running with "
        "the same config does nothing. `harness data show DIR` logs clips to rerun.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    data.add_argument("--source", choices=("procedural", "humanml3d"), help="where the motions come from")
    data.add_argument("--out", metavar="DIR", help="library directory to write")
    data.add_argument("--seed", type=int, default=0, help="generator seed (procedural; default 0)")
    data.add_argument(
        "--clips",
        type=positive_int,
        default=2000,
        help="procedural source clips before mirroring (default 2000)",
    )
    data.add_argument("--workers", type=positive_int, default=2, help="worker processes (default 2)")
    data.add_argument("--no-mirror", action="store_true", help="procedural: do not add left/right mirrors")
    data.add_argument("--force", action="store_true", help="procedural: regenerate even if DIR is up to date")
    data.add_argument("--humanml3d", metavar="PATH", help="HumanML3D directory (texts/, splits, index.csv)")
    data.add_argument("--amass", metavar="PATH", help="AMASS root holding the .npz files index.csv points at")
    data.add_argument(
        "--strict", action="store_true", help="humanml3d: stop at the first bad item instead of skipping it"
    )
    data.add_argument("--quiet", action="store_true", help="no progress bar")
    data.set_defaults(func=_main, data_command=None)
    data_sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    show_p = data_sub.add_parser(
        "show", help="log clips of a library to a rerun .rrd file with their captions"
    )
    show_p.add_argument("library", metavar="DIR", help="library directory")
    show_p.add_argument("--clips", type=positive_int, default=8, help="how many clips (default 8)")
    show_p.add_argument("--out", required=True, metavar="FILE.rrd", help="recording to write")
    show_p.add_argument("--split", choices=("train", "val", "test"), help="only clips of this split")
    show_p.add_argument("--seed", type=int, default=0, help="which clips are drawn (default 0)")
