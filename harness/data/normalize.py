"""The per-channel normalisers every method uses: z-score and min-max to [-1, 1].

Both are affine maps of the last axis with an exact inverse, on numpy arrays (computed and
returned in float64; a caller casts) and on torch tensors (computed in the tensor's dtype
and on its device, the parameters cast to them once and cached):

* ``ZScore(mean, std, floor)``: ``(x - mean) / std``, std floored at ``floor``;
* ``MinMax(low, high, eps)``: ``scale * x + offset`` onto [-1, 1] over the fitted range (the
  Diffusion Policy convention); a channel whose range is below ``eps`` maps to ``x - low``
  (0 on the data) and inverts exactly, as Diffusion Policy's normaliser does.

The methods differ only in which statistics they fit and with which floor: the dataset's
state z-score and action min-max (``harness.data.windows.Normalizer``: MIND), PDP's min-max of
states and actions (eps 1e-4), UniPhys's z-scores of states, actions and latents, CLoSD's
z-score of its planner frames (floor 1e-3), MIND's delta actions.
"""

from __future__ import annotations

import numpy as np
import torch


class _Affine:
    _params: tuple[str, ...] = ()

    def _param(self, name: str, like: torch.Tensor) -> torch.Tensor:
        key = (name, like.dtype, like.device)
        cache = self.__dict__.setdefault("_torch", {})
        if key not in cache:
            cache[key] = torch.as_tensor(getattr(self, name), dtype=like.dtype, device=like.device)
        return cache[key]

    def to_dict(self) -> dict:
        return {name: getattr(self, name).tolist() for name in self._params}


class ZScore(_Affine):
    """x -> (x - mean) / std over the last axis; ``inverse`` undoes it."""

    _params = ("mean", "std")

    def __init__(self, mean, std, floor: float = 0.0):
        self.mean = np.asarray(mean, np.float64)
        std = np.asarray(std, np.float64)
        self.std = np.maximum(std, floor) if floor > 0 else std

    @classmethod
    def from_dict(cls, d: dict) -> ZScore:
        return cls(d["mean"], d["std"])

    def __call__(self, x):
        if isinstance(x, torch.Tensor):
            return (x - self._param("mean", x)) / self._param("std", x)
        return (np.asarray(x, np.float64) - self.mean) / self.std

    def inverse(self, y):
        if isinstance(y, torch.Tensor):
            return y * self._param("std", y) + self._param("mean", y)
        return np.asarray(y, np.float64) * self.std + self.mean


class MinMax(_Affine):
    """x -> scale * x + offset onto [-1, 1] over the fitted rows; ``inverse`` undoes it."""

    _params = ("low", "high")

    def __init__(self, low, high, eps: float = 1e-4):
        self.low = np.asarray(low, np.float64)
        self.high = np.asarray(high, np.float64)
        span = self.high - self.low
        flat = span < eps
        self.scale = np.where(flat, 1.0, 2.0 / np.where(flat, 1.0, span))
        self.offset = np.where(flat, -self.low, -1.0 - self.scale * self.low)

    @classmethod
    def fit(cls, rows: np.ndarray, eps: float = 1e-4, chunk: int = 1 << 16) -> MinMax:
        """Per-dimension min and max of (N, D) rows, read in chunks (a memory map is fine)."""
        if len(rows) == 0:
            raise ValueError("no rows to fit a normaliser on")
        low = np.full(rows.shape[1], np.inf)
        high = np.full(rows.shape[1], -np.inf)
        for i in range(0, len(rows), chunk):
            part = np.asarray(rows[i : i + chunk], np.float64)
            low, high = np.minimum(low, part.min(0)), np.maximum(high, part.max(0))
        return cls(low, high, eps)

    @classmethod
    def from_dict(cls, d: dict, eps: float = 1e-4) -> MinMax:
        return cls(d["low"], d["high"], eps)

    def __call__(self, x):
        if isinstance(x, torch.Tensor):
            return x * self._param("scale", x) + self._param("offset", x)
        return np.asarray(x, np.float64) * self.scale + self.offset

    def inverse(self, y):
        if isinstance(y, torch.Tensor):
            return (y - self._param("offset", y)) / self._param("scale", y)
        return (np.asarray(y, np.float64) - self.offset) / self.scale
