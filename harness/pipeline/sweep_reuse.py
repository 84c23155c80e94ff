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

from harness.io import sha256_file, write_json_atomic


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


def adoptable(jobs: list, reuse: Reuse, configs: dict[str, dict], data_hash: str, evaluator_hash: str,
              done) -> dict[str, str]:  # fmt: skip
    """Job key -> the reproduce stage that is exactly that job, for every job of ``jobs`` (in
    plan order: a run after its training) that ``reuse`` holds and that is not ``done``
    already; ``configs`` maps a training job's key to its resolved config."""
    stage_of: dict[Path, str] = {}  # a training's cache entry -> the reproduce stage it is
    found: dict[str, str] = {}
    for job in jobs:
        if job.kind == "train":
            if done(job):
                held = json.loads((job.out / "sweep_key.json").read_text()).get("adopted_stage")
                if held:
                    stage_of[job.out] = held
                continue
            name = reuse.training(job.argv[2], configs[job.key], data_hash)
            if name:
                found[job.key] = stage_of[job.out] = name
        elif job.kind == "run" and "--ckpt" in job.argv:  # a reference row (stand) has no training to adopt
            trained = stage_of.get(Path(job.argv[job.argv.index("--ckpt") + 1]).parent)
            if trained is None or done(job):
                continue
            name = reuse.run(trained, list(job.argv), evaluator_hash)
            if name:
                found[job.key] = name
    return found
