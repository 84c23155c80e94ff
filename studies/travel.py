"""How far a method's rollouts travel against Phys-GT's, family by family.

A fall rate alone rewards standing still. This compares the root speed by family of a run
(``root_speed_by_family`` in its ``summary.json``: the rollouts that stayed up) with that of
Phys-GT on the same split (``harness eval --physgt DATA --split S``), and averages the
ratio over the library's locomotion families (``kind == "locomotion"`` in
``harness.motion.procedural.families``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def locomotion_families() -> list[str]:
    from harness.motion.procedural.families import FAMILIES

    return sorted(name for name, fam in FAMILIES.items() if fam.kind == "locomotion")


def _summary(path: str | Path) -> dict:
    path = Path(path)
    file = path / "summary.json" if path.is_dir() else path
    if not file.is_file():
        raise ValueError(f"{file}: no summary.json (run `harness run` or `harness eval` first)")
    summary = json.loads(file.read_text())
    if "root_speed_by_family" not in summary:
        raise ValueError(f"{file}: no root_speed_by_family (re-evaluate it with `harness eval`)")
    return summary


def travel(run: dict, physgt: dict, families: list[str] | None = None) -> dict:
    """Per family the run's root speed over Phys-GT's, and the mean of those ratios over
    ``families`` (default: the locomotion families) present in both; families where every
    rollout fell have no speed and are listed under ``"no_rollout_stayed_up"``."""
    mine, ref = run["root_speed_by_family"], physgt["root_speed_by_family"]
    ratio = {f: mine[f] / ref[f] for f in sorted(mine) if ref.get(f, 0.0) > 0}
    chosen = locomotion_families() if families is None else families
    used = [f for f in chosen if f in ratio]
    return {
        "ratio_by_family": ratio,
        "families": used,
        "mean_ratio": sum(ratio[f] for f in used) / len(used) if used else None,
        "no_rollout_stayed_up": sorted(f for f in chosen if f in ref and f not in mine),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.travel",
        description="Root speed by family of a run against Phys-GT's, and its mean over the "
        "locomotion families: read next to the fall rate, since standing still never falls.",
    )
    p.add_argument("run", help="a run directory or summary.json (harness run / harness eval)")
    p.add_argument("physgt", help="Phys-GT physics of the same split (harness eval --physgt)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = p.parse_args(argv)
    try:
        out = travel(_summary(args.run), _summary(args.physgt))
    except ValueError as err:
        p.error(str(err))
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print("| family | root speed / Phys-GT |\n|---|---|")
    for f, r in out["ratio_by_family"].items():
        print(f"| {f}{' (locomotion)' if f in out['families'] else ''} | {r:.2f} |")
    mean = out["mean_ratio"]
    print(f"\nlocomotion mean: {mean:.2f}" if mean is not None else "\nlocomotion mean: none stayed up")
    if out["no_rollout_stayed_up"]:
        print(f"every rollout fell: {', '.join(out['no_rollout_stayed_up'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
