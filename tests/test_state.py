import numpy as np
import pytest

from harness.sim import rotations as rot
from harness.sim.env import HumanoidEnv
from harness.sim.state import LAYOUT, STATE_DIM, compute_state, split_state
from tests.conftest import random_pose


@pytest.fixture(scope="module")
def env2():
    return HumanoidEnv(2)


def _transform(qpos, qvel, yaw, shift):
    """Rotate the whole humanoid by yaw about world z and move it by shift (x, y)."""
    qpos, qvel = qpos.copy(), qvel.copy()
    rz = rot.yaw_mat(yaw)
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    qpos[:3] = rz @ qpos[:3] + [shift[0], shift[1], 0.0]
    qpos[3:7] = rot.quat_mul(qz, qpos[3:7])
    qvel[:3] = rz @ qvel[:3]  # free-joint linear velocity is in the world frame
    # free-joint angular velocity is in the body frame: unchanged by a world rotation
    return qpos, qvel


@pytest.mark.parametrize("yaw,shift", [(0.7, (0.0, 0.0)), (0.0, (3.0, -2.0)), (-2.5, (10.0, 4.0))])
def test_state_is_yaw_and_xy_invariant(env2, neutral, rng, yaw, shift):
    qpos, qvel = random_pose(rng, neutral)
    q2, v2 = _transform(qpos[0], qvel[0], yaw, shift)
    states = env2.set_state(np.stack([qpos[0], q2]), np.stack([qvel[0], v2]))
    np.testing.assert_allclose(states[1], states[0], atol=1e-9)
    # and the state is not trivially constant
    assert np.abs(states[0, LAYOUT["body_linvel"]]).max() > 0.1


def test_state_changes_with_pitch(env2, neutral, rng):
    qpos, qvel = random_pose(rng, neutral, n=2)
    qpos[1] = qpos[0]
    qvel[1] = qvel[0]
    pitch = 0.3
    qpos[1, 3:7] = rot.quat_mul(np.array([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0]), qpos[0, 3:7])
    states = env2.set_state(qpos, qvel)
    assert np.abs(states[1] - states[0]).max() > 0.05  # only yaw is factored out


def test_layout_and_split(env2, neutral, rng):
    qpos, qvel = random_pose(rng, neutral, n=2)
    states = env2.set_state(qpos, qvel)
    assert states.shape == (2, STATE_DIM)
    parts = split_state(states)
    assert parts["body_pos"].shape == (2, 23, 3) and parts["body_rot6d"].shape == (2, 24, 6)
    assert parts["body_linvel"].shape == (2, 24, 3) and parts["body_angvel"].shape == (2, 24, 3)
    np.testing.assert_allclose(parts["root_height"], qpos[:, 2])
    # 6D parts are two orthonormal axes per body
    six = parts["body_rot6d"]
    np.testing.assert_allclose(np.linalg.norm(six[..., :3], axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(six[..., :3] * six[..., 3:], axis=-1), 0.0, atol=1e-12)
    # the root's heading-frame x axis has no lateral component
    assert np.abs(six[:, 0, 1]).max() < 1e-12
    # positions are relative to the root
    pos = env2.body_positions()
    dist = np.linalg.norm(pos[:, 1:] - pos[:, :1], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(parts["body_pos"], axis=-1), dist, atol=1e-12)


def test_velocities_match_finite_differences(model, neutral, rng):
    """Body velocities in the state equal d/dt of body poses along qvel, in the heading frame."""
    import mujoco

    from harness.sim.state import heading_inverse

    env = HumanoidEnv(2)
    qpos, qvel = random_pose(rng, neutral)
    h = 1e-6
    q2 = qpos[0].copy()
    mujoco.mj_integratePos(model, q2, qvel[0], h)
    states = env.set_state(np.stack([qpos[0], q2]), np.stack([qvel[0], qvel[0]]))
    pos = env.body_positions()
    mats = rot.quat_to_mat(env.body_quaternions())
    inv = heading_inverse(mats[0, 0])
    lin_fd = (pos[1] - pos[0]) / h @ inv.T
    skew = (mats[1] @ np.swapaxes(mats[0], -1, -2) - np.eye(3)) / h
    ang_fd = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], -1) @ inv.T
    parts = split_state(states[:1])
    np.testing.assert_allclose(parts["body_linvel"][0], lin_fd, atol=1e-4)
    np.testing.assert_allclose(parts["body_angvel"][0], ang_fd, atol=1e-4)


def test_compute_state_vectorises_over_time_and_envs(rng):
    mats = rot.quat_to_mat(rng.normal(size=(5, 7, 24, 4)))
    pos = rng.normal(size=(5, 7, 24, 3))
    lin, ang = rng.normal(size=(2, 5, 7, 24, 3))
    out = compute_state(pos, mats, lin, ang)
    assert out.shape == (5, 7, STATE_DIM)
    np.testing.assert_allclose(out[3, 4], compute_state(pos[3, 4], mats[3, 4], lin[3, 4], ang[3, 4]))


def test_joint_angles_are_read_back_from_the_state(env2, neutral, rng):
    from harness.sim import skeleton as sk
    from harness.sim.state import joint_angles

    # per-DoF ranges: small everywhere, but knees bent past 90 degrees about y and shoulders
    # raised past 90 degrees about x and z, where the two XYZ decompositions disagree
    lo, hi = np.full((23, 3), -0.3), np.full((23, 3), 0.3)
    knee, shoulder = sk.BODY_INDEX["L_Knee"] - 1, sk.BODY_INDEX["R_Shoulder"] - 1
    for side in "LR":
        k, s = sk.BODY_INDEX[f"{side}_Knee"] - 1, sk.BODY_INDEX[f"{side}_Shoulder"] - 1
        lo[k, 1], hi[k, 1] = 0.0, 2.2
        lo[s, [0, 2]], hi[s, [0, 2]] = -2.5, 2.5
        lo[s, 1], hi[s, 1] = -0.05, 0.05
    mean, std = ((lo + hi) / 2).ravel(), ((hi - lo) / np.sqrt(12)).ravel()
    qpos = np.repeat(neutral[None], 40, 0)
    qpos[:, 7:] = rng.uniform(lo.ravel(), hi.ravel(), size=(40, 69))
    hard = qpos[:2, 7:].reshape(2, 23, 3)
    hard[0, knee] = (0.0, 2.0, 0.0)  # a deep knee bend
    hard[1, shoulder] = (2.4, 0.0, 2.45)  # an arm raised far over the head
    qpos[:2, 7:] = hard.reshape(2, 69)
    states = np.concatenate([env2.set_state(q, np.zeros((2, 75))) for q in np.split(qpos, 20)])
    got = joint_angles(states, mean, std)
    assert got.shape == (40, 69)
    np.testing.assert_allclose(got, qpos[:, 7:], atol=1e-4)
    # the prior is what picks the decomposition: one that trusts only the middle angle picks
    # the principal decomposition (wrong for the knee), one centred on zero the wrong shoulder
    principal = joint_angles(states[:1], mean, np.where(np.arange(69) % 3 == 1, 1e-2, 1e3))
    nearest_zero = joint_angles(states[1:2], np.zeros(69), np.ones(69))
    assert np.abs(principal[0, 3 * knee + 1] - 2.0) > 0.5
    assert np.abs(nearest_zero[0, 3 * shoulder : 3 * shoulder + 3] - (2.4, 0.0, 2.45)).max() > 0.5
