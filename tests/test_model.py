import mujoco
import numpy as np
import pytest

from harness.sim import skeleton as sk
from harness.sim.model import SimConfig, humanoid_xml, total_mass
from harness.sim.pose import local_rotations_to_qpos, qpos_to_local_rotations
from harness.sim.state import ACTION_DIM, STATE_DIM


def test_dimensions(model):
    assert STATE_DIM == 358 and ACTION_DIM == 69
    assert model.nbody == 25  # world + 24
    assert model.nu == 69 and model.njnt == 1 + 69
    assert model.nq == 76 and model.nv == 75
    assert tuple(model.body(i).name for i in range(1, 25)) == sk.BODY_NAMES
    assert tuple(model.actuator(i).name for i in range(69)) == sk.JOINT_NAMES


def test_timing_and_integrator(model):
    cfg = SimConfig()
    assert model.opt.timestep == pytest.approx(1 / 450)
    assert cfg.substeps == 15 and cfg.control_hz == pytest.approx(30.0)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_mass_is_human(model):
    assert 60.0 <= total_mass(model) <= 75.0


def test_body_is_left_right_symmetric(model):
    # exact symmetry is what makes mirrored clips physically equivalent to their sources
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ids = np.arange(1, 25)
    mirror = ids[sk.MIRROR_INDEX]
    flip = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(data.xpos[mirror], data.xpos[ids] * flip, atol=1e-12)
    np.testing.assert_allclose(model.body_mass[mirror], model.body_mass[ids], rtol=1e-12)
    np.testing.assert_allclose(model.body_inertia[mirror], model.body_inertia[ids], rtol=1e-9)
    geom_body = model.geom_bodyid[1:]  # geom 0 is the floor
    order = np.argsort(geom_body)
    sizes = model.geom_size[1:][order]
    np.testing.assert_allclose(sizes[sk.MIRROR_INDEX], sizes, rtol=1e-12)
    np.testing.assert_allclose(
        data.geom_xpos[1:][order][sk.MIRROR_INDEX], data.geom_xpos[1:][order] * flip, atol=1e-12
    )


def test_pd_gains_and_effort_limits(model):
    kp = model.actuator_gainprm[:, 0]
    np.testing.assert_array_equal(kp, sk.KP)
    np.testing.assert_array_equal(model.actuator_biasprm[:, 1], -sk.KP)
    np.testing.assert_array_equal(model.actuator_biasprm[:, 2], -sk.KD)
    assert kp[sk.JOINT_NAMES.index("L_Knee_y")] == 800 and kp[sk.JOINT_NAMES.index("Chest_x")] == 1000
    assert kp[sk.JOINT_NAMES.index("R_Wrist_z")] == 300 and kp[sk.JOINT_NAMES.index("L_Toe_x")] == 500
    np.testing.assert_array_equal(model.actuator_forcerange, np.tile([-500.0, 500.0], (69, 1)))
    assert model.actuator_forcelimited.all()


def test_hinges_are_xyz_per_body(model):
    for i, name in enumerate(sk.JOINT_NAMES):
        jnt = model.joint(name)
        assert jnt.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_array_equal(jnt.axis, np.eye(3)[i % 3])
        assert model.body(int(jnt.bodyid[0])).name == name[:-2]


def test_contact_excludes(model):
    pairs = {
        frozenset((model.body(int(model.exclude_signature[i] >> 16)).name,
                   model.body(int(model.exclude_signature[i] & 0xFFFF)).name))
        for i in range(model.nexclude)
    }  # fmt: skip
    assert pairs == {frozenset(p) for p in sk.CONTACT_EXCLUDES}


def test_smpl_mapping_is_a_permutation():
    assert sorted(sk.SMPL_TO_MUJOCO) == list(range(24))
    np.testing.assert_array_equal(sk.MUJOCO_TO_SMPL[sk.SMPL_TO_MUJOCO], np.arange(24))
    for m_idx, name in enumerate(sk.BODY_NAMES):
        assert sk.SMPL_BODY_NAMES[sk.SMPL_TO_MUJOCO[m_idx]] == name
    # SMPL parents precede children, as SMPL's kinematic tree requires
    smpl_parent = [sk.PARENT_INDEX[sk.MUJOCO_TO_SMPL[j]] for j in range(24)]
    assert all(p == -1 or sk.SMPL_TO_MUJOCO[p] < j for j, p in enumerate(smpl_parent))


def test_mirror_index_is_an_involution():
    np.testing.assert_array_equal(sk.MIRROR_INDEX[sk.MIRROR_INDEX], np.arange(24))
    assert sk.BODY_NAMES[sk.MIRROR_INDEX[sk.BODY_INDEX["L_Elbow"]]] == "R_Elbow"


def test_xml_is_deterministic():
    assert humanoid_xml() == humanoid_xml()


def test_joint_angle_round_trip(rng):
    qpos = np.zeros((64, 76))
    qpos[:, :3] = rng.normal(size=(64, 3))
    q = rng.normal(size=(64, 4))
    qpos[:, 3:7] = q / np.linalg.norm(q, axis=-1, keepdims=True) * np.sign(q[:, :1])
    angles = rng.uniform(-np.pi, np.pi, (64, 23, 3))
    angles[..., 1] = rng.uniform(-1.5, 1.5, (64, 23))  # the middle Euler angle is in (-pi/2, pi/2)
    qpos[:, 7:] = angles.reshape(64, 69)
    root, local = qpos_to_local_rotations(qpos)
    assert local.shape == (64, 24, 3, 3)
    np.testing.assert_allclose(local_rotations_to_qpos(root, local), qpos, atol=1e-10)


def test_local_rotations_compose_to_mujoco_world_frames(model, rng):
    data = mujoco.MjData(model)
    qpos = np.zeros(76)
    qpos[3:7] = [0.9, 0.1, -0.3, 0.2]
    qpos[3:7] /= np.linalg.norm(qpos[3:7])
    qpos[7:] = rng.uniform(-1.0, 1.0, 69)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    _, local = qpos_to_local_rotations(qpos)
    world = np.zeros((24, 3, 3))
    for i in range(24):  # parents precede children in depth-first order
        p = sk.PARENT_INDEX[i]
        world[i] = local[i] if p < 0 else world[p] @ local[i]
    np.testing.assert_allclose(world, data.xmat[1:].reshape(24, 3, 3), atol=1e-12)
