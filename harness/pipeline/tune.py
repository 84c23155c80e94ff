"""``harness tune``: every method's open inference settings chosen on val, by one rule.

A tuning file (``configs/tuning/*.toml``) holds the rule, the run options and, per method, its
faithful default and the grid of the options its paper leaves open (the options the method
declares ``open``). ``harness tune FILE``:

1. checks every method, option and value against the registry before anything runs;
2. rolls every grid point out on val (``harness run --split val``, child processes, ``--jobs``
   at a time), each in a directory named by its content (method, checkpoint hash, options,
   evaluator and data hashes, run options, seed), so an interrupted tuning resumes and a point
   two files share runs once;
3. applies the rule (``choose``) to the points' summaries and writes, per method,
   ``RESULTS/<method>.json`` (every point's figures, the rule, the choice, provenance) and
   ``RESULTS/<method>.md`` (the val table).

The rule (``dominates_default``, the one kind there is): a point replaces the faithful default
only if it is at least as good on top-3 and on falls and better on one, each beyond the two
points' 95 % half-widths together; the highest top-3 among those, then the lowest fall rate,
then the first listed.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from harness.cli_args import positive_int
from harness.io import sha256_file, write_json_atomic, write_text_atomic

TUNING_DIR = Path(__file__).resolve().parents[2] / "configs" / "tuning"
RULES = ("dominates_default",)


@dataclass(frozen=True)
class MethodGrid:
    method: str  # the registered method the row runs
    default: dict
    grid: dict  # option -> values, in the file's order
    ckpt: str | None = None  # None: the method's default checkpoint (runs/ first, else shipped)
    row: str = ""  # the table's name: the method's, or a variant row's (``method = "..."`` in it)

    @property
    def variant(self) -> bool:
        return bool(self.row) and self.row != self.method

    def points(self) -> list[dict]:
        """Every combination of the grid's values (the last option varying fastest)."""
        names = list(self.grid)
        return [dict(zip(names, vals, strict=True)) for vals in itertools.product(*self.grid.values())]

    def default_index(self) -> int:
        pts = self.points()
        full = {**pts[0], **self.default}
        return pts.index(full)


@dataclass(frozen=True)
class Tuning:
    path: Path
    name: str
    rule: str
    run: tuple[str, ...]
    seed: int
    methods: dict[str, MethodGrid] = field(default_factory=dict)


def tuning_path(path: str | Path) -> Path:
    """``path``, or for a bare name (``val``) configs/tuning/<name>.toml (relative to the
    checkout when run from it, as sweep files are: results record the path)."""
    from harness.pipeline.sweep_file import project_file

    return project_file(path, TUNING_DIR)


def read_tuning(path: str | Path) -> Tuning:
    """The tuning file, every method, option and value checked (errors name the file and field)."""
    from harness.methods import available_methods, load_method
    from harness.resolve import check_sampling

    path = tuning_path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such tuning file") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: invalid TOML ({err})") from None
    rule = (doc.get("rule") or {}).get("kind")
    if rule not in RULES:
        raise ValueError(f"{path}: [rule] kind = {rule!r}; known: {', '.join(RULES)}")
    known = available_methods()
    methods = {}
    for row, entry in (doc.get("methods") or {}).items():
        where = f"{path}: [methods.{row}]"
        name = entry.get("method", row)  # a variant row names the method it runs
        if name not in known:
            what = "unknown method" if name == row else f"method = {name!r}: unknown method"
            raise ValueError(f"{where}: {what}; known: {', '.join(sorted(known))}")
        grid, default = entry.get("grid"), entry.get("default")
        if (
            not isinstance(grid, dict)
            or not grid
            or not all(isinstance(v, list) and v for v in grid.values())
        ):
            raise ValueError(f"{where}: grid must map each option to a non-empty list of values")
        if not isinstance(default, dict) or set(default) != set(grid):
            raise ValueError(f"{where}: default must give a value for each grid option ({', '.join(grid)})")
        declared = {o.name: o for o in load_method(name).sampling_options}
        for opt in grid:
            if opt not in declared:
                raise ValueError(
                    f"{where}: {name} has no sampling option {opt!r}; it has {', '.join(declared)}"
                )
            if not declared[opt].open:
                raise ValueError(f"{where}: {name} does not declare {opt!r} open (its paper fixes it)")
        g = MethodGrid(name, dict(default), {k: list(v) for k, v in grid.items()}, entry.get("ckpt"), row)
        for point in g.points():
            try:
                check_sampling(load_method(name), point)
            except ValueError as err:
                raise ValueError(f"{where}: {err}") from None
        if {**g.points()[0], **g.default} not in g.points():
            raise ValueError(f"{where}: the default {default} is not a point of the grid")
        methods[row] = g
    if not methods:
        raise ValueError(f"{path}: no [methods.NAME] tables")
    return Tuning(path, str(doc.get("name", path.stem)), rule, tuple(str(a) for a in doc.get("run", [])),
                  int(doc.get("seed", 0)), methods)  # fmt: skip


# --- the rule -------------------------------------------------------------------------------


def figures(summary: dict) -> dict:
    """A val run's two figures and their 95 % half-widths: top-3 as the hit rate pooled over
    the replications' full batches (the proportion's normal interval over those pairs) and the
    fall rate over every rollout (the same interval, ``evaluators.physics.fall_rate_ci``)."""
    from evaluators.physics import fall_rate_ci
    from evaluators.t2m_metrics import BATCH

    m = summary["metrics"]
    per = int(m["pairs_per_rep"])
    pairs = int(m["reps"]) * (per - per % BATCH)  # R-precision drops a last incomplete batch
    top3 = float(m["top3"]["mean"])
    fall = float(summary["fall_rate"])
    return {"top3": top3, "top3_ci": fall_rate_ci(top3, pairs), "pairs": pairs,
            "fall_rate": fall, "fall_ci": fall_rate_ci(fall, int(summary["rollouts"])),
            "rollouts": int(summary["rollouts"])}  # fmt: skip


def choose(figs: list[dict], default: int) -> tuple[int, list[str]]:
    """The rule ``dominates_default`` over the points' ``figures``: the chosen index and, per
    point, why it was or was not a candidate."""
    d = figs[default]
    why, qualified = [], []
    for i, f in enumerate(figs):
        if i == default:
            why.append("the faithful default")
            continue
        top_m, fall_m = f["top3_ci"] + d["top3_ci"], f["fall_ci"] + d["fall_ci"]
        dt, df = f["top3"] - d["top3"], d["fall_rate"] - f["fall_rate"]  # > 0: better
        if dt < -top_m:
            why.append(f"top-3 lower beyond the intervals ({dt:+.3f}, margin {top_m:.3f})")
        elif df < -fall_m:
            why.append(f"falls more beyond the intervals ({-df:+.3f}, margin {fall_m:.3f})")
        elif dt > top_m or df > fall_m:
            qualified.append(i)
            gains = [f"top-3 {dt:+.3f} (margin {top_m:.3f})" if dt > top_m else "",
                     f"falls {-df:+.3f} (margin {fall_m:.3f})" if df > fall_m else ""]  # fmt: skip
            why.append("qualifies: " + ", ".join(g for g in gains if g))
        else:
            why.append(f"within the intervals of the default (top-3 {dt:+.3f}, falls {-df:+.3f})")
    if not qualified:
        return default, why
    best = min(qualified, key=lambda i: (-figs[i]["top3"], figs[i]["fall_rate"], i))
    return best, why


# --- running the points ---------------------------------------------------------------------


@dataclass(frozen=True)
class Point:
    method: str
    options: dict
    key: str
    out: Path
    argv: tuple[str, ...]


def _flags(options: dict) -> list[str]:
    return [a for k, v in options.items() for a in ("--" + k.replace("_", "-"), str(v))]


def plan(t: Tuning, data: Path, evaluator: Path, cache: Path, only: list[str] | None = None,
         ckpts: dict[str, str] | None = None, skipped: list[str] | None = None) -> dict[str, list[Point]]:  # fmt: skip
    """Every method's points, keyed by content. ``ckpts``: method -> checkpoint, in place of
    the file's ``ckpt`` or the method's default (a checkpoint trained since the file was written).
    A variant row with no checkpoint named is an error when ``only`` names it, else it is left
    out and a line saying so goes to ``skipped`` (its training may not exist yet)."""
    from harness.data.episodes import load_dataset
    from harness.methods import needs_checkpoint
    from harness.resolve import default_checkpoint

    ckpts = dict(ckpts or {})
    missing = sorted((set(only or []) | set(ckpts)) - set(t.methods))
    if missing:
        raise ValueError(f"{t.path}: no [methods.{missing[0]}]; it has {', '.join(t.methods)}")
    unnamed = set()
    for name, g in t.methods.items():  # a variant row's checkpoint is not its method's default
        if (
            (not only or name in only)
            and g.variant
            and not (ckpts.get(name) or g.ckpt)
            and needs_checkpoint(g.method)
        ):
            why = (f"{t.path}: [methods.{name}]: a variant row of {g.method} needs its checkpoint "
                   f"(ckpt = PATH in the file, or --ckpt {name}=PATH)")  # fmt: skip
            if only:
                raise ValueError(why)
            unnamed.add(name)
            if skipped is not None:
                skipped.append(why + ": skipped")
    if not (data / "manifest.json").is_file():
        raise ValueError(f"--data {data}: no Phys-GT dataset there (made by `harness collect`, or "
                         f"`harness reproduce --out runs --until physgt`)")  # fmt: skip
    ev_file = evaluator / "evaluator.pt"
    if not ev_file.is_file():
        raise ValueError(f"--evaluator {evaluator}: no evaluator.pt there")
    data_hash, ev_hash = load_dataset(data).data_hash, sha256_file(ev_file)[:16]
    out: dict[str, list[Point]] = {}
    for name, g in t.methods.items():
        if (only and name not in only) or name in unnamed:
            continue
        given = ckpts.get(name) or g.ckpt
        method = g.method
        ckpt = Path(given) if given else (default_checkpoint(method) if needs_checkpoint(method) else None)
        if needs_checkpoint(method) and (ckpt is None or not ckpt.exists()):
            where = f"--ckpt {name}={ckpt}" if name in ckpts else f"{t.path}: [methods.{name}]"
            raise ValueError(f"{where}: no checkpoint (train one, or name it as ckpt)")
        ck_hash = sha256_file(ckpt)[:16] if ckpt else None
        pts = []
        for opts in g.points():
            payload = {"method": method, "ckpt": ck_hash, "options": opts, "evaluator": ev_hash, "data": data_hash,
                       "run": list(t.run), "seed": t.seed}  # fmt: skip
            key = hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]
            pout = cache / name / key
            argv = ["run", "--method", method, *(["--ckpt", str(ckpt)] if ckpt else []), "--evaluator", str(evaluator),
                    "--split", "val", "--data", str(data), "--seed", str(t.seed), "--out", str(pout),
                    *_flags(opts), *t.run]  # fmt: skip
            pts.append(Point(name, opts, key, pout, tuple(argv)))
        out[name] = pts
    return out


def _done(p: Point) -> bool:
    marker = p.out / "tune_key.json"
    if not marker.exists():
        return False
    held = json.loads(marker.read_text())
    if held.get("key") != p.key:
        raise ValueError(f"{p.out}: a point of key {held.get('key')}, not {p.key}; delete it")
    return (p.out / "summary.json").exists()


def _table(name: str, t: Tuning, pts: list[Point], figs: list[dict], default: int, chosen: int,
           why: list[str]) -> str:  # fmt: skip
    lines = [f"# {name}: its open inference settings on val", "",
             f"Rule `{t.rule}` of `{t.path.as_posix()}` (written before these numbers): a point replaces the "
             "faithful default only if it is at least as good on top-3 and on falls and better on one, each "
             "beyond the two points' 95 % half-widths together.", "",
             "| " + " | ".join(pts[0].options) + " | top-3 | falls | rollouts | |",
             "|" + "---|" * (len(pts[0].options) + 4)]  # fmt: skip
    for i, (p, f) in enumerate(zip(pts, figs, strict=True)):
        marks = (["**chosen**"] if i == chosen else []) + (["(default)"] if i == default else []) + [why[i]]
        mark = "; ".join(m for m in marks if m)
        lines.append("| " + " | ".join(str(v) for v in p.options.values())
                     + f" | {f['top3']:.3f} ± {f['top3_ci']:.3f} | {100 * f['fall_rate']:.1f} % ± "
                     f"{100 * f['fall_ci']:.1f} | {f['rollouts']} | {mark.strip()} |")  # fmt: skip
    lines += ["", f"Chosen: {json.dumps(pts[chosen].options)}" + (" (the faithful default)" if chosen == default
              else f" (the default was {json.dumps(pts[default].options)})"), ""]  # fmt: skip
    return "\n".join(lines)


def run_tune(path: str | Path, data: str = "runs/physgt", evaluator: str = "runs/evaluator",
             cache: str = "runs/tune", results: str = "results/tuning", only: list[str] | None = None,
             jobs: int = 1, dry_run: bool = False, progress: bool = True,
             ckpts: dict[str, str] | None = None) -> dict:  # fmt: skip
    """Plan, run what is not done, choose; returns {method: {"chosen", "points"}} (dry run: the plan)."""
    from harness.pipeline.sweep import LocalExecutor
    from harness.provenance import provenance

    t = read_tuning(path)
    skipped: list[str] = []
    planned = plan(t, Path(data), Path(evaluator), Path(cache), only, ckpts, skipped)
    for line in skipped:
        print(f"[tune] {line}", file=sys.stderr, flush=True)
    todo = [p for pts in planned.values() for p in pts if not _done(p)]
    if dry_run:
        return {name: {"points": [{"options": p.options, "out": str(p.out), "done": _done(p),
                                   "command": "harness " + " ".join(p.argv)} for p in pts]}
                for name, pts in planned.items()}  # fmt: skip

    def on_done(c: int, j: int, rc: int) -> None:
        if rc == 0:
            write_json_atomic(todo[c].out / "tune_key.json", {"key": todo[c].key, "options": todo[c].options})

    if todo:
        codes = LocalExecutor(jobs, progress).run_chains([[list(p.argv)] for p in todo], on_done)
        failed = [todo[c] for c, rc in enumerate(codes) if any(rc)]
        if failed:
            raise ValueError("points failed: " + "; ".join(f"{p.method} {p.options}" for p in failed))
    report = {}
    res = Path(results)
    for name, pts in planned.items():
        g = t.methods[name]
        summaries = [json.loads((p.out / "summary.json").read_text()) for p in pts]
        figs = [figures(s) for s in summaries]
        default = g.default_index()
        chosen, why = choose(figs, default)
        doc = {"method": g.method, "row": name, "tuning_file": t.path.as_posix(), "tuning_file_sha256": sha256_file(t.path)[:16],
               "rule": t.rule, "default": pts[default].options, "chosen": pts[chosen].options,
               "checkpoint": summaries[0].get("checkpoint"),
               "points": [{"options": p.options, **f, "why": w, "summary": str(p.out / "summary.json"),
                           "code_version": s["provenance"]["code_version"]}
                          for p, f, w, s in zip(pts, figs, why, summaries, strict=True)],
               "provenance": provenance({"file": t.path.as_posix(), "data": data, "evaluator": evaluator,
                                         "run": list(t.run)}, summaries[0]["provenance"].get("data_hash"), t.seed)}  # fmt: skip
        write_json_atomic(res / f"{name}.json", doc)
        write_text_atomic(res / f"{name}.md", _table(name, t, pts, figs, default, chosen, why))
        report[name] = {"chosen": pts[chosen].options, "default": pts[default].options}
    return report


def _main(args: argparse.Namespace) -> int:
    only = args.only.split(",") if args.only else None
    ckpts = {}
    for given in args.ckpt:
        name, sep, path = given.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--ckpt {given!r}: expected METHOD=PATH (e.g. closd=runs/closd/cpu/model.pt)")
        ckpts[name] = path
    r = run_tune(args.file, args.data, args.evaluator, args.cache, args.results, only, args.jobs, args.dry_run,
                 not args.quiet, ckpts)  # fmt: skip
    print(json.dumps(r, indent=2))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="choose every method's open inference settings on val, by the one rule of a tuning file",
        description="Roll out every grid point of FILE (configs/tuning/*.toml) on the val split, cached by "
        "content and resumable, and apply the file's rule: a point replaces a method's faithful default only "
        "if it is at least as good on top-3 and on falls and better on one, beyond the intervals. Writes "
        "RESULTS/<method>.json and .md (the val table of the choice).",
    )
    p.add_argument("file", metavar="FILE", nargs="?", default="val",
                   help="tuning file, or the name of one of configs/tuning/*.toml (default val)")  # fmt: skip
    p.add_argument("--only", metavar="M1,M2", help="only these methods")
    p.add_argument("--ckpt", action="append", default=[], metavar="METHOD=PATH",
                   help="this checkpoint for METHOD instead of the file's or the default (repeatable)")  # fmt: skip
    p.add_argument(
        "--jobs", type=positive_int, default=1, help="points at once, one torch thread each (default 1)"
    )
    p.add_argument(
        "--data", default="runs/physgt", metavar="DIR", help="Phys-GT dataset (default runs/physgt)"
    )
    p.add_argument("--evaluator", default="runs/evaluator", metavar="DIR",
                   help="evaluator trained on that dataset (default runs/evaluator)")  # fmt: skip
    p.add_argument("--cache", default="runs/tune", metavar="DIR", help="the points' runs (default runs/tune)")
    p.add_argument("--results", default="results/tuning", metavar="DIR",
                   help="where each method's val table goes (default results/tuning)")  # fmt: skip
    p.add_argument("--dry-run", action="store_true", help="list the points and what is done; run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_main)
