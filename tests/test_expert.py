import json
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from harness.cli import main
from harness.data.episodes import load_dataset
from harness.expert.collect import CollectConfig, Tracker, collect
from harness.motion.clip import MotionClip
from harness.motion.library import LibraryConfig, build_clip, build_procedural_library, plan_jobs


@pytest.fixture(scope="module")
def tracker():
    return Tracker(CollectConfig(noisy=1, noise_std=0.01))


def _family_clip(family):
    cfg = LibraryConfig()
    job = next(
        j for j in plan_jobs(cfg) if j.family == family and dict(j.params).get("tempo", "normal") == "normal"
    )
    return build_clip(job, cfg)


def test_holds_the_neutral_pose(tracker, model, neutral):
    clip = MotionClip.from_qpos("P0", np.tile(neutral, (91, 1)), ["a person stands still"], split="train")
    ep, _, _, force = tracker.run(clip, "P0_0", noisy=False)
    assert ep.success and ep.gmpjpe_mm < 10.0 and ep.max_error_mm < 20.0
    assert force == 0.0  # only actuators and contacts act on the body
    assert ep.states.shape == (90, 358) and ep.actions.shape == (90, 69) and ep.body_pos.shape == (90, 24, 3)
    np.testing.assert_allclose(ep.states[0, 0], neutral[2], atol=1e-6)


@pytest.mark.parametrize("family", ["wave_one_hand", "squat", "walk_backward"])
def test_tracks_library_clips(tracker, family):
    clip = _family_clip(family)
    ep, wall, _, force = tracker.run(clip, clip.clip_id + "_0", noisy=False)
    assert ep.success, (family, ep.max_error_mm)
    assert ep.gmpjpe_mm < 60.0
    assert force == 0.0
    assert ep.seconds == pytest.approx(clip.duration, abs=1e-6)


def test_a_mirrored_clip_tracks_like_its_source(tracker):
    # the body is symmetric, so the library's left/right augmentation is exact in physics
    clip = _family_clip("hop_one_foot")
    ep, *_ = tracker.run(clip, clip.clip_id + "_0", noisy=False)
    mirror, *_ = tracker.run(clip.mirrored(), "M" + clip.clip_id + "_0", noisy=False)
    assert ep.success and mirror.success
    assert mirror.gmpjpe_mm == pytest.approx(ep.gmpjpe_mm, abs=0.5)
    np.testing.assert_allclose(mirror.body_pos[:, :, 1].mean(), -ep.body_pos[:, :, 1].mean(), atol=1e-3)


def test_forward_feedforward_tracks_a_hop_better_than_central_differences():
    clip = _family_clip("hop_one_foot")
    errors = {}
    for ff in ("forward", "central"):
        ep, *_ = Tracker(CollectConfig(expert_config={"feedforward": ff})).run(clip, "h_0", noisy=False)
        errors[ff] = ep.gmpjpe_mm if ep.success else np.inf
    assert errors["forward"] < errors["central"], errors


def test_reference_forward_acceleration_integrates_the_velocities(model):
    from harness.expert.reference import Reference

    ref = Reference.from_clip(_family_clip("jog"), model)
    np.testing.assert_allclose(ref.qvel[:-1] + ref.qacc_next[:-1] / 30.0, ref.qvel[1:], atol=1e-9)


def test_reference_finds_a_jumps_flight_and_none_in_a_walk(model):
    from harness.expert.reference import AIRBORNE_M, Reference
    from harness.motion.kinematics import Kinematics

    kin = Kinematics(model)
    clip = _family_clip("jump_in_place")
    ref = Reference.from_clip(clip, model, kin)
    ((a, b),) = ref.flights
    low = kin.lowest_point(*kin.forward(clip.root_pos, clip.local_rotations()))
    assert b - a >= 6 and (low[a:b] > AIRBORNE_M).all() and low[a - 1] <= AIRBORNE_M and low[b] <= AIRBORNE_M
    assert Reference.from_clip(_family_clip("walk_forward"), model, kin).flights == ()


def test_flight_sync_keeps_the_references_clock_on_its_own_arc_and_holds_take_off_or_landing(model):
    from harness.expert.base import load_expert
    from harness.expert.reference import Reference

    ref = Reference.from_clip(_family_clip("jump_in_place"), model)
    expert = load_expert("id_tracker", model)
    ((a, b),) = ref.flights
    for k in range(a, b):  # airborne exactly on the reference's arc: the same time to landing
        expert.act(ref, k, ref.qpos[k], ref.qvel[k])
        assert expert.last_info["contacts"] == 0 and abs(expert.last_info["frame"] - k) <= 1, k
    # the reference's last frame on the floor may hover within AIRBORNE_M of it (the clip's
    # rounding differs by CPU): sink each pose 2 mm so that MuJoCo sees the contact
    down = np.zeros_like(ref.qpos[0])
    down[2] = -0.002
    expert.act(ref, a + 1, ref.qpos[a - 1] + down, ref.qvel[a - 1])  # late: still on the floor, pushing
    assert expert.last_info["contacts"] > 0 and expert.last_info["frame"] == a - 1
    expert.act(ref, b - 2, ref.qpos[b + 1] + down, ref.qvel[b + 1])  # early: landed, coming down
    assert expert.last_info["contacts"] > 0 and expert.last_info["frame"] == b
    expert.act(ref, a - 20, ref.qpos[a - 20], ref.qvel[a - 20])  # far from the flight: the clock
    assert expert.last_info["frame"] == a - 20


def test_around_a_jump_the_root_is_held_over_the_feet_wherever_they_are(model):
    from harness.expert.base import load_expert
    from harness.expert.reference import Reference

    ref = Reference.from_clip(_family_clip("jump_in_place"), model)
    ((a, _),) = ref.flights
    k = a - 12  # standing, crouching for the take-off
    here = ref.qpos[k].copy()
    here[2] -= 0.002  # feet 2 mm into the floor: in contact
    moved = here.copy()
    moved[:2] += [0.05, -0.03]  # the whole body 6 cm off the reference, feet included
    for window, invariant in ((48, True), (0, False)):
        expert = load_expert("id_tracker", model, {"anchor_window": window})
        here_act, there_act = (expert.act(ref, k, q, ref.qvel[k]) for q in (here, moved))
        assert expert.last_info["contacts"] > 0
        assert np.allclose(here_act, there_act, atol=1e-6) == invariant, window


def test_clips_without_a_long_flight_are_tracked_as_without_flight_sync(model):
    from harness.expert.reference import Reference

    clip = _family_clip("jog")
    flights = Reference.from_clip(clip, model).flights
    assert flights and max(b - a for a, b in flights) < 6  # a jog's short flights
    off = {"flight_sync": False, "anchor_window": 0}
    on, *_ = Tracker(CollectConfig()).run(clip, "j_0", noisy=False)
    without, *_ = Tracker(CollectConfig(expert_config=off)).run(clip, "j_0", noisy=False)
    np.testing.assert_array_equal(on.actions, without.actions)
    np.testing.assert_array_equal(on.states, without.states)


def test_unknown_feedforward_is_refused(model):
    from harness.expert.base import load_expert

    with pytest.raises(ValueError, match="feedforward"):
        load_expert("id_tracker", model, {"feedforward": "backward"})


def test_episodes_are_deterministic_and_noise_is_per_episode(tracker):
    clip = _family_clip("raise_both_arms")
    a, *_ = tracker.run(clip, clip.clip_id + "_1", noisy=True)
    b, *_ = tracker.run(clip, clip.clip_id + "_1", noisy=True)
    c, *_ = tracker.run(clip, clip.clip_id + "_2", noisy=True)
    clean, *_ = tracker.run(clip, clip.clip_id + "_0", noisy=False)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, c.states)  # another episode, another noise draw
    assert not np.array_equal(a.states, clean.states)
    assert a.noisy and a.noise_std == 0.01 and not clean.noisy


#: a PD lead this far behind the state makes the tracker fall within a second (measured)
_FALLING = {"lead": -2.0}


def test_a_failed_episode_is_rolled_out_again_from_the_start_with_the_next_retry():
    clip = _family_clip("bow")
    eid = clip.clip_id + "_1"
    alone, *_ = Tracker(CollectConfig(noisy=1, expert_config=_FALLING)).run(clip, eid, noisy=True)
    assert not alone.success and "attempt" not in alone.extra  # as before retries existed
    retried = Tracker(CollectConfig(noisy=1, expert_config=_FALLING, retries=({"lead": 0.5},)))
    ep, wall, sim, force = retried.run(clip, eid, noisy=True)
    assert ep.success and ep.extra["attempt"] == 1 and force == 0.0
    assert sim == pytest.approx(alone.seconds + ep.seconds)  # the failed attempt is counted
    # the retry is a fresh rollout with the same noise draws, nothing kept from the fall
    fresh, *_ = Tracker(CollectConfig(noisy=1, expert_config={"lead": 0.5})).run(clip, eid, noisy=True)
    np.testing.assert_array_equal(ep.states, fresh.states)
    np.testing.assert_array_equal(ep.actions, fresh.actions)
    # an episode that no attempt tracks keeps the last attempt, marked as such
    hopeless = Tracker(CollectConfig(noisy=0, expert_config=_FALLING, retries=({"lead": -2.5},)))
    ep, *_ = hopeless.run(clip, clip.clip_id + "_0", noisy=False)
    assert not ep.success and ep.extra["attempt"] == 1


def test_a_rewind_goes_on_from_a_checkpoint_before_the_failure_as_one_continuous_rollout(model):
    from harness.expert.base import load_expert
    from harness.expert.collect import _noise_seed, one_blas_thread
    from harness.expert.reference import Reference
    from harness.sim.env import HumanoidEnv

    clip = _family_clip("bow")
    eid = clip.clip_id + "_1"
    alone, *_ = Tracker(CollectConfig(noisy=1, expert_config=_FALLING)).run(clip, eid, noisy=True)
    fail = alone.extra["frames_tracked"] - 1
    rewind = fail // 3  # the first checkpoint it backs up to is then past frame 0
    cfg = CollectConfig(
        noisy=1, expert_config=_FALLING, retries=({"lead": 0.5},), rewind=rewind, max_attempts=6
    )
    ep, _, sim, force = Tracker(cfg).run(clip, eid, noisy=True)
    at = (fail - rewind) // rewind * rewind  # the checkpoint the first retry goes on from
    schedule = ep.extra["schedule"]
    assert ep.success and force == 0.0 and schedule[0] == [0, 0] and len(schedule) >= 2
    assert all(s % rewind == 0 and 0 < s <= at for s, _ in schedule[1:])
    if ep.extra["attempt"] == 1:  # the retry from there held (on the CPU the test was written on)
        assert schedule == [[0, 0], [at, 1]]
        assert sim == pytest.approx((fail + 1 + clip.num_frames - 1 - at) / clip.fps)  # both attempts count
    else:  # it failed too, and the rollout backed up further (another CPU rounds differently)
        assert sim > (fail + 1 + clip.num_frames - 1 - at) / clip.fps
    # the same schedule rolled out in one go, from scratch: bit for bit the kept episode
    env = HumanoidEnv(1, nthread=1)
    ref = Reference.from_clip(clip, env.model)
    experts = [
        load_expert("id_tracker", env.model, _FALLING),
        load_expert("id_tracker", env.model, {"lead": 0.5}),
    ]
    noise = 0.01 * np.random.default_rng(_noise_seed(cfg, eid)).standard_normal((ref.num_frames - 1, 69))
    states = [env.set_state(ref.qpos[:1], ref.qvel[:1])[0]]
    actions = []
    with one_blas_thread():  # as the tracker computes, whatever this process's BLAS threads
        for k in range(ref.num_frames - 1):
            driver = [e for start, e in schedule if start <= k][-1]
            actions.append(experts[driver].act(ref, k, env.qpos[0], env.qvel[0]))
            states.append(env.step(np.clip(actions[-1] + noise[k], -np.pi, np.pi)[None]).states[0])
    np.testing.assert_array_equal(ep.states, np.asarray(states[:-1], np.float32))
    np.testing.assert_array_equal(ep.actions, np.asarray(actions, np.float32))
    # a collect config without rewinds writes the manifest it wrote before they existed
    assert "rewind" not in CollectConfig().to_dict() and cfg.to_dict()["rewind"] == rewind


@pytest.fixture(scope="module")
def tiny_library(tmp_path_factory):
    out = tmp_path_factory.mktemp("lib") / "motions"
    build_procedural_library(out, LibraryConfig(clips=30, seed=2, mirror=False), workers=1, progress=False)
    return out


def _arm_clips(lib, n=4):
    from harness.motion.store import load_library

    clips = [c for c in load_library(lib) if c.family in ("raise_one_arm", "look_around", "bow", "clap")]
    return clips[:n]


def test_collect_finalize_and_resume_give_the_same_dataset(tiny_library, tmp_path):
    clips = _arm_clips(tiny_library)
    cfg = CollectConfig(noisy=1, noise_std=0.01)
    full = collect(clips, tmp_path / "full", cfg, workers=1, progress=False)
    assert full["max_external_force"] == 0.0
    # a "crash" after half the episodes: only the first clips were collected
    part = collect(clips[:2], tmp_path / "resumed", cfg, workers=1, progress=False)
    assert part["manifest"]["data_hash"] != full["manifest"]["data_hash"]
    resumed = collect(clips, tmp_path / "resumed", cfg, workers=1, progress=False)
    assert resumed["new_episodes"] == 2 * (len(clips) - 2)
    assert resumed["manifest"]["data_hash"] == full["manifest"]["data_hash"]
    data = load_dataset(tmp_path / "full")
    assert len(data.episodes) == 2 * len(clips)
    ok = data.episodes[data.episodes["success"]]
    assert data.states.shape[0] == ok["row_count"].sum()


def test_killed_collection_resumes_to_the_same_hash(tiny_library, tmp_path):
    """A real interruption (SIGKILL mid-run) then a rerun equals an uninterrupted run."""
    args = [sys.executable, "-m", "harness.cli", "collect", "--motions", str(tiny_library), "--noisy", "1",
            "--noise-std", "0.01", "--clips", "10", "--workers", "1", "--quiet"]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    ref = subprocess.run(
        args + ["--out", str(tmp_path / "ref")], capture_output=True, text=True, env=env, timeout=600
    )
    assert ref.returncode == 0, ref.stderr
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        args + ["--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
    )
    deadline = time.time() + 300
    while time.time() < deadline and len(list((out / "episodes").glob("*.npz"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "manifest.json").exists()  # it died before finalizing
    again = subprocess.run(args + ["--out", str(out)], capture_output=True, text=True, env=env, timeout=600)
    assert again.returncode == 0, again.stderr
    a = json.loads((tmp_path / "ref" / "summary.json").read_text())
    b = json.loads((out / "summary.json").read_text())
    assert a["data_hash"] == b["data_hash"]
    assert b["new_episodes_this_run"] < a["new_episodes_this_run"]


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--noisy", "-1"], "--noisy must be >= 0"),
        (["--rewind", "-1"], "--rewind must be >= 0"),
        (["--expert", "nope"], "unknown expert 'nope'"),
        (["--set", "no_such_field=1"], "no_such_field"),
        (["--families", "bow,nope"], "no clips of family nope; known: "),
    ],
)
def test_collect_bad_input(tiny_library, tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit) as exc:
        main(["collect", "--motions", str(tiny_library), "--out", str(tmp_path / "d"), "--quiet", *extra])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_collect_reports_retries_and_refuses_a_bad_one(tiny_library, tmp_path, capsys):
    out = tmp_path / "d"
    argv = _collect_argv(tiny_library, out, "--noisy", "0", "--workers", "1", "--set", "lead=-2")
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--retry", "lead=0.5", "--retry", "lead=0.5,nope=1"])
    assert exc.value.code == 2 and "retry 2" in capsys.readouterr().err
    assert main([*argv, "--retry", "lead=0.5"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success_rate"] == 1.0 and summary["first_attempt_success_rate"] == 0.0
    assert summary["successes_by_attempt"] == {"1": 1}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["collect_config"]["retries"] == [{"lead": 0.5}]
    # without --retry a collection takes the expert's own retries, and none with --no-retries
    from harness.expert.id_tracker import InverseDynamicsTracker

    search = InverseDynamicsTracker.default_search
    for name, flags, expected, rewind in (
        ("e", [], [dict(r) for r in InverseDynamicsTracker.default_retries], search["rewind"]),
        ("f", ["--no-retries"], [], None),  # as before retries existed: no search fields
        ("g", ["--rewind", "0"], [dict(r) for r in InverseDynamicsTracker.default_retries], None),
    ):
        assert (
            main(_collect_argv(tiny_library, tmp_path / name, "--noisy", "0", "--workers", "1", *flags)) == 0
        )
        config = json.loads((tmp_path / name / "manifest.json").read_text())["collect_config"]
        assert config["retries"] == expected and config.get("rewind") == rewind


def _collect_argv(library, out, *extra) -> list[str]:
    return ["collect", "--motions", str(library), "--out", str(out), "--clips", "1", "--quiet", *extra]


def test_collect_refuses_a_foreign_dataset_dir(tiny_library, tmp_path, capsys):
    out = tmp_path / "d"
    assert main(_collect_argv(tiny_library, out, "--noisy", "0", "--workers", "1")) == 0
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(_collect_argv(tiny_library, out, "--noisy", "1"))
    assert "another motion library or collect config" in capsys.readouterr().err


def test_an_interrupted_collection_refuses_a_resume_with_another_config(tiny_library, tmp_path, capsys):
    """Before the manifest exists (interrupted before the final consolidation), the job file
    written at the start still ties the episodes to their collect config."""
    from harness.data.episodes import EPISODES_DIR

    out = tmp_path / "d"
    argv = _collect_argv(tiny_library, out, "--workers", "1")
    assert main([*argv, "--noisy", "1"]) == 0
    capsys.readouterr()
    kept = {p.name for p in (out / EPISODES_DIR).glob("*.npz")}
    for p in out.iterdir():  # back to the state of a run killed after its episodes
        if p.is_file() and p.name != "collect_job.json":
            p.unlink()
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--noisy", "1", "--noise-std", "0.02"])
    assert exc.value.code == 2
    assert "collect_job.json" in capsys.readouterr().err
    assert {p.name for p in (out / EPISODES_DIR).glob("*.npz")} == kept  # nothing touched
    assert main([*argv, "--noisy", "1"]) == 0  # the same job resumes
    assert (out / "manifest.json").exists()


def test_collect_selects_families_per_family_and_split(tiny_library, tmp_path):
    from harness.expert.commands import select_clips
    from harness.motion.store import load_library

    clips = load_library(tiny_library)
    fams = sorted({c.family for c in clips})[:2]
    some = select_clips(clips, families=fams, per_family=1)
    assert sorted(c.family for c in some) == fams  # one clip of each, the first in library order
    for c in some:
        assert c is next(x for x in clips if x.family == c.family)
    # a family's clips are spread over, first and last included, in library order
    grid = [SimpleNamespace(family=f, split="train", n=i) for f, n in (("a", 9), ("b", 2)) for i in range(n)]
    assert [(c.family, c.n) for c in select_clips(grid, per_family=3)] == [
        ("a", 0), ("a", 4), ("a", 8), ("b", 0), ("b", 1)
    ]  # fmt: skip
    train = select_clips(clips, split="train")
    assert train and all(c.split == "train" for c in train)
    assert len(train) == sum(c.split == "train" for c in clips)
    with pytest.raises(ValueError, match="no clips match"):
        select_clips([c for c in clips if c.split != "val"], split="val")
    out = tmp_path / "d"
    argv = ["collect", "--motions", str(tiny_library), "--out", str(out), "--families", ",".join(fams),
            "--per-family", "1", "--noisy", "0", "--workers", "1", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    data = load_dataset(out)
    assert sorted(data.episodes["family"]) == fams and not data.episodes["noisy"].any()
