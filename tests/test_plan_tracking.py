"""studies.plan_tracking: the val episodes it rolls out and the falls it reports."""

from types import SimpleNamespace

import pytest

from studies.plan_tracking import falls, val_items


def test_falls_counts_by_family_with_a_wilson_interval():
    rolls = [SimpleNamespace(fallen=f, family=fam) for f, fam in
             [(True, "jog"), (False, "jog"), (False, "wave"), (False, "wave")]]  # fmt: skip
    out = falls(rolls)
    assert (out["falls"], out["rollouts"], out["fall_rate"]) == (1, 4, 0.25)
    assert out["by_family"] == {"jog": {"falls": 1, "rollouts": 2}, "wave": {"falls": 0, "rollouts": 2}}
    lo, hi = out["ci95"]
    assert 0.0 < lo < 0.25 < hi < 1.0  # Wilson: never outside [0, 1], wider than the normal one at n = 4
    assert falls([SimpleNamespace(fallen=False, family="x")] * 10)["ci95"][0] == pytest.approx(0.0, abs=1e-12)


def test_the_episodes_are_the_first_clips_of_every_family_of_the_split(tmp_path):
    from harness.motion.library import LibraryConfig, build_procedural_library
    from harness.motion.store import load_library

    build_procedural_library(tmp_path / "m", LibraryConfig(clips=29, seed=2, mirror=False), workers=1,
                             progress=False)  # fmt: skip
    library = load_library(tmp_path / "m")
    split = library[0].split  # a tiny library may not have every split
    clips = [c for c in library if c.split == split]
    items = val_items(str(tmp_path / "m"), per_family=1, split=split)
    assert len(items) == len({c.family for c in clips}) and all(it.family for it in items)
    first = {}
    for c in sorted(clips, key=lambda c: c.clip_id):
        first.setdefault(c.family, c)
    for it in items:  # frames: a clip of n frames is an episode of n - 1 steps, as a test item is
        c = first[it.family]
        assert (it.clip_id, it.caption, it.frames) == (c.clip_id, c.captions[0], c.num_frames - 1)
    with pytest.raises(ValueError, match="no train_only clips"):
        val_items(str(tmp_path / "m"), 1, split="train_only")
