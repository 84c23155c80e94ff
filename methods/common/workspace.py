"""The training workspace every method shares: stages of iterations with progress bars,
periodic resume points, exact resume, ``--stop-after``, the learning-rate schedule, the
loss log and the final checkpoint with provenance.

A method describes its training as ``Stage`` objects (an intent VAE, then a joint model;
or one stage) and a ``Trainable``: what its resume point and its final checkpoint hold.
The workspace owns everything else, identically for every method:

* randomness: iteration ``it`` of stage ``s`` draws from ``SeedSequence([seed, s, it])``
  (a numpy generator handed to the step, and torch's global seed), so a resumed run draws
  the same batches and noise as an uninterrupted one;
* ``OUT/last.pt`` every ``checkpoint_every`` iterations and at the end of each stage,
  ``OUT/model.pt`` at the end (then ``last.pt`` is removed), ``OUT/train_log.jsonl`` (one
  line per resume point: stage, iteration, losses) rewritten with each resume point;
* resume: a rerun with ``last.pt`` present continues from it, refusing one of another
  config or dataset (``key``);
* ``stop_after``: stop at that iteration of the last stage with a resume point (preemptible
  jobs), returning None;
* under ``torchrun`` (``methods.common.distributed``): every process draws its own batches
  (the rank joins the seed), gradients are averaged over the processes, rank 0 writes.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from tqdm import tqdm

from harness.io import write_text_atomic
from methods.common import checkpoint as ck
from methods.common import distributed

LOG = "train_log.jsonl"


def cosine_warmup(it: int, warmup: int, total: int, base: float, floor: float = 0.0) -> float:
    """Linear warm-up over ``warmup`` iterations, then a half cosine from ``base`` down to
    ``floor * base`` at ``total``."""
    if it < warmup:
        return base * (it + 1) / warmup
    frac = (it - warmup) / max(1, total - warmup)
    return base * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0))))


def iteration_seed(seed: int, stage: int, it: int, rank: int = 0) -> tuple[np.random.Generator, int]:
    """(numpy generator, torch seed) of iteration ``it`` of stage ``stage`` (of process
    ``rank`` of a distributed run; a single process draws rank 0's)."""
    ss = np.random.SeedSequence([seed, stage, it] + ([rank] if rank else []))
    return np.random.default_rng(ss), int(ss.generate_state(1, np.uint64)[0] % (2**63))


@dataclass
class Stage:
    """``iters`` calls of ``step(it, rng) -> losses`` (floats); ``after`` runs once when the
    stage has ended, before the next one starts (and is part of what a resume point saves)."""

    name: str  # in the history and the log
    label: str  # of the progress bar
    iters: int
    step: Callable[[int, np.random.Generator], dict[str, float]]
    checkpoint_every: int
    postfix_every: int = 20
    postfix: Callable[[dict[str, float]], dict[str, str]] | None = None
    after: Callable[[], None] | None = None


class Trainable(Protocol):
    def payload(self, final: bool) -> dict:
        """What the method's checkpoint holds beyond the workspace's keys: at least
        ``config``, ``data_hash`` and the weights sampling needs; with ``final=False`` also
        ``"resume"``: the training state (models, optimisers, averages)."""

    def restore(self, ckpt: dict) -> None:
        """Load a resume point's state (``ckpt["resume"]`` and the rest of ``payload``)."""

    # optional: ``trained_modules() -> list[nn.Module]``, whose gradients a distributed run
    # averages (the modules the stages' optimisers step)


class Workspace:
    def __init__(self, out: str | Path, method: str, key: dict, seed: int, progress: bool = True,
                 provenance: dict | None = None):  # fmt: skip
        self.out, self.method, self.key, self.seed = Path(out), method, key, int(seed)
        self.rank, self.world = distributed.init()
        self.progress, self.provenance = progress and self.rank == 0, provenance
        self.stage, self.it, self.seconds = 0, 0, 0.0
        self.history: list[dict] = []

    @classmethod
    def of_run(cls, out: str | Path, method: str, cfg, data_hash: str, progress: bool = True,
               provenance: dict | None = None) -> Workspace:  # fmt: skip
        """The workspace of a training of ``cfg`` (a method config with ``to_dict()`` and
        ``seed``) on the data ``data_hash``: both make its key, which a resume point must match."""
        return cls(
            out, method, {"config": cfg.to_dict(), "data_hash": data_hash}, cfg.seed, progress, provenance
        )

    def state(self, trainable: Trainable, final: bool) -> dict:
        return {
            "kind": ck.KIND, "method": self.method, "key": self.key, **trainable.payload(final),
            "stage": self.stage, "iteration": self.it, "train_seconds": self.seconds, "history": self.history,
            "provenance": self.provenance,
        }  # fmt: skip

    def save(self, trainable: Trainable, name: str = ck.LAST, final: bool = False) -> Path:
        path = self.out / name
        if self.rank == 0:  # one writer; the others wait for it
            ck.save(path, self.state(trainable, final))
            write_text_atomic(self.out / LOG, "".join(json.dumps(h) + "\n" for h in self.history))
        distributed.barrier()
        return path

    def resume(self, trainable: Trainable) -> bool:
        path = self.out / ck.LAST
        if not path.exists():
            return False
        ckpt = ck.load(path)
        if ckpt.get("key") != ck.plain(self.key) or ckpt.get("method") != self.method:
            raise ValueError(
                f"{path}: an interrupted run of another method, config or dataset; use a new --out or delete it"
            )
        if "resume" not in ckpt:
            raise ValueError(f"{path}: a resume point of an older format; delete it to train from the start")
        trainable.restore(ckpt)
        self.stage, self.it, self.seconds, self.history = (
            ckpt["stage"], ckpt["iteration"], ckpt["train_seconds"], ckpt["history"]
        )  # fmt: skip
        if self.progress:
            print(f"resuming {self.out}: stage {self.stage}, iteration {self.it}")
        return True

    def run(self, stages: list[Stage], trainable: Trainable, stop_after: int | None = None,
            final_extra: Callable[[dict], None] | None = None) -> Path | None:  # fmt: skip
        """Train every stage to its end and return the final checkpoint, or stop at
        iteration ``stop_after`` of the last stage (None). ``final_extra(final_state)``
        may write more files next to ``model.pt``."""
        self.out.mkdir(parents=True, exist_ok=True)
        self._trainable = trainable
        self.resume(trainable)
        modules = getattr(trainable, "trained_modules", lambda: [])()
        hooks = distributed.average_gradients(modules)
        if self.world > 1 and not hooks:
            raise ValueError(f"{self.method}: distributed training needs the trainer's trained_modules()")
        for index, stage in enumerate(stages):
            if index < self.stage:
                continue
            last = index == len(stages) - 1
            end = stage.iters if stop_after is None or not last else min(stage.iters, int(stop_after))
            self._loop(index, stage, end)
            if self.it < stage.iters:
                for h in hooks:
                    h.remove()
                return None
            if not last:
                if stage.after is not None:
                    stage.after()
                self.stage, self.it = index + 1, 0
                self.save(trainable)
        for h in hooks:
            h.remove()
        path = self.out / ck.FINAL
        if self.rank == 0:
            final = self.state(trainable, final=True)
            ck.save(path, final)
            if final_extra is not None:
                final_extra(final)
            (self.out / ck.LAST).unlink(missing_ok=True)
        distributed.barrier()
        return path

    def _loop(self, index: int, stage: Stage, end: int) -> None:
        bar = tqdm(total=stage.iters, initial=self.it, desc=stage.label, disable=not self.progress)
        while self.it < end:
            t0 = time.perf_counter()
            rng, tseed = iteration_seed(self.seed, index, self.it, self.rank)
            torch.manual_seed(tseed)
            losses = stage.step(self.it, rng)
            self.it += 1
            self.seconds += time.perf_counter() - t0
            bar.update(1)
            if self.it % stage.postfix_every == 0:
                shown = stage.postfix(losses) if stage.postfix else {k: f"{v:.4f}" for k, v in losses.items()}
                bar.set_postfix(shown)
            if self.it % stage.checkpoint_every == 0 or self.it == end:
                self.history.append({"stage": stage.name, "iteration": self.it, **losses})
                self.save(self._trainable)
        bar.close()
