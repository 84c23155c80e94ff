"""``harness data``: build a motion library (procedural or HumanML3D + AMASS) and show it."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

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
