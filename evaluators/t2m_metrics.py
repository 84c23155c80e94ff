"""Text-to-motion metrics exactly as the HumanML3D protocol (Guo et al. 2022, MDM).

All functions take embeddings produced by a text encoder and a motion (state-sequence)
encoder trained contrastively into one space. Each formula is documented where it is
defined; ``replicate`` turns any of them into a mean and a 95% confidence interval.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import linalg

BATCH = 32  # R-Precision and MM Dist are computed in shuffled batches of 32 pairs


def _check(name: str, x: np.ndarray, ndim: int = 2) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-d array of embeddings, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or inf")
    return x


def euclidean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, D), (M, D) -> (N, M) Euclidean distances."""
    sq = np.sum(a * a, 1)[:, None] + np.sum(b * b, 1)[None] - 2 * a @ b.T
    return np.sqrt(np.maximum(sq, 0.0))


def r_precision(
    text: np.ndarray, motion: np.ndarray, rng: np.random.Generator, top_k: int = 3, batch: int = BATCH
) -> np.ndarray:
    """R-Precision top-1..top_k: the pairs are shuffled and cut into batches of ``batch``
    (a last incomplete batch is dropped); in each batch the batch x batch Euclidean
    distances from every text to every motion are ranked, and a text is a hit at k
    when its own motion is among its k nearest. Returns (top_k,) hit rates."""
    text, motion = _check("text", text), _check("motion", motion)
    if text.shape != motion.shape:
        raise ValueError(f"text {text.shape} and motion {motion.shape} embeddings must pair up")
    n = len(text)
    if n < batch:
        raise ValueError(f"R-Precision needs at least {batch} pairs (one batch), got {n}")
    order = rng.permutation(n)[: n - n % batch].reshape(-1, batch)
    hits = np.zeros(top_k)
    for idx in order:
        dist = euclidean(text[idx], motion[idx])
        rank = np.argsort(dist, axis=1)  # per text, motions nearest first
        correct = rank == np.arange(batch)[:, None]
        hits += np.cumsum(correct[:, :top_k], axis=1).sum(0)
    return hits / order.size


def mm_dist(text: np.ndarray, motion: np.ndarray) -> float:
    """Multimodal distance: mean Euclidean distance between each text and its own motion."""
    text, motion = _check("text", text), _check("motion", motion)
    return float(np.linalg.norm(text - motion, axis=1).mean())


def fid(generated: np.ndarray, reference: np.ndarray) -> float:
    """Frechet distance of Gaussians fitted to two embedding sets:
    |mu1 - mu2|^2 + Tr(S1 + S2 - 2 (S1 S2)^(1/2)), covariances with rowvar=False (N-1)."""
    g, r = _check("generated", generated), _check("reference", reference)
    if g.shape[1] != r.shape[1]:
        raise ValueError(f"embedding sizes differ: {g.shape[1]} vs {r.shape[1]}")
    mu1, mu2 = g.mean(0), r.mean(0)
    s1, s2 = np.cov(g, rowvar=False), np.cov(r, rowvar=False)
    covmean = linalg.sqrtm(s1 @ s2)
    if not np.isfinite(covmean).all():  # singular product: regularise as the reference code does
        offset = np.eye(len(s1)) * 1e-6
        covmean = linalg.sqrtm((s1 + offset) @ (s2 + offset))
    covmean = np.real(covmean)
    value = float(np.sum((mu1 - mu2) ** 2) + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))
    return max(value, 0.0)  # sqrtm round-off gives about -1e-8 for identical sets


def diversity(motion: np.ndarray, rng: np.random.Generator, pairs: int = 300) -> float:
    """Mean Euclidean distance between ``pairs`` random pairs of motions (two index sets
    drawn without replacement)."""
    motion = _check("motion", motion)
    if len(motion) < pairs:
        raise ValueError(f"Diversity over {pairs} pairs needs at least {pairs} motions, got {len(motion)}")
    a = rng.choice(len(motion), pairs, replace=False)
    b = rng.choice(len(motion), pairs, replace=False)
    return float(np.linalg.norm(motion[a] - motion[b], axis=1).mean())


def multimodality(motion: np.ndarray, rng: np.random.Generator, pairs: int = 10) -> float:
    """MModality: motions (texts, generations, D) of several generations per text; per text
    the mean distance over ``pairs`` random pairs of its generations, then over texts."""
    motion = _check("motion", motion, ndim=3)
    n_gen = motion.shape[1]
    if n_gen < pairs:
        raise ValueError(
            f"MModality with {pairs} pairs needs at least {pairs} generations per text, got {n_gen}"
        )
    a = np.stack([rng.choice(n_gen, pairs, replace=False) for _ in range(len(motion))])
    b = np.stack([rng.choice(n_gen, pairs, replace=False) for _ in range(len(motion))])
    rows = np.arange(len(motion))[:, None]
    return float(np.linalg.norm(motion[rows, a] - motion[rows, b], axis=-1).mean())


def confidence_interval(values) -> tuple[float, float]:
    """(mean, half-width of the 95% interval): 1.96 * std / sqrt(n), population std."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        raise ValueError("confidence_interval needs at least one replication")
    return float(v.mean(axis=0)), float(1.96 * v.std(axis=0) / np.sqrt(len(v)))


def replicate(metric: Callable[[np.random.Generator], float], reps: int, seed: int) -> dict:
    """Run ``metric(rng)`` ``reps`` times with independent generators from ``seed``;
    returns {"mean", "ci", "values"}."""
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    children = np.random.SeedSequence(seed).spawn(reps)
    values = [metric(np.random.default_rng(s)) for s in children]
    mean, ci = confidence_interval(values)
    return {"mean": mean, "ci": ci, "values": values}
