"""Sweep cells taken from a finished ``harness reproduce`` pipeline instead of run again.

The default pipeline already trains every method on the cpu config and rolls each out on the
test split with the default protocol, which is exactly what the comparison sweep's ``cpu``
cells are. ``harness sweep FILE --reuse RUNS`` adopts such a stage's output as a cache entry
when, and only when, it is what the job would make:

- a training: the reproduce stage is finished and its files are as recorded (their hash),
  and its final checkpoint holds the job's resolved config and the job's data hash;
- a run: the reproduce stage rolled out that adopted training's checkpoint (by the hashes
  the record keeps for its inputs) with the evaluator the sweep was given (by the hash of
  ``evaluator.pt``), and its options and protocol are the job's.

``--reuse`` also takes a finished training made outside any pipeline (``harness train --out
DIR``: ``model.pt`` and ``summary.json`` there, no ``last.pt`` left): it is adopted for the
training job whose resolved config and data hash its final checkpoint holds. And it takes a
finished rollout made outside any pipeline (``harness run --out DIR``: ``summary.json`` and
``rollouts.parquet``): adopted for the run (or push) job that would make it, when

- its command's options and protocol are the job's (the method, sampling options, seed,
  split, replications, pushes: everything but the paths),
- the checkpoint it rolled out is, by content, the one the job would roll out (the adopted or
  cached training's) and its evaluator is the sweep's, by the hashes the run recorded before
  rolling out (``inputs``); a run made before runs recorded them is matched by the files at
  its recorded paths, only if they are unchanged since it began (not modified after its
  start time) and hash the same,
- its evaluator was trained on the sweep's data.

Its provenance (code version included) goes into the cell summary as it was recorded.

``--reuse`` may be given several times; the sources are asked in order.

Anything else is run as usual. An adopted entry is a copy of the stage's directory (hard
links where the file system allows) whose ``sweep_key.json`` says where it came from; the
cell summary ``harness sweep`` writes carries that too (``sweep.adopted_from``).
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
from pathlib import Path

from harness.io import sha256_file, sha256_path, write_json_atomic


def _plain(value):
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def _copy_tree(src: Path, dst: Path) -> None:
    def link(a, b):
        try:
            os.link(a, b)
        except OSError:  # another file system, or links not allowed: a copy
            shutil.copy2(a, b)

    if dst.exists():
        shutil.rmtree(dst)  # an unfinished entry of the same key: replaced by the finished stage
    shutil.copytree(src, dst, copy_function=link)


class Reuse:
    """The finished stages of the reproduce pipeline in ``runs`` (its ``reproduce.json``)."""

    def __init__(self, runs: str | Path):
        from harness.pipeline import reproduce as rp

        self.runs = Path(runs)
        path = self.runs / rp.RECORD
        if not path.is_file():
            raise ValueError(f"--reuse {self.runs}: no {rp.RECORD} (a `harness reproduce --out` directory)")
        self.record = rp.load_record(self.runs)["stages"]
        self.stages = {s.name: s for s in rp.STAGES}
        self.adopted: dict[str, str] = {}  # train job key -> reproduce stage name

    def _current(self, name: str) -> bool:
        from harness.pipeline import reproduce as rp

        done = self.record.get(name)
        return bool(done) and rp.is_current(self.stages[name], self.runs, done, done["key"])

    def training(self, method: str, config: dict, data_hash: str) -> str | None:
        """The reproduce stage that trained ``method`` with this config on this data, if any."""
        from harness.resolve import read_checkpoint

        for name, stage in self.stages.items():
            argv = stage.argv(self.runs, 1)
            if argv[:3] != ["train", "--method", method] or not self._current(name):
                continue
            ckpt = read_checkpoint(method, stage.output(self.runs))
            if ckpt is None:
                continue
            if ckpt.get("data_hash") == data_hash and _plain(ckpt.get("config")) == _plain(config):
                return name
        return None

    def run(self, trained: str, argv: list[str], evaluator_hash: str) -> str | None:
        """The reproduce stage that rolled out stage ``trained``'s checkpoint as ``argv`` would
        (the same method, options and protocol) with the evaluator of this hash, if any."""
        from harness.pipeline import reproduce as rp

        want = rp.run_config(list(argv))
        ev_file = self.stages["evaluator"].output(self.runs) / "evaluator.pt"
        if not self._current("evaluator") or not ev_file.is_file():
            return None
        if sha256_file(ev_file)[:16] != evaluator_hash:
            return None
        for name, done in self.record.items():
            stage = self.stages.get(name)
            if stage is None or not done["command"].startswith("harness run "):
                continue
            inputs = done.get("inputs", {})
            if inputs.get(trained) != self.record[trained]["output_hash"]:
                continue
            if inputs.get("evaluator") != self.record["evaluator"]["output_hash"] or not self._current(name):
                continue
            if rp.run_config(shlex.split(done["command"])[1:]) == want:
                return name
        return None

    def source(self, name: str) -> Path:
        return self.stages[name].output(self.runs)

    def adopt(self, name: str, dest: Path, key: str, argv: list[str]) -> None:
        """Make stage ``name``'s output the finished cache entry ``dest`` of job ``key``."""
        src = self.source(name)
        _copy_tree(src, dest)
        write_json_atomic(dest / "sweep_key.json", {"key": key, "argv": list(argv), "finished": True,
                                                    "adopted_from": str(src), "adopted_stage": name})  # fmt: skip


class _Plain:
    """A source that is one directory made outside a pipeline: adopted as a copy of it."""

    path: Path

    def source(self, name: str) -> Path:
        return self.path

    def adopt(self, name: str, dest: Path, key: str, argv: list[str]) -> None:
        _copy_tree(self.path, dest)
        write_json_atomic(dest / "sweep_key.json", {"key": key, "argv": list(argv), "finished": True,
                                                    "adopted_from": str(self.path)})  # fmt: skip


class Trained(_Plain):
    """A finished training made outside a pipeline (``harness train --out DIR``)."""

    def __init__(self, path: str | Path):
        from methods.common.checkpoint import FINAL, LAST

        self.path = Path(path)
        if (self.path / LAST).exists():
            raise ValueError(
                f"--reuse {self.path}: an unfinished training ({LAST} is there); finish it first"
            )
        missing = [f for f in (FINAL, "summary.json") if not (self.path / f).is_file()]
        if missing:
            raise ValueError(f"--reuse {self.path}: neither a `harness reproduce --out` directory (no "
                             f"reproduce.json) nor a finished `harness train --out` one (no {', '.join(missing)})")  # fmt: skip

    def training(self, method: str, config: dict, data_hash: str) -> str | None:
        from harness.resolve import read_checkpoint

        ckpt = read_checkpoint(method, self.path)
        if ckpt and ckpt.get("data_hash") == data_hash and _plain(ckpt.get("config")) == _plain(config):
            return str(self.path)
        return None

    def run(self, trained: str, argv: list[str], evaluator_hash: str) -> None:
        return None  # a plain training's checkpoint was rolled out by nothing this sweep can check


class Rolled(_Plain):
    """A finished rollout made outside a pipeline (``harness run --out DIR``)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.summary = json.loads((self.path / "summary.json").read_text())

    def training(self, method: str, config: dict, data_hash: str) -> None:
        return None

    def run(self, trained, argv: list[str], evaluator_hash: str) -> None:
        return None  # asked through ``rolled``, by content

    def rolled(
        self, argv: list[str], ckpt_hash: str | None, evaluator_hash: str, data_hash: str
    ) -> str | None:
        """This run, if it is what job ``argv`` would make with the checkpoint of this content
        hash (None: the job rolls out no checkpoint)."""
        from datetime import datetime

        from harness.pipeline import reproduce as rp

        s = self.summary
        prov = s.get("provenance") or {}
        mine = prov.get("argv") or []
        if not mine or mine[0] != "run":
            return None
        if (s.get("evaluator") or {}).get("data_hash") != data_hash:
            return None
        if rp.run_config(list(mine)) != rp.run_config(list(argv)):
            return None
        # created_utc is truncated to the second: a file written in the second the run began
        # (its checkpoint, when the run follows its training at once) is still older than the run
        began = datetime.fromisoformat(prov["created_utc"]).timestamp() + 1.0
        inputs = s.get("inputs")

        def same(recorded: str | None, field: str, want: str) -> bool:
            if inputs is not None:
                return inputs.get(field) == want
            # relative to where the run ran, as recorded; a file only (a directory's mtime does not
            # follow its files)
            path = Path(recorded) if recorded else None
            return bool(
                path and path.is_file() and path.stat().st_mtime <= began and sha256_file(path)[:16] == want
            )

        if ckpt_hash is None:
            if s.get("checkpoint") is not None:
                return None
        elif not same(s.get("checkpoint"), "checkpoint", ckpt_hash):
            return None
        ev_dir = (s.get("evaluator") or {}).get("dir")
        if not same(str(Path(ev_dir) / "evaluator.pt") if ev_dir else None, "evaluator", evaluator_hash):
            return None
        return str(self.path)


def _source(path: str | Path):
    from harness.pipeline import reproduce as rp

    path = Path(path)
    if (path / rp.RECORD).is_file():
        return Reuse(path)
    if (path / "rollouts.parquet").is_file() and (path / "summary.json").is_file():
        return Rolled(path)
    return Trained(path)


class Sources:
    """Every ``--reuse`` source, asked in order: a reproduce output (``Reuse``), a finished
    training (``Trained``) or a finished rollout (``Rolled``). A name is (source index, the
    source's own name)."""

    def __init__(self, paths: str | Path | list):
        paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
        self.items = [_source(p) for p in paths]

    def training(self, method: str, config: dict, data_hash: str) -> tuple | None:
        for i, src in enumerate(self.items):
            name = src.training(method, config, data_hash)
            if name:
                return (i, name)
        return None

    def run(self, trained, argv: list[str], evaluator_hash: str) -> tuple | None:
        # ``trained`` is a name from this call, or a stage name read back from an entry adopted
        # before (then any reproduce output may hold its runs)
        cands = [trained] if isinstance(trained, tuple) else [(i, trained) for i, s in enumerate(self.items)
                                                              if isinstance(s, Reuse) and trained in s.stages]  # fmt: skip
        for i, name in cands:
            found = self.items[i].run(name, argv, evaluator_hash)
            if found:
                return (i, found)
        return None

    def rolled(self, argv: list[str], ckpt: Path | None, evaluator_hash: str, data_hash: str) -> tuple | None:
        """The plain run that is job ``argv`` with checkpoint ``ckpt`` (None: none rolled out)."""
        if ckpt is not None and not ckpt.exists():
            return None
        ckpt_hash = sha256_path(ckpt)[:16] if ckpt is not None else None
        for i, src in enumerate(self.items):
            if isinstance(src, Rolled):
                name = src.rolled(argv, ckpt_hash, evaluator_hash, data_hash)
                if name:
                    return (i, name)
        return None

    def source(self, name: tuple) -> Path:
        return self.items[name[0]].source(name[1])

    def adopt(self, name: tuple, dest: Path, key: str, argv: list[str]) -> None:
        self.items[name[0]].adopt(name[1], dest, key, argv)


def adoptable(jobs: list, reuse, configs: dict[str, dict], data_hash: str, evaluator_hash: str,
              done) -> dict[str, str]:  # fmt: skip
    """Job key -> the source's name for exactly that job, for every job of ``jobs`` (in plan
    order: a run after its training) that ``reuse`` (``Sources``) holds and that is not
    ``done`` already; ``configs`` maps a training job's key to its resolved config."""
    stage_of: dict = {}  # a training's cache entry -> what it was adopted from
    held_in: dict = {}  # a training's cache entry -> where its checkpoint is once adopted or cached
    found: dict = {}
    for job in jobs:
        if job.kind == "train":
            if done(job):
                held = json.loads((job.out / "sweep_key.json").read_text()).get("adopted_stage")
                if held:
                    stage_of[job.out] = held
                held_in[job.out] = job.out
                continue
            name = reuse.training(job.argv[2], configs[job.key], job.data_hash or data_hash)
            if name:
                found[job.key] = stage_of[job.out] = name
                held_in[job.out] = reuse.source(name)
        elif job.kind in ("run", "push") and not done(job):
            name, ckpt = None, None
            if "--ckpt" in job.argv:
                given = Path(job.argv[job.argv.index("--ckpt") + 1])
                trained = stage_of.get(given.parent)
                if trained is not None and job.kind == "run":
                    name = reuse.run(trained, list(job.argv), evaluator_hash)
                if given.parent not in held_in:
                    continue  # its training is still to run: nothing can have rolled it out
                ckpt = held_in[given.parent] / given.name
            name = name or reuse.rolled(list(job.argv), ckpt, evaluator_hash, job.data_hash or data_hash)
            if name:
                found[job.key] = name
    return found
