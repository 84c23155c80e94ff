"""The MuJoCo Warp backend against the C one: same interface, same flags, and close states
after 1 s of the same actions (Warp computes in float32; the bounds below are what its CPU
device gives on this model: body positions within 3 mm and the root height within 0.2 mm)."""

import numpy as np
import pytest

pytest.importorskip("mujoco_warp")
pytestmark = pytest.mark.slow  # Warp compiles its kernels on first use (about a minute on a CPU)


def test_warp_follows_the_c_backend_for_one_second():
    from harness.sim.env import HumanoidEnv
    from harness.sim.warp_env import WarpHumanoidEnv

    c = HumanoidEnv(4, nthread=1)
    w = HumanoidEnv(4, backend="mjwarp", device="cpu")
    assert isinstance(w, WarpHumanoidEnv)
    np.testing.assert_allclose(c.reset(), w.reset(), atol=1e-5)
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = c.neutral_action + 0.05 * rng.standard_normal((4, 69))
        oc, ow = c.step(a), w.step(a)
    assert np.abs(c.body_positions() - w.body_positions()).max() < 3e-3
    assert np.abs(oc.states[:, 0] - ow.states[:, 0]).max() < 2e-4
    assert (oc.fallen == ow.fallen).all() and not ow.unstable.any()
    assert w.external_force() == 0.0 and w.qpos.shape == (4, 76) and w.lowest_point().shape == (4,)
    with pytest.raises(ValueError, match="shape"):
        w.step(np.zeros((3, 69)))
    with pytest.raises(ValueError, match="backend 'bullet'"):
        HumanoidEnv(1, backend="bullet")
