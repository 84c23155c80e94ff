"""What the caption paraphrases cost the token cache, and what they add in words, on val only.

``python -m studies.paraphrase_cache [--motions DIR] [--split S] [--n N] [--val FILE]
[--out FILE]``: every caption of the library's ``--split`` clips (mirrors included: the
captions MIND's training windows carry, ``train`` by default; ``all`` for the whole library)
and its ``--n`` paraphrases (``harness.motion.paraphrase``, the fixed set that
``MINDConfig.paraphrase`` draws from) go through the frozen text encoder once, as
``TokenCache.add`` does before training. Reports how many captions that is, the seconds of one
torch thread it took and the bytes the cache holds (float16 token features per caption, as
``TokenCache`` stores them).

Then, in words alone and on ``--val`` (``results/generate/val_phrasings.toml``, the set that
choices are made on), the share of val phrasings whose nearest cached caption by the encoder's
pooled sentence embedding (cosine) belongs to the family the phrasing was written for, with the
library's captions alone and with their paraphrases added: whether the grammar brings the
training words nearer to words it was not written from. The held-out phrasings are not read.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from harness.io import write_json_atomic


def library_captions(motions: str | Path, split: str) -> list[tuple[str, str]]:
    """(caption, family) of the library's ``split`` clips (``all``: every clip), mirrors included."""
    import pandas as pd

    from harness.motion.captions import mirror_caption
    from harness.motion.store import TABLE_FILE, read_manifest

    mirror = read_manifest(motions).get("mirror", False)
    table = pd.read_parquet(Path(motions) / TABLE_FILE, columns=["family", "split", "captions"])
    if split != "all":
        table = table[table["split"] == split]
    out = set()
    for row in table.itertuples(index=False):
        for c in row.captions:
            out.add((str(c), row.family))
            if mirror:
                out.add((mirror_caption(str(c)), row.family))
    return sorted(out)


def measure(motions: str = "runs/motions", split: str = "train", n: int = 8,
            val: str = "results/generate/val_phrasings.toml") -> dict:  # fmt: skip
    import torch

    from harness.motion.paraphrase import grammar_size, paraphrase
    from harness.text import load_backbone
    from methods.common.text import TokenCache
    from studies.phrasings import read_phrasings

    pairs = library_captions(motions, split)
    t0 = time.perf_counter()
    para = {(paraphrase(c, f, j), f) for c, f in pairs for j in range(n)}
    grammar_s = time.perf_counter() - t0
    family_of = {c: f for c, f in pairs}
    family_of.update({c: f for c, f in para if c not in family_of})
    originals = sorted({c for c, _ in pairs})
    extra = sorted(set(family_of) - set(originals))
    cache = TokenCache(load_backbone("minilm"))
    t0 = time.perf_counter()
    cache.add(originals)
    plain_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cache.add(extra)
    extra_s = time.perf_counter() - t0
    rows = cache._rows

    def nbytes(caps):
        return int(sum(rows[c][0].nbytes + rows[c][1].nbytes for c in caps))

    def pooled(caps):
        out = np.zeros((len(caps), cache.backbone.width), np.float32)
        for i, c in enumerate(caps):
            t = rows[c][0].astype(np.float32)
            out[i] = t.mean(0)
        return out / np.linalg.norm(out, axis=1, keepdims=True)

    phr = read_phrasings(val)
    queries = [(f, q) for f, qs in phr.items() for q in qs]
    with torch.inference_mode():
        qv = cache.backbone.sentences([q for _, q in queries])
    accuracy = {}
    for name, caps in (("library", originals), ("library+paraphrases", originals + extra)):
        emb = pooled(caps)
        nearest = np.argmax(qv @ emb.T, axis=1)
        accuracy[name] = float(
            np.mean([family_of[caps[j]] == f for (f, _), j in zip(queries, nearest, strict=True)])
        )
    return {
        "study": "paraphrase_cache", "motions": str(motions), "split": split, "paraphrases_per_caption": n,
        "grammar": {k: v for k, v in grammar_size().items() if k != "per_family"},
        "captions": len(originals), "paraphrases": len(extra), "grammar_seconds": grammar_s,
        "encode_seconds": {"captions": plain_s, "paraphrases": extra_s},
        "cache_bytes": {"captions": nbytes(originals), "paraphrases": nbytes(extra)},
        "val_phrasings": str(val), "val_nearest_caption_family_accuracy": accuracy, "val_phrasings_count": len(queries),
        "torch_threads": torch.get_num_threads(),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    from harness.cli_args import torch_threads
    from harness.provenance import provenance, set_command

    p = argparse.ArgumentParser(
        prog="python -m studies.paraphrase_cache", description=__doc__.split("\n\n")[1]
    )
    p.add_argument("--motions", default="runs/motions", metavar="DIR")
    p.add_argument("--split", choices=("train", "val", "test", "all"), default="train")
    p.add_argument("--n", type=int, default=8, help="paraphrases per caption (default 8)")
    p.add_argument("--val", default="results/generate/val_phrasings.toml", metavar="FILE")
    p.add_argument("--out", default="runs/paraphrase_cache.json", metavar="FILE")
    args = p.parse_args(argv)
    torch_threads()
    set_command(["paraphrase_cache", *(sys.argv[1:] if argv is None else argv)])
    try:
        r = measure(args.motions, args.split, args.n, args.val)
    except ValueError as err:
        p.exit(2, f"error: {err}\n")
    r["provenance"] = provenance(vars(args))
    write_json_atomic(Path(args.out), r)
    mb = {k: round(v / 2**20, 1) for k, v in r["cache_bytes"].items()}
    print(f"{r['captions']} captions + {r['paraphrases']} paraphrases; cache MiB {mb}; "
          f"encode s {r['encode_seconds']}; val accuracy {r['val_nearest_caption_family_accuracy']}; {args.out}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
