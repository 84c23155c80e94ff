"""The expert's falls under pushes on library clips of one split (choosing the push size on val):

    python -m studies.push_survival --split val --per-family 4 --dv 0.25,0.5,0.75,1.0 --every 2 \\
        --out results/pushes/val_expert.json

Every chosen clip is tracked once from the neutral pose (one attempt, no rewinds) through the
rollout loop, with the pushes of ``push:dv=D,every=E`` drawn from (seed, rep 0, item), for
each size D; the clips are the first ``per_family`` of each family by clip id.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

from evaluators.physics import fall_rate_ci
from harness.io import write_json_atomic
from harness.rollout.loop import Item, rollout
from harness.rollout.perturb import PushSpec


def clip_items(motions: str, split: str, per_family: int) -> list[Item]:
    from harness.motion.store import load_library

    clips = sorted(load_library(motions, splits=(split,)), key=lambda c: c.clip_id)
    taken: Counter = Counter()
    items = []
    for c in clips:
        if taken[c.family] < per_family:
            taken[c.family] += 1
            items.append(Item(c.captions[0], c.num_frames - 1, c.clip_id, c.family))
    return items


def survival(items: list[Item], spec: PushSpec | None, motions: str, seed: int = 0, batch: int = 128) -> dict:
    from methods.expert.plugin import Expert

    policy = Expert.load(None, motions=motions)
    t0 = time.perf_counter()
    rolls = rollout(policy, [items], batch=batch, seed=seed, progress=False, perturb=spec)
    n = len(rolls)
    falls = sum(r.fallen for r in rolls)
    p = falls / n
    by_family = Counter(r.family for r in rolls if r.fallen)
    return {"perturb": spec.to_dict() if spec else None, "rollouts": n, "falls": int(falls), "fall_rate": p,
            "fall_rate_ci": fall_rate_ci(p, n), "up_rate": 1 - p,
            "falls_by_family": dict(sorted(by_family.items())), "seconds": time.perf_counter() - t0}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--motions", default="runs/motions")
    ap.add_argument("--split", default="val", choices=("train", "val", "test"))
    ap.add_argument("--per-family", type=int, default=4)
    ap.add_argument("--dv", default="0.25,0.5,0.75,1.0", help="push sizes, m/s (0: no pushes)")
    ap.add_argument("--every", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    items = clip_items(args.motions, args.split, args.per_family)
    out = {"split": args.split, "per_family": args.per_family, "clips": len(items), "seed": args.seed,
           "motions": args.motions, "sizes": []}  # fmt: skip
    for dv in (float(x) for x in args.dv.split(",")):
        res = survival(items, PushSpec(dv, args.every) if dv > 0 else None, args.motions, args.seed)
        res["dv"] = dv
        out["sizes"].append(res)
        print(json.dumps({k: res[k] for k in ("dv", "rollouts", "falls", "up_rate", "seconds")}), flush=True)
        write_json_atomic(Path(args.out), out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
