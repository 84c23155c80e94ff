"""How far out each family's motion goes, a run's rollouts against Phys-GT's episodes.

A fall rate says that a family falls, not how. ``root_excursion`` (``evaluators.physics``)
is the pelvis's largest horizontal distance from its start; a policy that commits further
than the data does in a family (a lunge that keeps going instead of stepping back) shows it
here. A fallen rollout counts only up to ``margin`` seconds before its fall frame, so that the
slide of the fall itself is not excursion; its rows are still in ``falls``.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from evaluators.physics import root_excursion
from harness.motion.clip import FPS

#: below this Phys-GT excursion (m) a family stays in place and a ratio would only divide by
#: noise: the run's own excursion is its drift
MIN_REFERENCE_M = 0.05


def run_excursions(rs, margin_s: float = 0.5) -> dict[str, dict]:
    """Per family of a rollout set's main group: rollouts, falls, and the median excursion
    (m) over every rollout, each up to ``margin_s`` before its fall (a rollout that falls
    sooner than that counts from its first frames only)."""
    cut = int(round(margin_s * FPS))
    per: dict[str, list] = {}
    for row in rs.group("main").itertuples():
        pos = rs.frames_of("body_pos", row)
        if row.fallen and row.fall_frame >= 0:
            pos = pos[: max(1, int(row.fall_frame) - cut)]
        per.setdefault(row.family, []).append((root_excursion(pos), bool(row.fallen)))
    return {f: {"rollouts": len(v), "falls": sum(fell for _, fell in v),
                "excursion_m": float(np.median([e for e, _ in v]))} for f, v in sorted(per.items())}  # fmt: skip


def physgt_excursions(data, split: str) -> dict[str, dict]:
    """Per family: episodes and the median excursion (m) of the successful clean episodes of ``split``."""
    rows = data.split_episodes(split, clean_only=True)
    if rows.empty:
        raise ValueError(f"{data.root}: no successful clean episodes in the {split} split")
    per: dict[str, list[float]] = {}
    for row in rows.itertuples():
        lo = int(row.row_offset)
        per.setdefault(row.family, []).append(root_excursion(data.body_pos[lo : lo + int(row.row_count)]))
    return {f: {"episodes": len(v), "excursion_m": float(np.median(v))} for f, v in sorted(per.items())}


def compare(run: dict[str, dict], ref: dict[str, dict]) -> dict[str, dict]:
    """The two side by side, with the run's excursion over Phys-GT's where both have the family
    and Phys-GT's goes at least ``MIN_REFERENCE_M`` out."""
    out = {}
    for f in sorted(set(run) | set(ref)):
        r, g = run.get(f), ref.get(f)
        ratio = (
            r["excursion_m"] / g["excursion_m"] if r and g and g["excursion_m"] >= MIN_REFERENCE_M else None
        )
        out[f] = {"run": r, "physgt": g, "ratio": ratio}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.excursion",
        description="Per family, how far the pelvis goes from its start (median of the largest "
        "horizontal distance, m) in a run's rollouts and in Phys-GT's episodes of the same split, "
        "next to the run's falls: a family that falls because it overshoots shows a ratio above 1 "
        f"(no ratio where Phys-GT's stays within {MIN_REFERENCE_M} m).",
    )
    p.add_argument("rollouts", help="a rollout directory (harness run --out DIR)")
    p.add_argument("--physgt", required=True, help="the Phys-GT dataset the run's captions come from")
    p.add_argument(
        "--split", default="test", choices=("train", "val", "test"), help="the run's split (default test)"
    )
    p.add_argument("--margin", type=float, default=0.5,
                   help="seconds before a fall frame where a fallen rollout stops counting (default 0.5)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--out", help="also write the figures (with provenance) to this JSON file")
    args = p.parse_args(argv)
    from harness.data.episodes import load_dataset
    from harness.io import write_json_atomic
    from harness.provenance import provenance
    from harness.rollout.store import load_rollouts

    if args.margin < 0:
        p.error(f"--margin {args.margin}: must be >= 0")
    try:
        rs = load_rollouts(args.rollouts)
        data = load_dataset(args.physgt, verify=False)
        out = compare(run_excursions(rs, args.margin), physgt_excursions(data, args.split))
    except ValueError as err:
        p.error(str(err))
    if args.out:
        given = list(sys.argv[1:] if argv is None else argv)
        prov = provenance(vars(args), data.data_hash)
        prov["command"] = " ".join(["python -m studies.excursion", *given])
        prov["argv"] = ["python", "-m", "studies.excursion", *given]
        write_json_atomic(args.out, {"by_family": out, "rollouts_method": rs.manifest.get("method"),
                                     "margin_s": args.margin, "provenance": prov})  # fmt: skip
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print("| family | falls | excursion [m] | Phys-GT's [m] | ratio |\n|---|---|---|---|---|")
    for f, v in out.items():
        r, g = v["run"], v["physgt"]
        falls = f"{r['falls']}/{r['rollouts']}" if r else "-"
        mine = f"{r['excursion_m']:.2f}" if r else "-"
        ref = f"{g['excursion_m']:.2f}" if g else "-"
        ratio = f"{v['ratio']:.2f}" if v["ratio"] is not None else "-"
        print(f"| {f} | {falls} | {mine} | {ref} | {ratio} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
