"""What a row's training cost: the budget columns of the comparison tables.

Read from the checkpoint a run rolled out (``summary["checkpoint"]``, through the method's
plugin): iterations per training stage (from its loss history), the batch of its last stage,
its parameters (every tensor of the weights it samples with) and the measured training time in
hours (``train_seconds``: the workspace's wall clock over the iterations; the cpu profile's
trainings ran on one thread each). A row without a checkpoint (Phys-GT, the stand-still floor)
has no budget.

Measured wall clock compares only between trainings that ran under the same load, which the
trainings of one comparison seldom do (two or three jobs on two cores, the load changing
between resumes). So a sweep profile may name a file of per-iteration costs timed side by side
on one machine (``rates``: results/budget/rates.json); a row's **timed hours** are then each
stage's iterations times that stage's timed cost (``timed_hours``), and the budget ratio is
taken between timed hours.
"""

from __future__ import annotations

import json
from pathlib import Path


def of_checkpoint(ckpt: dict) -> dict:
    """The budget of a loaded checkpoint (a method's final checkpoint dict)."""
    import torch

    stages: dict[str, int] = {}
    for entry in ckpt.get("history") or []:
        stages[entry["stage"]] = max(stages.get(entry["stage"], 0), int(entry["iteration"]))
    params = sum(
        t.numel()
        for part in ckpt.values()
        if isinstance(part, dict)
        for t in part.values()
        if isinstance(t, torch.Tensor)
    )
    cfg = ckpt.get("config") or {}
    return {
        "iterations": " + ".join(f"{n:,}" for n in stages.values()),
        "batch": cfg.get("batch"),
        "parameters": int(params),
        "train_hours": round(float(ckpt.get("train_seconds", 0.0)) / 3600, 2),
        "stages": stages,
    }


def read_rates(path: str | Path) -> dict[str, list[float]]:
    """Seconds per iteration of each row's training stages, in stage order, from a rates file:
    ``{"runs": {NAME: {"row": ROW, "stages": {LABEL: {"iterations": N, "seconds": S}}}}}``
    (``row`` defaults to NAME). The timings of one row (repeats) are pooled stage by stage:
    their seconds over their iterations."""
    path = Path(path)
    try:
        runs = json.loads(path.read_text())["runs"]
    except (OSError, ValueError, KeyError) as err:
        raise ValueError(f"{path}: not a rates file (a JSON object with 'runs'): {err}") from None
    pooled: dict[str, list[list[float]]] = {}
    for name, run in runs.items():
        try:
            stages = [(float(st["seconds"]), int(st["iterations"])) for st in run["stages"].values()]
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise ValueError(f"{path}, run {name}: each stage needs seconds and iterations ({err})") from None
        row = run.get("row", name)
        if row in pooled and len(pooled[row]) != len(stages):
            raise ValueError(f"{path}, run {name}: {len(stages)} stages, another timing of {row} has "
                             f"{len(pooled[row])}")  # fmt: skip
        acc = pooled.setdefault(row, [[0.0, 0] for _ in stages])
        for a, (sec, n) in zip(acc, stages, strict=True):
            a[0] += sec
            a[1] += n
    return {row: [sec / n for sec, n in acc] for row, acc in pooled.items()}


def timed_hours(stages: dict[str, int], rates: list[float]) -> float | None:
    """Hours of a training by the timed costs: stage i's iterations (in the order the training
    ran them) times ``rates[i]``; None when the stages and the rates do not pair up."""
    if not stages or len(stages) != len(rates):
        return None
    return sum(n * r for n, r in zip(stages.values(), rates, strict=True)) / 3600


def budget(summary: dict) -> dict | None:
    """The budget of the run ``summary``: as the run recorded it (``summary["budget"]``), else
    read from the checkpoint it names, else from the shipped checkpoint of its method when that
    is of the run's data (a cell made before runs recorded budgets, on a machine whose
    ``runs/`` is gone: checkpoints/ holds those trainings, checkpoints/README.md); None for a
    row with no checkpoint."""
    if summary.get("budget"):
        return summary["budget"]
    from harness.methods import trained_method
    from harness.resolve import SHIPPED, read_checkpoint

    path, method = summary.get("checkpoint"), summary.get("method")
    if not path or path == "None" or not method:
        return None
    trained = trained_method(method)
    ckpt = read_checkpoint(trained, path) if Path(path).exists() else None
    source = str(path)
    if ckpt is None:
        shipped = SHIPPED / trained / "cpu" / "model.pt"
        ckpt = read_checkpoint(trained, shipped) if shipped.exists() else None
        data_hash = (summary.get("provenance") or {}).get("data_hash")
        if ckpt is None or ckpt.get("data_hash") != data_hash:
            return None
        source = f"{shipped} (the run's own {path} is not here)"
    return {**of_checkpoint(ckpt), "source": source}
