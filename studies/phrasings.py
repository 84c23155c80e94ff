"""How well a method answers words beyond the library's caption templates.

``python -m studies.phrasings FILE [--method M] [--ckpt PATH] [--evaluator DIR] [--seconds S]
[--reps N] [--snap MODE] [--sampling JSON] [--out DIR]``: every caption of FILE (a TOML
``[families]`` table: family -> captions in one's own words) is rolled out with ``harness
generate`` (``--snap`` as there; ``--sampling`` the method's options), and the evaluator names
the Phys-GT family its motion is nearest to (``evaluators.judge``). Writes
``OUT/phrasings.json``: the nearest-family accuracy (the share of rollouts whose nearest
family is the one the caption was written for), per family, with the fall rate and the
command's provenance. ``results/generate/heldout_phrasings.toml`` is the held-out set;
``val_phrasings.toml`` the one to choose on.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

from harness.io import write_json_atomic
from harness.snap import DEFAULT_SNAP, MODES


def read_phrasings(path: str | Path) -> dict[str, list[str]]:
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"{path}: not a readable TOML file ({err})") from None
    fams = doc.get("families")
    if not isinstance(fams, dict) or not all(isinstance(v, list) and v for v in fams.values()):
        raise ValueError(f"{path}: expected a [families] table of family = [captions]")
    return {k: [str(c) for c in v] for k, v in fams.items()}


def measure(path: str | Path, method: str = "mind", ckpt: str | None = None, evaluator: str | None = None,
            seconds: float = 6.0, reps: int = 1, seed: int = 0, out: str = "runs/phrasings",
            progress: bool = True, snap: str = DEFAULT_SNAP, vocabulary: str | None = None,
            sampling: dict | None = None) -> dict:  # fmt: skip
    from harness.generate import GenerateOptions, Prompt, run_generate

    table = read_phrasings(path)
    pairs = [(fam, c) for fam, caps in table.items() for c in caps]
    opts = GenerateOptions(tuple(Prompt(c, seconds) for _, c in pairs), method, ckpt, evaluator, False, reps, seed,
                           128, out, dict(sampling or {}), progress, snap=snap, vocabulary=vocabulary)  # fmt: skip
    summary = run_generate(opts)
    if not summary["judged"]:
        raise ValueError("measuring phrasings needs an evaluator (--evaluator DIR, or train one)")
    rows = []
    for r in summary["rollouts"]:
        fam, caption = pairs[r["prompt"]]
        j = r["segments"][0]["judgement"]
        rows.append({"family": fam, "caption": caption, "read_as": r["segments"][0].get("read_as", caption),
                     "rep": r["rep"], "nearest_family": j["nearest_family"], "hit": j["nearest_family"] == fam,
                     "fallen": r["fallen"]})  # fmt: skip
    hits = np.array([x["hit"] for x in rows])
    by_family = {
        fam: {"accuracy": float(np.mean([x["hit"] for x in rows if x["family"] == fam])),
              "n": sum(x["family"] == fam for x in rows)}
        for fam in table
    }  # fmt: skip
    result = {
        "phrasings": str(path), "method": method, "checkpoint": summary["checkpoint"], "snap": snap,
        "vocabulary": summary["vocabulary"], "sampling": summary["sampling"], "seconds": seconds,
        "reps": reps, "rollouts": len(rows), "nearest_family_accuracy": float(hits.mean()),
        "fall_rate": float(np.mean([x["fallen"] for x in rows])), "by_family": by_family, "rows": rows,
        "provenance": summary["provenance"],
    }  # fmt: skip
    write_json_atomic(Path(out) / "phrasings.json", result)
    return result


def main(argv: list[str] | None = None) -> int:
    from harness.config import json_object
    from harness.provenance import set_command

    p = argparse.ArgumentParser(prog="python -m studies.phrasings", description=__doc__.split("\n\n")[1])
    p.add_argument("phrasings", metavar="FILE")
    p.add_argument("--method", default="mind")
    p.add_argument("--ckpt", metavar="PATH")
    p.add_argument("--evaluator", metavar="DIR")
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--reps", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/phrasings", metavar="DIR")
    p.add_argument("--snap", choices=MODES, default=DEFAULT_SNAP, help="as harness generate --snap")
    p.add_argument("--vocabulary", metavar="FILE", help="as harness generate --vocabulary")
    p.add_argument("--sampling", metavar="JSON", default="{}",
                   help="the method's sampling options as a JSON object, e.g. '{\"guidance\": 2.5}'")  # fmt: skip
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    set_command(["phrasings", *(sys.argv[1:] if argv is None else argv)])
    try:
        r = measure(args.phrasings, args.method, args.ckpt, args.evaluator, args.seconds, args.reps, args.seed,
                    args.out, not args.quiet, args.snap, args.vocabulary,
                    json_object(args.sampling, "--sampling", "expected a JSON object of option = value"))  # fmt: skip
    except ValueError as err:
        p.exit(2, f"error: {err}\n")
    print(f"nearest-family accuracy {r['nearest_family_accuracy']:.3f} over {r['rollouts']} rollouts, "
          f"fall rate {r['fall_rate']:.3f}; {Path(args.out) / 'phrasings.json'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
