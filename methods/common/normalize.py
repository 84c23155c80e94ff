"""Min-max normalisation to [-1, 1] fitted on training rows (Diffusion Policy's "limits"
normaliser, which PDP uses for states and actions alike)."""

from __future__ import annotations

import numpy as np
import torch

#: a dimension whose range is below this maps to x - min (Diffusion Policy's range_eps)
RANGE_EPS = 1e-4


class MinMax:
    """x -> scale * x + offset, onto [-1, 1] over the fitted rows; ``inverse`` undoes it.
    Arrays of any leading shape; numpy or torch (float32 results)."""

    def __init__(self, low, high):
        self.low = np.asarray(low, np.float64)
        self.high = np.asarray(high, np.float64)
        span = self.high - self.low
        flat = span < RANGE_EPS
        self.scale = np.where(flat, 1.0, 2.0 / np.where(flat, 1.0, span))
        self.offset = np.where(flat, -self.low, -1.0 - self.scale * self.low)
        self._t = (
            torch.from_numpy(self.scale.astype(np.float32)),
            torch.from_numpy(self.offset.astype(np.float32)),
        )

    @classmethod
    def fit(cls, rows: np.ndarray, chunk: int = 1 << 16) -> MinMax:
        """Per-dimension min and max of (N, D) rows, read in chunks (a memory map is fine)."""
        if len(rows) == 0:
            raise ValueError("no rows to fit a normaliser on")
        low = np.full(rows.shape[1], np.inf)
        high = np.full(rows.shape[1], -np.inf)
        for i in range(0, len(rows), chunk):
            part = np.asarray(rows[i : i + chunk], np.float64)
            low, high = np.minimum(low, part.min(0)), np.maximum(high, part.max(0))
        return cls(low, high)

    def to_dict(self) -> dict:
        return {"low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> MinMax:
        return cls(d["low"], d["high"])

    def __call__(self, x):
        if isinstance(x, torch.Tensor):  # .to: a no-op on the CPU
            return x * self._t[0].to(x.device) + self._t[1].to(x.device)
        return (np.asarray(x, np.float64) * self.scale + self.offset).astype(np.float32)

    def inverse(self, y):
        if isinstance(y, torch.Tensor):
            return (y - self._t[1].to(y.device)) / self._t[0].to(y.device)
        return (np.asarray(y, np.float64) - self.offset) / self.scale
