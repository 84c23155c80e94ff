"""The CLoSD planner's plans as kinematic motion, family by family, beside the motion library's
own clips: no tracking, only what the tracker is handed.

``python -m studies.plan_quality --ckpt PATH --motions DIR [--guidance W] --out FILE.json``
samples the planner (``methods/closd``, the planner both CLoSD (ID tracker) and plan-then-track
use) for every caption of the split's clips:

- ``neutral``: the first plan, from the neutral pose held still (every rollout's first plan),
  once per seed (every distinct caption of the split once: a plan depends on the caption only);
- ``open_loop``: the plans after it, each continuing the planner's own previous plan (what
  plan-then-track tracks), from the first seed;
- ``closed_loop``: the plans CLoSD (ID tracker) makes from its own simulated rollouts (the
  rollout loop and the tracking expert, as ``harness run --method closd``), for the first
  caption of the first ``--closed-per-family`` clips of every family (the expert's 10 ms a
  step on one core is what keeps this a sample);
- ``library``: the clips themselves, cut into the same 2 s pieces (from frames 0, 60, 120).

Each 2 s piece (the frame it starts from, then 60 frames at 30 fps) gets: the root's
displacement over its first two frames (67 ms: the jump at the replan boundary), the pelvis's
height change over them, its horizontal root speed after them, the lowest point of the body
against the floor (median, and ``harness.sim.ground``'s floating and penetration), and the
frames the expert reads as flight (``harness.expert.reference.Reference.flights``; those of
``sync_min_frames`` or more switch on its jump logic). ``--probe`` adds the measurements that
located the teleport of the shipped planner (``probe``).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from harness.io import write_json_atomic

PIECE = 60  # control steps (30 Hz) per plan: the loops replan every 2 s
FIGURES = ("jump_2f_m", "drop_2f_m", "speed_m_s", "lowest_median_mm", "floating_mm", "penetration_mm",
           "airborne_frames", "jump_logic_flights")  # fmt: skip


class Pieces:
    """Figures of 2 s pieces, each (start (76,), frames (T, 76)), collected with their family."""

    def __init__(self, model=None):
        from harness.expert.id_tracker import TrackerConfig
        from harness.motion.kinematics import Kinematics
        from harness.sim.model import build_model

        self.model = model or build_model()
        self.kin = Kinematics(self.model)
        self.min_flight = TrackerConfig().sync_min_frames
        self.rows: list[tuple[str, str, int, dict]] = []  # (source, family, boundary index, figures)

    def figures(self, start: np.ndarray, frames: np.ndarray) -> dict:
        from harness.expert.reference import Reference
        from harness.motion.clip import MotionClip
        from harness.sim import ground

        q = np.concatenate([start[None], frames]).astype(np.float64)
        ref = Reference.from_clip(MotionClip.from_qpos("piece", q, ["piece"]), self.model, self.kin)
        low = ref.lowest[1:]
        long = [(a, b) for a, b in ref.flights if b - a >= self.min_flight]
        step = np.linalg.norm(np.diff(q[2:, :2], axis=0), axis=-1)
        return {
            "jump_2f_m": float(np.linalg.norm(q[2, :3] - q[0, :3])),
            "drop_2f_m": float(q[2, 2] - q[0, 2]),
            "speed_m_s": float(step.mean() * 30) if len(step) else 0.0,
            "lowest_median_mm": float(np.median(low) * 1000),
            "floating_mm": ground.floating(low),
            "penetration_mm": ground.penetration(low),
            "airborne_frames": int(sum(b - a for a, b in ref.flights)),
            "jump_logic_flights": len(long),
        }

    def add(self, source: str, family: str, boundary: int, start: np.ndarray, frames: np.ndarray) -> dict:
        f = self.figures(start, frames)
        self.rows.append((source, family, boundary, f))
        return f

    def table(self) -> dict:
        """Per source: every figure's mean over all its pieces and per family, the jump's 90th
        percentile and maximum, the share of pieces with a jump-logic flight, and per replan
        boundary the jump alone; a plan's root speed over the library's in the same family."""
        out: dict = {}
        for source in dict.fromkeys(r[0] for r in self.rows):
            rows = [r for r in self.rows if r[0] == source]
            fams = sorted({r[1] for r in rows})
            out[source] = {
                "all": _stats([r[3] for r in rows]),
                "by_family": {f: _stats([r[3] for r in rows if r[1] == f]) for f in fams},
                "by_boundary": {
                    str(b): {"jump_2f_m": _stats([r[3] for r in rows if r[2] == b])["jump_2f_m"],
                             "by_family": {f: _stats([r[3] for r in rows if r[2] == b and r[1] == f])["jump_2f_m"]
                                           for f in fams if any(r[2] == b and r[1] == f for r in rows)}}
                    for b in sorted({r[2] for r in rows})
                },
            }  # fmt: skip
        lib = out.get("library", {}).get("by_family", {})
        for source, block in out.items():
            if source == "library":
                continue
            for f, s in block["by_family"].items():
                ref = lib.get(f, {}).get("speed_m_s", {}).get("mean")
                s["speed_over_library"] = s["speed_m_s"]["mean"] / ref if ref and ref > 0.05 else None
        return out


def _stats(rows: list[dict]) -> dict:
    if not rows:
        return {}
    out = {"n": len(rows)}
    for k in FIGURES:
        v = np.array([r[k] for r in rows], float)
        out[k] = {"mean": float(v.mean())}
        if k == "jump_2f_m":
            out[k].update(p90=float(np.percentile(v, 90)), max=float(v.max()))
    out["jump_logic_share"] = float(np.mean([r["jump_logic_flights"] > 0 for r in rows]))
    return out


def load_planner(ckpt: str, guidance: float | None, loop: str = "open"):
    from methods.closd.plugin import CLoSD, PlanTrack

    return (PlanTrack if loop == "open" else CLoSD).load(ckpt, guidance=guidance)


def open_loop(policy, captions: list[str], plans: int, seed: int, batch: int) -> list[list[tuple]]:
    """Per caption, ``plans`` pieces (start, frames) planned from the neutral pose, each after the
    first continuing the previous one (plan-then-track), in batches of ``batch`` captions."""
    from harness.sim.pose import neutral_qpos

    q0 = neutral_qpos(policy.model)
    out: list[list[tuple]] = []
    for lo in range(0, len(captions), batch):
        caps = captions[lo : lo + batch]
        policy.begin(caps, np.zeros((len(caps), 358)), seed + lo)
        source = np.repeat(q0[None, None], len(caps), axis=0)
        pieces = []
        for _ in range(plans):
            plan = policy._plan(source)
            pieces.append((source[:, -1], plan))
            source = np.concatenate([source, plan], 1)
        out += [[(s[i], p[i]) for s, p in pieces] for i in range(len(caps))]
    return out


def closed_loop(policy, captions: list[str], plans: int, seed: int, batch: int = 32) -> tuple[list, list]:
    """Per caption, the ``plans`` pieces (the simulated frame each plan starts from, the plan)
    of a CLoSD (ID tracker) rollout, and whether it fell."""
    from harness.rollout.loop import Item, rollout

    frames = PIECE * (plans - 1) + 2  # the last plan is made at frame PIECE * (plans - 1)
    out, fell = [], []
    for lo in range(0, len(captions), batch):
        caps = captions[lo : lo + batch]
        rolls = rollout(policy, [[Item(c, frames) for c in caps]], batch=len(caps), seed=seed + lo,
                        group="main", progress=False, nthread=1)  # fmt: skip
        sim = np.stack(policy.sim, 1)
        out += [[(sim[i, PIECE * j], policy.plans[j][i]) for j in range(plans)] for i in range(len(caps))]
        fell += [bool(r.fallen) for r in rolls]
    return out, fell


def run(ckpt: str, motions: str, out: str | None = None, guidance: float | None = None,
        seeds: tuple[int, ...] = (0, 1), plans: int = 3, closed_per_family: int = 4, split: str = "val",
        max_clips: int | None = None, texts: tuple[str, ...] = (), batch: int = 256,
        probe: bool = False) -> dict:  # fmt: skip
    from harness.motion.store import load_library, read_manifest

    t0 = time.perf_counter()
    clips = load_library(motions, splits=(split,))
    if max_clips is not None:
        clips = clips[:max_clips]
    if not clips:
        raise ValueError(f"{motions}: no {split} clips")
    policy = load_planner(ckpt, guidance)
    pieces = Pieces(policy.model)
    caps = list(dict.fromkeys((c, cl.family) for cl in clips for c in cl.captions))
    timing = {}
    for n, seed in enumerate(seeds):
        got = open_loop(policy, [c for c, _ in caps], plans if n == 0 else 1, seed, batch)
        for (_, fam), ps in zip(caps, got, strict=True):
            for j, (s, p) in enumerate(ps):
                pieces.add("neutral" if j == 0 else "open_loop", fam, j, s, p)
    timing["open_loop_s"] = time.perf_counter() - t0
    falls = None
    if closed_per_family and plans > 1:
        t1 = time.perf_counter()
        closed = load_planner(ckpt, guidance, "closed")
        per: dict[str, list] = {}
        for cl in clips:
            per.setdefault(cl.family, []).append(cl)
        items = [(cl.captions[0], f) for f, cls in sorted(per.items()) for cl in cls[:closed_per_family]]
        got, fell = closed_loop(closed, [c for c, _ in items], plans, seeds[0])
        for (_, fam), ps in zip(items, got, strict=True):
            for j, (s, p) in enumerate(ps[1:], 1):
                pieces.add("closed_loop", fam, j, s, p)
        falls = {
            "rollouts": len(fell),
            "fallen": int(sum(fell)),
            "seconds": PIECE * (plans - 1) / 30 + 1 / 15,
        }
        timing["closed_loop_s"] = time.perf_counter() - t1
    for cl in clips:
        q = cl.to_qpos()
        for j in range(plans):
            if PIECE * j + PIECE < len(q):
                pieces.add("library", cl.family, j, q[PIECE * j], q[PIECE * j + 1 : PIECE * j + PIECE + 1])
    own = {}
    for text in texts:  # captions of one's own, one plan from the neutral pose per seed
        rows = [pieces.figures(*open_loop(policy, [text], 1, seed, 1)[0][0]) for seed in seeds]
        own[text] = {"by_seed": dict(zip(map(str, seeds), rows, strict=True))}
    summary = {
        "checkpoint": ckpt,
        "motions": motions,
        "split": split,
        "guidance": policy.guidance,
        "seeds": list(seeds),
        "plans": plans,
        "clips": len(clips),
        "captions": len(caps),
        "closed_loop": falls,
        "jump_logic_min_frames": pieces.min_flight,
        "figures": pieces.table(),
        "texts": own,
    }
    if probe:
        summary["probe"] = run_probe(ckpt, clips, policy, seeds[0])
    summary["wall_seconds"] = time.perf_counter() - t0
    summary["timing"] = timing
    if out is not None:
        from harness.provenance import provenance

        config = {"ckpt": ckpt, "motions": motions, "split": split, "guidance": policy.guidance,
                  "seeds": list(seeds), "plans": plans, "closed_per_family": closed_per_family,
                  "max_clips": max_clips, "texts": list(texts), "probe": probe}  # fmt: skip
        summary["provenance"] = provenance(config, read_manifest(motions).get("data_hash"), seeds[0])
        write_json_atomic(out, summary)
    return summary


# ---------------------------------------------------------------------------------------- probe
PROBE_FRAMES = (0, 5, 14, 29)  # planner frames (15 fps) of the horizon shown


def run_probe(ckpt: str, clips, policy, seed: int, crops: int = 256) -> dict:
    """The measurements behind the teleport's cause (results/closd/README.md, plan quality):

    - ``levels``: val crops of the clips whose horizon travels 0.5 m or more (the training crop
      rule, ``methods.closd.train.Crops``), noised to each level k; the mean root x (m) at
      horizon frames ``PROBE_FRAMES`` of the truth, of the conditional and the caption-masked
      x0 predictions and of their guided combination;
    - ``root_x_error_k0``: at the cleanest level, the root x error (z-score units) of the
      conditional prediction and of the noisy input itself, by the truth's |z|;
    - ``prefix``: the neutral prefix's largest |z| over the 78 channels, and the first plan's
      jump from the clip's own first frame held still instead of the neutral pose;
    - ``ema``: the share of the initial weights left in the EMA (decay ** iterations), and the
      jump of the walk after that share is taken out (the initial weights re-made from the seed);
    - ``interpolation``: the jump at the first 30 fps frame (interpolated) and at the first
      planner frame.
    """
    import torch

    from methods.closd.frames import anchor_of, to_frames
    from methods.closd.train import Crops

    cfg, planner, diff = policy.cfg, policy.planner, policy.diffusion
    rng = np.random.default_rng([seed, 5])
    gen = torch.Generator().manual_seed(seed)
    pre, hor, mask, caps = Crops(clips, cfg).draw(rng, 4 * crops)
    moving = np.abs(hor[:, -1, :2] - hor[:, 0, :2]).max(-1) >= 0.5
    pre, hor, caps = pre[moving][:crops], hor[moving][:crops], [c for c, m in zip(caps, moving, strict=True) if m][
        :crops]  # fmt: skip
    out: dict = {"moving_crops": len(caps)}
    if caps:
        npre, nhor = policy._norm(pre), policy._norm(hor)
        tok, tmask = policy.tokens.batch(caps)
        on = torch.ones(len(caps), dtype=torch.bool)
        levels = {}
        with torch.inference_mode():
            for k in sorted({cfg.train_steps - 1, cfg.train_steps // 2, 0}, reverse=True):
                ks = torch.full((len(caps),), k)
                xk = diff.q_sample(nhor, ks, torch.randn(nhor.shape, generator=gen))
                c = planner(xk, ks, npre, tok, tmask, on).numpy()
                u = planner(xk, ks, npre, tok, tmask, ~on).numpy()
                back = lambda z: z[:, PROBE_FRAMES, 0] * policy.frames.std[0] + policy.frames.mean[0]  # noqa: E731
                g = u + policy.guidance * (c - u)
                levels[str(k)] = {"truth": back(nhor.numpy()).mean(0).tolist(), "conditional": back(c).mean(0).tolist(),
                                  "masked": back(u).mean(0).tolist(), "guided": back(g).mean(0).tolist()}  # fmt: skip
                if k == 0:
                    t = nhor.numpy()[..., 0].ravel()
                    ec = np.abs(c[..., 0].ravel() - t)
                    ei = np.abs(xk.numpy()[..., 0].ravel() / float(diff.alpha_bar[0].sqrt()) - t)
                    bins = {}
                    for lo, hi in ((0, 1), (1, 3), (3, 6), (6, np.inf)):
                        m = (np.abs(t) >= lo) & (np.abs(t) < hi)
                        if m.any():
                            bins[f"{lo}-{hi}"] = {"n": int(m.sum()), "model": float(ec[m].mean()),
                                                  "noisy_input": float(ei[m].mean())}  # fmt: skip
                    jt = nhor.numpy()[..., 9:]
                    out["root_x_error_k0"] = bins
                    out["joint_error_k0"] = {"model": float(np.abs(c[..., 9:] - jt).mean()),
                                             "noisy_input": float(np.abs(xk.numpy()[..., 9:] /
                                                                  float(diff.alpha_bar[0].sqrt()) - jt).mean())}  # fmt: skip
        out["levels"] = levels
        out["frame_std_root_xyz"] = [float(v) for v in policy.frames.std[:3]]
    from harness.sim.pose import neutral_qpos

    q0 = neutral_qpos(policy.model)
    z = policy.frames(to_frames(q0[None], *anchor_of(q0)))
    loco = [cl for cl in clips if cl.family in ("walk_forward", "jog", "walk_backward", "side_step")]
    own = []
    for cl in loco:
        first = cl.to_qpos()[:1]
        policy.begin([cl.captions[0], cl.captions[0]], np.zeros((2, 358)), seed)
        src = np.stack([np.repeat(q0[None], 1, 0), first])
        plan = policy._plan(src)
        own.append([float(np.linalg.norm(plan[i, 1, :3] - src[i, -1, :3])) for i in range(2)])
    out["prefix"] = {"neutral_max_abs_z": float(np.abs(z).max()), "clips": len(own),
                     "jump_2f_m_neutral": float(np.mean([a for a, _ in own])) if own else None,
                     "jump_2f_m_own_first_frame": float(np.mean([b for _, b in own])) if own else None}  # fmt: skip
    walk = "someone walks straight ahead"
    out["ema"] = _ema_probe(ckpt, policy, walk, seed)
    policy.begin([walk], np.zeros((1, 358)), seed)
    plan = policy._plan(q0[None, None])
    out["interpolation"] = {"caption": walk, "jump_1f_m": float(np.linalg.norm(plan[0, 0, :3] - q0[:3])),
                            "jump_2f_m": float(np.linalg.norm(plan[0, 1, :3] - q0[:3]))}  # fmt: skip
    return out


def _ema_probe(ckpt: str, policy, caption: str, seed: int) -> dict:
    import torch

    from methods.closd.model import Planner
    from methods.common.checkpoint import read_final

    raw = read_final(ckpt, "closd")
    cfg = policy.cfg
    n = int(raw.get("iteration") or cfg.iters)
    share = cfg.ema_decay**n
    torch.manual_seed(cfg.seed)  # the trainer's initial weights (Trainer: seed, then Planner)
    init = Planner(cfg, raw["text_width"]).state_dict()
    ema = raw["ema"]
    debiased = {
        k: (v - share * init[k]) / (1 - share) if v.is_floating_point() else v for k, v in ema.items()
    }
    from harness.sim.pose import neutral_qpos

    q0 = neutral_qpos(policy.model)
    jumps = {}
    for name, state in (("shipped", ema), ("without_initial_share", debiased)):
        policy.planner.load_state_dict(state)
        policy.begin([caption], np.zeros((1, 358)), seed)
        jumps[name] = float(np.linalg.norm(policy._plan(q0[None, None])[0, 1, :3] - q0[:3]))
    policy.planner.load_state_dict(ema)
    return {
        "decay": cfg.ema_decay,
        "iterations": n,
        "initial_share": share,
        "caption": caption,
        "jump_2f_m": jumps,
    }


# ------------------------------------------------------------------------------------------ CLI
def _print(summary: dict) -> None:
    fig = summary["figures"]
    lib = fig.get("library", {}).get("by_family", {})
    print(f"guidance {summary['guidance']}: jump over the first two frames (m), root speed (m/s), "
          "lowest point (median, mm), share of pieces with a jump-logic flight")  # fmt: skip
    print("| family | jump neutral | open loop | closed loop | library | speed plan / library | lowest plan / library "
          "| jump logic plan / library |\n|---|---|---|---|---|---|---|---|")  # fmt: skip
    for f, s in fig.get("neutral", {}).get("by_family", {}).items():
        o = fig.get("open_loop", {}).get("by_family", {}).get(f, {})
        c = fig.get("closed_loop", {}).get("by_family", {}).get(f, {})
        li = lib.get(f, {})
        g = lambda d, k: f"{d[k]['mean']:.2f}" if k in d else "-"  # noqa: E731
        print(f"| {f} | {g(s, 'jump_2f_m')} | {g(o, 'jump_2f_m')} | {g(c, 'jump_2f_m')} | {g(li, 'jump_2f_m')} "
              f"| {g(s, 'speed_m_s')} / {g(li, 'speed_m_s')} | {s['lowest_median_mm']['mean']:.0f} / "
              f"{li.get('lowest_median_mm', {}).get('mean', float('nan')):.0f} "
              f"| {s['jump_logic_share']:.2f} / {li.get('jump_logic_share', float('nan')):.2f} |")  # fmt: skip
    for text, block in summary["texts"].items():
        rows = ", ".join(f"seed {k}: {v['jump_2f_m']:.3f} m" for k, v in block["by_seed"].items())
        print(f"{text!r}: jump over the first two frames {rows}")


def main(argv: list[str] | None = None) -> int:
    from harness.provenance import set_command

    p = argparse.ArgumentParser(prog="python -m studies.plan_quality", description=__doc__.split("\n\n")[0])
    p.add_argument("--ckpt", default="checkpoints/closd/cpu/model.pt", metavar="PATH",
                   help="the CLoSD planner's checkpoint (default: the shipped one)")  # fmt: skip
    p.add_argument("--motions", default="runs/motions", metavar="DIR",
                   help="the motion library (`harness data`): its clips' captions and the clips themselves")  # fmt: skip
    p.add_argument("--split", default="val")
    p.add_argument("--guidance", type=float, default=None, metavar="W",
                   help="classifier-free guidance (default: the checkpoint config's)")  # fmt: skip
    p.add_argument(
        "--seeds", default="0,1", help="comma-separated; the neutral and open-loop plans, once per seed"
    )
    p.add_argument("--plans", type=int, default=3, help="2 s plans per caption: the first and its replans")
    p.add_argument("--closed-per-family", type=int, default=4, metavar="N",
                   help="clips per family rolled out closed loop in physics, their first caption (0: none)")  # fmt: skip
    p.add_argument("--max-clips", type=int, default=None, metavar="N", help="the split's first N clips only")
    p.add_argument("--text", action="append", default=[], metavar="CAPTION",
                   help="a caption of one's own, reported alone (repeatable)")  # fmt: skip
    p.add_argument("--batch", type=int, default=256, help="captions per planner call")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1: one core)")
    p.add_argument("--probe", action="store_true", help="add the measurements behind the teleport's cause")
    p.add_argument("--out", default=None, metavar="FILE.json")
    args = p.parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(",") if s.strip())
    if not seeds or args.plans < 1:
        p.error("--seeds needs a seed and --plans at least 1")
    set_command(["plan_quality", *(sys.argv[1:] if argv is None else argv)])
    import torch

    torch.set_num_threads(args.threads)
    try:
        s = run(args.ckpt, args.motions, args.out, args.guidance, seeds, args.plans, args.closed_per_family,
                args.split, args.max_clips, tuple(args.text), args.batch, args.probe)  # fmt: skip
    except ValueError as err:
        p.error(str(err))
    _print(s)
    print(f"{s['wall_seconds']:.0f} s" + (f"; {args.out}" if args.out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
