"""Where does a run's jerk come from? Jerk split by what the body is doing, beside Phys-GT's.

``python -m studies.jerk_sources --physgt runs/physgt --split val [--rollouts DIR ...]
[--chunk 4] --out FILE.json``

The physics tables' jerk (``evaluators.physics.jerk``) is each trajectory's mean, over frames
and bodies, of the third difference of the global body positions, then the mean over
trajectories. That one number mixes several causes, which call for different fixes; here it is
split, per source (Phys-GT's successful clean episodes of the split; each run's main group):

* ``all``: the table's figure, recomputed;
* ``upright``: the rollouts that did not fall, and of those that fell the frames up to a second
  before the fall (a fall's impact is jerk no controller avoids once it has fallen);
* ``by_phase``: the upright frames' jerk by the frame's index modulo ``--chunk`` (a policy that
  replans every ``chunk`` frames from an independent draw jumps its PD targets at phase 0; the
  third difference at frame t spans frames t..t+3, so a target jump at frame k shows in the
  differences that start at k-3..k); the ratio of the largest phase to the smallest says whether
  the replans carry it;
* ``by_body``: the upright frames' jerk of the feet (ankles, toes), the hands (wrists, hands),
  the trunk (pelvis to head) and the rest (hips, knees, shoulders, elbows): impacts of the feet
  on the floor against jitter of the free limbs;
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from harness.motion.clip import FPS

GROUPS = {
    "feet": ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe"),
    "hands": ("L_Wrist", "L_Hand", "R_Wrist", "R_Hand"),
    "trunk": ("Pelvis", "Torso", "Spine", "Chest", "Neck", "Head"),
}


def body_groups() -> dict[str, np.ndarray]:
    """Indices (into the 24 bodies) of each group, ``rest`` the bodies of no other group."""
    from harness.sim.skeleton import BODY_INDEX, BODY_NAMES

    out = {g: np.array([BODY_INDEX[n] for n in names]) for g, names in GROUPS.items()}
    taken = np.concatenate(list(out.values()))
    out["rest"] = np.array([i for i in range(len(BODY_NAMES)) if i not in taken])
    return out


def jerk_series(body_pos: np.ndarray) -> np.ndarray:
    """(T - 3, 24) the norm of each body's third difference (mm/frame^3) of body_pos (T, 24, 3)."""
    return np.linalg.norm(np.diff(np.asarray(body_pos, np.float64), n=3, axis=0), axis=-1) * 1000


class Tally:
    """Sums over trajectories; ``summary()`` gives the figures the module docstring lists."""

    def __init__(self, chunk: int):
        self.chunk = int(chunk)
        self.groups = body_groups()
        self.all, self.upright = [], []
        self.phase_sum, self.phase_n = np.zeros(self.chunk), np.zeros(self.chunk)
        self.group_sum = {g: 0.0 for g in self.groups}
        self.frames = 0
        self.families: dict[str, list[float]] = {}

    def add(self, body_pos: np.ndarray, family: str, fall_frame: int = -1) -> None:
        j = jerk_series(body_pos)
        if len(j) == 0:
            return
        self.all.append(float(j.mean()))
        keep = len(j) if fall_frame < 0 else max(0, fall_frame - int(FPS) - 3)
        up = j[:keep]
        if len(up) == 0:
            return
        self.upright.append(float(up.mean()))
        self.families.setdefault(family, []).append(float(up.mean()))
        per_frame = up.mean(axis=1)
        phase = np.arange(len(up)) % self.chunk
        np.add.at(self.phase_sum, phase, per_frame)
        np.add.at(self.phase_n, phase, 1)
        for g, idx in self.groups.items():
            self.group_sum[g] += float(up[:, idx].mean(axis=1).sum())
        self.frames += len(up)

    def summary(self) -> dict:
        phase = self.phase_sum / np.maximum(self.phase_n, 1)
        return {
            "trajectories": len(self.all), "upright_trajectories": len(self.upright),
            "all": float(np.mean(self.all)) if self.all else 0.0,
            "upright": float(np.mean(self.upright)) if self.upright else 0.0,
            "by_phase": [float(x) for x in phase],
            "phase_max_over_min": float(phase.max() / max(phase.min(), 1e-12)),
            "by_body": {g: s / max(self.frames, 1) for g, s in self.group_sum.items()},
            "upright_by_family": {f: float(np.mean(v)) for f, v in sorted(self.families.items())},
        }  # fmt: skip


def physgt_jerk(data, split: str, chunk: int) -> dict:
    """Phys-GT's successful clean episodes of ``split``."""
    tally = Tally(chunk)
    for row in data.split_episodes(split, clean_only=True).itertuples():
        rows = slice(int(row.row_offset), int(row.row_offset) + int(row.row_count))
        tally.add(np.asarray(data.body_pos[rows]), row.family)
    return tally.summary()


def rollout_jerk(rs, chunk: int) -> dict:
    """A rollout set's main group, each rollout cut a second before its fall."""
    tally = Tally(chunk)
    for row in rs.group("main").itertuples():
        tally.add(rs.frames_of("body_pos", row), row.family, int(row.fall_frame) if row.fallen else -1)
    return tally.summary()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.jerk_sources", description=__doc__.split("\n\n")[0])
    p.add_argument("--physgt", required=True, help="the Phys-GT dataset (harness collect --out DIR)")
    p.add_argument("--split", default="val", choices=("train", "val", "test"), help="its split (default val)")
    p.add_argument(
        "--rollouts", nargs="*", default=[], metavar="DIR", help="rollout directories (harness run --out)"
    )
    p.add_argument(
        "--chunk", type=int, default=4, help="frames between replans, for the phase profile (default 4)"
    )
    p.add_argument("--out", help="write the figures (with provenance) to this JSON file")
    args = p.parse_args(argv)
    if args.chunk < 1:
        p.error(f"--chunk {args.chunk}: must be at least 1")
    from harness.data.episodes import load_dataset
    from harness.io import write_json_atomic
    from harness.provenance import provenance
    from harness.rollout.store import load_rollouts

    try:
        data = load_dataset(args.physgt, verify=False)
        sources = {"physgt": physgt_jerk(data, args.split, args.chunk)}
        for d in args.rollouts:
            rs = load_rollouts(d)
            sources[f"{rs.manifest.get('method')} ({d})"] = rollout_jerk(rs, args.chunk)
    except ValueError as err:
        p.error(str(err))
    ref = sources["physgt"]
    print("| source | n | jerk | upright | / Phys-GT's | by phase | max/min | feet | hands | trunk | rest |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, s in sources.items():
        b = s["by_body"]
        print(f"| {name} | {s['trajectories']} | {s['all']:.2f} | {s['upright']:.2f} | "
              f"{s['upright'] / max(ref['upright'], 1e-12):.2f}x | {' '.join(f'{x:.2f}' for x in s['by_phase'])} | "
              f"{s['phase_max_over_min']:.2f} | {b['feet']:.2f} | {b['hands']:.2f} | {b['trunk']:.2f} | "
              f"{b['rest']:.2f} |")  # fmt: skip
    if args.out:
        given = list(sys.argv[1:] if argv is None else argv)
        prov = provenance(vars(args), data.data_hash)
        prov["command"] = " ".join(["python -m studies.jerk_sources", *given])
        prov["argv"] = ["python", "-m", "studies.jerk_sources", *given]
        write_json_atomic(args.out, {"split": args.split, "chunk": args.chunk,
                                     "sources": sources, "provenance": prov})  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
