"""Does this machine compute the shipped bits? Embeds Phys-GT's test episodes with an evaluator
and compares them, bit for bit, with the embeddings its training stored (``reference.npz``,
made on the machine that trained it).

The collection's data hash already says whether numpy, OpenBLAS and MuJoCo gave the same
episodes; this checks torch's kernels on top (the evaluator's transformer), in seconds, without
training anything. ``harness/kernels.py`` pins the kernels at import; run with
``HARNESS_NATIVE_KERNELS=1`` to see what the machine's own kernels give.

    python -m studies.kernel_check --data runs/physgt --evaluator checkpoints/evaluator --out FILE
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from evaluators.evaluator import REFERENCE, Evaluator
from harness.data.episodes import load_dataset
from harness.io import write_json_atomic
from harness.provenance import provenance, set_command


def check(data_dir: str | Path, evaluator_dir: str | Path) -> dict:
    """The figures of one check: identical or not, the largest difference, and the hashes."""
    ev = Evaluator.load(evaluator_dir)
    data = load_dataset(data_dir)
    if not ev.check_data_hash(data.data_hash, "dataset"):
        raise ValueError(f"{data_dir}: data hash {data.data_hash}, the evaluator's is {ev.data_hash}")
    with np.load(Path(evaluator_dir) / REFERENCE, allow_pickle=False) as z:
        ref, ids = z["motion"], list(z["episode_id"])
    states = [ev.normalise(data.states[data.episode_rows(e)]) for e in ids]
    with torch.inference_mode():
        mine = ev.embed_motions_normalised(states)
    return {
        "episodes": len(ids),
        "identical": bool(np.array_equal(mine, ref)),
        "max_abs_diff": float(np.abs(mine - ref).max()),
        "data_hash": data.data_hash,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.kernel_check", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default="runs/physgt", help="Phys-GT dataset (default runs/physgt)")
    p.add_argument("--evaluator", default="checkpoints/evaluator", help="evaluator directory")
    p.add_argument("--out", help="write the figures and provenance as JSON here")
    args = p.parse_args(argv)
    set_command(["kernel_check", *(sys.argv[1:] if argv is None else argv)])
    torch.set_num_threads(1)  # a reduction split over threads could differ in its last bit
    res = check(args.data, args.evaluator)
    print(json.dumps(res))
    if args.out:
        write_json_atomic(args.out, {**res, "provenance": provenance(vars(args), res["data_hash"])})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
