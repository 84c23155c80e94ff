"""The T2M table over replications (HumanML3D practice): which embeddings each metric sees.

Replication r evaluates the r-th set of (caption, motion) pairs: R-Precision and MM Dist on
the pairs, FID of the motions against the Phys-GT test reference, Diversity over the
motions; MModality on a separate (texts, generations) set. Means and 95% intervals come from
``t2m_metrics.confidence_interval`` over the replications.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from evaluators import t2m_metrics as m

DIVERSITY_PAIRS = 300
MM_PAIRS = 10


def t2m_table(
    pairs: Sequence[tuple[np.ndarray, np.ndarray]],
    reference: np.ndarray,
    seed: int,
    diversity_pairs: int = DIVERSITY_PAIRS,
    multimodal: np.ndarray | None = None,
    mm_pairs: int = MM_PAIRS,
) -> dict:
    """``pairs``: one (text (N, D), motion (N, D)) per replication; ``reference`` (M, D);
    ``multimodal``: optional (texts, generations, D). Returns {metric: {"mean", "ci"}} for
    top1, top2, top3, fid, mm_dist, diversity (and multimodality), plus "reps" and the
    pair counts actually used."""
    if not pairs:
        raise ValueError("no replications to evaluate")
    n = min(len(t) for t, _ in pairs)
    div_pairs = min(diversity_pairs, n)
    rows: dict[str, list[float]] = {k: [] for k in ("top1", "top2", "top3", "fid", "mm_dist", "diversity")}
    children = np.random.SeedSequence(seed).spawn(len(pairs))
    for (text, motion), child in zip(pairs, children, strict=True):
        rng = np.random.default_rng(child)
        top = m.r_precision(text, motion, rng)
        for k in range(3):
            rows[f"top{k + 1}"].append(float(top[k]))
        rows["mm_dist"].append(m.mm_dist(text, motion))
        rows["fid"].append(m.fid(motion, reference))
        rows["diversity"].append(m.diversity(motion, rng, pairs=div_pairs))
    out: dict = {}
    for k, v in rows.items():
        mean, ci = m.confidence_interval(v)
        out[k] = {"mean": mean, "ci": ci}
    if multimodal is not None:
        mm = m.replicate(lambda rng: m.multimodality(multimodal, rng, pairs=mm_pairs), len(pairs), seed + 1)
        out["multimodality"] = {"mean": mm["mean"], "ci": mm["ci"]}
    out["reps"] = len(pairs)
    out["pairs_per_rep"] = int(n)
    out["diversity_pairs"] = int(div_pairs)
    return out


def random_pairing_top1(text: np.ndarray, motion: np.ndarray, reps: int, seed: int) -> dict:
    """R-Precision top-1 when each text is paired with a random other motion (chance level,
    about 1/32 with batches of 32)."""

    def once(rng: np.random.Generator) -> float:
        return float(m.r_precision(text, motion[rng.permutation(len(motion))], rng, top_k=1)[0])

    r = m.replicate(once, reps, seed)
    return {"mean": r["mean"], "ci": r["ci"]}
