"""Does a method follow a caption that changes mid-episode?

``python -m studies.caption_switch [--pairs choose|report] [--method M] [--ckpt PATH]
[--evaluator DIR] [--motions DIR] [--split S] [--switch S] [--window S] [--reps N] [--seed N]
[--sampling JSON] [--out FILE] [--rollouts DIR]``: for every family pair (A, B) of the chosen list, each rollout
starts from the neutral pose with a caption of family A, and at ``--switch`` seconds (3 by
default, the issue's walk-then-wave sequence) the caption becomes one of family B, without
resetting the body (``harness generate``'s caption sequences, ``Item.switches``: the switch
lands at the first chunk boundary at or after that time). The captions are the motion
library's own captions of the split (``--split val`` by default; mirrors included), drawn per
(seed, pair, rep).

How a switch is judged: the episode ends ``--window`` seconds (2) after the switch time, so the
second caption segment of ``harness generate`` is exactly the window after the switch (from the
chunk boundary where it landed to the episode's end, 61 states at the defaults), and the
verdict is ``harness generate``'s own judgement of that segment (``evaluators.judge.Judge``:
the family most common among the 5 Phys-GT test motions nearest its motion embedding). A
rollout *switched* when that nearest family is B's. The first segment's verdict (is it A's
family?) is reported beside it, as is whether the rollout fell (anywhere in it). Shares carry a
proportion's 95 % interval, 1.96 sqrt(p (1 - p) / n) (``evaluators.physics.fall_rate_ci``),
per pair and overall.

The pairs, fixed before any result was seen: two lists of six families each, one locomotion
family and five in-place families of different body parts, no family in both lists; the pairs
of a list are all 30 ordered pairs (A, B), A != B, of its families. ``choose`` (the list that
choices are made on): walk_forward, wave_one_hand, clap, squat, kick, bow. ``report`` (kept
for the report, never used for a choice): march_in_place, raise_both_arms, punch, lunge,
touch_toes, stretch_up.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from harness.io import write_json_atomic

PAIR_LISTS = {
    "choose": ("walk_forward", "wave_one_hand", "clap", "squat", "kick", "bow"),
    "report": ("march_in_place", "raise_both_arms", "punch", "lunge", "touch_toes", "stretch_up"),
}


def pairs_of(name: str) -> list[tuple[str, str]]:
    """All ordered pairs of distinct families of the list ``name`` (``PAIR_LISTS``)."""
    if name not in PAIR_LISTS:
        raise ValueError(f"--pairs {name!r}: expected one of {sorted(PAIR_LISTS)}")
    fams = PAIR_LISTS[name]
    return [(a, b) for a in fams for b in fams if a != b]


def split_captions(motions: str | Path, split: str) -> dict[str, list[str]]:
    """family -> the sorted captions of the library's ``split`` clips (their mirrors' too,
    when the library mirrors), read from its clip table without loading the motions."""
    import pandas as pd

    from harness.motion.captions import mirror_caption
    from harness.motion.store import TABLE_FILE, read_manifest

    manifest = read_manifest(motions)
    table = pd.read_parquet(Path(motions) / TABLE_FILE)
    out: dict[str, set[str]] = {}
    for row in table[table["split"] == split].itertuples(index=False):
        caps = list(row.captions)
        if manifest.get("mirror", False):
            caps += [mirror_caption(c) for c in caps]
        out.setdefault(row.family, set()).update(caps)
    return {f: sorted(c) for f, c in out.items()}


def share(hits: list[bool]) -> dict:
    from evaluators.physics import fall_rate_ci

    n = len(hits)
    p = float(np.mean(hits)) if n else float("nan")
    return {"share": p, "ci": fall_rate_ci(p, n) if n else None, "n": n}


def measure(pairs: str = "choose", method: str = "mind", ckpt: str | None = None, evaluator: str | None = None,
            motions: str = "runs/motions", split: str = "val", switch: float = 3.0, window: float = 2.0,
            reps: int = 2, seed: int = 0, out: str = "runs/caption_switch/switch.json", progress: bool = True,
            sampling: dict | None = None, rollouts: str | None = None) -> dict:  # fmt: skip
    from harness.generate import GenerateOptions, make_prompt, run_generate

    if reps < 1 or switch <= 0 or window <= 0:
        raise ValueError(f"--reps {reps}, --switch {switch}, --window {window}: each must be > 0")
    chosen = pairs_of(pairs)
    captions = split_captions(motions, split)
    missing = sorted({f for p in chosen for f in p} - set(captions))
    if missing:
        raise ValueError(f"{motions}: no {split} clips of {missing}")
    # one prompt per (pair, rep): the captions differ by rep, so each prompt is rolled out once
    rows, prompts = [], []
    for k, (a, b) in enumerate(chosen):
        for r in range(reps):
            rng = np.random.default_rng([seed, k, r])
            ca = captions[a][int(rng.integers(len(captions[a])))]
            cb = captions[b][int(rng.integers(len(captions[b])))]
            prompts.append(make_prompt([ca, cb], [switch], switch + window, f"pair {a} -> {b}, rep {r}"))
            rows.append({"a": a, "b": b, "rep": r, "caption_a": ca, "caption_b": cb})
    run_dir = Path(rollouts) if rollouts else Path("runs/caption_switch") / Path(out).stem
    opts = GenerateOptions(tuple(prompts), method, ckpt, evaluator, False, 1, seed, 128, str(run_dir),
                           dict(sampling or {}), progress)  # fmt: skip
    summary = run_generate(opts)
    if not summary["judged"]:
        raise ValueError("judging a switch needs an evaluator (--evaluator DIR, or train one)")
    for r in summary["rollouts"]:
        row, segs = rows[r["prompt"]], r["segments"]
        first, second = segs[0]["judgement"], segs[1]["judgement"] if len(segs) > 1 else None
        row.update(
            switch_s=segs[1]["start_s"] if len(segs) > 1 else None,
            nearest_a=first["nearest_family"] if first else None,
            nearest_b=second["nearest_family"] if second else None,
            a_held=bool(first and first["nearest_family"] == row["a"]),
            switched=bool(second and second["nearest_family"] == row["b"]),
            fallen=bool(r["fallen"]),
        )
    by_pair = {
        f"{a}->{b}": {
            "switched": share([x["switched"] for x in rows if (x["a"], x["b"]) == (a, b)]),
            "a_held": share([x["a_held"] for x in rows if (x["a"], x["b"]) == (a, b)]),
            "falls": share([x["fallen"] for x in rows if (x["a"], x["b"]) == (a, b)]),
        }
        for a, b in chosen
    }
    by_target = {f: share([x["switched"] for x in rows if x["b"] == f]) for f in PAIR_LISTS[pairs]}
    result = {
        "study": "caption_switch", "pairs": pairs, "families": list(PAIR_LISTS[pairs]), "method": method,
        "checkpoint": summary["checkpoint"], "evaluator": summary["evaluator"], "sampling": summary["sampling"],
        "motions": str(motions), "split": split, "switch_s": switch, "window_s": window, "reps": reps,
        "seed": seed, "rollouts": len(rows),
        "switched": share([x["switched"] for x in rows]), "a_held": share([x["a_held"] for x in rows]),
        "falls": share([x["fallen"] for x in rows]), "switched_by_target": by_target, "by_pair": by_pair,
        "rows": rows, "generate_dir": str(run_dir), "wall_seconds": summary["wall_seconds"],
        "provenance": summary["provenance"],
    }  # fmt: skip
    write_json_atomic(Path(out), result)
    return result


def main(argv: list[str] | None = None) -> int:
    from harness.cli_args import torch_threads
    from harness.config import json_object
    from harness.provenance import set_command

    p = argparse.ArgumentParser(prog="python -m studies.caption_switch", description=__doc__.split("\n\n")[1])
    p.add_argument("--pairs", choices=sorted(PAIR_LISTS), default="choose",
                   help="which fixed list of family pairs (the module docstring); default %(default)s")  # fmt: skip
    p.add_argument("--method", default="mind")
    p.add_argument("--ckpt", metavar="PATH")
    p.add_argument("--evaluator", metavar="DIR")
    p.add_argument(
        "--motions", default="runs/motions", metavar="DIR", help="the motion library (its captions)"
    )
    p.add_argument("--split", choices=("train", "val", "test"), default="val")
    p.add_argument("--switch", type=float, default=3.0, help="seconds of caption A before B (default 3)")
    p.add_argument(
        "--window", type=float, default=2.0, help="seconds after the switch that are judged (default 2)"
    )
    p.add_argument(
        "--reps", type=int, default=2, help="rollouts per pair, each with its own captions (default 2)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sampling", metavar="JSON", default="{}", help="the method's sampling options (JSON)")
    p.add_argument("--out", default="runs/caption_switch/switch.json", metavar="FILE", help="the result JSON")
    p.add_argument("--rollouts", metavar="DIR",
                   help="where harness generate writes the rollouts (default runs/caption_switch/<--out's stem>)")  # fmt: skip
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    torch_threads()
    set_command(["caption_switch", *(sys.argv[1:] if argv is None else argv)])
    try:
        r = measure(args.pairs, args.method, args.ckpt, args.evaluator, args.motions, args.split, args.switch,
                    args.window, args.reps, args.seed, args.out, not args.quiet,
                    json_object(args.sampling, "--sampling", "expected a JSON object of option = value"),
                    args.rollouts)  # fmt: skip
    except ValueError as err:
        p.exit(2, f"error: {err}\n")
    s = r["switched"]
    print(json.dumps({k: r[k] for k in ("pairs", "split", "rollouts", "switched", "a_held", "falls")}))
    print(f"switched to B's family within {args.window:g} s in {s['share']:.3f} ± {s['ci']:.3f} of "
          f"{s['n']} rollouts; {args.out}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
