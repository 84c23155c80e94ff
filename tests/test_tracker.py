"""The learned tracker (methods.tracker): its features' shapes and heading-frame invariance,
the state it computes from qpos / qvel, a tiny behaviour cloning + DAgger training through
``harness train-tracker`` that resumes exactly, the ``learned_tracker`` expert entry point,
``harness track`` and the CLoSD rows' ``--tracker`` choice of it."""

import json

import numpy as np
import pytest
import torch

from harness.cli import main
from harness.expert.base import load_expert
from harness.expert.reference import Reference
from harness.sim import rotations as rot
from harness.sim.env import HumanoidEnv
from methods.common import checkpoint as ck
from methods.tracker.config import LearnedTrackerConfig
from methods.tracker.dagger import labelling_reference
from methods.tracker.expert import sim_state
from methods.tracker.features import RefTable, feature_dim, frames_of, tracking_features
from methods.tracker.train import flight_rows
from tests.conftest import random_pose

TINY = {"width": 32, "layers": 1, "batch": 16, "iters": 6, "checkpoint_every": 2, "warmup": 2, "stats_rows": 500,
        "dagger_rounds": 1, "dagger_iters": 4, "dagger_episodes": 2, "dagger_envs": 2}  # fmt: skip


def _sets(**extra) -> list[str]:
    out = []
    for k, v in {**TINY, **extra}.items():
        out += ["--set", f"{k}={json.dumps(v)}"]
    return out


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    from harness.data.episodes import load_dataset
    from harness.motion.library import LibraryConfig, build_procedural_library

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("tracker")
    build_procedural_library(
        root / "motions", LibraryConfig(clips=29, seed=2, mirror=False), workers=1, progress=False
    )
    assert main(["collect", "--motions", str(root / "motions"), "--out", str(root / "physgt"), "--clips", "3",
                 "--noisy", "0", "--no-retries", "--workers", "1", "--quiet"]) == 0  # fmt: skip
    return root, load_dataset(root / "physgt")


@pytest.fixture(scope="module")
def clips(collected):
    from harness.motion.store import load_library

    root, _ = collected
    return sorted(load_library(root / "motions"), key=lambda c: c.num_frames)


@pytest.fixture(scope="module")
def trained(collected):
    root, _ = collected
    out = root / "run"
    assert (
        main(["train-tracker", "--data", str(root / "physgt"), "--out", str(out), "--quiet", *_sets()]) == 0
    )
    return out / "model.pt"


def _yawed(qpos, qvel, yaw, shift):
    """The same pose and motion turned by ``yaw`` about the vertical and moved by ``shift`` (x, y)."""
    r = rot.yaw_mat(np.float64(yaw))
    q, v = np.array(qpos, np.float64), np.array(qvel, np.float64)
    q[..., :3] = q[..., :3] @ r.T + [shift[0], shift[1], 0.0]
    q[..., 3:7] = rot.quat_mul(np.broadcast_to([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], q[..., 3:7].shape),
                               q[..., 3:7])  # fmt: skip
    # the free joint's linear velocity is in the world frame, its angular one in the root's
    v[..., :3] = v[..., :3] @ r.T
    return q, v


def test_features_have_their_shapes_and_do_not_see_heading_or_position(model, neutral, clips):
    clip = clips[0]
    ref = Reference.from_clip(clip, model)
    rng = np.random.default_rng(5)
    qpos, qvel = random_pose(rng, neutral, n=3)
    data = __import__("mujoco").MjData(model)
    states = np.stack([sim_state(model, data, qpos[i], qvel[i]) for i in range(3)])
    table = RefTable([clip.clip_id], [ref])
    k = np.array([0, 10, ref.num_frames - 2])
    frames = table.gather(np.zeros(3, int), k, 4)
    assert frames.qpos.shape == (3, 4, 76) and frames.body_pos.shape == (3, 4, 24, 3)
    np.testing.assert_allclose(frames.qpos[2, -1], ref.qpos[-1], atol=1e-6)  # clipped at the clip's end
    f = tracking_features(states, qpos, frames)
    assert f.shape == (3, feature_dim(4)) == (3, 358 + 69 + 4 * 154) and np.isfinite(f).all()
    one = tracking_features(states[1:2], qpos[1:2], frames_of(ref, 10, 4))
    np.testing.assert_allclose(one[0], f[1], atol=1e-5)

    # the body and its reference turned and moved together: the same features
    yaw, shift = 2.1, (3.0, -1.5)
    q2, v2 = _yawed(qpos, qvel, yaw, shift)
    states2 = np.stack([sim_state(model, data, q2[i], v2[i]) for i in range(3)])
    np.testing.assert_allclose(states2, states, atol=1e-6)
    rq, rv = _yawed(frames.qpos, frames.qvel, yaw, shift)
    rb = frames.body_pos @ rot.yaw_mat(np.float64(yaw)).T + [shift[0], shift[1], 0.0]
    moved = type(frames)(rq, rv, rb, frames.airborne)
    np.testing.assert_allclose(tracking_features(states2, q2, moved), f, atol=1e-4)
    # and the features do see the reference moving away from the body
    rb2 = frames.body_pos + [0.3, 0.0, 0.0]
    assert not np.allclose(tracking_features(states, qpos, type(frames)(frames.qpos, frames.qvel, rb2,
                                                                        frames.airborne)), f, atol=1e-3)  # fmt: skip


def test_the_expert_computes_the_envs_state(model, neutral):
    env = HumanoidEnv(2, nthread=1)
    qpos, qvel = random_pose(np.random.default_rng(2), neutral, n=2)
    states = env.set_state(qpos, qvel)
    data = __import__("mujoco").MjData(model)
    for i in range(2):
        np.testing.assert_allclose(sim_state(model, data, env.qpos[i], env.qvel[i]), states[i], atol=1e-9)


def test_training_writes_its_rounds_and_resumes_exactly(collected, trained):
    root, _ = collected
    full = ck.load(trained)
    assert [h["stage"] for h in full["history"]] == ["bc"] * 3 + ["dagger1"] * 2
    (r,) = full["rounds"]
    assert r["episodes"] == 2 and r["rows"] == full["dagger_files"][0]["rows"] > 0
    assert (trained.parent / full["dagger_files"][0]["file"]).is_file()
    out = root / "resumed"
    args = ["train-tracker", "--data", str(root / "physgt"), "--out", str(out), "--quiet", *_sets()]
    assert main([*args, "--stop-after", "2"]) == 0
    assert (out / "last.pt").is_file() and not (out / "model.pt").exists()
    assert main(args) == 0
    resumed = ck.load(out / "model.pt")
    for k in full["model"]:
        torch.testing.assert_close(resumed["model"][k], full["model"][k], rtol=0, atol=0)
    assert resumed["rounds"][0]["rows"] == r["rows"]
    # another config refuses the interrupted run's resume point, naming it
    assert (
        main([*args[: -len(_sets())], *_sets(width=48), "--stop-after", "1", "--out", str(root / "other")])
        == 0
    )
    with pytest.raises(SystemExit):
        main([*args[: -len(_sets())], *_sets(width=64), "--out", str(root / "other")])


def test_the_learned_tracker_is_an_expert(model, neutral, clips, trained):
    tracker = load_expert("learned_tracker", model, {"checkpoint": str(trained.parent)})
    ref = Reference.from_clip(clips[0], model)
    qpos, qvel = random_pose(np.random.default_rng(3), neutral)
    a = tracker.act(ref, 3, qpos[0], qvel[0])
    assert a.shape == (69,) and np.isfinite(a).all() and np.abs(a).max() <= np.pi
    np.testing.assert_array_equal(tracker.act(ref, 3, qpos[0], qvel[0]), a)  # deterministic
    assert not np.allclose(tracker.act(ref, 30, qpos[0], qvel[0]), a)  # it follows the reference
    with pytest.raises(ValueError, match="checkpoint"):
        load_expert("learned_tracker", model, {})
    with pytest.raises(ValueError, match="no such file"):
        load_expert("learned_tracker", model, {"checkpoint": "/nonexistent/model.pt"})


def test_harness_track_writes_its_summary_and_rollouts(collected, clips, trained, tmp_path):
    from harness.rollout.store import load_rollouts

    root, _ = collected
    ids = [c.clip_id for c in clips[:2]]
    out = tmp_path / "track"
    assert main(["track", "--motions", str(root / "motions"), "--ckpt", str(trained), "--clips", *ids,
                 "--out", str(out), "--seed", "1", "--quiet"]) == 0  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    assert s["expert"] == "learned_tracker" and s["episodes"] == 2
    assert s["fall"]["rollouts"] == 2 and 0.0 <= s["fall"]["rate"] <= 1.0 and s["fall"]["ci95"] >= 0.0
    assert sum(f["fall"]["rollouts"] for f in s["by_family"].values()) == 2
    assert [e["clip_id"] for e in s["episodes_detail"]] == ids
    rs = load_rollouts(out)  # what harness replay reads
    assert list(rs.table["clip_id"]) == ids and list(rs.table["frames"]) == [
        c.num_frames - 1 for c in clips[:2]
    ]
    with pytest.raises(SystemExit):  # the learned tracker without its checkpoint
        main(["track", "--motions", str(root / "motions"), "--clips", ids[0], "--out", str(tmp_path / "x")])


def test_closd_can_track_with_the_learned_tracker(trained):
    from methods.closd.plugin import _gain_set

    assert _gain_set('{"mu": 0.7}', "id_tracker") == ("id_tracker", {"mu": 0.7})  # unchanged
    text = json.dumps({"expert": "learned_tracker", "checkpoint": str(trained)})
    assert _gain_set(text, "id_tracker") == ("learned_tracker", {"checkpoint": str(trained)})
    with pytest.raises(ValueError, match="unknown expert"):
        _gain_set('{"expert": "nobody"}', "id_tracker")
    with pytest.raises(ValueError, match="checkpoint"):
        _gain_set('{"expert": "learned_tracker"}', "id_tracker")


def test_flight_choices(model, clips):
    ref = Reference.from_clip(clips[0], model)
    jumped = labelling_reference(type(ref)(**{**ref.__dict__, "flights": ((60, 70),)}), "clock")
    assert jumped.flights == () and labelling_reference(ref, "expert") is ref
    rows = flight_rows(((60, 70), (100, 102)), 200)  # the short flight (a jog's) is left alone
    assert rows[12] and rows[118] and not rows[11] and not rows[119] and rows.sum() == 107
    with pytest.raises(ValueError, match="flights"):
        LearnedTrackerConfig(flights="sometimes")
    with pytest.raises(ValueError, match="residual_frame"):
        LearnedTrackerConfig(future=2, residual_frame=2)


def test_the_other_choices_train_and_track(collected, model, neutral, clips):
    root, _ = collected
    out = root / "clock"
    args = ["train-tracker", "--data", str(root / "physgt"), "--out", str(out), "--seed", "3", "--quiet"]
    assert main([*args, *_sets(flights="clock", action="absolute", dagger_rounds=0, future=2)]) == 0
    ckpt = ck.load(out / "model.pt")
    assert ckpt["config"]["flights"] == "clock" and ckpt["config"]["seed"] == 3 and ckpt["rounds"] == []
    tracker = load_expert("learned_tracker", model, {"checkpoint": str(out)})
    qpos, qvel = random_pose(np.random.default_rng(4), neutral)
    assert np.isfinite(tracker.act(Reference.from_clip(clips[1], model), 0, qpos[0], qvel[0])).all()


def test_dagger_rounds_can_track_the_planners_own_plans(collected, tmp_path):
    """``plans_from``: a share of each round's episodes tracks an open-loop plan of a CLoSD
    planner (from the neutral pose, a train clip's caption and length), the same plans each
    time; without it the config and its key are as before the field."""
    from harness.motion.clip import MotionClip
    from harness.sim.model import build_model
    from harness.sim.pose import neutral_qpos
    from methods.closd.config import ClosdConfig
    from methods.closd.plugin import CLoSD
    from methods.tracker.config import LearnedTrackerConfig
    from methods.tracker.train import Trainer

    root, data = collected
    planner = CLoSD.train(data, ClosdConfig(width=32, layers=1, heads=2, ffn=64, batch=8, iters=4,
                                            checkpoint_every=2, warmup=1, dropout=0.0), tmp_path / "planner",
                          progress=False)  # fmt: skip
    assert "plans_from" not in LearnedTrackerConfig().to_dict()
    cfg = LearnedTrackerConfig(
        **{**TINY, "dagger_episodes": 2, "plans_from": str(planner), "plan_share": 0.5}
    )
    one = Trainer(data, cfg, tmp_path / "a", False, None)
    plans = [one.clips[int(r)] for r in one.plan_rows]
    assert [p.clip_id for p in plans] == ["plan0_0"] and all(isinstance(p, MotionClip) for p in plans)
    q = plans[0].to_qpos()
    np.testing.assert_allclose(q[0], neutral_qpos(build_model()), atol=1e-6)  # from the neutral pose
    assert plans[0].num_frames in {one.clips[int(c)].num_frames for c in one.train_clips}
    again = Trainer(data, cfg, tmp_path / "b", False, None)
    np.testing.assert_allclose(again.clips[int(again.plan_rows[0])].to_qpos(), q)  # the same plans
    one._collect(0)
    assert int(one.plan_rows[0]) in set(one.dagger.clip.tolist())  # the round tracked the plan
    assert one.rounds[0]["episodes"] == 2
    with pytest.raises(ValueError, match="no such planner checkpoint"):
        Trainer(data, LearnedTrackerConfig(**{**TINY, "plans_from": str(tmp_path / "none.pt")}), tmp_path / "c",
                False, None)  # fmt: skip
