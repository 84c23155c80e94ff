"""studies.jerk_sources: the split of a trajectory's jerk (by replan phase, by body, upright)."""

import numpy as np

from evaluators.physics import jerk
from studies.jerk_sources import Tally, body_groups, jerk_series


def _smooth(t: int = 120) -> np.ndarray:
    """(T, 24, 3) a body drifting smoothly forward with a slow sway."""
    x = np.linspace(0, 2, t)[:, None, None] * np.array([1.0, 0, 0])
    sway = 0.02 * np.sin(np.linspace(0, 6, t))[:, None, None] * np.array([0, 1.0, 0])
    return np.broadcast_to(x + sway, (t, 24, 3)).copy() + np.arange(24)[None, :, None] * 0.01


def test_series_mean_is_the_table_jerk():
    pos = _smooth() + np.random.default_rng(0).normal(0, 1e-3, (120, 24, 3))
    assert np.isclose(jerk_series(pos).mean(), jerk(pos))
    assert sorted(np.concatenate(list(body_groups().values()))) == list(range(24))


def test_replan_jumps_show_at_their_phase_and_falls_are_cut():
    pos = _smooth()
    kicked = pos.copy()
    kicked[8::4, 16:19, 2] += 0.01  # the arms jump every 4th frame: phase 0 of a 4-frame chunk
    t = Tally(chunk=4)
    t.add(kicked, "wave")
    s = t.summary()
    assert s["phase_max_over_min"] > 1.5  # the 4-periodic jump concentrates in some phases
    assert s["by_body"]["rest"] > 10 * s["by_body"]["trunk"]  # elbows (16) are "rest", the trunk still
    smooth = Tally(chunk=4)
    smooth.add(pos, "walk")
    assert smooth.summary()["upright"] < 0.01 * s["upright"]
    fell = Tally(chunk=4)
    wild = pos.copy()
    wild[80:] += np.random.default_rng(1).normal(0, 0.05, (40, 24, 3))
    fell.add(wild, "walk", fall_frame=100)
    f = fell.summary()
    assert f["all"] > 100 * f["upright"]  # the frames from a second before the fall are left out
