"""Speed of the tracking expert: simulated seconds per wall second for one worker.

The collection bar is >= 10 simulated s per wall s per worker; ``extra_info`` records
the figure for a walking clip (contacts change every step) and a standing one.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.expert.collect import CollectConfig, Tracker
from harness.motion.clip import MotionClip
from harness.motion.library import LibraryConfig, build_clip, plan_jobs


def _clip(kind: str) -> MotionClip:
    if kind == "stand":
        from harness.sim.model import build_model
        from harness.sim.pose import neutral_qpos

        q = neutral_qpos(build_model())
        return MotionClip.from_qpos("P0", np.tile(q, (91, 1)), ["a person stands"], split="train")
    cfg = LibraryConfig()
    job = next(j for j in plan_jobs(cfg) if j.family == "walk_backward")
    return build_clip(job, cfg)


@pytest.mark.parametrize("kind", ["stand", "walk"])
def test_tracking_speed(benchmark, kind):
    tracker = Tracker(CollectConfig())
    clip = _clip(kind)
    out = {}

    def run():
        out["ep"] = tracker.run(clip, clip.clip_id + "_0", noisy=False)[0]

    benchmark.pedantic(run, rounds=3, warmup_rounds=1)
    benchmark.extra_info["sim_seconds"] = out["ep"].seconds
    benchmark.extra_info["sim_seconds_per_wall_second"] = out["ep"].seconds / benchmark.stats["mean"]
