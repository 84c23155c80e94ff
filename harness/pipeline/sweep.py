"""``harness sweep``: the cells of a sweep file trained and rolled out, cached by content.

A sweep file (``configs/sweeps/*.toml``) names its cells (a method and config overrides, or
the Phys-GT row) and its profiles (``smoke``, ``cpu``, ``paper``: the base config, overrides
for every cell, the run's protocol, the training seeds). ``harness sweep FILE --profile P``:

1. resolves and validates every cell's config before anything runs;
2. plans one training job per (cell, seed) and one run job after it (a reference row whose
   method has ``needs_checkpoint = False``, stand still: the run alone); a profile with
   ``perturb = "push:..."`` also plans, per run, the same run under those pushes (with its
   ``perturb_run`` options), and for the Phys-GT row the expert tracking each clip under them
   (``methods.expert``), their summaries in ``OUT/<profile>/<sweep>/pushes/``;
3. runs them through an executor as chains, a training then the runs of its checkpoint
   (``LocalExecutor``: child processes, ``--jobs`` chains at a time with one torch thread
   each when several run; ``RayExecutor``: one Ray task per chain); each job's output lives in a cache directory named by its
   content key (method, resolved config, data hash, seed; a run also the evaluator's hash and
   its options), shared by every sweep file, so a cell two sweeps share is trained once;
   a finished entry is skipped, an entry holding another key is refused, an interrupted
   training resumes (its own resume point);
4. copies each run's ``summary.json``, as soon as the run ends, to
   ``OUT/<profile>/<sweep>/<cell>_seed<S>.json`` (``results/tables`` by default, so each
   cell's summary can be committed as it finishes),
   which is all ``harness tables`` reads.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from harness.cli_args import positive_int
from harness.io import sha256_file, write_json_atomic
from harness.pipeline.sweep_file import (
    DEFAULT_PROFILE,
    PROFILES,
    Cell,
    Sweep,
    cell_overrides,
    read_sweep,
    resolved_config,
)


def _key(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Job:
    cell: Cell
    seed: int
    kind: str  # "train" | "run" | "physgt" | "push" (a run under the profile's pushes)
    key: str
    argv: tuple[str, ...]
    out: Path
    data_hash: str = ""  # a training's collection by its hash, where it is a cell's own (else the sweep's)


def _motions_of(data: Path) -> list[str]:
    """``--motions LIB`` for the expert's push run: the library the dataset was collected from
    (its manifest's provenance), or nothing (the expert's default, runs/motions)."""
    try:
        manifest = json.loads((data / "manifest.json").read_text())
    except (OSError, ValueError):
        return []
    lib = ((manifest.get("provenance") or {}).get("config") or {}).get("motions")
    return ["--motions", str(lib)] if lib else []


def plan(sweep: Sweep, profile: str, data: Path, evaluator: Path, cache: Path, seeds: list[int] | None = None,
         only: list[str] | None = None) -> list[Job]:  # fmt: skip
    """Every job of the sweep, configs resolved and validated first (a bad cell fails the
    whole sweep before anything runs)."""
    from harness.methods import available_methods, needs_checkpoint, trained_method

    prof = sweep.profile(profile)
    seeds = seeds or list(prof.get("seeds", [0]))
    sweep_data_hash = _data_hash(data)
    ev_file = evaluator / "evaluator.pt"
    ev_hash = sha256_file(ev_file)[:16] if ev_file.is_file() else "missing"
    known = available_methods()
    cells = [c for c in sweep.cells if not only or c.name in only]
    missing = sorted(set(only or []) - {c.name for c in sweep.cells})
    if missing:
        raise ValueError(f"{sweep.path}: no cell {', '.join(missing)}")
    jobs: list[Job] = []
    run_args = [str(a) for a in prof.get("run", [])]
    run_keyed = list(run_args)  # what a run's key holds: the data by its hash, not its path
    if prof.get("split", "test") == "val":  # the val captions, their Phys-GT the FID reference
        run_args += ["--split", "val", "--data", str(data)]
        run_keyed += ["--split", "val", "--data", sweep_data_hash]
    base_args, base_keyed = list(run_args), list(run_keyed)  # a cell's `sampling` goes after them
    spec = prof.get("perturb")  # a profile with pushes: every row rolled out under them too
    push_args = ["--perturb", str(spec), *[str(a) for a in prof.get("perturb_run", [])]] if spec else []

    def push_job(cell: Cell, seed: int, payload: dict, argv: tuple[str, ...]) -> Job:
        pkey = _key({**payload, "kind": "push", "push": push_args})
        return Job(cell, seed, "push", pkey, (*argv, "--out", str(cache / "push" / pkey), *push_args),
                   cache / "push" / pkey)  # fmt: skip

    for cell in cells:
        if cell.method == "physgt":
            if cell.sampling:
                raise ValueError(
                    f"{sweep.path}, cell {cell.name}: the Phys-GT row samples nothing (no sampling)"
                )
            key = _key({"kind": "physgt", "data": sweep_data_hash, "evaluator": ev_hash})
            jobs.append(Job(cell, 0, "physgt", key, ("eval", "--physgt", str(data), "--split", "test"),
                            cache / "physgt" / key))  # fmt: skip
            if spec:  # Phys-GT's own falls under pushes: the expert tracking each clip (methods.expert)
                jobs.append(push_job(cell, 0, {"method": "expert", "data": sweep_data_hash, "evaluator": ev_hash,
                                               "run": base_keyed}, ("run", "--method", "expert", "--evaluator",
                                               str(evaluator), *_motions_of(data), *base_args)))  # fmt: skip
            continue
        if cell.method not in known:
            continue  # not built yet: the tables print its note
        flags = _sampling_flags(sweep, cell)
        cell_data, data_hash = data, sweep_data_hash
        if cell.data:
            cell_data = data.parent / cell.data
            data_hash = _data_hash(cell_data)
            if data_hash == "missing":  # a placeholder of its own: no two such cells share a key
                data_hash = f"missing {cell.data}"
            _check_based_on(sweep, cell, cell_data, sweep_data_hash)
        # its runs read the sweep's data (the evaluator's own: the same val and test episodes)
        run_args, run_keyed = [*base_args, *flags], [*base_keyed, *flags]
        if not needs_checkpoint(cell.method):  # a reference row: no training
            payload = {"kind": "run", "method": cell.method, "evaluator": ev_hash, "run": run_keyed}
            argv = ("run", "--method", cell.method, "--evaluator", str(evaluator), *run_args)
            rkey = _key(payload)
            jobs.append(
                Job(cell, 0, "run", rkey, (*argv, "--out", str(cache / "run" / rkey)), cache / "run" / rkey)
            )
            if spec:
                jobs.append(push_job(cell, 0, payload, argv))
            continue
        for seed in seeds:
            try:
                config = resolved_config(cell, prof, seed)
            except ValueError as err:
                raise ValueError(f"{sweep.path}, cell {cell.name}: {err}") from None
            method = trained_method(cell.method)
            tkey = _key({"kind": "train", "method": method, "config": config, "data": data_hash})
            tout = cache / "train" / tkey
            overrides = cell_overrides(cell, prof, seed)
            sets = [a for k, v in overrides.items() for a in ("--set", f"{k}={json.dumps(v)}")]
            if all(j.key != tkey for j in jobs):  # one training for every cell that shares it
                jobs.append(Job(cell, seed, "train", tkey, ("train", "--method", method, "--config",
                                prof.get("config", "cpu"), "--data", str(cell_data), "--out", str(tout), *sets), tout,
                                data_hash))  # fmt: skip
            rkey = _key(
                {"kind": "run", "method": cell.method, "train": tkey, "evaluator": ev_hash, "run": run_keyed}
            )
            rout = cache / "run" / rkey
            jobs.append(Job(cell, seed, "run", rkey, ("run", "--method", cell.method, "--ckpt", str(tout / "model.pt"),
                            "--evaluator", str(evaluator), "--out", str(rout), *run_args), rout))  # fmt: skip
            if spec:
                jobs.append(push_job(cell, seed, {"method": cell.method, "train": tkey, "evaluator": ev_hash,
                                                  "run": run_keyed}, ("run", "--method", cell.method, "--ckpt",
                                                  str(tout / "model.pt"), "--evaluator", str(evaluator),
                                                  *run_args)))  # fmt: skip
    return jobs


def _data_hash(data: Path) -> str:
    """A collection's data hash; a dry run lists the jobs before their inputs exist
    (``missing_inputs``): their keys then hold a placeholder, and nothing is cached under one."""
    from harness.data.episodes import load_dataset

    return load_dataset(data).data_hash if (data / "manifest.json").is_file() else "missing"


def _check_based_on(sweep: Sweep, cell: Cell, cell_data: Path, sweep_data_hash: str) -> None:
    """A cell's own collection must be made on the sweep's (``harness collect --base``), so
    that its val and test episodes are the ones every other cell is judged on. A later DAgger
    round is made on the round before it, so the bases are followed back, each one a collection
    beside the sweep's data whose own hash is the one its successor recorded."""
    manifest = cell_data / "manifest.json"
    if not manifest.is_file() or sweep_data_hash == "missing":
        return  # listed before it exists (a dry run), as the sweep's own data is
    chain = [cell_data.name]
    base = json.loads(manifest.read_text()).get("base") or {}
    while base.get("data_hash") != sweep_data_hash:
        step = cell_data.parent / Path(base.get("path") or "").name
        doc = json.loads((step / "manifest.json").read_text()) if (step / "manifest.json").is_file() else {}
        found = bool(base.get("path")) and doc.get("data_hash") == base.get("data_hash")
        if not found or step.name in chain or len(chain) >= 16:
            raise ValueError(
                f"{sweep.path}, cell {cell.name}: {cell_data} was not collected with --base of the sweep's data "
                f"({sweep_data_hash}), nor on a collection beside it that was (bases followed: "
                f"{' <- '.join(chain)}; the last one's base: {base.get('data_hash') or 'none'}), so its val and "
                "test episodes may not be the other cells'"
            )
        chain.append(step.name)
        base = doc.get("base") or {}


def _sampling_flags(sweep: Sweep, cell: Cell) -> list[str]:
    """The ``harness run`` flags of a cell's ``sampling`` table, each checked against the
    method's own sampling options."""
    if not cell.sampling:
        return []
    from harness.methods import load_method

    options = {o.name: o for o in load_method(cell.method).sampling_options}
    flags = []
    for name, value in cell.sampling.items():
        if name not in options:
            raise ValueError(f"{sweep.path}, cell {cell.name}: sampling option {name!r} is not one of "
                             f"{cell.method}'s ({', '.join(options) or 'none'})")  # fmt: skip
        flags += [options[name].flag, str(value)]
    return flags


def missing_inputs(data: Path, evaluator: Path) -> list[tuple[str, str]]:
    """The sweep's inputs that do not exist yet, each with the command that makes it: the
    Phys-GT dataset and the evaluator, both stages of ``harness reproduce``."""
    out = []
    if not (data / "manifest.json").is_file():
        out.append(
            (f"--data {data} (the Phys-GT dataset)", f"harness reproduce --out {data.parent} --until physgt")
        )
    if not (evaluator / "evaluator.pt").is_file():
        out.append((f"--evaluator {evaluator} (the evaluator)",
                    f"harness reproduce --out {evaluator.parent} --until evaluator"))  # fmt: skip
    return out


def _harness(argv, quiet: tuple[str, ...] = ()) -> list[str]:
    return [sys.executable, "-m", "harness.cli", *argv, *quiet]


def _chain(argvs: list, quiet: tuple[str, ...], env: dict, on_done=None) -> list[int]:
    """Run ``argvs`` in order as harness child processes, stopping at the first that fails;
    their exit codes (``on_done(j, rc)`` after each)."""
    codes = []
    for j, argv in enumerate(argvs):
        codes.append(subprocess.run(_harness(argv, quiet), env=env).returncode)
        if on_done:
            on_done(j, codes[-1])
        if codes[-1]:
            break
    return codes


class LocalExecutor:
    """Chains of jobs as child processes on this machine, ``jobs`` chains at a time (one
    torch thread each when more than one runs)."""

    def __init__(self, jobs: int = 1, progress: bool = True):
        self.jobs, self.progress = int(jobs), progress

    def run_chains(self, chains: list[list], on_done) -> list[list[int]]:
        """Each chain's jobs in order (a training, then the runs of its checkpoint), chains
        side by side; ``on_done(chain, job, rc)`` as each job ends."""
        env = dict(os.environ)
        if self.jobs > 1:
            env["OMP_NUM_THREADS"] = "1"
        quiet = () if self.progress else ("--quiet",)

        def one(c):
            return _chain(chains[c], quiet, env, lambda j, rc: on_done(c, j, rc))

        with ThreadPoolExecutor(self.jobs) as pool:
            return list(pool.map(one, range(len(chains))))


class RayExecutor:
    """Chains of jobs as child processes on the nodes of a Ray cluster, one task (one CPU and
    one torch thread) per chain. Every node must see the data, evaluator and cache
    directories at the same paths (a shared file system)."""

    def __init__(self, address: str | None = None, progress: bool = True):
        self.address, self.progress = address, progress

    def run_chains(self, chains: list[list], on_done) -> list[list[int]]:
        """As ``LocalExecutor.run_chains``; ``on_done`` is called here, for every job of a
        chain, when its task ends."""
        from harness.executors import ray_session

        def one(argvs, quiet):
            return _chain(argvs, quiet, {**os.environ, "OMP_NUM_THREADS": "1"})

        with ray_session(self.address) as ray:
            task = ray.remote(num_cpus=1)(one)
            quiet = () if self.progress else ("--quiet",)
            index = {task.remote(c, quiet): i for i, c in enumerate(chains)}
            results: list[list[int]] = [[] for _ in chains]
            pending = list(index)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                c = index[ready[0]]
                results[c] = ray.get(ready[0])
                for j, rc in enumerate(results[c]):
                    on_done(c, j, rc)
            return results


def _chains(todo: list[Job]) -> list[list[Job]]:
    """The jobs to run as chains: the Phys-GT row alone; each training followed by the runs of
    its checkpoint (so a cell's summary lands as soon as its own run ends); a run whose
    training is cached alone."""
    chains: list[list[Job]] = [[j] for j in todo if j.kind == "physgt"]
    of: dict[Path, list[Job]] = {}
    for j in todo:
        if j.kind == "train":
            of[j.out] = [j]
            chains.append(of[j.out])
    for j in todo:
        if j.kind in ("run", "push"):
            trained = Path(j.argv[j.argv.index("--ckpt") + 1]).parent if "--ckpt" in j.argv else None
            if trained in of:
                of[trained].append(j)
            else:
                chains.append([j])
    return chains


def _done(job: Job) -> bool:
    """A finished cache entry of this key; one holding another key is refused."""
    marker = job.out / "sweep_key.json"
    if not marker.exists():
        return False
    held = json.loads(marker.read_text())
    if held.get("key") != job.key:
        raise ValueError(f"{job.out}: a cache entry of key {held.get('key')}, not {job.key}; delete it")
    return (job.out / "summary.json").exists() and held.get("finished", False)


def run_sweep(path: str | Path, profile: str = DEFAULT_PROFILE, data: str = "runs/physgt", evaluator: str = "runs/evaluator",
              cache: str = "runs/sweeps", out: str = "results/tables", seeds: list[int] | None = None,
              only: list[str] | None = None, jobs: int = 1, dry_run: bool = False, force: bool = False,
              progress: bool = True, executor=None, ray_address: str | None = None, reuse: str | list | None = None,
              tables: bool = False) -> dict:  # fmt: skip
    sweep = read_sweep(path)
    cache_dir, ev_dir = Path(cache), Path(evaluator)
    missing = missing_inputs(Path(data), ev_dir)
    if missing and not dry_run:
        raise ValueError("; ".join(f"{what}: missing (made by `{command}`)" for what, command in missing))
    planned = plan(sweep, profile, Path(data), ev_dir, cache_dir, seeds, only)
    absent = sorted({j.cell.name: j.cell.data for j in planned if j.data_hash.startswith("missing ")}.items())
    if absent and not dry_run:
        raise ValueError("; ".join(
            f"{sweep.path}, cell {name}: its data {Path(data).parent / d} does not exist yet (a collection made "
            f"with `harness collect --base {data} --out {Path(data).parent / d} ...`)" for name, d in absent
        ))  # fmt: skip
    if missing:
        for what, command in missing:
            print(f"[sweep {sweep.name}/{profile}] needs {what}: made by `{command}`", flush=True)
        for j in planned:
            print(f"[sweep {sweep.name}/{profile}] {j.cell.name} seed {j.seed} {j.kind}: to do, once its inputs "
                  "exist", flush=True)  # fmt: skip
        return {"sweep": sweep.name, "profile": profile, "jobs": len(planned), "todo": len(planned), "adopt": 0,
                "missing": [what for what, _ in missing]}  # fmt: skip
    ev_hash = sha256_file(ev_dir / "evaluator.pt")[:16]
    adopt: dict = {}  # job key -> the --reuse source's name for it
    reuse_from = None
    if reuse and not force:
        from harness.data.episodes import load_dataset
        from harness.pipeline.sweep_reuse import Sources, adoptable

        reuse_from = Sources(reuse)
        prof = sweep.profile(profile)
        configs = {j.key: resolved_config(j.cell, prof, j.seed) for j in planned if j.kind == "train"}
        adopt = adoptable(planned, reuse_from, configs, load_dataset(data).data_hash, ev_hash, _done)
    if executor == "ray":
        executor = RayExecutor(ray_address, progress)
    elif executor in (None, "local"):
        executor = LocalExecutor(jobs, progress)
    t0 = time.perf_counter()
    todo = [j for j in planned if force or not _done(j)]
    for j in planned:
        state = "cached" if j not in todo else "to do"
        if j.key in adopt:
            state = f"adopt {reuse_from.source(adopt[j.key])}"
        print(
            f"[sweep {sweep.name}/{profile}] {j.cell.name} seed {j.seed} {j.kind}: {state} ({j.out})",
            flush=True,
        )
    if dry_run:
        return {"sweep": sweep.name, "profile": profile, "jobs": len(planned), "todo": len(todo) - len(adopt),
                "adopt": len(adopt)}  # fmt: skip
    for j in todo:
        if j.key in adopt:
            reuse_from.adopt(adopt[j.key], j.out, j.key, list(j.argv))
    todo = [j for j in todo if j.key not in adopt]

    def cell_summary(j: Job) -> str:
        """Write job ``j``'s cell summary (a run's or the Phys-GT row's) for the tables."""
        # a push run's summary beside its cell's, in pushes/ (the tables' "falls under pushes")
        dest = (
            Path(out)
            / profile
            / sweep.name
            / ("pushes" if j.kind == "push" else "")
            / f"{j.cell.name}_seed{j.seed}.json"
        )
        summary = json.loads((j.out / "summary.json").read_text())
        summary["sweep"] = {"file": str(sweep.path), "name": sweep.name, "profile": profile, "cell": j.cell.name,
                            "label": j.cell.label, "seed": j.seed, "key": j.key, "evaluator_hash": ev_hash}  # fmt: skip
        source = json.loads((j.out / "sweep_key.json").read_text()).get("adopted_from")
        if source:
            summary["sweep"]["adopted_from"] = source
        if j.kind == "physgt":
            from evaluators.evaluator import Evaluator

            ev = json.loads((ev_dir / "summary.json").read_text())
            summary["metrics"] = ev["phys_gt_test"]
            summary["evaluator"] = {"dir": str(ev_dir), "data_hash": Evaluator.load(ev_dir).data_hash}
        if j.kind == "run" and summary.get("split") == "val":
            # the val reference a ratio needs: Phys-GT's own val R-Precision under this
            # evaluator (measured when the evaluator chose its epoch)
            summary["physgt_val"] = json.loads((ev_dir / "summary.json").read_text())["val"]
        write_json_atomic(dest, summary)
        return str(dest)

    for j in todo:
        j.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(j.out / "sweep_key.json", {"key": j.key, "argv": list(j.argv), "finished": False})
    chains = _chains(todo)
    failed: list[str] = []

    def on_done(c: int, i: int, rc: int) -> None:
        j = chains[c][i]
        if rc != 0:
            failed.append(f"{sweep.name}, cell {j.cell.name} seed {j.seed}: {j.kind} failed (exit {rc}): "
                          f"harness {' '.join(j.argv)}")  # fmt: skip
            return
        if j.kind == "physgt":
            shutil.copyfile(j.out / "physics" / "summary.json", j.out / "summary.json")
        write_json_atomic(j.out / "sweep_key.json", {"key": j.key, "argv": list(j.argv), "finished": True})
        if j.kind in ("run", "physgt", "push"):
            cell_summary(j)  # at once: a long sweep's finished cells can be committed as they land

    argvs = [[(*j.argv, "--out", str(j.out / "physics")) if j.kind == "physgt" else j.argv for j in chain]
             for chain in chains]  # fmt: skip
    if chains:
        executor.run_chains(argvs, on_done)
    if failed:
        raise ValueError("; ".join(failed))
    written = [cell_summary(j) for j in planned if j.kind in ("run", "physgt", "push")]
    made = []
    if tables:
        from harness.pipeline.tables import make_tables

        made = [str(p) for p in make_tables([str(sweep.path)], profile, out)]
    result = {"sweep": sweep.name, "profile": profile, "jobs": len(planned), "ran": len(todo),
              "adopted": {k: str(reuse_from.source(v)) for k, v in adopt.items()}, "summaries": written, "tables": made,
              "wall_seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
    # what this call did, beside the cells and tables it wrote
    from harness.data.episodes import load_dataset
    from harness.provenance import provenance

    config = {"file": str(sweep.path), "profile": profile, "reuse": reuse, "seeds": seeds, "only": only}
    write_json_atomic(Path(out) / profile / f"{sweep.name}.json",
                      {**result, "provenance": provenance(config, load_dataset(data).data_hash)})  # fmt: skip
    return result


def _main(args: argparse.Namespace) -> int:
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else None
    only = args.only.split(",") if args.only else None
    r = run_sweep(args.file, args.profile, args.data, args.evaluator, args.cache, args.out, seeds, only, args.jobs,
                  args.dry_run, args.force, not args.quiet, args.executor, args.ray_address, args.reuse,
                  args.tables)  # fmt: skip
    print(json.dumps({k: v for k, v in r.items() if k not in ("summaries", "tables", "adopted")}, indent=2))
    for path in r.get("tables", []):
        print(path)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="train and roll out the cells of a sweep file (configs/sweeps/), cached by content",
        description="Plan the (train, run) jobs of every cell of FILE for --profile, validate every config, "
        "run what is not cached (keyed by method, resolved config, data, seed, evaluator and run options; "
        "shared by every sweep file), and write each run's summary to OUT/PROFILE/SWEEP/CELL_seedS.json "
        "for `harness tables`.",
    )
    p.add_argument("file", metavar="FILE", help="sweep file, or the name of one of configs/sweeps/*.toml")
    p.add_argument("--profile", default=DEFAULT_PROFILE, choices=PROFILES,
                   help=f"smoke | cpu | paper (default {DEFAULT_PROFILE})")  # fmt: skip
    p.add_argument("--only", metavar="C1,C2", help="only these cells")
    p.add_argument("--seeds", metavar="S1,S2", help="training seeds (default: the profile's)")
    p.add_argument(
        "--jobs", type=positive_int, default=1, help="jobs at once, one torch thread each (default 1)"
    )
    p.add_argument(
        "--data", default="runs/physgt", metavar="DIR", help="Phys-GT dataset (default runs/physgt)"
    )
    p.add_argument(
        "--evaluator", default="runs/evaluator", metavar="DIR3", help="evaluator (default runs/evaluator)"
    )
    p.add_argument("--cache", default="runs/sweeps", metavar="DIR", help="job cache (default runs/sweeps)")
    p.add_argument(
        "--out", default="results/tables", metavar="DIR", help="cell summaries (default results/tables)"
    )
    p.add_argument("--dry-run", action="store_true", help="list the jobs and what is cached; run nothing")
    p.add_argument("--force", action="store_true", help="run every job again")
    p.add_argument(
        "--executor", choices=("local", "ray"), default="local",
        help="local: child processes here, --jobs at a time (default); ray: tasks on a Ray cluster",
    )  # fmt: skip
    p.add_argument(
        "--ray-address", metavar="ADDR", help="Ray cluster to connect to (default RAY_ADDRESS, else local)"
    )
    p.add_argument(
        "--reuse", metavar="RUNS", action="append",
        help="a `harness reproduce` output: adopt its trainings and runs where they are exactly this sweep's "
        "jobs (same config, data, evaluator, options), instead of running them again; or a finished "
        "`harness train --out DIR`: adopted for the training job of its config and data (repeatable)",
    )  # fmt: skip
    p.add_argument(
        "--tables", action="store_true", help="then write the sweep's tables (as `harness tables`)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_main)
