"""Does a jump leave the floor? Flight in the library's clips, in Phys-GT's episodes and in a
run's rollouts, per family.

``python -m studies.flight --motions runs/motions --physgt runs/physgt [--rollouts DIR ...]
[--split test] [--families F1,F2] --out FILE.json``

A frame is airborne when the lowest point of the body's geometry is more than
``harness.expert.reference.AIRBORNE_M`` (1 cm) above the floor, the expert's own reading of a
reference. Per family and source: the share of clips (episodes, rollouts) with an airborne
frame, the mean airborne frames per clip, the median of each clip's highest lowest point and
of its pelvis rise above its first frame. The library's clips are the kinematic targets, Phys-GT
the expert's tracking of them in physics (``lowest`` as the collection recorded it), a run what
a method's policy does; where the first has flights and a later one has none, that stage lost
them.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from harness.expert.reference import AIRBORNE_M

#: the library's families whose clips leave the floor
JUMPS = ("jump_in_place", "jump_forward", "hop_one_foot", "squat_then_jump")


def flight_stats(lowest: np.ndarray, root_z: np.ndarray) -> tuple[float, float, float]:
    """(airborne frames, highest lowest point (m), pelvis rise above frame 0 (m)) of one clip;
    ``lowest`` (T,) and ``root_z`` (T,)."""
    return float((lowest > AIRBORNE_M).sum()), float(lowest.max()), float(root_z.max() - root_z[0])


def summarise(per: dict[str, list[tuple]]) -> dict[str, dict]:
    out = {}
    for f, v in sorted(per.items()):
        a = np.array(v, np.float64).reshape(-1, 3)
        out[f] = {"n": len(a), "with_flight": float((a[:, 0] > 0).mean()), "airborne_frames": float(a[:, 0].mean()),
                  "peak_lowest_m": float(np.median(a[:, 1])), "pelvis_rise_m": float(np.median(a[:, 2]))}  # fmt: skip
    return out


def library_flights(motions: str, split: str, families: tuple[str, ...]) -> dict[str, dict]:
    """The library's clips of ``split`` (mirrored ones included, as the collection tracks them)."""
    from harness.expert.reference import Reference
    from harness.motion.kinematics import Kinematics
    from harness.motion.store import load_library
    from harness.sim.model import build_model

    model = build_model()
    kin = Kinematics(model)
    per: dict[str, list] = {}
    for clip in load_library(motions, splits=(split,), verify=False):
        if clip.family in families:
            ref = Reference.from_clip(clip, model, kin)
            per.setdefault(clip.family, []).append(flight_stats(ref.lowest, ref.qpos[:, 2]))
    return summarise(per)


def physgt_flights(data, split: str, families: tuple[str, ...]) -> dict[str, dict]:
    """Phys-GT's successful clean episodes of ``split``: the expert's tracking in physics."""
    per: dict[str, list] = {}
    for row in data.split_episodes(split, clean_only=True).itertuples():
        if row.family in families:
            rows = slice(int(row.row_offset), int(row.row_offset) + int(row.row_count))
            per.setdefault(row.family, []).append(flight_stats(np.asarray(data.lowest[rows]),
                                                               np.asarray(data.qpos[rows, 2])))  # fmt: skip
    return summarise(per)


def rollout_flights(rs, families: tuple[str, ...]) -> dict[str, dict]:
    """A rollout set's main group: the geometry's lowest point from each rollout's qpos."""
    from harness.expert.reference import Reference
    from harness.motion.clip import MotionClip
    from harness.motion.kinematics import Kinematics
    from harness.sim.model import build_model

    model = build_model()
    kin = Kinematics(model)
    per: dict[str, list] = {}
    for row in rs.group("main").itertuples():
        if row.family in families:
            qpos = rs.frames_of("qpos", row)
            ref = Reference.from_clip(MotionClip.from_qpos("rollout", qpos, [row.caption]), model, kin)
            per.setdefault(row.family, []).append(flight_stats(ref.lowest, qpos[:, 2]))
    return summarise(per)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.flight", description=__doc__.split("\n\n")[0])
    p.add_argument("--motions", required=True, help="the motion library (harness data --out DIR)")
    p.add_argument("--physgt", help="the Phys-GT dataset tracked from it (harness collect --out DIR)")
    p.add_argument(
        "--rollouts", nargs="*", default=[], metavar="DIR", help="rollout directories (harness run --out)"
    )
    p.add_argument(
        "--split", default="test", choices=("train", "val", "test"), help="the clips' split (default test)"
    )
    p.add_argument("--families", default=",".join(JUMPS), help=f"families (default {','.join(JUMPS)})")
    p.add_argument("--out", help="write the figures (with provenance) to this JSON file")
    args = p.parse_args(argv)
    from harness.data.episodes import load_dataset
    from harness.io import write_json_atomic
    from harness.provenance import provenance
    from harness.rollout.store import load_rollouts

    families = tuple(f for f in args.families.split(",") if f)
    try:
        sources = {"library": library_flights(args.motions, args.split, families)}
        data = load_dataset(args.physgt, verify=False) if args.physgt else None
        if data is not None:
            sources["physgt"] = physgt_flights(data, args.split, families)
        for d in args.rollouts:
            rs = load_rollouts(d)
            sources[f"{rs.manifest.get('method')} ({d})"] = rollout_flights(rs, families)
    except ValueError as err:
        p.error(str(err))
    print(
        "| source | family | n | with a flight | airborne frames | peak lowest point [m] | pelvis rise [m] |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, per in sources.items():
        for f, v in per.items():
            print(f"| {name} | {f} | {v['n']} | {v['with_flight']:.2f} | {v['airborne_frames']:.1f} | "
                  f"{v['peak_lowest_m']:.3f} | {v['pelvis_rise_m']:.3f} |")  # fmt: skip
    if args.out:
        given = list(sys.argv[1:] if argv is None else argv)
        prov = provenance(vars(args), data.data_hash if data is not None else None)
        prov["command"] = " ".join(["python -m studies.flight", *given])
        prov["argv"] = ["python", "-m", "studies.flight", *given]
        write_json_atomic(args.out, {"airborne_m": AIRBORNE_M, "split": args.split, "sources": sources,
                                     "provenance": prov})  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
