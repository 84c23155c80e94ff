"""The trained tracker as a ``harness.experts`` plugin, ``learned_tracker``: the same
``act(ref, k, qpos, qvel) -> (69,)`` as ``id_tracker``, so ``harness collect --expert
learned_tracker --set checkpoint=PATH``, ``harness track`` and the CLoSD rows' ``--tracker``
can use it in the expert's place.

It declares how it is trained (``trainer``, ``config_class``, ``config_dir``), which
``harness train-tracker`` reads through the registry.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from harness.expert.reference import Reference
from harness.sim.state import body_velocities, compute_state
from methods.tracker.config import LearnedTrackerConfig
from methods.tracker.features import airborne_of, frames_of
from methods.tracker.net import TrackerNet

METHOD = "tracker"


@lru_cache(maxsize=8)
def _net(path: str, mtime: float) -> TrackerNet:
    """One loaded network per checkpoint file (every env of a batch gets its own expert)."""
    from methods.common.checkpoint import read_final

    return TrackerNet.from_checkpoint(read_final(path, METHOD))


def load_net(checkpoint: str | Path) -> TrackerNet:
    """The network of a final ``harness train-tracker`` checkpoint (a file or its directory)."""
    path = Path(checkpoint)
    path = path / "model.pt" if path.is_dir() else path
    if not path.is_file():
        raise ValueError(f"learned_tracker checkpoint {str(path)!r}: no such file (train one with "
                         "`harness train-tracker --data DIR`)")  # fmt: skip
    return _net(str(path.resolve()), path.stat().st_mtime)


def sim_state(model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """(76,), (75,) -> the (358,) state ``HumanoidEnv`` computes at that qpos and qvel (in the
    scratch ``data``)."""
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    mujoco.mj_forward(model, data)
    pos = data.xpos[1:]
    mat = data.xmat[1:].reshape(-1, 3, 3)
    lin, ang = body_velocities(pos, data.cvel[1:], data.subtree_com[1])
    return compute_state(pos, mat, lin, ang)


class LearnedTracker:
    """PD targets from a trained tracker's checkpoint (``checkpoint``: a model.pt or its run
    directory). Keeps a scratch MjData of its own: it never writes to the simulator."""

    name = "learned_tracker"
    trainer = "methods.tracker.train:train"
    config_class = LearnedTrackerConfig
    config_dir = Path(__file__).resolve().parents[2] / "configs" / "tracker"

    def __init__(self, model: mujoco.MjModel, checkpoint: str | None = None):
        if not checkpoint:
            raise ValueError("learned_tracker needs its checkpoint (config field checkpoint=PATH)")
        self.model = model
        self.checkpoint = str(checkpoint)
        self.net = load_net(checkpoint)
        self.data = mujoco.MjData(model)
        self._air: tuple[Reference, np.ndarray] | None = None  # (the last reference, its flight flags)

    def act(self, ref: Reference, k: int, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """PD targets (69,) for control step k (reference frame k) at state (qpos, qvel)."""
        qpos = np.asarray(qpos, np.float64)
        state = sim_state(self.model, self.data, qpos, np.asarray(qvel, np.float64))
        if self._air is None or self._air[0] is not ref:
            self._air = (ref, airborne_of(ref))
        frames = frames_of(ref, k, self.net.cfg.future, self._air[1])
        return self.net.act(state[None], qpos[None], frames)[0]
