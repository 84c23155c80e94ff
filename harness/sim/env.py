"""Batched humanoid environment: many worlds of one model, stepped on a thread pool.

Plain arrays in, plain arrays out:

    env = HumanoidEnv(num_envs=64)
    states = env.reset()                      # (64, 358) float64, neutral pose
    out = env.step(actions)                   # actions (64, 69) PD targets, radians
    out.states, out.fallen, out.unstable      # (64, 358), (64,) bool, (64,) bool

Actions are the 69 PD targets in radians, in skeleton.JOINT_NAMES order, with no
normalisation; MuJoCo clamps them to +-SimConfig.ctrl_limit. Each action is held for
SimConfig.substeps physics steps (15 x 1/450 s = one 30 Hz control step).

Definitions (one place):
* fallen: the root (pelvis) height is below ``fallen_height`` (0.3 m) at this step.
  It is reported, not acted on: the rollout loop decides what a fall means.
* unstable: MuJoCo raised a simulation error or a bad-qpos/qvel/qacc warning
  (it then silently resets that world), or the state became non-finite or exploded
  (|qvel| > ``max_qvel``, or |root xy| > ``max_distance``). Such an env is restored
  to its last valid state (at rest, if the velocity it was given was itself invalid),
  frozen there, and flagged until the next reset; the other envs go on stepping.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from harness.sim import skeleton as sk
from harness.sim.ground import GeomExtent
from harness.sim.model import SimConfig, build_model
from harness.sim.pose import NQ, NV, neutral_qpos
from harness.sim.state import ACTION_DIM, STATE_DIM, body_velocities, compute_state
from harness.sim.step import StepOutput

_BAD_WARNINGS = [
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
]


class HumanoidEnv:
    """``num_envs`` independent humanoids sharing one MuJoCo model.

    Args:
        num_envs: number of worlds, >= 1.
        config: physics settings; the default is the harness standard.
        nthread: worker threads for stepping (0: all CPUs, capped at num_envs).
        fallen_height: root height (m) below which an env is reported fallen.
        max_qvel: |qvel| above which the state counts as exploded (rad/s or m/s).
        max_distance: |root x|, |root y| above which the state counts as exploded (m).
        backend: "mujoco" (the C library, this class) or "mjwarp" (MuJoCo Warp, ``device``
            "cuda" or "cpu"; ``harness.sim.warp_env``).
    """

    def __new__(cls, *args, backend: str = "mujoco", device: str | None = None, **kwargs):
        """``backend="mjwarp"`` gives the same interface on MuJoCo Warp (``harness.sim.warp_env``)."""
        if backend == "mjwarp":
            from harness.sim.warp_env import WarpHumanoidEnv

            kwargs.pop("nthread", None)
            return WarpHumanoidEnv(*args, device=device, **kwargs)
        if backend != "mujoco":
            raise ValueError(f"backend {backend!r}: 'mujoco' (the C library) or 'mjwarp' (MuJoCo Warp)")
        return super().__new__(cls)

    def __init__(
        self,
        num_envs: int = 1,
        config: SimConfig = SimConfig(),
        nthread: int = 0,
        fallen_height: float = 0.3,
        max_qvel: float = 1e3,
        max_distance: float = 1e3,
        backend: str = "mujoco",
        device: str | None = None,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.config = config
        self.model = build_model(config)
        self.fallen_height = fallen_height
        self.max_qvel = max_qvel
        self.max_distance = max_distance
        threads = nthread or (os.cpu_count() or 1)
        self._batch = mjbatch.Batch(self.model, self.num_envs, min(threads, self.num_envs))
        b = self._batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._qfrc_applied, self._xfrc_applied = b.bind("qfrc_applied"), b.bind("xfrc_applied")
        self._warmstart = b.bind("qacc_warmstart")
        self._qfrc_applied[...] = 0.0  # only actuators and contacts act on the body
        self._xfrc_applied[...] = 0.0
        # derived fields must be bound before the calls that fill them
        self._xpos, self._xmat, self._xquat = b.bind("xpos"), b.bind("xmat"), b.bind("xquat")
        self._cvel, self._subtree_com = b.bind("cvel"), b.bind("subtree_com")
        self._geom_xpos, self._geom_xmat = b.bind("geom_xpos"), b.bind("geom_xmat")
        self._extent = GeomExtent(self.model)
        self.neutral_qpos = neutral_qpos(self.model)
        self.neutral_action = self.neutral_qpos[7:].copy()
        self.unstable = np.zeros(self.num_envs, dtype=bool)
        self._good_qpos = np.zeros((self.num_envs, NQ))
        self._good_qvel = np.zeros((self.num_envs, NV))
        self._states = np.zeros((self.num_envs, STATE_DIM))
        self._warn_count = np.zeros((self.num_envs, len(_BAD_WARNINGS)), dtype=np.int64)

    # ------------------------------------------------------------------ control
    @property
    def control_dt(self) -> float:
        return self.config.substeps / self.config.physics_hz

    def reset(self) -> np.ndarray:
        """All envs to the neutral standing pose at rest; returns (num_envs, 358)."""
        return self.set_state(
            np.broadcast_to(self.neutral_qpos, (self.num_envs, NQ)),
            np.zeros((self.num_envs, NV)),
        )

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Place every env at (qpos (num_envs, 76), qvel (num_envs, 75)); clears flags.

        PD targets are set to the pose's joint angles so that the first step holds it.
        Returns the (num_envs, 358) states.
        """
        qpos = self._check_array("qpos", qpos, NQ)
        qvel = self._check_array("qvel", qvel, NV)
        self._batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[:] = qpos
        self._qvel[:] = qvel
        self._ctrl[:] = qpos[:, 7:]
        self.unstable[:] = False
        self._warn_count[:] = self._batch.warning[:, _BAD_WARNINGS, 1]
        self._good_qpos[:] = qpos
        self._good_qvel[:] = qvel
        self._batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        # a state MuJoCo already rejects (huge values) is flagged before any step
        self._detect_instability(np.arange(self.num_envs))
        self._states[:] = self._compute_states()
        return self._states.copy()

    def snapshot(self) -> np.ndarray:
        """(num_envs, 226) the state a later ``restore`` continues from exactly:
        qpos (76), qvel (75) and the constraint solver's warm start (75), which
        ``set_state`` alone resets (the solver's result can depend on it when it stops early)."""
        return np.concatenate([self._qpos, self._qvel, self._warmstart], axis=1)

    def restore(self, snapshot: np.ndarray) -> np.ndarray:
        """Put every env back at a ``snapshot()``; stepping on from it gives bit for bit
        what stepping on from the snapshot's moment gave. Returns the (num_envs, 358) states."""
        snapshot = self._check_array("snapshot", snapshot, NQ + 2 * NV)
        states = self.set_state(snapshot[:, :NQ], snapshot[:, NQ : NQ + NV])
        self._warmstart[:] = snapshot[:, NQ + NV :]
        return states

    def step(self, actions: np.ndarray) -> StepOutput:
        """Hold PD targets ``actions`` (num_envs, 69), radians, for one control step."""
        actions = self._check_array("actions", actions, ACTION_DIM)
        active = np.flatnonzero(~self.unstable)
        if active.size:
            self._ctrl[active] = actions[active]
            try:
                self._batch.step(
                    ids=active if active.size < self.num_envs else None,
                    nstep=self.config.substeps,
                    stage=mujoco.mjtStage.mjSTAGE_VEL,
                )
            except mjbatch.SimulationError as err:
                # the failing worlds kept their pre-call state; the rest completed
                self._freeze(err.ids)
        self._detect_instability(active)
        live = np.flatnonzero(~self.unstable)
        self._good_qpos[live] = self._qpos[live]
        self._good_qvel[live] = self._qvel[live]
        self._states[live] = self._compute_states()[live]
        return StepOutput(
            states=self._states.copy(),
            fallen=self._states[:, 0] < self.fallen_height,
            unstable=self.unstable.copy(),
        )

    # ------------------------------------------------------------ observations
    @property
    def qpos(self) -> np.ndarray:
        """(num_envs, 76) generalized positions (a copy)."""
        return np.array(self._qpos)

    @property
    def qvel(self) -> np.ndarray:
        """(num_envs, 75) generalized velocities (a copy)."""
        return np.array(self._qvel)

    def body_positions(self) -> np.ndarray:
        """(num_envs, 24, 3) global body origins, world frame (for metrics)."""
        return np.array(self._xpos[:, 1:])

    def body_quaternions(self) -> np.ndarray:
        """(num_envs, 24, 4) global body orientations, wxyz."""
        return np.array(self._xquat[:, 1:])

    def lowest_point(self) -> np.ndarray:
        """(num_envs,) height of the lowest point of the humanoid's geometry (m)."""
        return self._extent.lowest(self._geom_xpos, self._geom_xmat)

    def external_force(self) -> float:
        """Largest |qfrc_applied| or |xfrc_applied| over all envs (0 by construction)."""
        return float(max(np.abs(self._qfrc_applied).max(), np.abs(self._xfrc_applied).max()))

    # ---------------------------------------------------------------- internals
    def _compute_states(self) -> np.ndarray:
        pos = self._xpos[:, 1:]
        mat = self._xmat[:, 1:].reshape(self.num_envs, sk.NUM_BODIES, 3, 3)
        lin, ang = body_velocities(pos, self._cvel[:, 1:], self._subtree_com[:, 1])
        return compute_state(pos, mat, lin, ang)

    def _detect_instability(self, stepped: np.ndarray) -> None:
        counts = self._batch.warning[:, _BAD_WARNINGS, 1]
        warned = (counts > self._warn_count).any(axis=1)
        self._warn_count[:] = counts
        finite = np.isfinite(self._qpos).all(axis=1) & np.isfinite(self._qvel).all(axis=1)
        exploded = (np.abs(self._qvel) > self.max_qvel).any(axis=1) | (
            np.abs(self._qpos[:, :2]) > self.max_distance
        ).any(axis=1)
        bad = np.zeros(self.num_envs, dtype=bool)
        bad[stepped] = (warned | ~finite | exploded)[stepped]
        self._freeze(np.flatnonzero(bad & ~self.unstable))

    def _freeze(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        ids = np.asarray(ids)
        self.unstable[ids] = True
        # a velocity MuJoCo itself rejects (set_state with huge values) is dropped:
        # such an env is frozen at its last valid pose, at rest
        vel = self._good_qvel[ids]
        invalid = ~np.isfinite(vel).all(axis=1) | (np.abs(vel) > self.max_qvel).any(axis=1)
        self._good_qvel[ids[invalid]] = 0.0
        self._qpos[ids] = self._good_qpos[ids]
        self._qvel[ids] = self._good_qvel[ids]
        self._batch.forward(ids=ids, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def _check_array(self, name: str, value, width: int) -> np.ndarray:
        expected = f"({self.num_envs}, {width})"
        arr = np.asarray(value)
        if arr.dtype.kind != "f":
            raise ValueError(f"{name} must be a float array of shape {expected}, got dtype {arr.dtype}")
        if arr.shape != (self.num_envs, width):
            raise ValueError(f"{name} must have shape {expected}, got {arr.shape}")
        if not np.isfinite(arr).all():
            rows = np.flatnonzero(~np.isfinite(arr).all(axis=1))
            raise ValueError(f"{name} of shape {expected} contains NaN or inf (rows {rows[:8].tolist()})")
        return arr.astype(np.float64, copy=False)
