"""Does the tracking expert survive the planner's plans? Falls of the planner rows beside the
expert's own on the library's clips, on val, in physics, from the neutral pose.

``python -m studies.plan_tracking --ckpt PATH --motions DIR [--guidance 1 5] [--per-family 4]
[--tracker JSON] [--no-expert] [--seed 0] --out FILE.json``

The episodes are the first ``per_family`` val clips of every family of the motion library, by
clip id (the caption each rollout answers is its clip's first caption, its length the clip's
as a test item's is): the
expert tracking each clip itself (``methods.expert``: one attempt, default gains, no rewinds),
and, at each guidance weight, the CLoSD planner's plans tracked by the same expert open loop
(plan-then-track) and closed loop (CLoSD). A plan that passes ``studies.plan_quality`` (guidance
1: 0.04 m in its first two frames) and still falls where the clip does not is the tracker's
limit, not the planner's. ``--tracker`` is the CLoSD rows' own option (a gain set, or another
``harness.experts`` plugin such as ``{"expert": "learned_tracker", "checkpoint": DIR}``); the
learned tracker's row on the clips themselves is ``harness track`` on the same episodes.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def val_items(motions: str, per_family: int, split: str = "val") -> list:
    """The first ``per_family`` clips of every family of ``split`` as rollout items (the same
    episodes as ``studies.push_survival``'s choice of the push size)."""
    from studies.push_survival import clip_items

    items = clip_items(motions, split, per_family)
    if not items:
        raise ValueError(f"{motions}: no {split} clips")
    return items


def falls(rolls) -> dict:
    """Overall and per-family falls of a rollout list, with a 95 % Wilson interval overall."""
    fell = np.array([r.fallen for r in rolls], bool)
    n, k = len(fell), int(fell.sum())
    z, p = 1.96, k / n
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    fam: dict[str, list[int]] = {}
    for r in rolls:
        fam.setdefault(r.family, [0, 0])
        fam[r.family][0] += int(r.fallen)
        fam[r.family][1] += 1
    return {"rollouts": n, "falls": k, "fall_rate": p, "ci95": [centre - half, centre + half],
            "by_family": {f: {"falls": a, "rollouts": b} for f, (a, b) in sorted(fam.items())}}  # fmt: skip


def run(
    ckpt: str,
    motions: str,
    guidances: list[float],
    per_family: int,
    seed: int,
    out: str | None,
    tracker: str | None = None,
    expert_row: bool = True,
) -> dict:
    import torch

    from harness.io import write_json_atomic
    from harness.provenance import provenance
    from harness.resolve import resolve_policy
    from harness.rollout.loop import rollout

    torch.set_num_threads(1)
    items = val_items(motions, per_family)
    rows = {}
    t0 = time.perf_counter()
    if expert_row:
        expert = resolve_policy("expert", sampling={"motions": motions}).policy
        rows["expert on the clips"] = falls(
            rollout(expert, [items], batch=len(items), seed=seed, progress=False)
        )
    extra = {} if tracker is None else {"tracker": tracker}
    for g in guidances:
        for name in ("plan_track", "closd"):
            policy = resolve_policy(name, ckpt, {"guidance": float(g), **extra}).policy
            rolls = rollout(policy, [items], batch=len(items), seed=seed, progress=False)
            rows[f"{name} at guidance {g:g}"] = falls(rolls)
    summary = {"split": "val", "per_family": per_family, "episodes": len(items), "seed": seed,
               "checkpoint": ckpt, "motions": motions, "tracker": tracker, "rows": rows,
               "seconds": time.perf_counter() - t0,
               "provenance": provenance({"ckpt": ckpt, "motions": motions, "guidance": guidances,
                                         "per_family": per_family, "tracker": tracker}, None, seed)}  # fmt: skip
    if out:
        summary["provenance"]["command"] = " ".join(["python -m studies.plan_tracking", *sys.argv[1:]])
        write_json_atomic(out, summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.plan_tracking", description=__doc__.split("\n\n")[0])
    p.add_argument("--ckpt", default="checkpoints/closd/cpu/model.pt", help="the CLoSD planner (model.pt)")
    p.add_argument(
        "--motions", default="runs/motions", metavar="DIR", help="motion library (default runs/motions)"
    )
    p.add_argument("--guidance", type=float, nargs="+", default=[1.0, 5.0], help="planner guidance weights")
    p.add_argument("--per-family", type=int, default=4, help="val clips per family (default 4)")
    p.add_argument(
        "--tracker",
        metavar="JSON",
        help="the planner rows' tracker (their --tracker option; default: the config's expert)",
    )
    p.add_argument("--no-expert", action="store_true", help="leave out the expert-on-the-clips row")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--out", metavar="FILE.json", help="write the figures here")
    args = p.parse_args(argv)
    s = run(
        args.ckpt,
        args.motions,
        args.guidance,
        args.per_family,
        args.seed,
        args.out,
        args.tracker,
        not args.no_expert,
    )
    for name, r in s["rows"].items():
        print(f"{name:32s} falls {r['falls']:4d} / {r['rollouts']}  ({100 * r['fall_rate']:.1f} %, "
              f"95 % CI {100 * r['ci95'][0]:.1f}-{100 * r['ci95'][1]:.1f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
