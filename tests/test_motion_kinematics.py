import mujoco
import numpy as np

from harness.motion.kinematics import Kinematics
from harness.sim.pose import qpos_to_local_rotations


def test_fk_matches_mujoco(model, rng):
    kin = Kinematics(model)
    data = mujoco.MjData(model)
    qpos = np.zeros((6, 76))
    qpos[:, :3] = rng.normal(size=(6, 3))
    q = rng.normal(size=(6, 4))
    qpos[:, 3:7] = q / np.linalg.norm(q, axis=-1, keepdims=True)
    qpos[:, 7:] = rng.uniform(-1, 1, (6, 69))
    root, local = qpos_to_local_rotations(qpos)
    pos, mats = kin.forward(root, local)
    gx, gm = kin.geom_poses(pos, mats)
    com = kin.center_of_mass(pos, mats)
    low = kin.lowest_point(pos, mats)
    from harness.sim.ground import GeomExtent

    extent = GeomExtent(model)
    for t in range(6):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        np.testing.assert_allclose(pos[t], data.xpos[1:], atol=1e-12)
        np.testing.assert_allclose(mats[t].reshape(24, 9), data.xmat[1:], atol=1e-12)
        np.testing.assert_allclose(gx[t, 1:], data.geom_xpos[1:], atol=1e-12)
        np.testing.assert_allclose(gm[t, 1:], data.geom_xmat[1:], atol=1e-12)
        np.testing.assert_allclose(com[t], data.subtree_com[1], atol=1e-12)
        np.testing.assert_allclose(low[t], extent.lowest(data.geom_xpos, data.geom_xmat), atol=1e-12)
