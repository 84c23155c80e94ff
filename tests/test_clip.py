import mujoco
import numpy as np
import pytest

from harness.motion.captions import mirror_caption, times_word
from harness.motion.clip import MotionClip
from harness.motion.kinematics import Kinematics
from harness.sim import rotations as rot
from harness.sim import skeleton as sk


def _clip(rng, t=40, scale=0.5):
    qpos = np.zeros((t, 76))
    qpos[:, 0] = np.linspace(0, 1, t)
    qpos[:, 2] = 0.9
    yaw = np.linspace(0, 0.8, t)
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    base = rng.uniform(-scale, scale, 69)
    qpos[:, 7:] = base + np.outer(np.linspace(0, 1, t), rng.uniform(-0.3, 0.3, 69))
    return MotionClip.from_qpos("P00001", qpos, ["a person raises the left arm"], family="test"), qpos


def test_qpos_round_trip(rng):
    clip, qpos = _clip(rng)
    np.testing.assert_allclose(clip.to_qpos(), qpos, atol=1e-10)
    assert clip.num_frames == 40 and clip.duration == pytest.approx(39 / 30)


def test_qvel_by_differentiate_pos(model, rng):
    clip, qpos = _clip(rng)
    qvel = clip.to_qvel(model)
    assert qvel.shape == (40, 75)
    # root translation is linear in time: constant world velocity 1 m per 39 frames
    np.testing.assert_allclose(qvel[:, 0], 30.0 / 39.0, atol=1e-9)
    # hinge angles are linear in time: constant rates
    rates = (qpos[-1, 7:] - qpos[0, 7:]) / clip.duration
    np.testing.assert_allclose(qvel[5:-5, 6:], np.tile(rates, (30, 1)), atol=1e-9)
    # yaw rate about the body z axis (free-joint angular velocity is in the body frame)
    np.testing.assert_allclose(qvel[5:-5, 5], 0.8 / clip.duration, atol=1e-9)


def test_hinge_angles_unwrap_across_pi(model):
    qpos = np.zeros((20, 76))
    qpos[:, 3] = 1.0
    qpos[:, 7 + 2] = np.linspace(2.8, 3.4, 20)  # crosses +pi: stored rotations wrap
    clip = MotionClip.from_qpos("P1", np.where(qpos > np.pi, qpos - 2 * np.pi, qpos), ["x"])
    out = clip.to_qpos()[:, 9]
    assert np.all(np.abs(np.diff(out)) < 0.1)  # no 2 pi jump


def test_smpl_round_trip(rng):
    clip, _ = _clip(rng, scale=0.4)
    poses, trans = clip.to_smpl()
    back = MotionClip.from_smpl("P00001", poses, trans, clip.captions)
    np.testing.assert_allclose(back.to_qpos(), clip.to_qpos(), atol=1e-8)


def test_smpl_axes_map_to_simulator_axes():
    # SMPL's canonical body is y-up, facing +z; AMASS's root [pi/2, 0, 0] stands it up in z-up
    poses = np.zeros((2, 24, 3))
    poses[:, 0] = [np.pi / 2, 0, 0]
    clip = MotionClip.from_smpl("x", poses, np.zeros((2, 3)), ["stand"])
    up = rot.quat_to_mat(clip.root_quat[0])[:, 2]
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-12)
    # an SMPL left-shoulder rotation about SMPL z (forward axis) is a rotation about sim x
    poses = np.zeros((2, 24, 3))
    poses[:, sk.SMPL_BODY_NAMES.index("L_Shoulder"), 2] = 0.5
    clip = MotionClip.from_smpl("x", poses, np.zeros((2, 3)), ["arm"])
    q = clip.to_qpos()[0, 7:].reshape(23, 3)[sk.BODY_INDEX["L_Shoulder"] - 1]
    np.testing.assert_allclose(q, [0.5, 0, 0], atol=1e-12)


def test_mirror_twice_is_identity(rng):
    clip, _ = _clip(rng)
    back = clip.mirrored().mirrored()
    assert back.clip_id == clip.clip_id and back.captions == clip.captions
    np.testing.assert_allclose(back.to_qpos(), clip.to_qpos(), atol=1e-9)


def test_mirror_swaps_sides(model):
    qpos = np.zeros((3, 76))
    qpos[:, 2] = 0.95
    qpos[:, 3] = 1.0
    qpos[:, 7 + 3 * (sk.BODY_INDEX["L_Shoulder"] - 1)] = 0.6  # left arm raised
    qpos[:, 1] = 0.3
    clip = MotionClip.from_qpos("P7", qpos, ["a person raises their left arm"])
    m = clip.mirrored()
    assert m.clip_id == "MP7" and m.captions == ["a person raises their right arm"]
    kin = Kinematics(model)
    p0, _ = kin.forward(clip.root_pos, clip.local_rotations())
    p1, _ = kin.forward(m.root_pos, m.local_rotations())
    flip = np.array([1.0, -1.0, 1.0])
    # body i of the mirror sits exactly where mirror(i) was, reflected (the body is symmetric)
    np.testing.assert_allclose(p1, p0[:, sk.MIRROR_INDEX] * flip, atol=1e-9)


def test_caption_mirroring_and_numbers():
    assert (
        mirror_caption("Left hand, then right; turns counterclockwise")
        == "Right hand, then left; turns clockwise"
    )
    assert mirror_caption("a person brightly waves") == "a person brightly waves"  # no partial words
    assert times_word(1) == "once" and times_word(2) == "twice" and times_word(3) == "three times"


@pytest.mark.parametrize("bad", ["nan", "shape", "captions", "frames"])
def test_clip_validation(bad):
    qpos = np.zeros((5, 76))
    qpos[:, 3] = 1
    if bad == "nan":
        qpos[2, 10] = np.nan
        with pytest.raises(ValueError, match="P9"):
            MotionClip.from_qpos("P9", qpos, ["c"])
    elif bad == "shape":
        with pytest.raises(ValueError, match=r"qpos must be \(T, 76\)"):
            MotionClip.from_qpos("P9", qpos[:, :70], ["c"])
    elif bad == "captions":
        with pytest.raises(ValueError, match="caption"):
            MotionClip.from_qpos("P9", qpos, ["  "])
    else:
        with pytest.raises(ValueError, match="at least 2 frames"):
            MotionClip.from_qpos("P9", qpos[:1], ["c"])


def test_to_qvel_matches_mujoco_integration(model, rng):
    """Integrating qvel over a frame from qpos[t] lands near qpos[t+1] (central differences)."""
    clip, _ = _clip(rng)
    qpos, qvel = clip.to_qpos(), clip.to_qvel(model)
    q = qpos[10].copy()
    mujoco.mj_integratePos(model, q, (qvel[10] + qvel[11]) / 2, 1 / 30)
    np.testing.assert_allclose(q[7:], qpos[11, 7:], atol=1e-9)
