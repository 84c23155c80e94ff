import numpy as np
import pytest

from harness.sim import rotations as rot


def _random_mats(rng, n):
    q = rng.normal(size=(n, 4))
    return rot.quat_to_mat(q)


def test_quat_mat_round_trip(rng):
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q *= np.sign(q[:, :1])
    np.testing.assert_allclose(rot.mat_to_quat(rot.quat_to_mat(q)), q, atol=1e-12)


def test_quat_to_mat_is_rotation(rng):
    m = _random_mats(rng, 100)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)


def test_quat_mul_matches_matrix_product(rng):
    a, b = rng.normal(size=(2, 50, 4))
    np.testing.assert_allclose(
        rot.quat_to_mat(rot.quat_mul(a, b)), rot.quat_to_mat(a) @ rot.quat_to_mat(b), atol=1e-12
    )


def test_tan_norm_round_trip(rng):
    m = _random_mats(rng, 500)
    six = rot.mat_to_tan_norm(m)
    assert six.shape == (500, 6)
    np.testing.assert_allclose(rot.tan_norm_to_mat(six), m, atol=1e-12)


def test_tan_norm_recovers_from_perturbation(rng):
    m = _random_mats(rng, 100)
    noisy = rot.mat_to_tan_norm(m) + rng.normal(0, 1e-3, (100, 6))
    back = rot.tan_norm_to_mat(noisy)
    np.testing.assert_allclose(
        back @ np.swapaxes(back, -1, -2), np.broadcast_to(np.eye(3), back.shape), atol=1e-12
    )
    assert np.abs(back - m).max() < 1e-2


def test_euler_xyz_is_intrinsic_x_then_y_then_z(rng):
    e = rng.uniform(-1.2, 1.2, (50, 3))

    def axis_rot(axis, angle):
        aa = np.zeros(angle.shape + (3,))
        aa[..., axis] = angle
        return rot.axis_angle_to_mat(aa)

    expected = axis_rot(0, e[:, 0]) @ axis_rot(1, e[:, 1]) @ axis_rot(2, e[:, 2])
    np.testing.assert_allclose(rot.euler_xyz_to_mat(e), expected, atol=1e-12)
    np.testing.assert_allclose(rot.mat_to_euler_xyz(expected), e, atol=1e-10)


def test_axis_angle_round_trip(rng):
    aa = rng.normal(size=(200, 3))
    aa *= rng.uniform(0, np.pi - 1e-3, (200, 1)) / np.linalg.norm(aa, axis=-1, keepdims=True)
    np.testing.assert_allclose(rot.mat_to_axis_angle(rot.axis_angle_to_mat(aa)), aa, atol=1e-9)
    np.testing.assert_allclose(rot.axis_angle_to_mat(np.zeros(3)), np.eye(3))


@pytest.mark.parametrize("yaw", [-3.0, -0.5, 0.0, 1.0, 2.9])
def test_heading_angle_of_yaw(yaw):
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    assert rot.heading_angle(q) == pytest.approx(yaw)
    np.testing.assert_allclose(rot.yaw_mat(yaw), rot.quat_to_mat(q), atol=1e-12)
