"""The humanoid environment on MuJoCo Warp (``HumanoidEnv(backend="mjwarp")``): the same
model, interface and flags as the C backend, the worlds stepped by Warp kernels on a GPU
(``device="cuda"``) or, slowly, on the CPU (development and tests).

Needs ``mujoco-warp`` (the optional extra ``.[warp]``): 4.0.0 pairs with the pinned
``mujoco==4.0.1`` (4.1.0 requires ``mujoco-core>=4.0.0``, the 4.1 package split). The states,
body positions, lowest points and the fallen / unstable flags are computed from Warp's arrays
exactly as the C backend computes them from MjData; MuJoCo's bad-qpos/qvel/qacc warnings
have no Warp counterpart, so instability is a non-finite or exploded state only.
"""

from __future__ import annotations

import numpy as np

from harness.sim import skeleton as sk
from harness.sim.ground import GeomExtent
from harness.sim.model import SimConfig, build_model
from harness.sim.pose import NQ, NV, neutral_qpos
from harness.sim.state import ACTION_DIM, STATE_DIM, body_velocities, compute_state
from harness.sim.step import StepOutput


def _warp():
    try:
        import mujoco_warp as mjw
        import warp as wp
    except ImportError:
        raise ValueError('backend "mjwarp" needs MuJoCo Warp: pip install -e ".[warp]"') from None
    wp.config.quiet = True
    return wp, mjw


class WarpHumanoidEnv:
    """``HumanoidEnv``'s interface on MuJoCo Warp; see ``harness.sim.env`` for the definitions."""

    def __init__(self, num_envs: int = 1, config: SimConfig = SimConfig(), device: str | None = None,
                 fallen_height: float = 0.3, max_qvel: float = 1e3, max_distance: float = 1e3):  # fmt: skip
        import mujoco

        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.wp, self.mjw = _warp()
        self.num_envs, self.config = int(num_envs), config
        self.device = device or ("cuda" if self.wp.get_cuda_device_count() > 0 else "cpu")
        self.model = build_model(config)
        self.fallen_height, self.max_qvel, self.max_distance = fallen_height, max_qvel, max_distance
        self.neutral_qpos = neutral_qpos(self.model)
        self.neutral_action = self.neutral_qpos[7:].copy()
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.neutral_qpos
        mujoco.mj_forward(self.model, data)
        with self.wp.ScopedDevice(self.device):
            self._m = self.mjw.put_model(self.model)
            self._d = self.mjw.put_data(self.model, data, nworld=self.num_envs)
        self._extent = GeomExtent(self.model)
        self.unstable = np.zeros(self.num_envs, dtype=bool)
        self._good_qpos = np.zeros((self.num_envs, NQ))
        self._good_qvel = np.zeros((self.num_envs, NV))
        self._states = np.zeros((self.num_envs, STATE_DIM))

    @property
    def control_dt(self) -> float:
        return self.config.substeps / self.config.physics_hz

    # ------------------------------------------------------------------ arrays
    def _get(self, name: str) -> np.ndarray:
        return getattr(self._d, name).numpy().astype(np.float64)

    def _set(self, name: str, value: np.ndarray) -> None:
        arr = getattr(self._d, name)
        arr.assign(self.wp.array(np.asarray(value, np.float32), dtype=arr.dtype, device=self.device))

    def _forward(self) -> None:
        with self.wp.ScopedDevice(self.device):
            self.mjw.forward(self._m, self._d)

    # ------------------------------------------------------------------ control
    def reset(self) -> np.ndarray:
        return self.set_state(
            np.broadcast_to(self.neutral_qpos, (self.num_envs, NQ)), np.zeros((self.num_envs, NV))
        )

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        qpos, qvel = self._check("qpos", qpos, NQ), self._check("qvel", qvel, NV)
        self._set("qpos", qpos)
        self._set("qvel", qvel)
        self._set("ctrl", qpos[:, 7:])
        self._set("qacc_warmstart", np.zeros((self.num_envs, NV)))
        self.unstable[:] = False
        self._good_qpos[:], self._good_qvel[:] = qpos, qvel
        self._forward()
        self._states[:] = self._compute_states()
        return self._states.copy()

    def snapshot(self) -> np.ndarray:
        return np.concatenate([self._get("qpos"), self._get("qvel"), self._get("qacc_warmstart")], axis=1)

    def restore(self, snapshot: np.ndarray) -> np.ndarray:
        snapshot = self._check("snapshot", snapshot, NQ + 2 * NV)
        states = self.set_state(snapshot[:, :NQ], snapshot[:, NQ : NQ + NV])
        self._set("qacc_warmstart", snapshot[:, NQ + NV :])
        return states

    def step(self, actions: np.ndarray) -> StepOutput:
        actions = self._check("actions", actions, ACTION_DIM)
        ctrl = np.where(self.unstable[:, None], self._get("ctrl"), actions)
        self._set("ctrl", ctrl)
        with self.wp.ScopedDevice(self.device):
            for _ in range(self.config.substeps):
                self.mjw.step(self._m, self._d)
        qpos, qvel = self._get("qpos"), self._get("qvel")
        bad = ~(np.isfinite(qpos).all(1) & np.isfinite(qvel).all(1))
        bad |= (np.abs(qvel) > self.max_qvel).any(1) | (np.abs(qpos[:, :2]) > self.max_distance).any(1)
        # frozen worlds (unstable before this step, or now) go back to their last valid state
        freeze = bad | self.unstable
        self.unstable |= bad
        if freeze.any():
            qpos[freeze], qvel[freeze] = (
                self._good_qpos[freeze],
                np.where(bad[freeze, None], 0.0, self._good_qvel[freeze]),
            )
            self._set("qpos", qpos)
            self._set("qvel", qvel)
            self._forward()
        live = ~self.unstable
        self._good_qpos[live], self._good_qvel[live] = qpos[live], qvel[live]
        self._states[live] = self._compute_states()[live]
        return StepOutput(states=self._states.copy(), fallen=self._states[:, 0] < self.fallen_height,
                          unstable=self.unstable.copy())  # fmt: skip

    # ------------------------------------------------------------ observations
    @property
    def qpos(self) -> np.ndarray:
        return self._get("qpos")

    @property
    def qvel(self) -> np.ndarray:
        return self._get("qvel")

    def body_positions(self) -> np.ndarray:
        return self._get("xpos")[:, 1:]

    def body_quaternions(self) -> np.ndarray:
        return self._get("xquat")[:, 1:]

    def lowest_point(self) -> np.ndarray:
        n = self.num_envs
        return self._extent.lowest(self._get("geom_xpos"), self._get("geom_xmat").reshape(n, -1, 9))

    def external_force(self) -> float:
        return float(max(np.abs(self._get("qfrc_applied")).max(), np.abs(self._get("xfrc_applied")).max()))

    def _compute_states(self) -> np.ndarray:
        pos = self._get("xpos")[:, 1:]
        mat = self._get("xmat")[:, 1:].reshape(self.num_envs, sk.NUM_BODIES, 3, 3)
        lin, ang = body_velocities(pos, self._get("cvel")[:, 1:], self._get("subtree_com")[:, 1])
        return compute_state(pos, mat, lin, ang)

    def _check(self, name: str, value, width: int) -> np.ndarray:
        arr = np.asarray(value)
        if arr.dtype.kind != "f" or arr.shape != (self.num_envs, width) or not np.isfinite(arr).all():
            raise ValueError(f"{name} must be a finite float array of shape ({self.num_envs}, {width})")
        return arr.astype(np.float64, copy=False)
