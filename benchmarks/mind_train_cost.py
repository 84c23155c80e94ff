"""Seconds per training iteration of MIND's configs on this machine, one torch thread: the
intent VAE's step and the joint (HIP + IIP + ADiT) step of each, on real batches of a Phys-GT
collection, the configs interleaved rep by rep so that they share whatever load the machine
carries. What compares is the ratio between configs (machines here differ up to 3x); times a
known training's wall time, it estimates what a config costs before anyone pays for it.

    python benchmarks/mind_train_cost.py --data runs/physgt --configs cpu,paper --reps 3 \\
        --out results/benchmarks/mind_train_cost.json

Fresh weights (a step costs the same whatever the weights). The VAE steps run first: the first
joint step freezes the VAE. A paper-config joint step is minutes on one thread, so --reps 3
takes about 15 minutes.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
import time

import numpy as np
import torch


def measure(data_dir: str, configs: list[str], reps: int, seed: int = 0) -> dict:
    from harness.config import load
    from harness.data.episodes import load_dataset
    from harness.resolve import config_path
    from methods.mind.config import MINDConfig
    from methods.mind.train import Trainer

    torch.set_num_threads(1)
    data = load_dataset(data_dir)
    with contextlib.ExitStack() as stack:  # the trainers' workspaces are thrown away
        trainers = {
            name: Trainer(data, load(MINDConfig, config_path("mind", name), {"seed": seed}),
                          stack.enter_context(tempfile.TemporaryDirectory(prefix=f"mind_cost_{name}_")), False, None)
            for name in configs
        }  # fmt: skip
        seconds = _time_steps(trainers, reps, seed)
    median = {n: {k: float(np.median(v)) for k, v in d.items()} for n, d in seconds.items()}
    return {"configs": configs, "reps": reps, "data_hash": data.data_hash, "seconds_per_iter": seconds,
            "median_seconds_per_iter": median}  # fmt: skip


def _time_steps(trainers: dict, reps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    seconds = {n: {"vae": [], "joint": []} for n in trainers}
    for kind in ("vae", "joint"):
        for t in trainers.values():  # one untimed step each: allocations, caches
            getattr(t, f"_{kind}_step")(0, rng)
        for _ in range(reps):
            for name, t in trainers.items():
                # a small config's step is too short to time once: repeat it for about 2 s
                last = seconds[name][kind][-1] if seconds[name][kind] else 2.0
                k = max(1, round(2.0 / last))
                start = time.perf_counter()
                for i in range(k):
                    getattr(t, f"_{kind}_step")(i + 1, rng)
                seconds[name][kind].append((time.perf_counter() - start) / k)
    return seconds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default="runs/physgt", help="Phys-GT collection (default runs/physgt)")
    p.add_argument("--configs", default="cpu,paper", help="MIND config names (default cpu,paper)")
    p.add_argument("--reps", type=int, default=3, help="timed repetitions per config and step (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="JSON file to write (with provenance)")
    args = p.parse_args(argv)
    if args.reps < 1:
        p.error("--reps must be >= 1")
    from harness.io import write_json_atomic
    from harness.provenance import provenance

    result = measure(args.data, args.configs.split(","), args.reps, args.seed)
    for name, m in result["median_seconds_per_iter"].items():
        print(f"{name}: VAE {m['vae']:.3f} s/iter, joint {m['joint']:.3f} s/iter")
    if args.out:
        prov = provenance(vars(args), result["data_hash"], args.seed)
        prov["command"] = " ".join(
            ["python", "benchmarks/mind_train_cost.py", *(sys.argv[1:] if argv is None else argv)]
        )
        write_json_atomic(args.out, {**result, "provenance": prov})
    return 0


if __name__ == "__main__":
    sys.exit(main())
