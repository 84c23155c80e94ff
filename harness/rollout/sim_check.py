"""``harness sim check``: stand in the neutral pose under PD control and report.

Resets every env to the neutral pose, holds the neutral PD targets (plus optional
Gaussian noise, seeded) for a few seconds, writes ``rollout.rrd`` and ``summary.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from harness.io import write_json_atomic
from harness.provenance import provenance
from harness.sim.env import HumanoidEnv
from harness.sim.model import SimConfig, total_mass
from harness.sim.state import ACTION_DIM, STATE_DIM
from harness.viz.rerun_log import log_rollouts


def run_check(
    out_dir: str | Path,
    seconds: float = 3.0,
    num_envs: int = 1,
    action_noise: float = 0.0,
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """Run the standing check; returns the summary that is also written to disk."""
    if seconds <= 0:
        raise ValueError(f"seconds must be > 0, got {seconds}")
    if action_noise < 0:
        raise ValueError(f"action_noise must be >= 0, got {action_noise}")
    out_dir = Path(out_dir)
    cfg = SimConfig()
    env = HumanoidEnv(num_envs, cfg)
    rng = np.random.default_rng(seed)
    steps = int(round(seconds * cfg.control_hz))
    env.reset()
    pos, quat, lowest = [env.body_positions()], [env.body_quaternions()], [env.lowest_point()]
    fallen = np.zeros(num_envs, dtype=bool)
    unstable = np.zeros(num_envs, dtype=bool)
    sim_time = 0.0
    for _ in tqdm(range(steps), desc="sim check", unit="step", disable=not progress):
        action = env.neutral_action + action_noise * rng.standard_normal((num_envs, ACTION_DIM))
        t0 = time.perf_counter()
        out = env.step(action)
        sim_time += time.perf_counter() - t0
        fallen |= out.fallen
        unstable |= out.unstable
        pos.append(env.body_positions())
        quat.append(env.body_quaternions())
        lowest.append(env.lowest_point())
    pos, quat, lowest = np.stack(pos, 1), np.stack(quat, 1), np.stack(lowest, 1)
    caption = "a person stands still in the neutral pose"
    rrd = log_rollouts(out_dir / "rollout.rrd", pos, quat, [caption] * num_envs, fps=cfg.control_hz)
    config = {
        "sim": cfg.to_dict(), "seconds": seconds, "num_envs": num_envs,
        "action_noise": action_noise, "fallen_height": env.fallen_height,
    }  # fmt: skip
    summary = {
        "state_dim": STATE_DIM,
        "action_dim": ACTION_DIM,
        "num_bodies": len(env.model.body_mass) - 1,
        "physics_hz": cfg.physics_hz,
        "control_hz": cfg.control_hz,
        "substeps": cfg.substeps,
        "mass_kg": round(total_mass(env.model), 3),
        "control_steps": steps,
        # environment control steps per wall second of env.step (all envs counted)
        "control_steps_per_second": round(steps * num_envs / sim_time, 1),
        "neutral_root_height_m": round(float(env.neutral_qpos[2]), 4),
        "final_root_height_m": [round(float(h), 4) for h in pos[:, -1, 0, 2]],
        "root_drift_m": [
            round(float(d), 4) for d in np.linalg.norm(pos[:, -1, 0, :2] - pos[:, 0, 0, :2], axis=-1)
        ],
        "max_penetration_mm": round(float(max(0.0, -lowest.min()) * 1000), 3),
        "fallen": fallen.tolist(),
        "unstable": unstable.tolist(),
        "max_external_force": env.external_force(),
        "rrd": str(rrd),
        "provenance": provenance(config, seed=seed),
    }
    write_json_atomic(out_dir / "summary.json", summary)
    return summary
