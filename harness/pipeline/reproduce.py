"""``harness reproduce``: the project's default pipeline, stage by stage.

Every stage is one of the project's own commands with nothing but its defaults (and the
paths that chain the stages), run as a child process, exactly as a user typing it would:
the motion library, the Phys-GT collection, Phys-GT's physics row, the evaluator, MIND's
training and ``harness run``. With ``--out runs`` (the default) the paths are the
commands' own defaults, so ``harness run --method mind`` afterwards uses what it made.

A stage is cached by content: its key hashes the command line, the resolved config it runs
with (the config file's fields, the collection's search, the library generator's source)
and the output hashes of the stages it reads. ``OUT/reproduce.json`` records each finished
stage (command, key, output hash, summary path, wall time), written atomically after every
stage; a second call skips each stage whose key and output are unchanged, and an
interrupted stage is resumed by its own command (collection, evaluator and training resume
where they stopped). Every baseline is a stage: PDP, UniPhys, and CLoSD's planner with its two
rows (CLoSD and plan-then-track).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from harness.cli_args import positive_int
from harness.io import write_json_atomic

RECORD = "reproduce.json"


def _sha256_files(paths: list[Path]) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode())
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def _weights_hash(path: Path, keys: tuple[str, ...] = ("ema", "vae", "latent_mean", "latent_std")) -> str:
    """Hash of a method checkpoint's weights (its file also holds timings and provenance,
    which differ between two runs that trained the same weights)."""
    import torch

    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    h = hashlib.sha256()

    def add(name: str, value) -> None:
        if isinstance(value, dict):
            for k in sorted(value):
                add(f"{name}.{k}", value[k])
        elif isinstance(value, torch.Tensor):
            h.update(name.encode())
            h.update(value.detach().contiguous().numpy().tobytes())

    for key in keys:
        add(key, ckpt.get(key))
    return h.hexdigest()[:16]


def _rollouts_hash(d: Path) -> str:
    """Hash of a rollout directory's arrays and table (their sha256s, as its manifest lists
    them) and of its metrics: the same rollouts and numbers give the same hash."""
    files = json.loads((d / "manifest.json").read_text())["files"]
    h = hashlib.sha256(json.dumps(files, sort_keys=True).encode())
    h.update((d / "metrics.md").read_bytes())
    return h.hexdigest()[:16]


def _manifest_hash(d: Path) -> str:
    return json.loads((d / "manifest.json").read_text())["data_hash"]


@dataclass(frozen=True)
class Stage:
    """One step of the pipeline: ``argv(out, workers)`` is its command line (after
    ``harness``), ``inputs`` the stages whose outputs it reads, ``output`` the directory it
    writes (its ``summary.json`` is the stage's summary), ``output_hash`` what identifies what
    it made, ``config`` the resolved settings beyond the command line, and ``estimate_s`` its
    wall time on a 2-core machine (for the overall estimate)."""

    name: str
    argv: Callable[[Path, int], list[str]]
    inputs: tuple[str, ...]
    output: Callable[[Path], Path]
    output_hash: Callable[[Path], str]
    config: Callable[[list[str]], dict]
    estimate_s: float
    summary_name: str = "summary.json"
    summary_at: Callable[[Path], Path] | None = None  # where the summary is, when not OUTPUT/summary_name

    def summary(self, out: Path) -> Path:
        return self.summary_at(out) if self.summary_at else self.output(out) / self.summary_name


def _parse(argv: list[str]) -> argparse.Namespace:
    """A stage's command line parsed by the parsers of the commands a stage runs (the CLI's
    own, so every option and default is defined once); ``argv`` picks the method whose
    sampling options ``run`` takes."""
    from evaluators import commands as evaluator_commands
    from harness import method_commands
    from harness.expert import commands as expert_commands
    from harness.motion import commands as motion_commands

    parser = argparse.ArgumentParser(prog="harness")
    sub = parser.add_subparsers(dest="command", required=True)
    motion_commands.add_parser(sub)
    expert_commands.add_parser(sub)
    evaluator_commands.add_parsers(sub)
    method_commands.add_parsers(sub, argv)
    return parser.parse_args(argv)


def _motions_config(argv: list[str]) -> dict:
    from harness.motion.library import LibraryConfig, config_hash

    args = _parse(argv)
    cfg = LibraryConfig(seed=args.seed, clips=args.clips, mirror=not args.no_mirror)
    return {"library": cfg.to_dict(), "config_hash": config_hash(cfg)}


def _collect_config(argv: list[str]) -> dict:
    from harness.expert.commands import CollectOptions, resolve_config

    return resolve_config(CollectOptions.from_args(_parse(argv))).to_dict()


def _evaluator_config(argv: list[str]) -> dict:
    from evaluators.commands import evaluator_config
    from harness.cli_args import parse_sets

    args = _parse(argv)
    return asdict(evaluator_config(args.config, parse_sets(args.set)))


def _train_config(argv: list[str]) -> dict:
    from harness.config import load
    from harness.method_commands import TrainOptions
    from harness.methods import load_method
    from harness.resolve import config_path

    opts = TrainOptions.from_args(_parse(argv))
    cfg = load(load_method(opts.method).config_class, config_path(opts.method, opts.config), opts.sets)
    # the config's own key, as the sweep's (sweep_file.resolved_config)
    return cfg.to_dict() if hasattr(cfg, "to_dict") else asdict(cfg)


def run_config(argv: list[str]) -> dict:
    from harness.method_commands import RunOptions

    opts = RunOptions.from_args(_parse(argv))
    fields = {
        k: v for k, v in asdict(opts).items() if k not in ("progress", "out", "ckpt", "evaluator", "data")
    }
    if fields.get("device") == "cpu":  # the stages run on the CPU: keys as before devices existed
        fields.pop("device")
    if fields.get("perturb") is None:  # without pushes: keys as before --perturb existed
        fields.pop("perturb")
    return {"options": fields, "protocol": opts.resolved_protocol().to_dict()}


def _no_config(argv: list[str]) -> dict:
    return {}


def _tables_config(argv: list[str]) -> dict:
    """The sweep file by its content (editing a cell or profile runs the stage again) and the
    profile, read from the stage's own ``sweep FILE ... [--profile P]`` line (below): the
    sweep command adopts this pipeline's stages, so the pipeline does not import it."""
    from harness.pipeline.sweep_file import DEFAULT_PROFILE, sweep_path

    if argv[0] != "sweep" or len(argv) < 2:
        raise ValueError(f"the tables stage runs `harness sweep FILE ...`, not `harness {' '.join(argv)}`")
    profile = argv[argv.index("--profile") + 1] if "--profile" in argv else DEFAULT_PROFILE
    return {"sweep_file": _sha256_files([sweep_path(argv[1])]), "profile": profile}


def _tables_hash(out: Path) -> str:
    """Hash of the tables' CSV files (every value their .md and .tex show) without the columns
    of the metrics that time the machine (``tables.TIMED``): the same rollouts tabled again,
    after a resumed stage or on another machine, give the same hash."""
    from harness.pipeline.tables import TIMED

    timed, h = tuple(f"{t}_" for t in TIMED), hashlib.sha256()
    for path in sorted((out / "tables").glob("*/*.csv")):
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
        keep = [i for i, c in enumerate(rows[0] if rows else []) if not c.startswith(timed)]
        h.update(path.name.encode())
        h.update(json.dumps([[r[i] for i in keep if i < len(r)] for r in rows]).encode())
    return h.hexdigest()[:16]


def _tables_summary(out: Path) -> Path:
    made = sorted((out / "tables").glob("*/comparison.json"))  # one profile per pipeline directory
    return made[0] if made else out / "tables" / "cpu" / "comparison.json"


def _train_stage(method: str, weights: tuple[str, ...], estimate_s: float = 1800) -> Stage:
    """``harness train --method METHOD --config cpu`` on the collection; its output hash is that
    of the checkpoint entries ``weights``."""
    out = lambda o: o / method / "cpu"  # noqa: E731
    return Stage(
        method,
        lambda o, w: ["train", "--method", method, "--config", "cpu", "--data", str(o / "physgt"), "--out", str(out(o))],
        ("physgt",), out, lambda o: _weights_hash(out(o) / "model.pt", weights), _train_config, estimate_s,
    )  # fmt: skip


def _run_stage(method: str, estimate_s: float, trained: str | None = None) -> Stage:
    """``harness run --method METHOD`` on the test split with the checkpoint of the ``trained``
    stage (default: the method's own) and the evaluator."""
    trained = trained or method
    out = lambda o: o / "run" / method  # noqa: E731
    return Stage(
        f"run_{method}",
        lambda o, w: ["run", "--method", method, "--ckpt", str(o / trained / "cpu" / "model.pt"),
                      "--evaluator", str(o / "evaluator"), "--out", str(out(o))],
        (trained, "evaluator"), out, lambda o: _rollouts_hash(out(o)), run_config, estimate_s,
    )  # fmt: skip


STAGES: tuple[Stage, ...] = (
    Stage(
        "motions",
        lambda o, w: ["data", "--source", "procedural", "--out", str(o / "motions"), "--workers", str(w)],
        (), lambda o: o / "motions", lambda o: _manifest_hash(o / "motions"), _motions_config, 100,
    ),
    Stage(
        "physgt",
        lambda o, w: ["collect", "--motions", str(o / "motions"), "--out", str(o / "physgt"), "--workers", str(w)],
        ("motions",), lambda o: o / "physgt", lambda o: _manifest_hash(o / "physgt"), _collect_config, 3600,
    ),
    Stage(
        "physgt_physics",
        lambda o, w: ["eval", "--physgt", str(o / "physgt"), "--split", "test", "--out", str(o / "physgt" / "physics_test")],
        ("physgt",), lambda o: o / "physgt" / "physics_test",
        lambda o: _sha256_files([o / "physgt" / "physics_test" / "metrics.md"]), _no_config, 60,
    ),
    Stage(
        "evaluator",
        lambda o, w: ["train-evaluator", "--data", str(o / "physgt"), "--out", str(o / "evaluator")],
        ("physgt",), lambda o: o / "evaluator",
        lambda o: _sha256_files([o / "evaluator" / f for f in ("evaluator.pt", "reference.npz", "test_items.json")]),
        _evaluator_config, 720,
    ),
    # the training estimates: one torch thread beside another stage, the cpu configs on MIND's
    # budget (about 2.5-3 one-thread hours each, results/budget/)
    _train_stage("mind", ("ema", "vae", "latent_mean", "latent_std"), 9500),
    _run_stage("mind", 240),
    _train_stage("pdp", ("ema",), 9500),
    _run_stage("pdp", 360),
    _train_stage("uniphys", ("model", "vae", "latent_mean", "latent_std"), 9500),
    _run_stage("uniphys", 480),
    _train_stage("closd", ("ema",), 9500),
    _run_stage("closd", 900),
    _run_stage("plan_track", 900, trained="closd"),  # the same planner, open loop
    # the paper's comparison tables, from the stages above: `harness sweep --reuse` adopts each
    # training and run that is exactly the comparison sweep's cell (its cpu profile is the
    # default pipeline), so only the Phys-GT row's physics (seconds), the stand-still row
    # (minutes), the rows whose cell samples at its val choice (MIND, UniPhys, the two planner
    # rows: the plain run stages sample at the configs' defaults) and, on the cpu profile, every
    # row under pushes (its `perturb`: one replication each, the expert's for Phys-GT) are
    # computed here: about three hours on 2 cores
    Stage(
        "tables",
        lambda o, w: ["sweep", "comparison", "--data", str(o / "physgt"), "--evaluator", str(o / "evaluator"),
                      "--cache", str(o / "sweeps"), "--out", str(o / "tables"), "--reuse", str(o), "--tables"],
        ("physgt", "evaluator", "mind", "run_mind", "pdp", "run_pdp", "uniphys", "run_uniphys", "closd",
         "run_closd", "run_plan_track"),
        lambda o: o / "tables", _tables_hash, _tables_config, 10800, summary_at=_tables_summary,
    ),
)  # fmt: skip
NAMES = tuple(s.name for s in STAGES)


def _smoke() -> dict[str, list[str]]:
    """The ``smoke`` profile's extra arguments per stage: tiny data, and the trainings and runs
    of the comparison sweep's own ``smoke`` profile (one definition, so that the tables stage
    adopts them as it adopts the default pipeline's on the ``cpu`` profile)."""
    from harness.pipeline.sweep_file import read_sweep

    prof = read_sweep("comparison").profile("smoke")
    extra = {
        # three source clips per family: two mirrored clips in each of train, val and test
        "motions": ["--clips", "87"],
        "physgt": ["--noisy", "0", "--no-retries"],
        "evaluator": ["--set", "epochs=1", "--set", "batch=16", "--reps", "2"],
        "tables": ["--profile", "smoke"],
    }
    for method, sets in prof.get("set", {}).items():
        extra[method] = [a for k, v in sets.items() for a in ("--set", f"{k}={json.dumps(v)}")]
    for stage in STAGES:
        if stage.name.startswith("run_"):
            extra[stage.name] = [str(a) for a in prof.get("run", [])]
    return extra


#: ``smoke``: tiny sizes that take the pipeline end to end in minutes, for checking the
#: machinery (tests, CI); its numbers mean nothing. Extra arguments per stage.
PROFILES: dict[str, dict[str, list[str]]] = {"default": {}, "smoke": _smoke()}


def _key(stage: Stage, argv: list[str], out: Path, inputs: dict[str, str]) -> str:
    # the command line with OUT taken out (the same pipeline elsewhere has the same key) and
    # without --workers (the library and the collection do not depend on it; tested)
    shown, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a == "--workers":
            skip = True
            continue
        shown.append(a.replace(str(out), "OUT"))
    payload = {"stage": stage.name, "argv": shown, "config": stage.config(argv), "inputs": inputs}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


def load_record(out: Path) -> dict:
    path = out / RECORD
    if not path.is_file():
        return {"stages": {}}
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not a reproduce record ({err}); move it away to start over") from err
    record.setdefault("stages", {})
    return record


def _duration(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"


def is_current(stage: Stage, out: Path, done: dict | None, key: str) -> bool:
    if not done or done.get("key") != key:
        return False
    try:
        return stage.output_hash(out) == done.get("output_hash")
    except (OSError, KeyError, json.JSONDecodeError):
        return False  # missing or half-written: run it (its command resumes)


def reproduce(out: str | Path = "runs", workers: int = 2, start: str | None = None, until: str | None = None,
              force: bool = False, dry_run: bool = False, progress: bool = True, profile: str = "default",
              jobs: int = 1) -> dict:  # fmt: skip
    """Run (or skip, when cached) every stage from ``start`` to ``until``; returns the record.
    ``jobs`` > 1 runs that many stages at once when their inputs are ready (after the
    collection: the evaluator and the trainings), each child with one torch thread."""
    from harness.provenance import provenance

    if profile not in PROFILES:
        raise ValueError(f"--profile {profile!r}: one of {', '.join(PROFILES)}")
    for flag, name in (("--from", start), ("--until", until)):
        if name is not None and name not in NAMES:
            raise ValueError(f"{flag} {name!r}: a stage name, one of {', '.join(NAMES)}")
    lo = NAMES.index(start) if start else 0
    hi = NAMES.index(until) + 1 if until else len(STAGES)
    if lo >= hi:
        raise ValueError(f"--from {start} comes after --until {until}")
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    out = Path(out)
    record = load_record(out)
    if record.get("profile", profile) != profile:
        raise ValueError(
            f"{out / RECORD}: a pipeline of profile {record['profile']!r}, not {profile!r}; use another --out"
        )
    record["profile"] = profile
    record["provenance"] = provenance(
        {"out": str(out), "workers": workers, "from": start, "until": until, "profile": profile, "jobs": jobs}
    )
    env = dict(os.environ)
    if jobs > 1:  # several stages share the cores: one torch thread each
        env["OMP_NUM_THREADS"] = "1"
    t_all = time.perf_counter()
    chosen = list(STAGES[lo:hi])
    total, names = len(chosen), [s.name for s in chosen]
    left = sum(s.estimate_s for s in chosen)
    todo: dict[str, tuple[list[str], str, dict]] = {}  # stage -> (argv, key, inputs) still to run
    pending: set[str] = set()  # stages to run in this call (a dry run only lists them)
    for i, stage in enumerate(chosen, start=1):
        argv = stage.argv(out, workers) + PROFILES[profile].get(stage.name, [])
        head = f"[reproduce {i}/{total}] {stage.name}: harness {' '.join(argv)}"
        if pending.intersection(stage.inputs):
            after = ", ".join(sorted(pending.intersection(stage.inputs)))
            print(f"{head}\n    to run after {after}", flush=True)
            pending.add(stage.name)
            todo[stage.name] = (argv, "", {})
            continue
        missing = [n for n in stage.inputs if n not in record["stages"]]
        if missing:
            raise ValueError(
                f"stage {stage.name} reads {', '.join(missing)}, which {out / RECORD} does not record; "
                f"run `harness reproduce --out {out}` without --from (or --from {missing[0]})"
            )
        inputs = {n: record["stages"][n]["output_hash"] for n in stage.inputs}
        key = _key(stage, argv, out, inputs)
        done = record["stages"].get(stage.name)
        if not force and is_current(stage, out, done, key):
            print(f"{head}\n    up to date (key {key}, output {done['output_hash']}), skipped", flush=True)
            left -= stage.estimate_s
            continue
        print(f"{head}\n    to run" + (f" (about {_duration(stage.estimate_s)} on 2 cores)" if profile == "default" else ""),
              flush=True)  # fmt: skip
        pending.add(stage.name)
        todo[stage.name] = (argv, key, inputs)
    if dry_run:
        record["wall_seconds_this_call"] = round(time.perf_counter() - t_all, 1)
        return record
    by_name = {s.name: s for s in chosen}
    running: dict[str, tuple[subprocess.Popen, float, str, dict]] = {}
    finished = 0
    while todo or running:
        # ready: to do, and every input made (``pending`` holds what is still to do or running)
        ready = [n for n in names if n in todo and not pending.intersection(by_name[n].inputs)]
        # in pipeline order: MIND's chain (the README's model) is ready first, and a core freed by
        # a short stage goes to the next training rather than waiting for a long one
        ready.sort(key=names.index)
        while ready and len(running) < jobs:
            name = ready.pop(0)
            stage = by_name[name]
            argv, key, inputs = todo.pop(name)
            if not key:  # its inputs ran in this call: key it now
                inputs = {n: record["stages"][n]["output_hash"] for n in stage.inputs}
                key = _key(stage, argv, out, inputs)
            alone = not running and not ready
            cmd = [sys.executable, "-m", "harness.cli", *argv] + ([] if progress and alone else ["--quiet"])
            eta = f"; about {_duration(left)} of stages left in all" if profile == "default" else ""
            print(f"[reproduce] {name} started{eta}", flush=True)
            running[name] = (subprocess.Popen(cmd, env=env), time.perf_counter(), key, inputs)
        if not running:
            raise ValueError(f"stages {', '.join(todo)} cannot start: an input of theirs was not made")
        time.sleep(0.2)
        for name, (proc, t0, key, inputs) in list(running.items()):
            rc = proc.poll()
            if rc is None:
                continue
            del running[name]
            if rc != 0:
                for other, (p2, *_rest) in running.items():
                    p2.terminate()
                    print(f"[reproduce] {other} stopped (it resumes on the next call)", flush=True)
                raise ValueError(
                    f"stage {name} failed (exit {rc}): harness {' '.join(by_name[name].argv(out, workers))}"
                )
            stage = by_name[name]
            seconds = time.perf_counter() - t0
            record["stages"][name] = {
                "command": "harness " + " ".join(proc.args[3:]).replace(" --quiet", ""), "key": key, "inputs": inputs,
                "output": str(stage.output(out)), "output_hash": stage.output_hash(out),
                "summary": str(stage.summary(out)), "wall_seconds": round(seconds, 1),
                "torch_threads": env.get("OMP_NUM_THREADS", "all cores"),
                "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            }  # fmt: skip
            write_json_atomic(out / RECORD, record)
            pending.discard(name)
            left -= stage.estimate_s
            finished += 1
            print(f"[reproduce] {name} done in {_duration(seconds)} ({finished} of {len(names)} stages this call)",
                  flush=True)  # fmt: skip
    record["wall_seconds_this_call"] = round(time.perf_counter() - t_all, 1)
    write_json_atomic(out / RECORD, record)
    return record


def _main(args: argparse.Namespace) -> int:
    record = reproduce(
        args.out, args.workers, start=args.start, until=args.until, force=args.force, dry_run=args.dry_run,
        progress=not args.quiet, profile=args.profile, jobs=args.jobs,
    )  # fmt: skip
    for name, st in record["stages"].items():
        print(f"{name:16s} {st['output_hash']}  {_duration(st['wall_seconds']):>14s}  {st['summary']}")
    print(f"this call: {_duration(record['wall_seconds_this_call'])}; record: {Path(args.out) / RECORD}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="run the whole default pipeline (library, collection, evaluator, MIND and the baselines, runs), cached and resumable",
        description="Every stage of the default pipeline in order, each one of the project's commands "
        "with its own defaults: " + "; ".join(f"{s.name}: harness {' '.join(s.argv(Path('OUT'), 2))}"
                                              for s in STAGES)
        + ". Each stage is cached by content (its command, resolved config and inputs' hashes): a "
        "second call skips what is up to date, and an interrupted stage resumes. OUT/reproduce.json "
        "records every stage's command, hashes, summary and wall time. About 3 hours on 2 cores.",
    )  # fmt: skip
    p.add_argument("--out", default="runs", metavar="DIR", help="where every stage writes (default runs)")
    p.add_argument(
        "--workers",
        type=positive_int,
        default=2,
        help="processes of the library and collection stages (default 2)",
    )
    p.add_argument(
        "--jobs", type=positive_int, default=2,
        help="stages at once when their inputs are ready, one torch thread each (default 2; 1: one at a time, "
        "with all cores)",
    )  # fmt: skip
    p.add_argument("--from", dest="start", choices=NAMES, metavar="STAGE", help="start at this stage")
    p.add_argument("--until", choices=NAMES, metavar="STAGE", help="stop after this stage")
    p.add_argument("--force", action="store_true", help="run the chosen stages even when they are up to date")
    p.add_argument(
        "--dry-run", action="store_true", help="print the stages and what is up to date; run nothing"
    )
    p.add_argument(
        "--profile", choices=tuple(PROFILES), default="default",
        help="default: the project's defaults; smoke: tiny sizes, minutes end to end, numbers meaningless",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bars in the stages")
    p.set_defaults(func=_main)
