import os

# before MuJoCo is imported (it picks its OpenGL backend then): offscreen rendering needs EGL
# on a machine without a display
if "DISPLAY" not in os.environ:
    os.environ.setdefault("MUJOCO_GL", "egl")

import harness  # noqa: F401  (pins the CPU kernels before numpy loads: harness/kernels.py)

# isort: split
import numpy as np
import pytest

from harness.sim.model import build_model
from harness.sim.pose import neutral_qpos


@pytest.fixture(scope="session")
def model():
    return build_model()


@pytest.fixture(scope="session")
def neutral(model):
    return neutral_qpos(model)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def random_pose(rng, neutral, n=1, scale=0.4):
    """Neutral pose with random joint angles (|middle Euler angle| < pi/2) and velocities."""
    qpos = np.tile(neutral, (n, 1))
    qpos[:, 7:] += rng.uniform(-scale, scale, (n, 69))
    qpos[:, 2] += 0.2  # in the air, away from contacts
    qvel = rng.normal(0.0, 0.5, (n, 75))
    return qpos, qvel
