"""The whole default collection's figures from a collection of the jump families alone.

    python results/physgt/combine.py [JUMPS_DIR] [LIBRARY_DIR]   # runs/physgt_j runs/motions

Commit 6f45f88 changed only the library's two-foot-jump clips, so ``harness collect
--families jump_forward,jump_in_place,squat_then_jump`` re-collected those; every other
family is taken as the collection of ``summary.json`` here measured it (identical clips,
the same expert code): its success rates from that summary and its clean G-MPJPE from the
family table of README.md.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
ROW = re.compile(r"\| (\w+) \| \w+ \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| (\d+) \|")


def old_gmpjpe() -> dict[str, float]:
    """Clean G-MPJPE per family from the table of the previous default's section."""
    text = (HERE / "README.md").read_text()
    section = text.split("## The previous default: rewinds")[1].split("\n## ")[0]
    return {m.group(1): float(m.group(5)) for m in map(ROW.match, section.splitlines()) if m}


def main(jumps_dir: str = "runs/physgt_j", library_dir: str = "runs/motions") -> dict:
    old = json.loads((HERE / "summary.json").read_text())
    clips = json.loads((Path(library_dir) / "summary.json").read_text())["clips_by_family"]
    new = pd.read_parquet(Path(jumps_dir) / "episodes.parquet")
    gmpjpe = old_gmpjpe()
    recollected = set(new["family"])
    episodes = kept = clean = clean_kept = 0
    error_sum = 0.0
    families = {}
    for fam, n_clips in sorted(clips.items()):
        n = 3 * n_clips  # one clean and two noisy episodes per clip
        if fam in recollected:
            eps = new[new["family"] == fam]
            assert len(eps) == n, f"{fam}: {len(eps)} episodes in {jumps_dir}, the library makes {n}"
            ok = eps[eps["success"]]
            s, sc = len(ok), int((~ok["noisy"]).sum())
            g = float(ok[~ok["noisy"]]["gmpjpe_mm"].mean())
        else:
            s = round(old["success_rate_by_family"][fam] * n)
            sc = round(old["clean_success_rate_by_family"][fam] * n_clips)
            g = gmpjpe[fam]
        episodes, kept, clean, clean_kept = episodes + n, kept + s, clean + n_clips, clean_kept + sc
        error_sum += sc * g
        families[fam] = {"success": round(s / n, 4), "clean_success": round(sc / n_clips, 4), "gmpjpe_mm": g}
    return {
        "episodes": episodes,
        "success_rate": round(kept / episodes, 4),
        "clean_success_rate": round(clean_kept / clean, 4),
        "gmpjpe_mm": round(error_sum / clean_kept, 2),
        "by_family": families,
    }


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:]), indent=2))
