"""Wall time of data-parallel training on CPU: one process at batch 2B against two torchrun
processes (gloo) at batch B each, with tests/test_distributed.py's tiny PDP.

    python benchmarks/bench_ddp.py [--iters 200] [--reps 2]

Prints the wall time of each training (start-up included); each training's summary prints its
own time inside the loop (``wall_seconds_this_run``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iters", type=int, default=200)
    p.add_argument("--reps", type=int, default=2)
    args = p.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.test_distributed import SETS, _free_port, train_argv
    from tests.test_evaluator import make_dataset

    tmp = Path(tempfile.mkdtemp())
    data = make_dataset(tmp / "physgt")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    sets = [s.replace("iters=60", f"iters={args.iters}") for s in SETS]
    base = train_argv(data.root, sets)
    for rep in range(args.reps):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", *base, "--out", str(tmp / f"one{rep}"), "--set", "batch=32"],
                       check=True, env=env)  # fmt: skip
        one = time.perf_counter() - t
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
                        str(_free_port()), "-m", *base, "--out", str(tmp / f"two{rep}"), "--set", "batch=16"],
                       check=True, env=env)  # fmt: skip
        two = time.perf_counter() - t
        print(f"rep {rep}: one process, batch 32: {one:.1f} s; two processes, batch 16 each: {two:.1f} s "
              f"({two / one:.2f}x)", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
