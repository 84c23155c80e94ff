"""Training-time readers of a finalized dataset: fixed-size windows around each frame
(``WindowDataset``), whole normalised sequences (``whole_sequences``), and the normaliser
both use (``normalizer``, on the maps of ``harness.data.normalize``), which methods use to
invert their outputs.

Normalisation (statistics from ``stats.json``, i.e. the train split):

* states: z-score, ``(s - mean) / std`` (std already floored at 1e-6 for constant dims);
* actions: min-max to [-1, 1], ``2 (a - min) / (max - min) - 1`` (the Diffusion Policy
  convention); a dimension whose range is below 1e-6 maps to ``a - min`` (0 on the data)
  and inverts exactly, as Diffusion Policy's normaliser does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from harness.data.episodes import PhysDataset
from harness.data.normalize import MinMax, ZScore

RANGE_EPS = 1e-6
_M64 = (1 << 64) - 1


def _splitmix64(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & _M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    return z ^ (z >> 31)


def _mix(*values: int) -> int:
    """A 64-bit hash of a few integers, identical in every process (unlike ``hash``)."""
    h = 0
    for v in values:
        h = _splitmix64(h ^ (int(v) & _M64))
    return h


class Normalizer:
    """The dataset's state z-score and action [-1, 1] min-max maps and their inverses
    (``harness.data.normalize``), numpy results in the input's float dtype (float32 for
    non-float input), torch results in the tensor's dtype and device. The last axis must be
    the state (358) or action (69) dimension."""

    def __init__(self, state_mean, state_std, action_min, action_max):
        self.state = ZScore(state_mean, state_std)
        self.action = MinMax(action_min, action_max, RANGE_EPS)

    @classmethod
    def from_stats(cls, stats: dict) -> Normalizer:
        return cls(stats["state_mean"], stats["state_std"], stats["action_min"], stats["action_max"])

    @staticmethod
    def _cast(f, x):
        if isinstance(x, torch.Tensor):
            return f(x)
        x = np.asarray(x)
        return f(x).astype(x.dtype if np.issubdtype(x.dtype, np.floating) else np.float32)

    def norm_state(self, s):
        return self._cast(self.state, s)

    def denorm_state(self, s):
        return self._cast(self.state.inverse, s)

    def norm_action(self, a):
        return self._cast(self.action, a)

    def denorm_action(self, a):
        return self._cast(self.action.inverse, a)


def normalizer(data: PhysDataset | dict) -> Normalizer:
    """The normaliser of a dataset (or of a ``stats.json`` dict)."""
    return Normalizer.from_stats(data if isinstance(data, dict) else data.stats)


@dataclass(frozen=True)
class WindowSpec:
    history: int = 16  # h past states including the current one
    future: int = 16  # L future states after the current one
    action_chunk: int = 4  # actions a_t .. a_{t+chunk-1}
    stride: int = 1  # window start stride

    def __post_init__(self):
        for name, low in (("history", 1), ("future", 0), ("action_chunk", 1), ("stride", 1)):
            if int(getattr(self, name)) < low:
                raise ValueError(f"WindowSpec.{name} = {getattr(self, name)}, expected >= {low}")


class WindowDataset(torch.utils.data.Dataset):
    """One item per current frame t (0, stride, 2*stride, ... < T) of every successful
    episode of ``split``:

    * ``"text"``: one of the episode's captions, chosen from (seed, i, epoch); call
      ``set_epoch(e)`` before each epoch to draw other captions reproducibly (DataLoader
      workers see it when they are re-created each epoch, i.e. without persistent_workers);
    * ``"history"`` (h, 358) float32: states t-h+1 .. t. Frames before the episode start are
      filled with the episode's first state, as the rollout loop fills its history FIFO with
      the initial state at reset; ``"history_mask"`` (h,) bool is True for real frames;
    * ``"future"`` (L, 358): states t+1 .. t+L, past the end the last state repeated;
      ``"future_mask"`` (L,) True for real frames;
    * ``"actions"`` (chunk, 69): actions t .. t+chunk-1, past the end the last action
      repeated; ``"action_mask"`` (chunk,);
    * ``"episode"``: the episode's row index in ``data.episodes``; ``"t"``: the frame.

    With ``normalize`` states are z-scored and actions mapped to [-1, 1] (``self.normalizer``
    inverts them). The window index is precomputed as arrays (``win_episode``, ``win_t``).
    """

    def __init__(
        self,
        data: PhysDataset,
        split: str,
        spec: WindowSpec = WindowSpec(),
        normalize: bool = True,
        clean_only: bool = False,
        seed: int = 0,
    ):
        self.data = data
        self.split = split
        self.spec = spec
        self.normalize = normalize
        self.seed = int(seed)
        self.epoch = 0
        self.normalizer = normalizer(data)
        self.episodes = data.split_episodes(split, clean_only=clean_only)
        self._ep_row = self.episodes.index.to_numpy(np.int64)
        self._offset = self.episodes["row_offset"].to_numpy(np.int64)
        self._frames = self.episodes["row_count"].to_numpy(np.int64)
        self._captions = [list(c) for c in self.episodes["captions"]]
        stride = int(spec.stride)
        per = (self._frames + stride - 1) // stride
        first = np.cumsum(per) - per
        self._k = np.repeat(np.arange(len(per), dtype=np.int64), per)
        self.win_t = (np.arange(int(per.sum()), dtype=np.int64) - np.repeat(first, per)) * stride
        self.win_episode = self._ep_row[self._k]
        self._h = np.arange(-int(spec.history) + 1, 1, dtype=np.int64)
        self._f = np.arange(1, int(spec.future) + 1, dtype=np.int64)
        self._a = np.arange(int(spec.action_chunk), dtype=np.int64)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.win_t)

    def caption_index(self, i: int) -> int:
        return _mix(self.seed, self.epoch, i) % len(self._captions[self._k[i]])

    def __getitem__(self, i) -> dict:
        n = len(self.win_t)
        i = int(i)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"window {i} out of range for {n} windows")
        k, t = self._k[i], int(self.win_t[i])
        off, frames = int(self._offset[k]), int(self._frames[k])
        hi, fi, ai = t + self._h, t + self._f, t + self._a
        states = np.asarray(
            self.data.states[off + np.concatenate([np.maximum(hi, 0), np.minimum(fi, frames - 1)])]
        )
        actions = np.asarray(self.data.actions[off + np.minimum(ai, frames - 1)])
        if self.normalize:
            states = self.normalizer.norm_state(states)
            actions = self.normalizer.norm_action(actions)
        h = len(hi)
        return {
            "text": self._captions[k][self.caption_index(i)],
            "history": torch.from_numpy(np.ascontiguousarray(states[:h], dtype=np.float32)),
            "history_mask": torch.from_numpy(hi >= 0),
            "future": torch.from_numpy(np.ascontiguousarray(states[h:], dtype=np.float32)),
            "future_mask": torch.from_numpy(fi < frames),
            "actions": torch.from_numpy(np.ascontiguousarray(actions, dtype=np.float32)),
            "action_mask": torch.from_numpy(ai < frames),
            "episode": int(self._ep_row[k]),
            "t": t,
        }


def resample(x: np.ndarray, n: int) -> np.ndarray:
    """(T, D) -> (n, D) by linear interpolation at n uniform times from frame 0 to T-1
    (both endpoints kept exactly)."""
    frames = len(x)
    if frames == 1:
        return np.repeat(x, n, axis=0)
    tq = np.linspace(0.0, frames - 1, n)
    i0 = np.minimum(np.floor(tq).astype(np.int64), frames - 2)
    w = (tq - i0)[:, None]
    x = x.astype(np.float64)
    return x[i0] * (1.0 - w) + x[i0 + 1] * w


def whole_sequences(
    data: PhysDataset,
    split: str,
    n_frames: int | None = None,
    clean_only: bool = False,
    normalize: bool = True,
) -> list[dict]:
    """Every successful episode of ``split`` as one sequence (for whole-sequence latents).

    Returns dicts with ``"episode"`` (row index in ``data.episodes``), ``"episode_id"``,
    ``"captions"`` (list), ``"frames"`` (T) and ``"states"``: float32 numpy (T, 358), or
    (n_frames, 358) resampled uniformly over the episode by linear interpolation along time
    when ``n_frames`` is given; z-scored with the dataset's statistics unless
    ``normalize=False``.
    """
    if n_frames is not None and int(n_frames) < 1:
        raise ValueError(f"n_frames = {n_frames}, expected >= 1 or None")
    norm = normalizer(data)
    out = []
    for idx, row in data.split_episodes(split, clean_only=clean_only).iterrows():
        lo = int(row["row_offset"])
        s = np.asarray(data.states[lo : lo + int(row["row_count"])], dtype=np.float64)
        if normalize:
            s = norm.norm_state(s)
        if n_frames is not None:
            s = resample(s, int(n_frames))
        out.append(
            {
                "episode": int(idx),
                "episode_id": row["episode_id"],
                "captions": list(row["captions"]),
                "frames": int(row["row_count"]),
                "states": s.astype(np.float32),
            }
        )
    return out
