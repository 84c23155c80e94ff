import numpy as np
import pytest

from evaluators.physics import (
    floating,
    floating_joints,
    foot_skate,
    jerk,
    limb_speed,
    max_penetration,
    penetration,
    root_speed,
)
from harness.sim import skeleton as sk


def test_floating_and_penetration_known_values():
    low = np.array([0.0, 0.005, 0.015, 0.025, -0.010])
    # max(h - 5 mm, 0): 0, 0, 10, 20, 0 mm -> mean 6 mm
    assert floating(low) == pytest.approx(6.0)
    # max(-(h + 5 mm), 0): only the last frame, 5 mm -> mean 1 mm
    assert penetration(low) == pytest.approx(1.0)
    assert max_penetration(low) == pytest.approx(10.0)


def test_foot_skate_counts_only_contact_frames():
    t = 6
    per_body = np.full((t, 24), 0.5)
    pos = np.zeros((t, 24, 3))
    la = sk.BODY_INDEX["L_Ankle"]
    per_body[:, la] = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0]  # left foot in contact except frame 3
    pos[:, la, 0] = [0.0, 0.001, 0.003, 0.5, 0.5, 0.504]  # slides 1, 2 mm, lifts, then 4 mm
    skate, n = foot_skate(per_body, pos)
    assert n == 3  # pairs (0,1), (1,2), (4,5)
    assert skate == pytest.approx((1 + 2 + 4) / 3)


def test_jerk_of_a_cubic_is_constant():
    frames = np.arange(10, dtype=float)
    pos = np.zeros((10, 24, 3))
    pos[..., 0] = (0.001 * frames**3)[:, None]  # third difference = 6e-3 m
    assert jerk(pos) == pytest.approx(6.0)  # mm/frame^3
    assert jerk(pos[:3]) == 0.0


def test_root_and_limb_speed_known_values():
    frames = np.arange(31, dtype=float)
    pos = np.zeros((31, 24, 3))
    pos[:, :, 0] = 0.01 * frames[:, None]  # the whole body translates 1 cm per frame along x
    pos[:, :, 2] = 0.5  # height does not count as travel
    assert root_speed(pos) == pytest.approx(0.3)  # m/s at 30 fps
    assert limb_speed(pos) == pytest.approx(0.0)  # no pose change relative to the pelvis
    pos[:, 1:, 1] += 0.002 * frames[:, None]  # every other body drifts 2 mm per frame sideways
    assert root_speed(pos) == pytest.approx(0.3)
    assert limb_speed(pos) == pytest.approx(0.06)  # mean over the 23 bodies other than the pelvis
    assert root_speed(pos[:1]) == 0.0 and limb_speed(pos[:1]) == 0.0


def test_floating_by_joint_centres():
    pos = np.zeros((3, 24, 3))
    pos[:, :, 2] = 0.5
    pos[:, 4, 2] = [0.0155, 0.005, 0.003]  # the lowest joint centre per frame
    # max(h - 5 mm, 0): 10.5 mm, 0, 0 -> mean 3.5 mm
    assert floating_joints(pos) == pytest.approx(3.5)
