"""``harness tables``: the paper's tables and its latent-size figure, from cell summaries only.

Reads the summaries ``harness sweep`` wrote (``DIR/PROFILE/SWEEP/CELL_seedS.json``) and writes,
per table of each sweep file, Markdown, LaTeX and CSV in the paper's layout: rows, columns
with their arrows, best in bold and second underlined among the methods (Diversity ranked by
closeness to Phys-GT's), 95 % intervals as the paper prints them; with several training
seeds, the mean of the seed means with an interval over seeds, labelled as such; a
"top-3 / Phys-GT" column (our evaluator and data are not the paper's, so ratios are what
compare); the paper's own numbers as a reference block; a footer with the profile,
replications, seeds and the data and evaluator hashes. A row whose data or evaluator hash
differs from the table's is refused, and a missing cell prints "—" with the reason. The
latent figure and MIND's training-compute curve are PNGs (matplotlib) and CSVs.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.budget import budget, read_rates, timed_hours
from harness.io import write_json_atomic, write_text_atomic
from harness.pipeline.sweep_file import DEFAULT_PROFILE, SWEEPS_DIR

PAPER_VALUES = SWEEPS_DIR / "paper_values.csv"
DOWN, UP, NEAR = "↓", "↑", "→"

# metric key -> (column title, direction, where in a summary)
T2M = {"top1": ("Top-1", UP), "top2": ("Top-2", UP), "top3": ("Top-3", UP), "fid": ("FID", DOWN),
       "mm_dist": ("MM Dist", DOWN), "diversity": ("Diversity", NEAR), "multimodality": ("MModality", UP)}  # fmt: skip
PHYSICS = {"floating_joints_mm": ("Floating, joints [mm]", DOWN), "floating_mm": ("Floating, geometry [mm]", DOWN),
           "jerk_mm_per_frame3": ("Jerk [mm/frame³]", DOWN), "fall_rate": ("Fall rate", DOWN),
           "fall_rate_push": ("Falls under pushes", DOWN), "real_time_factor": ("Real-time factor", UP)}  # fmt: skip
# read from the cell's push run (``CELLS/PROFILE/SWEEP/pushes/CELL_seedS.json``: the profile's
# ``perturb``), not from the cell's own summary
PUSHED = ("fall_rate_push",)
# metrics that time the machine rather than measure the rollouts: the same rollouts give others
# on another machine or another load (the pipeline's tables hash leaves their columns out)
TIMED = ("real_time_factor",)
# what each row's training cost (harness.budget), read from the checkpoint its run
# rolled out; not ranked. "budget_ratio": its training hours over MIND's row's, by the timed
# per-iteration costs where the profile names a rates file (harness.budget.timed_hours), else
# by the measured hours
BUDGET = {"iterations": "Iterations", "batch": "Batch", "parameters": "Parameters",
          "train_hours": "Training [h]", "budget_ratio": "Hours / MIND's"}  # fmt: skip
# the inference options a method's paper leaves open (``SamplingOption.open``), as the row's
# run sampled with them: the tuning that is part of the comparison; not ranked
OPEN = "open_settings"
LAYOUTS = {
    "comparison": (
        ("top1", "top2", "top3", "top3_ratio", "fid", "mm_dist", "diversity", "multimodality", OPEN, *BUDGET),
        "comparison",
    ),
    "physics_comparison": (tuple(PHYSICS), "physics_metric_comparsion"),
    "ablation": (("top1", "top2", "top3", "top3_ratio", "fid"), "ablation"),
    "physics_ablation": (tuple(k for k in PHYSICS if k not in PUSHED), "physics_metric_ablation"),
}
# the paper's row names for our cells (reference block)
PAPER_ROWS = {"physgt": "Phys-GT", "pdp": "PDP", "uniphys": "UniPhys", "closd": "CLoSD", "plan_track": "Kimodo++",
              "mind": "MIND"}  # fmt: skip


@dataclass
class Row:
    cell: str
    label: str
    values: dict  # metric -> (mean, ci) or None
    note: str = ""
    seeds: int = 0
    hashes: tuple = ()
    reference: bool = False  # Phys-GT or a row with no training (stand still): not ranked


def _is_reference(method: str) -> bool:
    """The Phys-GT row, or a method that loads no checkpoint (the stand-still floor)."""
    if method == "physgt":
        return True
    from harness.methods import needs_checkpoint

    try:
        return not needs_checkpoint(method)
    except ValueError:  # not built yet
        return False


def _metric(summary: dict, key: str):
    if key in T2M:
        m = summary.get("metrics", {}).get(key)
        return (m["mean"], m["ci"]) if m else None
    if key == "fall_rate":
        return (summary["fall_rate"], None) if "fall_rate" in summary else None
    if key == "fall_rate_push":  # a push run's fall rate, with a proportion's normal interval
        if "fall_rate" not in summary or not isinstance(summary.get("rollouts"), int):
            return None
        from evaluators.physics import fall_rate_ci

        return (summary["fall_rate"], fall_rate_ci(summary["fall_rate"], summary["rollouts"]))
    if key == "real_time_factor":
        if summary.get("simulated_seconds") and summary.get("rollout_seconds"):
            return (summary["simulated_seconds"] / summary["rollout_seconds"], None)
        return None
    p = summary.get("physics", {}).get(key)
    return (p["mean"], p["ci"]) if p else None


def _open_settings(summary: dict):
    """("guidance 1, schedule pyramid", None): the row's open sampling options as its run used
    them; "none" for a method whose paper leaves none open; None without a method."""
    from harness.methods import load_method

    try:
        opts = [o.name for o in load_method(summary["method"]).sampling_options if o.open]
    except (KeyError, ValueError):  # the Phys-GT row, or a method not built here
        return None
    used = summary.get("sampling") or {}
    text = ", ".join(f"{n.replace('_', ' ')} {used[n]:g}" if isinstance(used.get(n), float)
                     else f"{n.replace('_', ' ')} {used.get(n)}" for n in opts)  # fmt: skip
    return (text or "none", None)


def _ci_over_seeds(means: list[float]) -> float:
    return float(1.96 * np.std(means) / np.sqrt(len(means))) if len(means) > 1 else 0.0


def _rates_of(sweep, profile: str) -> dict[str, list[float]] | None:
    """The profile's timed per-iteration costs (its ``rates`` file), or None."""
    path = sweep.profile(profile).get("rates")
    return read_rates(path) if path else None


def _timed(cell, cost: dict | None, rates: dict[str, list[float]]) -> float | None:
    """The cell's timed training hours: its rates by cell name, else by the method whose
    checkpoint it rolls out (plan-then-track: CLoSD's planner)."""
    from harness.methods import trained_method

    if not cost or not cost.get("stages"):
        return None
    own = rates.get(cell.name)
    if own is None:
        try:
            own = rates.get(trained_method(cell.method))
        except ValueError:
            own = None
    return timed_hours(cost["stages"], own) if own else None


def load_rows(sweep, profile: str, cells_dir: Path, keys: tuple[str, ...]) -> list[Row]:
    rows = []
    rates = _rates_of(sweep, profile) if "budget_ratio" in keys else None
    for cell in sweep.cells:
        files = sorted((cells_dir / profile / sweep.name).glob(f"{cell.name}_seed*.json"))
        if not files:
            rows.append(Row(cell.name, cell.label, {}, cell.note or "not run yet"))
            continue
        summaries = [json.loads(f.read_text()) for f in files]
        pushed = _push_summaries(cells_dir / profile / sweep.name / "pushes", cell.name, summaries)
        values = {}
        cost = budget(summaries[0]) if any(k in BUDGET for k in keys) else None
        for k in keys:
            if k in ("top3_ratio", "budget_ratio"):
                continue
            if k in BUDGET:
                values[k] = (cost[k], None) if cost else None
                continue
            if k == OPEN:
                values[k] = _open_settings(summaries[0])
                continue
            got = [_metric(s, k) for s in (pushed if k in PUSHED else summaries)]
            if not got:
                values[k] = None
                continue
            if any(g is None for g in got):
                values[k] = None
            elif len(got) == 1:
                values[k] = got[0]
            else:  # mean of the seed means, interval over seeds
                means = [g[0] for g in got]
                values[k] = (float(np.mean(means)), _ci_over_seeds(means))
        if rates is not None:  # not a column: what the budget ratio is taken between
            t = _timed(cell, cost, rates)
            values["timed_hours"] = (t, None) if t is not None else None
        hashes = {
            (s.get("evaluator", {}).get("data_hash"), s.get("sweep", {}).get("evaluator_hash"))
            for s in summaries
        }
        rows.append(
            Row(
                cell.name,
                cell.label,
                values,
                seeds=len(files),
                hashes=tuple(sorted(hashes, key=str)),
                reference=_is_reference(cell.method),
            )
        )
    return rows


def _push_summaries(folder: Path, cell: str, summaries: list[dict]) -> list[dict]:
    """The cell's push runs of the seeds it has, those of its own data and evaluator."""
    own = {s.get("evaluator", {}).get("data_hash") for s in summaries}
    found = [json.loads(f.read_text()) for f in sorted(folder.glob(f"{cell}_seed*.json"))]
    return [s for s in found if s.get("evaluator", {}).get("data_hash") in own]


def _push_spec(sweep, profile: str, cells_dir: Path) -> str:
    """The pushes of the table's push runs, as their summaries record them (for the footer)."""
    specs = set()
    for f in sorted((cells_dir / profile / sweep.name / "pushes").glob("*.json")):
        p = json.loads(f.read_text()).get("perturb")
        if p:
            specs.add(f"push:dv={p['dv']:g},every={p['every']:g}")
    return ", ".join(sorted(specs))


def _check_hashes(rows: list[Row]) -> tuple:
    """The table's (data, evaluator) hashes: those of most rows; other rows are refused."""
    from collections import Counter

    counts = Counter(h for r in rows for h in r.hashes)
    if not counts:
        return (None, None)
    table = counts.most_common(1)[0][0]
    for r in rows:
        if r.hashes and set(r.hashes) != {table}:
            r.values, r.note = {}, f"refused: data / evaluator hash {r.hashes} is not the table's {table}"
    return table


def _ranks(rows: list[Row], key: str, direction: str, reference: float | None) -> dict[str, int]:
    """cell -> 1 (best) or 2 (second) among the method rows (Phys-GT and stand still excluded)."""
    scored = []
    for r in rows:
        v = r.values.get(key)
        if r.cell == "physgt" or r.reference or v is None:
            continue
        x = v[0]
        if direction == NEAR:
            if reference is None:
                continue
            x = -abs(x - reference)
        elif direction == DOWN:
            x = -x
        scored.append((x, r.cell))
    scored.sort(reverse=True)
    return {cell: i + 1 for i, (_, cell) in enumerate(scored[:2])}


def _fmt(v, digits: int = 4) -> str:
    mean, ci = v
    return f"{mean:.{digits}f}" + (f"±{ci:.{digits}f}" if ci is not None else "")


def _fmt_budget(key: str, value) -> str:
    if key == "parameters":
        return f"{value / 1e6:.2f} M"
    if key in ("train_hours", "budget_ratio"):
        return f"{value:.2f}"
    return str(value)


def render(sweep, layout: str, profile: str, cells_dir: Path) -> dict[str, str]:
    """The table ``layout`` of ``sweep`` as {"md", "tex", "csv"}."""
    keys, paper_table = LAYOUTS[layout]
    rows = load_rows(sweep, profile, cells_dir, keys)
    data_hash, ev_hash = _check_hashes(rows)
    gt = next((r for r in rows if r.cell == "physgt"), None)
    gt_top3 = gt.values.get("top3") if gt else None
    mind = next((r for r in rows if r.cell == "mind"), None)
    # load_rows read the rates file and gave the rows "timed_hours"; here only whether it did
    timed = "budget_ratio" in keys and bool(sweep.profile(profile).get("rates"))
    hours_key = "timed_hours" if timed else "train_hours"
    mind_hours = mind.values.get(hours_key) if mind else None
    for r in rows:
        if "top3_ratio" in keys and r.values.get("top3") and gt_top3:
            r.values["top3_ratio"] = (r.values["top3"][0] / gt_top3[0], None)
        if "budget_ratio" in keys and r.values.get(hours_key) and mind_hours and mind_hours[0]:
            r.values["budget_ratio"] = (r.values[hours_key][0] / mind_hours[0], None)
    titles = {**{k: f"{t} {d}" for k, (t, d) in T2M.items()}, **{k: f"{t} {d}" for k, (t, d) in PHYSICS.items()},
              "top3_ratio": "Top-3 / Phys-GT ↑", OPEN: "Open settings (val)", **BUDGET}  # fmt: skip
    directions = {
        **{k: d for k, (_, d) in T2M.items()},
        **{k: d for k, (_, d) in PHYSICS.items()},
        "top3_ratio": UP,
    }
    ranks = {
        k: _ranks(rows, k, directions[k], (gt.values.get(k) or (None,))[0] if gt else None)
        for k in keys
        if k not in BUDGET and k != OPEN
    }
    md = [f"| {'row'} | " + " | ".join(titles[k] for k in keys) + " |", "|---" * (len(keys) + 1) + "|"]
    tex = ["\\begin{tabular}{l" + "c" * len(keys) + "}", " & ".join(["", *[titles[k] for k in keys]]) + " \\\\",
           "\\hline"]  # fmt: skip
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["row", "seeds", *[f"{k}_{p}" for k in keys for p in ("mean", "ci")], "note"])
    for r in rows:
        cells_md, cells_tex, flat = [], [], []
        for k in keys:
            v = r.values.get(k)
            if v is None:
                reason = r.note or "not measured"
                cells_md.append(f"— ({reason})" if k == keys[0] else "—")
                cells_tex.append("--")
                flat += ["", ""]
                continue
            digits = 3 if k in ("fall_rate", "fall_rate_push", "real_time_factor", "top3_ratio") else 4
            text = v[0] if k == OPEN else _fmt_budget(k, v[0]) if k in BUDGET else _fmt(v, digits)
            rank = ranks.get(k, {}).get(r.cell)
            cells_md.append(f"**{text}**" if rank == 1 else f"<u>{text}</u>" if rank == 2 else text)
            tex_text = text.replace("±", "$\\pm$")
            cells_tex.append(f"\\textbf{{{tex_text}}}" if rank == 1 else f"\\underline{{{tex_text}}}" if rank == 2
                             else tex_text)  # fmt: skip
            flat += [v[0], "" if v[1] is None else v[1]]
        label = r.label + (f" (mean of {r.seeds} seeds)" if r.seeds > 1 else "")
        md.append(f"| {label} | " + " | ".join(cells_md) + " |")
        tex.append(" & ".join([label, *cells_tex]) + " \\\\")
        w.writerow([r.label, r.seeds, *flat, r.note])
    tex.append("\\end{tabular}")
    prof = sweep.profile(profile)
    seeds = prof.get("seeds", [0])
    reps = next((json.loads(f.read_text()).get("protocol", {}).get("reps")
                 for f in sorted((cells_dir / profile / sweep.name).glob("*.json"))
                 if "protocol" in json.loads(f.read_text())), None)  # fmt: skip
    footer = (f"Profile {profile}; {reps if reps is not None else '?'} replications per caption; training seeds "
              f"{', '.join(map(str, seeds))}" + (" (rows of several seeds: mean of the seed means, 95 % interval over "
              "seeds)" if len(seeds) > 1 else "") + f"; data {data_hash}; evaluator {ev_hash}. "
              "Bold: best, underlined: second among the methods (Phys-GT and the stand-still floor are references, not ranked); Diversity ranked by closeness to Phys-GT's. "
              "Floating, joints: the lowest body joint centre, max(h - 5 mm, 0) (CLoSD's code); Floating, geometry: "
              "the lowest point of the collision geometry. Jerk: third difference of body positions. "
              + ("Iterations, batch, parameters and training hours: what the rolled-out checkpoint's training cost "
                 "(its stages' iterations, its last stage's batch, the tensors it samples with, the workspace's "
                 "measured hours; harness/budget.py); Hours / MIND's: the budget ratio"
                 + (f", by timed hours (each stage's iterations times its cost per iteration, timed side by side on "
                    f"one machine: {sweep.profile(profile)['rates']}), since the measured hours of trainings that ran "
                    "under different loads do not compare. " if timed else ", by the measured hours. ")
                 if "iterations" in keys else "")
              + ("Open settings (val): the inference options each method's paper leaves open, as the row's run "
                 "used them, chosen on val by one rule for every method (configs/tuning/val.toml; results/tuning/). "
                 if OPEN in keys else "")
              + sweep.footer.replace("\n", " "))  # fmt: skip
    if any(k in PUSHED for k in keys):
        spec = _push_spec(sweep, profile, cells_dir)
        footer += (f" Falls under pushes: the fall rate under `--perturb {spec}` (docs/evaluation.md, Pushes), "
                   "95 % interval of a proportion; Phys-GT's: the tracking expert tracking each test clip from "
                   "the neutral pose under the same pushes (one attempt, no rewinds)." if spec else
                   " Falls under pushes: no push runs (a profile's `perturb`).")  # fmt: skip
    paper = _paper_block(paper_table, rows)
    md_text = f"# {sweep.name}: {layout} ({profile})\n\n" + "\n".join(md) + f"\n\n{footer}\n" + paper
    return {"md": md_text, "tex": "\n".join(tex) + "\n", "csv": buf.getvalue()}


def _paper_block(table: str, rows: list[Row]) -> str:
    lines = [x for x in PAPER_VALUES.read_text().splitlines() if x and not x.startswith("#")]
    got = [r for r in csv.DictReader(lines) if r["table"] == table]
    if not got:
        return ""
    metrics = list(dict.fromkeys(r["metric"] for r in got))
    names = list(dict.fromkeys(r["row"] for r in got))
    out = ["", "The paper's numbers (HumanML3D, its evaluator; for reference, not comparable cell by cell):", "",
           "| row | " + " | ".join(metrics) + " |", "|---" * (len(metrics) + 1) + "|"]  # fmt: skip
    for n in names:
        vals = {r["metric"]: r["mean"] + (f"±{r['ci']}" if r["ci"] else "") for r in got if r["row"] == n}
        out.append(f"| {n} | " + " | ".join(vals.get(m, "") for m in metrics) + " |")
    return "\n".join(out) + "\n"


def _save_figure(fig, table: str, out: Path, name: str) -> list[Path]:
    """A figure as OUT/NAME.png and its numbers as OUT/NAME.csv."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    png, csv_path = out / f"{name}.png", out / f"{name}.csv"
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    plt.close(fig)
    write_text_atomic(csv_path, table)
    return [png, csv_path]


def latent_figure(sweep, profile: str, cells_dir: Path, out: Path) -> list[Path]:
    """The latent-size figure: top-3 and FID against latent size (at 1/4) and downsampling
    (at 32), as PNG and CSV."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = load_rows(sweep, profile, cells_dir, ("top3", "fid"))
    points = []
    for r in rows:
        cell = next(c for c in sweep.cells if c.name == r.cell)
        latent, down = int(cell.sets.get("latent_dim", 32)), int(cell.sets.get("downsample", 4))
        points.append((latent, down, r.values.get("top3"), r.values.get("fid")))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["latent_dim", "downsample", "top3", "top3_ci", "fid", "fid_ci"])
    for lat, down, t3, fid in points:
        w.writerow([lat, down, *(t3 or ("", "")), *(fid or ("", ""))])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, (fixed, vary, name) in zip(axes, ((4, 0, "latent size (1/4 downsampling)"),
                                              (32, 1, "downsampling (latent 32)")), strict=True):  # fmt: skip
        sel = sorted(p for p in points if (p[1] if vary == 0 else p[0]) == fixed and p[2] is not None)
        xs = [p[vary] for p in sel]
        ax.errorbar(xs, [p[2][0] for p in sel], yerr=[p[2][1] or 0 for p in sel], marker="o", label="top-3 ↑")
        ax2 = ax.twinx()
        ax2.errorbar(xs, [p[3][0] for p in sel], yerr=[p[3][1] or 0 for p in sel], marker="s", color="C1",
                     label="FID ↓")  # fmt: skip
        ax.set_xlabel(name if vary == 0 else "downsampling factor")
        ax.set_ylabel("top-3")
        ax2.set_ylabel("FID")
        ax.set_xticks(xs)
        ax.set_title(name)
    return _save_figure(fig, buf.getvalue(), out, sweep.name)


def scale_figure(sweep, profile: str, cells_dir: Path, out: Path) -> list[Path]:
    """The training-compute curve: val top-3 as a fraction of Phys-GT's val top-3, and the fall
    rate, against the training samples seen (iterations x batch), one line per width; PNG and
    CSV with FID and root speed beside them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from harness.pipeline.sweep_file import resolved_config

    prof = sweep.profile(profile)
    rows = load_rows(sweep, profile, cells_dir, ("top3", "fid", "root_speed_m_s"))
    _check_hashes(rows)
    points = []
    for r in rows:
        cell = next(c for c in sweep.cells if c.name == r.cell)
        cfg = resolved_config(cell, prof, 0)
        files = sorted((cells_dir / profile / sweep.name).glob(f"{cell.name}_seed*.json"))
        summaries = [json.loads(f.read_text()) for f in files]
        falls = [(s["fall_rate"], s["rollouts"]) for s in summaries if "fall_rate" in s]
        fall = ci = ratio = None
        if falls:  # pooled over seeds: a proportion's normal interval
            n = sum(k for _, k in falls)
            fall = sum(p * k for p, k in falls) / n
            ci = 1.96 * float(np.sqrt(fall * (1 - fall) / n))
        refs = [s["physgt_val"]["top3"] for s in summaries if "physgt_val" in s]
        if r.values.get("top3") and refs:
            ratio = r.values["top3"][0] / float(np.mean(refs))
        points.append({"cell": cell.name, "label": cell.label, "width": cfg.get("width"), "iters": cfg["iters"],
                       "batch": cfg["batch"], "samples": cfg["iters"] * cfg["batch"], "top3": r.values.get("top3"),
                       "top3_ratio": ratio, "physgt_val_top3": float(np.mean(refs)) if refs else None,
                       "fid": r.values.get("fid"), "fall_rate": fall, "fall_rate_ci": ci,
                       "root_speed": r.values.get("root_speed_m_s"), "seeds": r.seeds, "note": r.note})  # fmt: skip
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["cell", "width", "iters", "batch", "samples", "top3", "top3_ci", "physgt_val_top3", "top3_ratio",
                "fid", "fid_ci", "fall_rate", "fall_rate_ci", "root_speed_m_s", "root_speed_ci", "seeds", "note"])  # fmt: skip
    for p in points:
        w.writerow([p["cell"], p["width"], p["iters"], p["batch"], p["samples"], *(p["top3"] or ("", "")),
                    p["physgt_val_top3"] if p["physgt_val_top3"] is not None else "",
                    "" if p["top3_ratio"] is None else p["top3_ratio"], *(p["fid"] or ("", "")),
                    "" if p["fall_rate"] is None else p["fall_rate"], "" if p["fall_rate_ci"] is None else p["fall_rate_ci"],
                    *(p["root_speed"] or ("", "")), p["seeds"], p["note"]])  # fmt: skip
    fig, (ax_t, ax_f) = plt.subplots(1, 2, figsize=(9, 3.4))
    for i, width in enumerate(sorted({p["width"] for p in points}, key=str)):
        sel = sorted((p for p in points if p["width"] == width and p["top3_ratio"] is not None),
                     key=lambda p: p["samples"])  # fmt: skip
        if not sel:
            continue
        xs = [p["samples"] for p in sel]
        ref = [p["physgt_val_top3"] for p in sel]
        ax_t.errorbar(xs, [p["top3_ratio"] for p in sel], yerr=[p["top3"][1] / r for p, r in zip(sel, ref, strict=True)],
                      marker="os^"[i % 3], label=f"width {width}")  # fmt: skip
        ax_f.errorbar(xs, [p["fall_rate"] for p in sel], yerr=[p["fall_rate_ci"] for p in sel], marker="os^"[i % 3],
                      label=f"width {width}")  # fmt: skip
    for ax, name in ((ax_t, "val top-3 / Phys-GT's"), (ax_f, "val fall rate")):
        ax.set_xscale("log")
        ax.set_xlabel("training samples (iterations x batch)")
        ax.set_ylabel(name)
        ax.set_title(name)
        ax.legend()
    return _save_figure(fig, buf.getvalue(), out, sweep.name)


def choice_table(sweep, profile: str, cells_dir: Path, out: Path) -> list[Path]:
    """A val sweep's choice: every cell against the first (the default), by the one rule of
    ``harness tune`` (``tune.choose``: a cell replaces the default only if it is at least as
    good on top-3 and falls and better on one, beyond the intervals). OUT/<sweep>_choice.md and
    .json; a cell not run yet is listed and not judged."""
    from harness.pipeline.tune import choose, figures

    judged, rows = [], []
    for cell in sweep.cells:
        files = sorted((cells_dir / profile / sweep.name).glob(f"{cell.name}_seed*.json"))
        if len(files) > 1:
            raise ValueError(f"{sweep.path}: cell {cell.name} has {len(files)} seeds; a choice reads one")
        summary = json.loads(files[0].read_text()) if files else None
        if summary is not None and summary.get("split") != "val":
            raise ValueError(f"{files[0]}: a {summary.get('split')} run; choices are made on val")
        rows.append((cell, figures(summary) if summary else None))
        if summary:
            judged.append(len(rows) - 1)
    if not rows or rows[0][1] is None:
        lines = [
            f"# {sweep.name}: the choice",
            "",
            f"The default ({sweep.cells[0].name}) is not run yet.",
            "",
        ]
        write_text_atomic(out / f"{sweep.name}_choice.md", "\n".join(lines))
        return [out / f"{sweep.name}_choice.md"]
    chosen, why = choose([rows[i][1] for i in judged], 0)
    verdict = dict(zip(judged, why, strict=True))
    lines = [f"# {sweep.name}: the choice on val", "",
             "Rule (harness tune's `dominates_default`): a cell replaces the first (the default) only if it is at "
             "least as good on top-3 and on falls and better on one, each beyond the two cells' 95 % half-widths "
             "together.", "", "| cell | top-3 | falls | rollouts | |", "|---|---|---|---|---|"]  # fmt: skip
    doc = []
    for i, (cell, f) in enumerate(rows):
        if f is None:
            lines.append(f"| {cell.label} | — | — | — | {cell.note or 'not run yet'} |")
            doc.append({"cell": cell.name, "figures": None})
            continue
        mark = ("**chosen** " if judged[chosen] == i else "") + verdict[i]
        lines.append(f"| {cell.label} | {f['top3']:.3f} ± {f['top3_ci']:.3f} | {100 * f['fall_rate']:.1f} % ± "
                     f"{100 * f['fall_ci']:.1f} | {f['rollouts']} | {mark} |")  # fmt: skip
        doc.append({"cell": cell.name, "figures": f, "why": verdict[i]})
    complete = len(judged) == len(rows)
    lines += [
        "",
        f"Chosen: {rows[judged[chosen]][0].name}" + ("" if complete else " (of the cells run so far)"),
        "",
    ]
    md, js = out / f"{sweep.name}_choice.md", out / f"{sweep.name}_choice.json"
    write_text_atomic(md, "\n".join(lines))
    write_json_atomic(js, {"sweep": sweep.name, "default": sweep.cells[0].name, "chosen": rows[judged[chosen]][0].name,
                           "complete": complete, "cells": doc})  # fmt: skip
    return [md, js]


FIGURES = {"latent": latent_figure, "scale": scale_figure, "choice": choice_table}


def make_tables(files: list[str], profile: str = DEFAULT_PROFILE, cells: str = "results/tables", out: str | None = None,
                formats: tuple[str, ...] = ("md", "tex", "csv")) -> list[Path]:  # fmt: skip
    from harness.pipeline.sweep_file import read_sweep

    cells_dir = Path(cells)
    out_dir = Path(out) if out else cells_dir / profile
    written = []
    for f in files:
        sweep = read_sweep(f)
        for layout in sweep.tables:
            if layout in FIGURES:
                written += FIGURES[layout](sweep, profile, cells_dir, out_dir)
                continue
            if layout not in LAYOUTS:
                raise ValueError(f"{f}: unknown table {layout!r}; known: {', '.join([*LAYOUTS, *FIGURES])}")
            rendered = render(sweep, layout, profile, cells_dir)
            for fmt in formats:
                path = out_dir / f"{layout}.{fmt}"
                write_text_atomic(path, rendered[fmt])
                written.append(path)
    return written


def _main(args: argparse.Namespace) -> int:
    formats = tuple(args.format.split(","))
    bad = sorted(set(formats) - {"md", "tex", "csv"})
    if bad:
        raise ValueError(f"--format {args.format}: md, tex and csv only")
    for path in make_tables(args.files, args.profile, args.cells, args.out, formats):
        print(path)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("tables", help="the paper's tables and figure from sweep cell summaries",
                       description=__doc__.split("\n\n")[1])  # fmt: skip
    p.add_argument("files", nargs="+", metavar="FILE", help="sweep files (configs/sweeps/*.toml)")
    p.add_argument(
        "--profile", default=DEFAULT_PROFILE, help=f"profile whose cells to read (default {DEFAULT_PROFILE})"
    )
    p.add_argument(
        "--cells",
        default="results/tables",
        metavar="DIR",
        help="where harness sweep wrote the cell summaries",
    )
    p.add_argument("--out", metavar="DIR", help="where to write (default CELLS/PROFILE)")
    p.add_argument("--format", default="md,tex,csv", help="md,tex,csv (default all three)")
    p.set_defaults(func=_main)
