"""Env steps per second of the MuJoCo Warp backend at 1k-8k worlds, against the C backend's
best on the CPU: one short call on a GPU machine.

    python benchmarks/bench_warp.py [--worlds 1024 2048 4096 8192] [--steps 30] [--out FILE.json]

A control step is 15 physics steps of every world; neutral PD targets plus small noise.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def measure(backend: str, worlds: int, steps: int, device: str | None = None) -> float:
    from harness.sim.env import HumanoidEnv

    env = HumanoidEnv(worlds, backend=backend, device=device) if backend == "mjwarp" else HumanoidEnv(worlds)
    env.reset()
    rng = np.random.default_rng(0)
    acts = env.neutral_action + 0.02 * rng.standard_normal((steps + 2, worlds, 69))
    env.step(acts[0])  # compile / warm up
    env.step(acts[1])
    t = time.perf_counter()
    for a in acts[2:]:
        env.step(a)
    return worlds * steps / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--worlds", type=int, nargs="+", default=[1024, 2048, 4096, 8192])
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--cpu-worlds", type=int, default=64, help="worlds of the C backend's figure")
    p.add_argument("--out", default="warp_bench.json")
    args = p.parse_args()
    result = {"c_backend_env_steps_per_s": measure("mujoco", args.cpu_worlds, args.steps), "mjwarp": {}}
    for n in args.worlds:
        result["mjwarp"][n] = measure("mjwarp", n, args.steps)
        print(n, result["mjwarp"][n], flush=True)
    json.dump(result, open(args.out, "w"), indent=2)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
