"""Control steps per second of HumanoidEnv vs the physical limit (bare mj_step loop).

Every variant advances ``num_envs`` worlds by ``STEPS`` control steps of 15 physics
steps each from the neutral pose under the neutral PD targets, so all do the same
physics work. ``extra_info`` records env-control-steps per wall second.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
import pytest
from mujoco import rollout as mjrollout

from harness.sim.env import HumanoidEnv
from harness.sim.model import SimConfig, build_model
from harness.sim.pose import neutral_qpos

STEPS = 15
SUBSTEPS = SimConfig().substeps


def _record(benchmark, num_envs):
    benchmark.extra_info["num_envs"] = num_envs
    benchmark.extra_info["control_steps"] = STEPS * num_envs


@pytest.mark.parametrize("nthread", [1, 2])
@pytest.mark.parametrize("num_envs", [1, 64])
def test_env_step(benchmark, num_envs, nthread):
    if num_envs == 1 and nthread == 2:
        pytest.skip("one env runs on one thread")
    env = HumanoidEnv(num_envs, nthread=nthread)
    action = np.tile(env.neutral_action, (num_envs, 1))

    def run():
        env.reset()
        for _ in range(STEPS):
            env.step(action)

    benchmark.group = f"envs={num_envs}"
    _record(benchmark, num_envs)
    benchmark.pedantic(run, rounds=5, warmup_rounds=1)


@pytest.mark.parametrize("num_envs", [1, 64])
def test_bare_mj_step(benchmark, num_envs):
    """The physical limit: a plain loop of mj_step on one thread, no features, no checks."""
    model = build_model()
    q0 = neutral_qpos(model)
    datas = [mujoco.MjData(model) for _ in range(num_envs)]

    def run():
        for d in datas:
            mujoco.mj_resetData(model, d)
            d.qpos[:] = q0
            d.ctrl[:] = q0[7:]
        for _ in range(STEPS):
            for d in datas:
                for _ in range(SUBSTEPS):
                    mujoco.mj_step(model, d)

    benchmark.group = f"envs={num_envs}"
    _record(benchmark, num_envs)
    benchmark.pedantic(run, rounds=5, warmup_rounds=1)


def test_bare_mj_step_threads(benchmark):
    """mj_step on a Python thread pool (the bindings release the GIL), 64 worlds, 2 threads."""
    model = build_model()
    q0 = neutral_qpos(model)
    datas = [mujoco.MjData(model) for _ in range(64)]
    chunks = [datas[0::2], datas[1::2]]
    pool = ThreadPoolExecutor(2)

    def advance(chunk):
        for d in chunk:
            for _ in range(SUBSTEPS):
                mujoco.mj_step(model, d)

    def run():
        for d in datas:
            mujoco.mj_resetData(model, d)
            d.qpos[:] = q0
            d.ctrl[:] = q0[7:]
        for _ in range(STEPS):
            list(pool.map(advance, chunks))

    benchmark.group = "envs=64"
    _record(benchmark, 64)
    benchmark.pedantic(run, rounds=5, warmup_rounds=1)
    pool.shutdown()


def test_mujoco_rollout_module(benchmark):
    """mujoco.rollout, one call per control step (state in, state out), 64 worlds, 2 threads."""
    model = build_model()
    q0 = neutral_qpos(model)
    data = [mujoco.MjData(model) for _ in range(2)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(model)
    d.qpos[:] = q0
    nstate = mujoco.mj_stateSize(model, spec)
    s0 = np.zeros(nstate)
    mujoco.mj_getState(model, d, s0, spec)
    control = np.tile(q0[7:], (64, SUBSTEPS, 1))
    runner = mjrollout.Rollout(nthread=2)

    def run():
        state = np.tile(s0, (64, 1))
        for _ in range(STEPS):
            states, _ = runner.rollout(model, data, state, control)
            state = states[:, -1]

    benchmark.group = "envs=64"
    _record(benchmark, 64)
    benchmark.pedantic(run, rounds=5, warmup_rounds=1)
    runner.close()
