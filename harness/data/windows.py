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

import functools
from collections.abc import Mapping, Sequence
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


@dataclass(frozen=True)
class CaptionDraw:
    """How a window's caption is drawn. The defaults draw one of its episode's captions, as
    always; each option below draws its own numbers from (seed, epoch, window), so with both
    probabilities 0 the items are those of a dataset without them, bit for bit.

    * ``paraphrase``: probability that the drawn caption is replaced by one of its
      ``paraphrases`` paraphrases (``harness.motion.paraphrase``, indices 0..n-1: a fixed,
      finite set per caption, which a token cache can hold);
    * ``segment``: probability that a window whose current frame lies in a later segment of a
      composition clip (``harness.motion.segments``: the wave of walk_then_wave) takes a caption
      of that segment's behaviour instead of the whole clip's (``WindowDataset(segments=...)``).
    """

    paraphrase: float = 0.0
    paraphrases: int = 8
    segment: float = 0.0

    def __post_init__(self):
        for name in ("paraphrase", "segment"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(
                    f"CaptionDraw.{name} = {getattr(self, name)}, expected a probability in [0, 1]"
                )
        if int(self.paraphrases) < 1:
            raise ValueError(f"CaptionDraw.paraphrases = {self.paraphrases}, expected >= 1")

    @property
    def off(self) -> bool:
        return self.paraphrase == 0.0 and self.segment == 0.0


# salts of the draws after the caption index's (which keeps the plain three-value hash)
_SEGMENT_DRAW, _SEGMENT_PICK, _PARAPHRASE_DRAW, _PARAPHRASE_PICK = 1, 2, 3, 4


def _unit(h: int) -> float:
    """A 64-bit hash as a float in [0, 1)."""
    return (h >> 11) / float(1 << 53)


@functools.lru_cache(maxsize=1 << 16)
def _paraphrase(caption: str, family: str, index: int) -> str:
    from harness.motion.paraphrase import paraphrase

    return paraphrase(caption, family, index)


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
    * ``"episode"``: the episode's row index in ``data.episodes``; ``"t"``: the frame;
    * with ``captions.segment`` > 0 only, ``"segment"``: 0 when the caption is the episode's,
      s >= 1 when it is that of the episode's segment s (``segment_bounds`` gives its frames).

    ``captions`` (``CaptionDraw``) may replace the drawn caption by a paraphrase or, in a
    later segment of a composition clip, by a caption of that segment; ``segments`` maps clip
    ids to their later segments (``harness.motion.segments.library_segments``) and is needed
    only for the latter. With ``normalize`` states are z-scored and actions mapped to [-1, 1]
    (``self.normalizer`` inverts them). The window index is precomputed as arrays
    (``win_episode``, ``win_t``).
    """

    def __init__(
        self,
        data: PhysDataset,
        split: str,
        spec: WindowSpec = WindowSpec(),
        normalize: bool = True,
        clean_only: bool = False,
        seed: int = 0,
        captions: CaptionDraw = CaptionDraw(),
        segments: Mapping[str, Sequence] | None = None,
    ):
        if captions.segment > 0 and segments is None:
            raise ValueError(
                "WindowDataset: CaptionDraw.segment > 0 needs segments (clip id -> later segments)"
            )
        self.data = data
        self.draw = captions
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
        self._family = [str(f) for f in self.episodes["family"]]
        # per episode, its later segments that start inside it: [(start, family, captions)]
        self._segments: list[list[tuple[int, str, list[str]]]] = [[] for _ in self._captions]
        if segments is not None:
            for k, (clip, frames) in enumerate(zip(self.episodes["clip_id"], self._frames, strict=True)):
                self._segments[k] = [(int(g.start), g.family, list(g.captions)) for g in segments.get(clip, ())
                                     if 0 < int(g.start) < int(frames)]  # fmt: skip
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

    def segment_of(self, k: int, t: int) -> int:
        """The segment of episode ``k`` (its position in this split) that frame ``t`` lies in:
        0 the first (before any later segment starts), s >= 1 its s-th later segment."""
        return sum(1 for start, _, _ in self._segments[k] if t >= start)

    def segment_bounds(self, k: int, s: int) -> tuple[int, int]:
        """(first frame, end frame) of segment ``s`` >= 1 of episode ``k``."""
        segs = self._segments[k]
        end = segs[s][0] if s < len(segs) else int(self._frames[k])
        return segs[s - 1][0], end

    def text(self, i: int) -> tuple[str, int]:
        """Window ``i``'s caption and the segment it describes (0: the whole episode)."""
        k, t = self._k[i], int(self.win_t[i])
        text, family, segment = self._captions[k][self.caption_index(i)], self._family[k], 0
        if self.draw.off:
            return text, segment
        s = self.segment_of(k, t) if self.draw.segment > 0 else 0
        if s and _unit(_mix(self.seed, self.epoch, i, _SEGMENT_DRAW)) < self.draw.segment:
            _, family, caps = self._segments[k][s - 1]
            text, segment = caps[_mix(self.seed, self.epoch, i, _SEGMENT_PICK) % len(caps)], s
        if (
            self.draw.paraphrase > 0
            and _unit(_mix(self.seed, self.epoch, i, _PARAPHRASE_DRAW)) < self.draw.paraphrase
        ):
            j = _mix(self.seed, self.epoch, i, _PARAPHRASE_PICK) % int(self.draw.paraphrases)
            text = _paraphrase(text, family, j)
        return text, segment

    def segment_sequences(self, n_frames: int) -> dict[tuple[int, int], np.ndarray]:
        """(episode row, segment s >= 1) -> that segment's states, z-scored (with ``normalize``)
        and resampled to (n_frames, 358) float32 as ``whole_sequences`` does a whole episode: the
        whole-sequence target of a window whose caption is its segment's."""
        out = {}
        for k, segs in enumerate(self._segments):
            off = int(self._offset[k])
            for s in range(1, len(segs) + 1):
                lo, hi = self.segment_bounds(k, s)
                x = np.asarray(self.data.states[off + lo : off + hi], dtype=np.float64)
                if self.normalize:
                    x = self.normalizer.norm_state(x)
                out[(int(self._ep_row[k]), s)] = resample(x, int(n_frames)).astype(np.float32)
        return out

    def texts(self) -> list[str]:
        """Every caption an item can carry under this draw, sorted: the episodes' captions, with
        ``segment`` their segments' too, with ``paraphrase`` every one's paraphrases 0..n-1. A
        token cache filled with them once (``TokenCache.add``) holds every caption training asks."""
        pairs = {(c, f) for caps, f in zip(self._captions, self._family, strict=True) for c in caps}
        if self.draw.segment > 0:
            pairs |= {(c, f) for segs in self._segments for _, f, caps in segs for c in caps}
        out = {c for c, _ in pairs}
        if self.draw.paraphrase > 0:
            out |= {_paraphrase(c, f, j) for c, f in pairs for j in range(int(self.draw.paraphrases))}
        return sorted(out)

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
        text, segment = self.text(i)
        item = {
            "text": text,
            "history": torch.from_numpy(np.ascontiguousarray(states[:h], dtype=np.float32)),
            "history_mask": torch.from_numpy(hi >= 0),
            "future": torch.from_numpy(np.ascontiguousarray(states[h:], dtype=np.float32)),
            "future_mask": torch.from_numpy(fi < frames),
            "actions": torch.from_numpy(np.ascontiguousarray(actions, dtype=np.float32)),
            "action_mask": torch.from_numpy(ai < frames),
            "episode": int(self._ep_row[k]),
            "t": t,
        }
        if self.draw.segment > 0:
            item["segment"] = segment
        return item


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
