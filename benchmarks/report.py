"""Summarise a pytest-benchmark JSON: control steps/s, the ratio to bare mj_step, and
the tracking expert's simulated seconds per wall second.

python benchmarks/report.py .tox/bench.json
"""

from __future__ import annotations

import json
import sys


def main(path: str) -> None:
    bench = json.load(open(path))["benchmarks"]
    rows = {b["name"]: b for b in bench}
    print(f"{'benchmark':45s} {'mean s':>9s} {'ctrl steps/s':>13s}")
    for name, b in rows.items():
        info = b["extra_info"]
        if "control_steps" in info:
            print(f"{name:45s} {b['stats']['mean']:9.4f} {info['control_steps'] / b['stats']['mean']:13.1f}")
        elif "latency_ms_per_control_step" in info:
            print(
                f"{name:45s} {b['stats']['mean']:9.4f}   {info['latency_ms_per_control_step']:.2f} ms / control step"
                f" = {info['control_steps_per_second']:.1f} steps/s (1 thread)"
            )
        elif "real_time_factor" in info:
            print(f"{name:45s} {b['stats']['mean']:9.4f}   real-time factor {info['real_time_factor']:.2f}")
        elif "sim_seconds_per_wall_second" in info:
            print(
                f"{name:45s} {b['stats']['mean']:9.4f}   sim s / wall s = {info['sim_seconds_per_wall_second']:.1f}"
            )
    for n in (1, 64):
        bare = rows.get(f"test_bare_mj_step[{n}]")
        env = rows.get(f"test_env_step[{n}-1]")
        if bare and env:
            ratio = env["stats"]["mean"] / bare["stats"]["mean"]
            print(f"envs={n}: HumanoidEnv (1 thread) / bare mj_step loop = {ratio:.3f}x")
    env2, bare = rows.get("test_env_step[64-2]"), rows.get("test_bare_mj_step[64]")
    if env2 and bare:
        print(
            f"envs=64: HumanoidEnv (2 threads) / bare mj_step loop = {env2['stats']['mean'] / bare['stats']['mean']:.3f}x"
        )


if __name__ == "__main__":
    main(sys.argv[1])
