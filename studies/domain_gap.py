"""The domain gap of a planner-plus-tracker method as a number: the evaluator's T2M metrics
of the planner's own output, judged as if a body tracked it perfectly (``evaluators.kinematic``:
states by forward kinematics and finite differences), to set beside the tracked rows
(``harness run --method closd`` and ``--method plan_track``).

``python -m studies.domain_gap --ckpt PATH --evaluator DIR [--reps 2] [--seed 0] --out DIR``
plans every test caption open loop from the neutral pose (each 2 s from the planner's own
previous plan, as plan-then-track does; what a closed loop would plan if its tracking were
perfect) and writes ``DIR/summary.json`` with two rows: the planner's kinematic output, and
Phys-GT's test episodes through the same kinematic path (its calibration: how much the
finite-difference velocities alone move the metrics).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from harness.io import write_json_atomic


def plan_episodes(
    policy, captions: list[str], frames: list[int], seed: int, batch: int = 256
) -> list[np.ndarray]:
    """Open-loop plans (T_i, 76) of ``captions`` from the neutral pose, ``frames[i]`` long."""
    from harness.sim.model import build_model
    from harness.sim.pose import neutral_qpos

    q0 = neutral_qpos(build_model())
    out: list[np.ndarray] = []
    for lo in range(0, len(captions), batch):
        caps, lens = captions[lo : lo + batch], frames[lo : lo + batch]
        policy.begin(caps, np.zeros((len(caps), 358)), seed + lo)
        source = np.repeat(q0[None, None], len(caps), axis=0)
        while source.shape[1] < max(lens):
            source = np.concatenate([source, policy._plan(source)], 1)
        out += [source[i, :n] for i, n in enumerate(lens)]
    return out


def run(ckpt: str, evaluator: str, out: str, reps: int = 2, seed: int = 0) -> dict:
    from evaluators.evaluator import Evaluator
    from evaluators.kinematic import states_of_qpos
    from evaluators.protocol import t2m_table
    from harness.motion.kinematics import Kinematics
    from harness.provenance import provenance
    from harness.rollout.loop import caption_draws
    from harness.sim.model import build_model
    from methods.closd.plugin import PlanTrack

    t0 = time.perf_counter()
    ev_dir = Path(evaluator)
    ev = Evaluator.load(ev_dir)
    policy = PlanTrack.load(ckpt)
    kin = Kinematics(build_model())
    items = ev.test_items()
    pairs = []
    for r, draw in enumerate(caption_draws(items, reps, seed)):
        caps = [it.caption for it in draw]
        plans = plan_episodes(policy, caps, [it.frames for it in draw], seed + 1000 * r)
        states = [states_of_qpos(kin, q) for q in plans]
        pairs.append((ev.embed_texts(caps), ev.embed_motions(states)))
    planner = t2m_table(pairs, ev.reference, seed=seed)
    summary = {"checkpoint": ckpt, "evaluator": str(ev_dir), "reps": reps, "planner_kinematic": planner}
    from harness.data.episodes import load_dataset

    data_dir = ((policy.checkpoint.get("provenance") or {}).get("config") or {}).get("data")
    if data_dir and Path(data_dir).is_dir():
        data = load_dataset(data_dir)
        rows = data.episodes.set_index("episode_id").loc[[it["episode_id"] for it in items]]
        states = [states_of_qpos(kin, data.qpos[int(r.row_offset) : int(r.row_offset) + int(r.row_count)])
                  for r in rows.itertuples()]  # fmt: skip
        text = ev.embed_texts([it["captions"][0] for it in items])
        summary["physgt_kinematic"] = t2m_table([(text, ev.embed_motions(states))], ev.reference, seed=seed)
    summary["wall_seconds"] = time.perf_counter() - t0
    summary["provenance"] = provenance(
        {"ckpt": ckpt, "evaluator": str(ev_dir), "reps": reps}, ev.data_hash, seed
    )
    write_json_atomic(Path(out) / "summary.json", summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    from harness.provenance import set_command

    p = argparse.ArgumentParser(prog="python -m studies.domain_gap", description=__doc__.split("\n\n")[0])
    p.add_argument("--ckpt", required=True, metavar="PATH", help="the CLoSD planner's checkpoint")
    p.add_argument("--evaluator", required=True, metavar="DIR", help="the evaluator that judges every row")
    p.add_argument("--reps", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, metavar="DIR")
    args = p.parse_args(argv)
    set_command(["domain_gap", *(sys.argv[1:] if argv is None else argv)])
    s = run(args.ckpt, args.evaluator, args.out, args.reps, args.seed)
    show = {k: round(v["mean"], 4) for k, v in s["planner_kinematic"].items() if isinstance(v, dict)}
    print(f"planner, kinematic: {show}; {Path(args.out) / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
