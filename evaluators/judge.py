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
            family = _vote(self.families, near)
            out[i] = {
                "caption_rank": 1 + int(np.sum(np.asarray(others) < d_own)),
                "captions_ranked": len(others) + 1,
                "nearest_family": family,
                "nearest": [
                    {"family": self.families[n], "similarity": round(float(sim[n]), 4)} for n in near
                ],
            }
        return out


def _vote(families: list[str], near: np.ndarray) -> str:
    votes = Counter(families[n] for n in near)
    best = max(votes.values())
    return next(families[n] for n in near if votes[families[n]] == best)


def reference_family_accuracy(evaluator, k: int = NEAREST) -> float:
    """How well the judge tells the families apart on Phys-GT's own motions: each test motion
    judged against the others, leaving out its own source clip and that clip's mirror
    (HumanML3D's and the library's ``M`` prefix), by the same k-nearest vote."""
    items = evaluator.test_items()
    fams = [it["family"] for it in items]
    source = np.array([it["clip_id"].removeprefix("M") for it in items])
    sim = evaluator.reference @ evaluator.reference.T
    hits = []
    for i in range(len(items)):
        s = np.where(source == source[i], -np.inf, sim[i])
        hits.append(_vote(fams, np.argsort(-s, kind="stable")[:k]) == fams[i])
    return float(np.mean(hits))


def rollout_family_accuracy(judge: Judge, rollouts) -> dict:
    """The share of a rollout set's main rollouts whose motion is nearest the family of the
    caption it answered (a library caption: ``harness run``'s test or val captions)."""
    t = rollouts.table[rollouts.table["group"] == "main"]
    verdicts = judge([rollouts.frames_of("states", r) for r in t.itertuples()], list(t["caption"]))
    judged = [(v["nearest_family"], f) for v, f in zip(verdicts, t["family"], strict=True) if v is not None]
    return {
        "rollouts": len(judged),
        "accuracy": float(np.mean([a == b for a, b in judged])) if judged else None,
    }


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json

    from evaluators.evaluator import Evaluator
    from harness.rollout.store import load_rollouts

    p = argparse.ArgumentParser(
        prog="python -m evaluators.judge",
        description="Nearest-family accuracy of the evaluator's judgement: on Phys-GT's own test motions "
        "(leave-one-clip-out), and on each rollout directory given (its library captions' families).",
    )
    p.add_argument("--evaluator", default="checkpoints/evaluator", metavar="DIR")
    p.add_argument(
        "--rollouts", action="append", default=[], metavar="DIR", help="a rollout directory (repeatable)"
    )
    args = p.parse_args(argv)
    ev = Evaluator.load(args.evaluator)
    out = {
        "evaluator": args.evaluator,
        "k": NEAREST,
        "physgt_leave_one_clip_out": reference_family_accuracy(ev),
    }
    judge = Judge(ev)
    for d in args.rollouts:
        out[d] = rollout_family_accuracy(judge, load_rollouts(d))
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
