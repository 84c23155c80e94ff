"""MIND's training-caption options chosen on val (``configs/sweeps/mind_words.toml``).

``python -m studies.words_choice [--sweep FILE] [--profile P] [--cells DIR ...] [--evaluator DIR]
[--motions DIR] [--out DIR] [--quiet]``: after ``harness sweep mind_words --profile P --out
CELLS`` has trained each cell and rolled it out on val, this measures on every cell's
checkpoint the two figures the flips aim at (each skipped when its file already holds that
checkpoint's figure, so an interrupted call resumes):

- phrasings: ``studies.phrasings`` on ``results/generate/val_phrasings.toml``, 2 replications;
- switches: ``studies.caption_switch --pairs choose``, 8 replications;

and applies the sweep file's rule (``decide``) to every cell that has run (a flip with no val
run yet is listed as not run; the default, the first cell, must have one): a flip replaces the default (the first cell)
only if its target figure is better beyond the two cells' 95 % half-widths together and
neither its val top-3 nor its val falls is worse beyond theirs. A flip's target is named by
the option it sets (``TARGETS``). Writes ``OUT/choice.md`` and ``OUT/choice.json`` beside the
measurements (``OUT/<cell>/phrasings.json``, ``OUT/<cell>/switch.json``). The held-out
phrasings and the ``report`` pairs are not read.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from harness.io import write_json_atomic, write_text_atomic

VAL_PHRASINGS = "results/generate/val_phrasings.toml"
PHRASING_REPS, SWITCH_REPS = 2, 8
# the option a flip sets -> the figure it is meant to move
TARGETS = {"paraphrase": "phrasings", "switch_captions": "switches"}
FIGURE_NAMES = {"phrasings": "val-phrasing accuracy", "switches": "switched within 2 s (choose pairs)"}


def target_of(cell) -> str | None:
    """The target figure of a sweep cell: the one its single flipped option aims at."""
    named = sorted({TARGETS[k] for k in cell.sets if k in TARGETS})
    if len(named) > 1:
        raise ValueError(
            f"cell {cell.name}: flips {sorted(cell.sets)}, more than one target; one flip per cell"
        )
    return named[0] if named else None


def decide(default: dict, cell: dict, target: str) -> tuple[bool, str]:
    """The rule: ``default`` and ``cell`` are figure dicts (``top3``, ``top3_ci``, ``fall_rate``,
    ``fall_ci`` as ``harness.pipeline.tune.figures``; ``<target>`` and ``<target>_ci``).
    Whether the cell qualifies, and why."""
    top_m, fall_m = cell["top3_ci"] + default["top3_ci"], cell["fall_ci"] + default["fall_ci"]
    dt, df = cell["top3"] - default["top3"], cell["fall_rate"] - default["fall_rate"]
    gm = cell[f"{target}_ci"] + default[f"{target}_ci"]
    dg = cell[target] - default[target]
    if dt < -top_m:
        return False, f"top-3 lower beyond the intervals ({dt:+.3f}, margin {top_m:.3f})"
    if df > fall_m:
        return False, f"falls more beyond the intervals ({df:+.3f}, margin {fall_m:.3f})"
    if dg > gm:
        return (
            True,
            f"qualifies: {FIGURE_NAMES[target]} {dg:+.3f} (margin {gm:.3f}); top-3 {dt:+.3f}, falls {df:+.3f}",
        )
    return False, f"{FIGURE_NAMES[target]} {dg:+.3f}, within the intervals (margin {gm:.3f})"


def _same_file(a: str, b: str) -> bool:
    pa, pb = Path(a), Path(b)
    pa, pb = (pa / "model.pt" if pa.is_dir() else pa), (pb / "model.pt" if pb.is_dir() else pb)
    return pa.resolve() == pb.resolve()


def _measured(path: Path, ckpt: str) -> dict | None:
    """A measurement file's figures, if it was made with this checkpoint."""
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    return doc if doc.get("checkpoint") and _same_file(doc["checkpoint"], ckpt) else None


def measure_cell(
    name: str, ckpt: str, evaluator: str | None, motions: str, out: Path, progress: bool
) -> dict:
    """The two target figures of one checkpoint, measured or read back."""
    from evaluators.physics import fall_rate_ci
    from studies import caption_switch, phrasings

    cdir = out / name
    ph = _measured(cdir / "phrasings.json", ckpt)
    if ph is None:
        ph = phrasings.measure(VAL_PHRASINGS, "mind", ckpt, evaluator, reps=PHRASING_REPS, out=str(cdir),
                               progress=progress)  # fmt: skip
    sw = _measured(cdir / "switch.json", ckpt)
    if sw is None:
        sw = caption_switch.measure("choose", "mind", ckpt, evaluator, motions, reps=SWITCH_REPS,
                                    out=str(cdir / "switch.json"), progress=progress,
                                    rollouts=str(cdir / "switch_rollouts"))  # fmt: skip
    acc, n = float(ph["nearest_family_accuracy"]), int(ph["rollouts"])
    return {"phrasings": acc, "phrasings_ci": fall_rate_ci(acc, n), "phrasings_n": n,
            "switches": float(sw["switched"]["share"]), "switches_ci": float(sw["switched"]["ci"]),
            "switches_n": int(sw["switched"]["n"])}  # fmt: skip


def choose(sweep_file: str = "mind_words", profile: str = "cpu", cells: str | list = "results/tables",
           evaluator: str | None = None, motions: str = "runs/motions", out: str = "runs/words_choice",
           progress: bool = True) -> dict:  # fmt: skip
    from harness.pipeline.sweep_file import read_sweep
    from harness.pipeline.tune import figures

    sweep = read_sweep(sweep_file)
    outp = Path(out)
    rows = []
    dirs = [cells] if isinstance(cells, (str, Path)) else list(cells)
    for cell in sweep.cells:
        # the first of ``dirs`` that holds the cell (a flip run on other data has a dir of its own)
        found = [sorted((Path(d) / profile / sweep.name).glob(f"{cell.name}_seed*.json")) for d in dirs]
        files = next((f for f in found if f), [])
        if not files and rows:  # a flip not run yet: judged when it is (the default must be there)
            rows.append({"cell": cell.name, "label": cell.label, "sets": dict(cell.sets), "checkpoint": None,
                         "target": target_of(cell), "figures": None})  # fmt: skip
            continue
        if len(files) != 1:
            raise ValueError(
                f"{', '.join(str(Path(d) / profile / sweep.name) for d in dirs)}: cell {cell.name} has "
                f"{len(files)} summaries; run `harness sweep {sweep.name} --profile {profile} --out DIR` first "
                "(one seed)"
            )
        summary = json.loads(files[0].read_text())
        if summary.get("split") != "val":
            raise ValueError(f"{files[0]}: a {summary.get('split')} run; choices are made on val")
        ckpt = summary.get("checkpoint")
        if not ckpt:
            raise ValueError(f"{files[0]}: names no checkpoint")
        ev = evaluator or (summary.get("evaluator") or {}).get("dir")
        f = figures(summary) | measure_cell(cell.name, ckpt, ev, motions, outp, progress)
        rows.append({"cell": cell.name, "label": cell.label, "sets": dict(cell.sets), "checkpoint": ckpt,
                     "target": target_of(cell), "figures": f})  # fmt: skip
    base = rows[0]["figures"]
    for r in rows[1:]:
        if r["figures"] is None:
            r["adopt"], r["why"] = False, "not run yet"
        elif r["target"] is None:
            r["adopt"], r["why"] = False, "no target figure (flips no caption option)"
        else:
            r["adopt"], r["why"] = decide(base, r["figures"], r["target"])
    rows[0]["adopt"], rows[0]["why"] = None, "the default"
    adopted = {k: v for r in rows[1:] if r["adopt"] for k, v in r["sets"].items()}
    doc = {"sweep": str(sweep.path), "profile": profile, "rows": rows, "adopted": adopted,
           "complete": all(r["figures"] is not None for r in rows),
           "rule": "a flip replaces the default only if its target figure is better beyond the two cells' 95 % "
                   "half-widths together and neither val top-3 nor val falls is worse beyond theirs"}  # fmt: skip
    write_json_atomic(outp / "choice.json", doc)
    write_text_atomic(outp / "choice.md", _table(doc))
    return doc


def _table(doc: dict) -> str:
    lines = [f"# {Path(doc['sweep']).stem}: the choice on val", "", f"Rule: {doc['rule']}.", "",
             "| cell | top-3 | falls | val-phrasing accuracy | switched within 2 s | |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for r in doc["rows"]:
        f = r["figures"]
        if f is None:
            lines.append(f"| {r['label']} | — | — | — | — | {r['why']} |")
            continue
        lines.append(f"| {r['label']} | {f['top3']:.3f} ± {f['top3_ci']:.3f} | {100 * f['fall_rate']:.1f} % ± "
                     f"{100 * f['fall_ci']:.1f} | {f['phrasings']:.3f} ± {f['phrasings_ci']:.3f} | "
                     f"{f['switches']:.3f} ± {f['switches_ci']:.3f} | {r['why']} |")  # fmt: skip
    lines += [
        "",
        "Adopted: " + (json.dumps(doc["adopted"]) if doc["adopted"] else "none (the default stays)")
        + ("" if doc["complete"] else " (of the cells run so far)"),
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from harness.provenance import set_command

    p = argparse.ArgumentParser(prog="python -m studies.words_choice", description=__doc__.split("\n\n")[1])
    p.add_argument(
        "--sweep", default="mind_words", metavar="FILE", help="the sweep file (default mind_words)"
    )
    p.add_argument("--profile", default="cpu")
    p.add_argument("--cells", action="append", metavar="DIR",
                   help="harness sweep's --out (default results/tables); repeatable: each cell is read from the "
                   "first that holds it, e.g. a flip trained on other data first")  # fmt: skip
    p.add_argument("--evaluator", metavar="DIR", help="default: the one each cell's val run used")
    p.add_argument(
        "--motions", default="runs/motions", metavar="DIR", help="the motion library (val captions)"
    )
    p.add_argument("--out", default="runs/words_choice", metavar="DIR")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    set_command(["words_choice", *(sys.argv[1:] if argv is None else argv)])
    try:
        doc = choose(args.sweep, args.profile, args.cells or ["results/tables"], args.evaluator, args.motions,
                     args.out, not args.quiet)  # fmt: skip
    except ValueError as err:
        p.exit(2, f"error: {err}\n")
    print(_table(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
