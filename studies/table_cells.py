"""Copy by-hand run summaries into the comparison's cell files, as ``harness sweep`` would write
them (its ``sweep`` block, with ``adopted_from`` naming the run), for ``harness tables``:

    python -m studies.table_cells stand=runs/run/stand            # a cell's own run
    python -m studies.table_cells --pushes stand=runs/run/stand_push physgt=runs/run/expert_push ...

Used because this machine holds no sweep cache (runs/sweeps) of the comparison: a cpu-profile
``harness sweep comparison`` (or ``harness reproduce``'s tables stage) plans the same runs
itself (``configs/sweeps/comparison.toml``, profile cpu: ``perturb``, ``perturb_run``)."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from harness.io import write_json_atomic
from harness.pipeline.sweep_file import read_sweep


def main(argv: list[str]) -> int:
    pushes = "--pushes" in argv
    sweep = read_sweep("comparison")
    labels = {c.name: c.label for c in sweep.cells}
    out = Path("results/tables/cpu/comparison") / ("pushes" if pushes else "")
    for arg in (a for a in argv if a != "--pushes"):
        cell, run = arg.split("=", 1)
        summary = json.loads((Path(run) / "summary.json").read_text())
        ev = Path(summary["evaluator"]["dir"]) / "evaluator.pt"
        summary["sweep"] = {"file": str(sweep.path), "name": sweep.name, "profile": "cpu", "cell": cell,
                            "label": labels[cell], "seed": 0, "key": None,
                            "evaluator_hash": hashlib.sha256(ev.read_bytes()).hexdigest()[:16],
                            "adopted_from": f"{run} ({summary['provenance']['command']})"}  # fmt: skip
        write_json_atomic(out / f"{cell}_seed0.json", summary)
        print(out / f"{cell}_seed0.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
