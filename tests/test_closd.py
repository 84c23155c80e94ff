"""CLoSD (ID tracker) and plan-then-track: the planner's frames, its training on the motion
library a collection was made from, the closed and open loops with the tracking expert in the
rollout loop, and bad input."""

import numpy as np
import pytest
import torch

from harness.cli import main
from harness.data.episodes import load_dataset
from harness.rollout.loop import Item, rollout
from methods.closd.config import ClosdConfig
from methods.closd.frames import anchor_of, to_frames, to_qpos, upsample
from methods.closd.plugin import CLoSD, PlanTrack
from methods.common import checkpoint as ck

TINY = dict(width=32, layers=1, heads=2, ffn=64, batch=8, iters=6, checkpoint_every=3, warmup=2, dropout=0.0)


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    from harness.motion.library import LibraryConfig, build_procedural_library

    root = tmp_path_factory.mktemp("closd")
    build_procedural_library(
        root / "motions", LibraryConfig(clips=29, seed=2, mirror=False), workers=1, progress=False
    )
    assert main(["collect", "--motions", str(root / "motions"), "--out", str(root / "physgt"), "--clips", "4",
                 "--noisy", "0", "--no-retries", "--workers", "1", "--quiet"]) == 0  # fmt: skip
    return root, load_dataset(root / "physgt")


@pytest.fixture(scope="module")
def trained(collected):
    root, data = collected
    return CLoSD.train(data, ClosdConfig(**TINY), root / "planner", progress=False)


def test_frames_are_relative_to_the_anchor_and_invert_exactly(collected):
    from harness.motion.store import load_library

    root, _ = collected
    q = load_library(root / "motions")[0].to_qpos()
    xy, yaw = anchor_of(q[5])
    f = to_frames(q, xy, yaw)
    assert np.allclose(f[5, :2], 0.0)  # the anchor frame stands at the origin, facing +x
    assert np.isclose(np.arctan2(f[5, 4], f[5, 3]), 0.0, atol=1e-9)
    back = to_qpos(f, xy, yaw)
    sign = np.sign(np.sum(back[:, 3:7] * q[:, 3:7], axis=1, keepdims=True))
    np.testing.assert_allclose(
        np.concatenate([back[:, :3], back[:, 3:7] * sign, back[:, 7:]], 1), q, atol=1e-9
    )
    # the same motion elsewhere, facing elsewhere, gives the same frames
    moved = q.copy()
    moved[:, :2] += [3.0, -2.0]
    np.testing.assert_allclose(to_frames(moved, xy + [3.0, -2.0], yaw), f, atol=1e-9)
    up = upsample(q[2::2][:4], 2, q[0])
    assert up.shape == (8, 76) and np.allclose(up[1::2], q[2:10:2])


def test_training_resumes_exactly(collected, trained, tmp_path):
    _, data = collected
    cfg = ClosdConfig(**TINY)
    assert CLoSD.train(data, cfg, tmp_path, progress=False, stop_after=3) is None
    resumed = ck.load(CLoSD.train(data, cfg, tmp_path, progress=False))
    full = ck.load(trained)
    for k in full["ema"]:
        torch.testing.assert_close(resumed["ema"][k], full["ema"][k], rtol=0, atol=0)


def test_closed_and_open_loops_with_the_tracker(trained):
    for cls, loop in ((CLoSD, "closed"), (PlanTrack, "open")):
        policy = cls.load(trained)
        assert policy.needs_sim_state and policy.options["loop"] == loop
        rolls = rollout(policy, [[Item("a person walks", 70), Item("a person waves", 30)]], progress=False)
        assert [len(r.states) for r in rolls] == [70, 30] and all(np.isfinite(r.qpos).all() for r in rolls)
        assert len(policy.plans) == 2  # a plan every 2 s: at frames 0 and 60
    # open loop: the plans never read the simulation; closed loop: the second one does
    plans = {}
    for cls in (CLoSD, PlanTrack):
        out = []
        for noise in (0.0, 0.3):
            p = cls.load(trained)
            p.begin(["a person walks"], np.zeros((1, 358)), 0)
            rng = np.random.default_rng(0)
            from harness.sim.model import build_model
            from harness.sim.pose import neutral_qpos

            q0 = neutral_qpos(build_model())
            for t in range(61):
                q = q0.copy()
                if t > 0:  # the same start, then other simulated frames
                    q[7:] += noise * rng.standard_normal(69)
                p.act(np.zeros((1, 1, 358)), q[None], np.zeros((1, 75)))
            out.append(p.plans[1])
        plans[cls.name] = out
    assert np.allclose(*plans["plan_track"]) and not np.allclose(*plans["closd"])
    # what summaries, metrics.md and tables call the two rows
    from harness.methods import method_label

    assert method_label("closd") == "CLoSD (ID tracker)"
    assert method_label("plan_track") == "plan-then-track (Kimodo++ analogue)"


def test_bad_input(collected, trained, tmp_path):
    _, data = collected
    with pytest.raises(ValueError, match="plan_track uses the CLoSD planner"):
        PlanTrack.train(data, ClosdConfig(**TINY), tmp_path)
    with pytest.raises(ValueError, match="loop 'sideways'"):
        from methods.closd.policy import ClosdPolicy

        ClosdPolicy(ClosdConfig(**TINY), None, [0.0], [1.0], None, loop="sideways")
    from methods.mind.plugin import MIND

    with pytest.raises(ck.CheckpointError, match="a checkpoint of method 'closd'"):
        MIND.load(trained)
    # the tracker's gain set at rollout (chosen on val): fields by name, unknown ones refused
    for bad, why in (
        ('{"nope": 1}', "unknown id_tracker config field"),
        ("mu=0.7", "not JSON"),
        ("[1]", "JSON object"),
    ):
        with pytest.raises(ValueError, match=why):
            CLoSD.load(trained, tracker=bad)
    policy = CLoSD.load(trained, tracker='{"mu": 0.7}')
    policy.begin(["a person walks"], np.zeros((1, 358)), 0)
    assert policy.options["tracker"] == '{"mu": 0.7}' and policy.experts[0].cfg.mu == 0.7
    assert CLoSD.load(trained).options["tracker"] == "{}"


def test_kinematic_states_of_a_tracked_episode_match_its_simulated_ones(collected):
    """The domain-gap path judges plans by states computed from qpos alone: on Phys-GT itself
    they equal the simulated states in position and orientation, and velocities come close."""
    from evaluators.kinematic import states_of_qpos
    from harness.motion.kinematics import Kinematics
    from harness.sim.model import build_model
    from harness.sim.state import LAYOUT

    _, data = collected
    ep = data.split_episodes(data.episodes["split"].iloc[0]).iloc[0]
    lo, n = int(ep.row_offset), int(ep.row_count)
    sim = np.asarray(data.states[lo : lo + n])
    kin = states_of_qpos(Kinematics(build_model()), np.asarray(data.qpos[lo : lo + n]))
    for part in ("root_height", "body_pos", "body_rot6d"):
        np.testing.assert_allclose(kin[:, LAYOUT[part]], sim[:, LAYOUT[part]], atol=1e-5)
    for part in ("body_linvel", "body_angvel"):
        err = np.abs(kin[:, LAYOUT[part]] - sim[:, LAYOUT[part]]).mean()
        assert err < 0.5 * np.abs(sim[:, LAYOUT[part]]).mean(), part


def test_open_loop_plans_for_the_domain_gap(trained):
    from studies.domain_gap import plan_episodes

    plans = plan_episodes(PlanTrack.load(trained), ["a person walks", "a person bows"], [70, 20], seed=0)
    assert [p.shape for p in plans] == [(70, 76), (20, 76)] and all(np.isfinite(p).all() for p in plans)


def test_interactive_session_drives_the_tracker(trained, tmp_path):
    """`harness generate --interactive --method closd`: the session hands the tracker the
    simulator's state, as the rollout loop does, and switches to a typed caption."""
    from tests.test_generate import run_interactive

    out = tmp_path / "live"
    run_interactive(["--method", "closd", "--ckpt", str(trained), "--out", str(out)], [
        (b"a person waves\n", "now: 'a person waves'", 60),
        (b"quit\n", "saved", 60),
    ], port=9932)  # fmt: skip
    assert (out / "session.json").is_file()
