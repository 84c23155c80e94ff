"""All metrics of a saved rollout directory: the T2M table (with a trained evaluator) and the
physics metrics, as ``summary.json`` data and a Markdown table.

No metric here knows which method produced the rollouts.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from evaluators import physics
from evaluators.evaluator import Evaluator, EvaluatorError, check_sequences
from evaluators.protocol import t2m_table
from evaluators.t2m_metrics import BATCH, confidence_interval
from harness.data.episodes import PhysDataset
from harness.motion.kinematics import Kinematics
from harness.rollout.store import RolloutSet
from harness.sim.pose import qpos_to_local_rotations

T2M_KEYS = ("top1", "top2", "top3", "fid", "mm_dist", "diversity", "multimodality")
PHYSICS_KEYS = ("floating_mm", "floating_joints_mm", "penetration_mm", "max_penetration_mm", "foot_skate_mm",
                "jerk_mm_per_frame3", "root_speed_m_s", "limb_speed_m_s")  # fmt: skip


def physics_of(kin: Kinematics, qpos: np.ndarray, body_pos: np.ndarray) -> dict[str, float]:
    """Physics metrics of one rollout from its qpos (T, 76) and body origins (T, 24, 3)."""
    root, local = qpos_to_local_rotations(qpos)
    pos, mats = kin.forward(root, local)
    per_body = kin.lowest_per_body(pos, mats)
    lowest = per_body.min(axis=1)
    skate, _ = physics.foot_skate(per_body, body_pos)
    return {
        "floating_mm": physics.floating(lowest),
        "floating_joints_mm": physics.floating_joints(body_pos),
        "penetration_mm": physics.penetration(lowest),
        "max_penetration_mm": physics.max_penetration(lowest),
        "foot_skate_mm": skate,
        "jerk_mm_per_frame3": physics.jerk(body_pos),
        "root_speed_m_s": physics.root_speed(body_pos),
        "limb_speed_m_s": physics.limb_speed(body_pos),
    }


def _physics_summary(kin: Kinematics, trajectories, total: int, progress: bool) -> dict:
    """Mean and 95% interval of every physics metric over (family, qpos, body_pos, fallen)
    trajectories; the fall rate and, per family, the fall rate and the root speed of the
    trajectories that did not fall."""
    from tqdm import tqdm

    values = {k: [] for k in PHYSICS_KEYS}
    families, fallen = [], []
    for family, qpos, body_pos, fell in tqdm(
        trajectories, total=total, desc="physics metrics", disable=not progress
    ):
        m = physics_of(kin, qpos, body_pos)
        for k in PHYSICS_KEYS:
            values[k].append(m[k])
        families.append(str(family))
        fallen.append(bool(fell))
    out = {}
    for k, v in values.items():
        mean, ci = confidence_interval(v)
        out[k] = {"mean": mean, "ci": ci}
    per = pd.DataFrame({"family": families, "fallen": fallen, "speed": values["root_speed_m_s"]})
    by_family = per.groupby("family", sort=True)
    return {
        "physics": out, "fall_rate": float(np.mean(fallen)) if fallen else 0.0, "rollouts": len(fallen),
        # where falls concentrate; "" is the family of rollouts that answer no library clip
        "fall_rate_by_family": {k: float(v) for k, v in by_family["fallen"].mean().items()},
        # the n behind each family's figures
        "rollouts_by_family": {k: int(v) for k, v in by_family.size().items()},
        "falls_by_family": {k: int(v) for k, v in by_family["fallen"].sum().items()},
        # next to the falls, how far each family travels (over the rollouts that stayed up, so
        # that a fall's own motion is not travel): standing still does not fall
        "root_speed_by_family": {
            k: float(v) for k, v in per[~per["fallen"]].groupby("family", sort=True)["speed"].mean().items()
        },
    }  # fmt: skip


def physics_table(rs: RolloutSet, kin: Kinematics, group: str = "main", progress: bool = False) -> dict:
    """Per-rollout physics metrics, then mean and 95% interval over rollouts; fall rate."""
    rows = rs.group(group)
    trajectories = (
        (row.family, rs.frames_of("qpos", row), rs.frames_of("body_pos", row), row.fallen)
        for row in rows.itertuples()
    )
    return _physics_summary(kin, trajectories, len(rows), progress)


def physgt_physics_table(data: PhysDataset, split: str, kin: Kinematics, progress: bool = False) -> dict:
    """The same physics metrics for the Phys-GT row: the successful clean episodes of ``split``
    (none of them fell: the expert's failures are not Phys-GT)."""
    rows = data.split_episodes(split, clean_only=True)
    if rows.empty:
        raise ValueError(f"{data.root}: no successful clean episodes in the {split} split")

    def trajectories():
        for row in rows.itertuples():
            lo, hi = int(row.row_offset), int(row.row_offset) + int(row.row_count)
            yield row.family, np.asarray(data.qpos[lo:hi]), np.asarray(data.body_pos[lo:hi]), False

    return _physics_summary(kin, trajectories(), len(rows), progress)


def t2m_of(rs: RolloutSet, ev: Evaluator, seed: int) -> dict:
    """The T2M table: one replication per ``rep`` of the main group (items in order), and
    MModality from the mmodality group when it has one."""
    main = rs.group("main").sort_values(["rep", "item"])
    if main.empty:
        raise EvaluatorError(f"{rs.root}: no rollouts in the 'main' group to evaluate")
    states = check_sequences([rs.frames_of("states", r) for r in main.itertuples()], what="rollout")
    motion = ev.embed_motions(states)
    text = ev.embed_texts(list(main["caption"]))
    pairs = []
    for rep in sorted(main["rep"].unique()):
        sel = (main["rep"] == rep).to_numpy()
        if sel.sum() < BATCH:
            raise EvaluatorError(
                f"{rs.root}: replication {rep} has {int(sel.sum())} rollouts, fewer than one "
                f"R-Precision batch of {BATCH}"
            )
        pairs.append((text[sel], motion[sel]))
    if ev.reference is None:
        raise EvaluatorError(f"{ev.root}: the evaluator has no Phys-GT reference embeddings for FID")
    multimodal = None
    mm = rs.group("mmodality")
    if not mm.empty:
        mm = mm.sort_values(["item", "rep"])
        gens = mm.groupby("item").size()
        if gens.nunique() != 1:
            raise EvaluatorError(f"{rs.root}: the mmodality group has unequal generations per text")
        mstates = check_sequences(
            [rs.frames_of("states", r) for r in mm.itertuples()], what="mmodality rollout"
        )
        multimodal = ev.embed_motions(mstates).reshape(len(gens), int(gens.iloc[0]), -1)
    return t2m_table(pairs, ev.reference, seed=seed, multimodal=multimodal)


def markdown(name: str, summary: dict) -> str:
    """One table row per available metric: value +- 95% interval."""
    lines = [f"# {name}", "", "| metric | mean | 95% CI |", "|---|---|---|"]
    for k in T2M_KEYS:
        if k in summary.get("metrics", {}):
            v = summary["metrics"][k]
            lines.append(f"| {k} | {v['mean']:.4f} | {v['ci']:.4f} |")
    for k in PHYSICS_KEYS:
        v = summary["physics"][k]
        lines.append(f"| {k} | {v['mean']:.4f} | {v['ci']:.4f} |")
    lines.append(f"| fall rate | {summary['fall_rate']:.4f} | |")
    if summary.get("protocol"):
        p = summary["protocol"]
        lines += ["", f"Protocol: {p['name']} ({p['reps']} replications"
                  + (f", MModality {p['mm_texts']} texts x {p['mm_gens']} generations" if p["mm_texts"] else "")
                  + ("; the paper's" if p["name"] == "paper" else "; not the paper's 20 replications") + ")."]  # fmt: skip
    if summary.get("falls_by_family"):
        lines += ["", "| family | rollouts | falls | fall rate |", "|---|---|---|---|"]
        for fam, n in summary["rollouts_by_family"].items():
            f = summary["falls_by_family"][fam]
            lines.append(f"| {fam or '(none)'} | {n} | {f} | {f / n:.3f} |")
    if summary.get("comparable") is False:
        lines += [
            "",
            "**Warning:** the evaluator was trained on other data; these T2M numbers are not comparable.",
        ]
    return "\n".join(lines) + "\n"
