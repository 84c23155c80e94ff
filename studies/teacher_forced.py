"""Teacher-forced action error of any method plugin on Phys-GT windows.

Closed-loop falls mix two causes: actions that are off the expert's in states the expert
visits, and drift into states it never visits. This measures the first alone: for windows
of successful clean Phys-GT episodes of one split, the policy gets the true state history
(padded with the episode's first state, as the rollout loop's FIFO buffer), one of the
episode's captions, and is asked once for an action chunk; the answer is compared with the
expert's recorded actions, in radians of PD target.

    python -m studies.teacher_forced --ckpt runs/mind/cpu/model.pt --data runs/physgt \
        [--method mind] [--split val] [--windows 512] [--samples 1] [--seed 0] [--out F.json]

``--samples N`` averages N chunks drawn with different seeds: how much of the error is
sampling noise rather than bias.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from harness.sim import skeleton as sk

#: the leg actuators (hips, knees, ankles, toes): balance is decided there
LEG_BODIES = ("L_Hip", "L_Knee", "L_Ankle", "L_Toe", "R_Hip", "R_Knee", "R_Ankle", "R_Toe")
LEGS = np.array([name.rsplit("_", 1)[0] in LEG_BODIES for name in sk.JOINT_NAMES])


def windows(data, split: str, n: int, history: int, chunk: int, seed: int) -> dict:
    """n random (history, actions) windows of successful clean episodes of ``split``:
    history (n, history, 358), actions (n, chunk, 69), captions, families, frames (n,) (the
    index in its episode of each window's newest state)."""
    eps = data.split_episodes(split, clean_only=True)
    eps = eps[eps["success"] & (eps["row_count"] > chunk)]
    if eps.empty:
        raise ValueError(f"{data.root}: no successful clean {split!r} episodes longer than {chunk} frames")
    rng = np.random.default_rng(seed)
    picks = eps.iloc[rng.integers(len(eps), size=n)]
    hist, acts, caps, fams, frames = [], [], [], [], []
    for r in picks.itertuples():
        rows = data.episode_rows(r.episode_id)
        t = int(rng.integers(0, rows.stop - rows.start - chunk + 1))
        idx = rows.start + np.clip(np.arange(t - history + 1, t + 1), 0, None)
        hist.append(np.asarray(data.states[idx], np.float64))
        acts.append(np.asarray(data.actions[rows.start + t : rows.start + t + chunk], np.float64))
        caps.append(str(r.captions[int(rng.integers(len(r.captions)))]))
        fams.append(r.family)
        frames.append(t)
    return {"history": np.stack(hist), "actions": np.stack(acts), "captions": caps, "families": fams,
            "frames": np.array(frames, np.int64)}  # fmt: skip


def action_error(policy, win: dict, samples: int = 1, seed: int = 0) -> dict:
    """RMS (rad) of the policy's chunk (mean of ``samples`` draws) minus the expert's."""
    hist = win["history"]
    draws = []
    for s in range(samples):
        policy.begin(win["captions"], hist[:, -1], seed=seed + s)
        if hasattr(policy, "frame"):  # a policy with a clock: each window's own frame
            policy.frame = win["frames"].copy()
        draws.append(np.asarray(policy.act(hist), np.float64))
    pred = np.mean(draws, 0)
    c = min(pred.shape[1], win["actions"].shape[1])
    err = pred[:, :c] - win["actions"][:, :c]

    def rms(e) -> float:
        return float(np.sqrt(np.mean(e**2)))

    fams = np.array(win["families"])
    return {
        "rms_rad": rms(err), "first_action_rms_rad": rms(err[:, 0]), "legs_rms_rad": rms(err[..., LEGS]),
        "by_family_rms_rad": {f: rms(err[fams == f]) for f in sorted(set(win["families"]))},
        "windows": int(len(err)), "samples": int(samples),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.teacher_forced",
        description="Teacher-forced action error (rad RMS against the expert) of a method's checkpoint "
        "on Phys-GT windows: the true state history in, one action chunk out.",
    )
    p.add_argument("--ckpt", required=True, help="the method's checkpoint")
    p.add_argument("--data", default="runs/physgt", help="Phys-GT dataset directory (harness collect)")
    p.add_argument("--method", default="mind", help="registered method name")
    p.add_argument("--split", default="val", choices=("train", "val", "test"))
    p.add_argument("--windows", type=int, default=512, help="windows drawn (one batch)")
    p.add_argument("--samples", type=int, default=1, help="chunks averaged per window (sampling noise)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="also write the figures (with provenance) to this JSON file")
    args = p.parse_args(argv)
    if args.windows < 1 or args.samples < 1:
        p.error("--windows and --samples must be >= 1")

    try:
        _run(args, list(sys.argv[1:] if argv is None else argv))
    except ValueError as err:  # bad input (checkpoint, dataset, method): a message, not a traceback
        p.exit(2, f"{p.prog}: error: {err}\n")
    return 0


def _run(args: argparse.Namespace, argv: list[str]) -> None:
    from harness.data.episodes import load_dataset
    from harness.io import write_json_atomic
    from harness.methods import load_method
    from harness.provenance import provenance

    data = load_dataset(args.data, verify=False)
    policy = load_method(args.method).load(args.ckpt)
    win = windows(data, args.split, args.windows, int(policy.history), int(policy.chunk), args.seed)
    out = {"method": args.method, "checkpoint": args.ckpt, "split": args.split,
           **action_error(policy, win, args.samples, args.seed)}  # fmt: skip
    print(json.dumps(out, indent=2))
    if args.out:
        prov = provenance(vars(args), data.data_hash, args.seed)
        prov["command"] = " ".join(["python -m studies.teacher_forced", *argv])
        prov["argv"] = ["python", "-m", "studies.teacher_forced", *argv]
        write_json_atomic(args.out, {**out, "provenance": prov})


if __name__ == "__main__":
    raise SystemExit(main())
