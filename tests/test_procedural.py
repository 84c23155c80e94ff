import json
from collections import defaultdict

import numpy as np
import pytest

from harness.motion.clip import MotionClip
from harness.motion.library import LibraryConfig, build_clip, canonical, plan_jobs
from harness.motion.procedural.families import FAMILIES
from harness.motion.quality import ClipMeter
from harness.sim.pose import neutral_qpos

LOCOMOTION = {"walk_forward", "walk_backward", "walk_turn", "side_step", "march_in_place", "jog",
              "jump_in_place", "jump_forward", "hop_one_foot", "turn_in_place"}  # fmt: skip
IN_PLACE = {"wave_one_hand", "wave_both_hands", "raise_one_arm", "raise_both_arms", "clap", "punch", "kick",
            "squat", "lunge", "bow", "touch_toes", "arm_circles", "stretch_up", "stand_one_leg", "sway",
            "look_around"}  # fmt: skip


@pytest.fixture(scope="module")
def meter(model):
    return ClipMeter(model)


@pytest.fixture(scope="module")
def one_per_family():
    """One generated clip per family (the first job of each)."""
    cfg = LibraryConfig(clips=len(FAMILIES))
    return {job.family: build_clip(job, cfg) for job in plan_jobs(cfg)}


def test_families_cover_the_paper_commands():
    assert len(FAMILIES) >= 24
    assert LOCOMOTION | IN_PLACE <= set(FAMILIES)
    assert any(f.kind == "composition" for f in FAMILIES.values())
    for fam in FAMILIES.values():
        assert fam.combinations(), fam.name


def test_every_family_is_plausible(one_per_family, meter, model):
    neutral = neutral_qpos(model)
    for name, clip in one_per_family.items():
        assert 2.0 <= clip.duration <= 10.0, (name, clip.duration)
        assert len(clip.captions) >= 3 and len(set(clip.captions)) == len(clip.captions), name
        q0 = clip.to_qpos()[0]
        # starts near the env's neutral standing pose
        assert abs(q0[2] - neutral[2]) < 0.03, name
        assert np.abs(q0[7:] - neutral[7:]).max() < 0.15, name
        m = meter.measure(clip)
        assert m["foot_skate_mm"] <= 10.0, (name, m)
        assert m["penetration_mm"] <= 5.0 and m["max_penetration_mm"] <= 5.0, (name, m)
        assert m["range_violation_frames"] == 0, (name, m)
        # no Euler flip or gimbal-lock spin of a hinge triple (a punch peaks near 20 rad/s)
        assert m["max_hinge_speed"] < 25.0, (name, m)
        assert m["zmp_frames"] > 0 and m["zmp_inside"] / m["zmp_frames"] >= 0.9, (name, m)


def test_walking_is_dynamically_consistent(one_per_family, meter):
    """ZMP of the whole-body CoM stays inside the support polygon, with weight shift."""
    m = meter.measure(one_per_family["walk_forward"], zmp_stride=1)
    assert m["zmp_inside"] / m["zmp_frames"] >= 0.97
    assert m["zmp_margin_mm"] > 20.0


def test_parameters_change_motion_and_caption():
    cfg = LibraryConfig()
    fam = FAMILIES["wave_one_hand"]
    base = {"side": "R", "reps": 2, "height": "high", "tempo": "normal"}
    from harness.motion.library import _Job

    def make(**kw):
        p = dict(base, **kw)
        return build_clip(_Job(0, fam.name, tuple(sorted(p.items())), 0, "train", 7), cfg)

    two, four = make(), make(reps=4)
    assert four.num_frames > two.num_frames
    assert any("twice" in c or "2" in c for c in fam.templates(base))
    assert any("four times" in c for c in fam.templates(dict(base, reps=4)))
    left = make(side="L")
    assert all("right" not in c for c in left.captions)
    assert not np.allclose(left.to_qpos()[:, 7:], two.to_qpos()[:, 7:])
    slow = make(tempo="slow")
    assert slow.num_frames > two.num_frames


def test_generation_is_deterministic():
    cfg = LibraryConfig(clips=10, seed=3)
    jobs = plan_jobs(cfg)
    a = [build_clip(j, cfg) for j in jobs[:3]]
    b = [build_clip(j, cfg) for j in jobs[:3]]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.to_qpos(), y.to_qpos())
        assert x.captions == y.captions
    other = [
        build_clip(j, LibraryConfig(clips=10, seed=4)) for j in plan_jobs(LibraryConfig(clips=10, seed=4))[:3]
    ]
    assert any(not np.array_equal(x.to_qpos(), y.to_qpos()) for x, y in zip(a, other, strict=True))


def test_no_parameter_combination_in_two_splits():
    jobs = plan_jobs(LibraryConfig())
    seen = defaultdict(set)
    for j in jobs:
        seen[(j.family, canonical(dict(j.params)))].add(j.split)
    assert all(len(s) == 1 for s in seen.values())
    splits = {j.split for j in jobs}
    assert splits == {"train", "val", "test"}
    # side twins share a split: wave left 3x high slow and wave right 3x high slow
    by_params = {(j.family, json.dumps(dict(j.params), sort_keys=True)): j.split for j in jobs}
    p = {"side": "L", "reps": 3, "height": "high", "tempo": "slow"}
    q = dict(p, side="R")
    assert (
        by_params[("wave_one_hand", json.dumps(p, sort_keys=True))]
        == by_params[("wave_one_hand", json.dumps(q, sort_keys=True))]
    )
    # every family has training data; the default size is about 2000 source clips
    assert {j.family for j in jobs if j.split == "train"} == set(FAMILIES)
    assert len(jobs) == 2000


def test_mirrored_clip_keeps_split_and_swaps_words(one_per_family):
    clip = one_per_family["wave_one_hand"]
    m = clip.mirrored()
    assert m.split == clip.split and m.family == clip.family and m.params["mirrored"]
    side = clip.params["side"]
    word, other = ("left", "right") if side == "L" else ("right", "left")
    assert any(word in c for c in clip.captions)
    assert all(word not in c for c in m.captions) and any(other in c for c in m.captions)
    assert isinstance(m, MotionClip) and m.clip_id == "M" + clip.clip_id


def test_jumps_take_off_with_little_pitch_momentum(model):
    """The flight-momentum correction leaves a jump's pitch angular momentum around its
    flight a fraction of what the uncorrected plan carries; hops are not corrected."""
    import mujoco

    from harness.motion.procedural.momentum import flight_windows, pitch_momentum
    from harness.motion.procedural.plan import DEFAULT_MOMENTUM, FPS, realise

    cfg = LibraryConfig()
    job = next(j for j in plan_jobs(cfg) if j.family == "jump_in_place")
    fam = FAMILIES[job.family]
    data = mujoco.MjData(model)
    peaks = {}
    for name, momentum in (("raw", None), ("corrected", DEFAULT_MOMENTUM)):
        plan = fam.build(dict(job.params), np.random.default_rng(job.seed)).plan()
        assert plan.conserve_flight_momentum
        ly, _ = pitch_momentum(model, data, realise(plan, momentum=momentum), FPS)
        flight = np.asarray(plan.flight, bool)
        near = np.concatenate(flight_windows(flight, 0.1, FPS))  # take-off, flight, landing
        peaks[name] = np.abs(ly[near]).max()
    assert peaks["raw"] > 3.0  # kg m^2/s: what made every simulated jump fall
    assert peaks["corrected"] < 0.5 * peaks["raw"], peaks
    hop = next(j for j in plan_jobs(cfg) if j.family == "hop_one_foot")
    assert (
        not FAMILIES["hop_one_foot"]
        .build(dict(hop.params), np.random.default_rng(hop.seed))
        .plan()
        .conserve_flight_momentum
    )


def test_two_foot_jumps_push_off_both_feet_and_within_the_legs_reach(model):
    """A far forward jump's reference stays centred between the feet (it was planned as
    two one-foot steps: off the right foot, onto the left, 9 cm to the side) and pushes off
    without its CoM falling faster than gravity while the feet are on the floor (the
    legs' reach limit dropped the pelvis by 6 cm at take-off: a dip no body can make)."""
    from harness.expert.reference import Reference

    cfg = LibraryConfig()
    job = next(
        j for j in plan_jobs(cfg)
        if j.family == "jump_forward" and dict(j.params) == {"reps": 2, "dist": "far"}
    )  # fmt: skip
    ref = Reference.from_clip(build_clip(job, cfg), model)
    assert len(ref.flights) == 2
    assert np.abs(ref.com[:, 1]).max() < 0.005
    az = np.diff(ref.com[:, 2], 2) * 30.0**2  # az[k]: acceleration at frame k + 1
    for a, _ in ref.flights:
        on_floor = az[a - 10 : a - 2]  # frames a - 9 .. a - 2: both feet down, pushing
        assert on_floor.min() > -9.81, on_floor


def test_reachable_flights_lower_a_whole_arc_only_where_the_legs_fall_short():
    from harness.motion.procedural.plan import FPS, REACH_TOL, reachable_flights

    t = np.arange(120) / FPS
    flight = (t > 1.4) & (t < 1.7)
    com_z = 0.9 + np.where(flight, 1.47 * (t - 1.4) - 4.905 * (t - 1.4) ** 2, 0.0)
    drop = np.zeros_like(t)
    drop[41] = 0.06  # the take-off frame out of reach
    out = reachable_flights(com_z, flight, drop)
    assert np.allclose(out[flight], com_z[flight] - 0.06)  # the arc shifted, still ballistic
    assert np.allclose(out[:20], com_z[:20]) and np.allclose(out[-20:], com_z[-20:])
    assert np.abs(np.diff(out - com_z, 3)).max() < 0.004  # blended in and out smoothly (a step: 0.06)
    drop[41] = REACH_TOL / 2
    assert np.array_equal(reachable_flights(com_z, flight, drop), com_z)


def test_every_family_has_at_least_twelve_val_and_test_clips():
    """The default library's val and test splits are filled by clip counts (mirrors counted),
    so no per-family figure rests on a handful of clips and no family dominates the test split."""
    from collections import Counter

    cfg = LibraryConfig()
    counts = Counter((j.family, j.split) for j in plan_jobs(cfg))
    for family in FAMILIES:
        for split in ("val", "test"):
            assert 2 * counts[(family, split)] >= cfg.min_split_clips, (family, split)
        # and training keeps about half of every family or more (touch the toes, with four
        # parameter combinations, keeps two of them: 49 %)
        total = sum(counts[(family, s)] for s in ("train", "val", "test"))
        assert counts[(family, "train")] >= 0.45 * total, family
    test_sizes = [2 * counts[(f, "test")] for f in FAMILIES]
    assert max(test_sizes) <= 3 * min(test_sizes)
