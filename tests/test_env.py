import numpy as np
import pytest

from harness.sim import skeleton as sk
from harness.sim.env import HumanoidEnv
from harness.sim.state import STATE_DIM


@pytest.fixture(scope="module")
def env3():
    return HumanoidEnv(3)


def _hold(env, steps):
    out = None
    for _ in range(steps):
        out = env.step(np.tile(env.neutral_action, (env.num_envs, 1)))
    return out


def test_reset_is_neutral_and_identical(env3):
    states = env3.reset()
    assert states.shape == (3, STATE_DIM) and states.dtype == np.float64
    np.testing.assert_array_equal(states[0], states[1])
    np.testing.assert_array_equal(env3.qvel, 0.0)
    q = env3.qpos[0]
    assert q[0] == 0 and q[1] == 0
    # upright, facing +x: heading-frame root x axis is world x
    np.testing.assert_allclose(states[0, 1 + 69 : 1 + 69 + 3], [1, 0, 0], atol=2e-4)


def test_neutral_pose_touches_floor_without_penetration(env3):
    env3.reset()
    np.testing.assert_allclose(env3.lowest_point(), 0.0, atol=1e-9)
    # both feet are flat on the floor: every foot box bottom is at z = 0
    from harness.sim.ground import GeomExtent

    extent = GeomExtent(env3.model)
    per_geom = extent.lowest_per_geom(env3._geom_xpos, env3._geom_xmat)[0]
    bodies = [sk.BODY_NAMES[b - 1] for b in env3.model.geom_bodyid[extent.ids]]
    for foot in sk.FOOT_BODIES:
        assert abs(per_geom[bodies.index(foot)]) < 1e-6, foot
    # arms hang down: hands below the shoulders and outside the hips
    pos = env3.body_positions()[0]
    for side in "LR":
        hand, shoulder = pos[sk.BODY_INDEX[f"{side}_Hand"]], pos[sk.BODY_INDEX[f"{side}_Shoulder"]]
        assert hand[2] < shoulder[2] - 0.45
    # holding the neutral targets for 1 s keeps the lowest point within 2 mm of the floor
    lows = []
    for _ in range(30):
        _hold(env3, 1)
        lows.append(env3.lowest_point())
    assert np.abs(np.array(lows)).max() < 2e-3


def test_standing_hold_does_not_fall(env3):
    env3.reset()
    out = _hold(env3, 90)
    assert not out.fallen.any() and not out.unstable.any()
    assert (out.states[:, 0] > 0.9).all()
    assert env3.external_force() == 0.0


def test_fallen_flag_is_root_height():
    env = HumanoidEnv(2)
    q = np.tile(env.neutral_qpos, (2, 1))
    q[1, 2] = 0.15  # lying on its back, pelvis below 0.3 m
    q[1, 3:7] = [np.cos(-np.pi / 4), 0.0, np.sin(-np.pi / 4), 0.0]
    env.set_state(q, np.zeros((2, 75)))
    out = env.step(np.tile(env.neutral_action, (2, 1)))
    assert out.fallen.tolist() == [False, True]


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.zeros((3, 68)), r"actions must have shape \(3, 69\)"),
        (np.zeros((2, 69)), r"actions must have shape \(3, 69\)"),
        (np.zeros(69), r"actions must have shape \(3, 69\)"),
        (np.zeros((3, 69), dtype=np.int64), r"actions must be a float array of shape \(3, 69\)"),
        (np.full((3, 69), np.nan), r"actions of shape \(3, 69\) contains NaN or inf"),
        (np.full((3, 69), np.inf), r"actions of shape \(3, 69\) contains NaN or inf"),
    ],
)
def test_bad_actions_raise_value_error(env3, bad, match):
    env3.reset()
    with pytest.raises(ValueError, match=match):
        env3.step(bad)


@pytest.mark.parametrize("n", [0, -2, 1.5, True, "4"])
def test_bad_num_envs(n):
    with pytest.raises(ValueError, match="num_envs"):
        HumanoidEnv(n)


def test_bad_state_shape(env3):
    with pytest.raises(ValueError, match=r"qpos must have shape \(3, 76\)"):
        env3.set_state(np.zeros((3, 75)), np.zeros((3, 75)))


def test_unstable_env_is_frozen_and_neighbours_keep_stepping(neutral):
    env = HumanoidEnv(3)
    ref = HumanoidEnv(1)
    qpos = np.tile(neutral, (3, 1))
    qvel = np.zeros((3, 75))
    qvel[1, 20] = 1e12  # an absurd joint velocity: MuJoCo diverges on env 1's first step
    env.set_state(qpos, qvel)
    ref.set_state(qpos[:1], qvel[:1])
    action = np.tile(env.neutral_action, (3, 1))
    for _ in range(10):
        out = env.step(action)
        ref_out = ref.step(action[:1])
        # the healthy neighbours evolve exactly as an env run alone
        np.testing.assert_array_equal(out.states[0], ref_out.states[0])
        np.testing.assert_array_equal(out.states[2], ref_out.states[0])
        assert out.unstable.tolist() == [False, True, False]
        assert np.isfinite(out.states).all()
    # env 1 is frozen at its last valid state, the one it was given
    np.testing.assert_array_equal(env.qpos[1], neutral)
    assert not np.array_equal(env.qpos[0], neutral)
    # and a reset clears the flag
    env.reset()
    assert not env.step(action).unstable.any()


def test_same_actions_same_states_any_thread_count(neutral, rng):
    actions = np.tile(neutral[7:], (4, 1)) + rng.normal(0, 0.05, (20, 4, 69))
    results = []
    for nthread in (1, 2):
        env = HumanoidEnv(4, nthread=nthread)
        env.reset()
        results.append(np.stack([env.step(a).states for a in actions]))
    np.testing.assert_array_equal(results[0], results[1])


def test_restoring_a_snapshot_continues_bit_for_bit(neutral, rng):
    env = HumanoidEnv(2, nthread=1)
    env.reset()
    actions = np.tile(neutral[7:], (2, 1)) + rng.normal(0, 0.1, (30, 2, 69))
    for a in actions[:10]:
        env.step(a)
    snap = env.snapshot()
    straight = np.stack([env.step(a).states for a in actions[10:]])
    env.reset()  # somewhere else entirely, then back
    env.restore(snap)
    again = np.stack([env.step(a).states for a in actions[10:]])
    np.testing.assert_array_equal(straight, again)
    with pytest.raises(ValueError, match=r"snapshot must have shape \(2, 226\)"):
        env.restore(snap[:, :151])
