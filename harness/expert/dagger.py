"""Policy-driven rollouts for DAgger-style data (``harness collect --dagger-ckpt PATH ...``).

A behaviour-cloned policy drifts into states the expert's own rollouts never visit, and
PDP-style noise (i.i.d., 0.01 rad on the PD targets) barely moves the body away from the
expert's path, so the data does not show how to come back from the policy's own errors.
In a DAgger episode a trained method's closed-loop policy drives some segments of the
rollout instead of the expert, and the expert drives the others; every frame records the
expert's action for the state reached (the DAgger label, Ross et al. 2011), and the expert
keeps tracking the clip, so the episode is judged by the same 0.5 m criterion as any other.

Choices (config fields of ``CollectConfig``, not from a paper): the rollout is cut into
segments of ``dagger_segment`` frames, each driven by the policy with probability
``dagger_share`` (drawn from the episode's seed); the policy answers one of the clip's
captions (drawn from the seed) from the clip's first frame, with its history FIFO filled with
that frame's state as in ``harness.rollout.loop``, and replans when its chunk is used up, after
frames the expert drove and after a rewind. Only train clips get DAgger episodes: they are training data.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np


def checkpoint_hash(path: str | Path) -> str:
    """First 16 hex digits of the checkpoint file's sha256 (the job an episode belongs to)."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.pt"
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


class PolicyDriver:
    """One worker's copy of the policy; decides, frame by frame, whether it drives."""

    def __init__(self, method: str, checkpoint: str | Path, share: float, segment: int):
        import torch

        from harness.methods import load_method

        torch.set_num_threads(1)  # worker processes already use every core
        self.policy = load_method(method).load(checkpoint)
        self.share, self.segment = float(share), int(segment)
        self.history = int(self.policy.history)
        self.drive = np.zeros(0, bool)
        self._queue: list[np.ndarray] = []

    def begin(self, captions: list[str], state0: np.ndarray, seed: int, frames: int) -> None:
        """Start an episode of ``frames`` control steps from state (358,)."""
        rng = np.random.default_rng(seed)
        self.drive = rng.random(-(-frames // self.segment)) < self.share
        caption = captions[int(rng.integers(len(captions)))]
        self.policy.begin([caption], np.asarray(state0, np.float32)[None], seed)
        self._queue = []

    def reset(self) -> None:
        """After a rewind: the next driven frame replans from the restored history."""
        self._queue = []

    def driven(self, k: int) -> bool:
        return bool(self.drive[k // self.segment])

    def frames_driven(self, frames: int) -> int:
        return int(np.repeat(self.drive, self.segment)[:frames].sum())

    def action(self, k: int, states: list[np.ndarray]) -> np.ndarray | None:
        """The policy's PD targets (69,) for frame k, or None where the expert drives.
        ``states``: the rollout's states up to frame k (k + 1 of them)."""
        if not self.driven(k):
            self._queue = []
            return None
        if not self._queue:
            hist = states[-self.history :]
            hist = [states[0]] * (self.history - len(hist)) + hist
            if hasattr(self.policy, "frame"):  # a policy with a clock: asked from frame k
                self.policy.frame = np.array([k], np.int64)
            self._queue = list(self.policy.act(np.asarray(hist, np.float32)[None])[0])
        return np.asarray(self._queue.pop(0), np.float64)
