"""What a row's training cost: the budget columns of the comparison tables.

Read from the checkpoint a run rolled out (``summary["checkpoint"]``, through the method's
plugin): iterations per training stage (from its loss history), the batch of its last stage,
its parameters (every tensor of the weights it samples with) and the measured training time in
hours (``train_seconds``: the workspace's wall clock over the iterations; the cpu profile's
trainings ran on one thread each). A row without a checkpoint (Phys-GT, the stand-still floor)
has no budget.
"""

from __future__ import annotations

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
