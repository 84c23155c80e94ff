"""The evaluator's judgement of a motion answering a caption of one's own (``harness generate``).

For one motion (a state sequence) and the caption it answered:

* ``caption_rank``: the rank of that caption among the evaluator's test captions plus itself,
  by distance to the motion in the shared embedding space (1: no test caption is nearer);
* ``nearest``: the ``k`` Phys-GT test motions nearest to it (the FID reference), with their
  families and cosine similarities, and ``nearest_family``: the family with the most of them
  (ties to the nearest). It says which behaviour of the library the motion looks like.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

#: shorter segments are not judged (the evaluator's motion tokens cover 4 frames each)
MIN_FRAMES = 8
NEAREST = 5


class Judge:
    def __init__(self, evaluator, k: int = NEAREST):
        items = evaluator.test_items()
        if evaluator.reference is None or len(evaluator.reference) != len(items):
            raise ValueError(f"{evaluator.root}: the evaluator's reference does not match its test items")
        self.ev, self.k = evaluator, int(k)
        self.families = [it["family"] for it in items]
        self.test_captions = sorted({c for it in items for c in it["captions"]})
        self.test_text = evaluator.embed_texts(self.test_captions)

    def __call__(self, states: list[np.ndarray], captions: list[str]) -> list[dict | None]:
        """One judgement per (T_i, 358) motion and the caption it answered (None when too short)."""
        keep = [i for i, s in enumerate(states) if len(s) >= MIN_FRAMES]
        out: list[dict | None] = [None] * len(states)
        if not keep:
            return out
        motion = self.ev.embed_motions([states[i] for i in keep])
        own = self.ev.embed_texts([captions[i] for i in keep])
        for j, i in enumerate(keep):
            d_own = float(np.linalg.norm(motion[j] - own[j]))
            d_test = np.linalg.norm(self.test_text - motion[j], axis=1)
            others = [d for c, d in zip(self.test_captions, d_test, strict=True) if c != captions[i]]
            sim = self.ev.reference @ motion[j]
            near = np.argsort(-sim, kind="stable")[: self.k]
            votes = Counter(self.families[n] for n in near)
            best = max(votes.values())
            family = next(self.families[n] for n in near if votes[self.families[n]] == best)
            out[i] = {
                "caption_rank": 1 + int(np.sum(np.asarray(others) < d_own)),
                "captions_ranked": len(others) + 1,
                "nearest_family": family,
                "nearest": [
                    {"family": self.families[n], "similarity": round(float(sim[n]), 4)} for n in near
                ],
            }
        return out
