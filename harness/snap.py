"""Caption snapping: a caption in one's own words read as the nearest caption a method was
trained on, before the method sees it.

A method's text encoder adapts frozen MiniLM tokens on its training captions only, so words
beyond them ("a man signals a taxi") land near the wrong behaviour. Snapping compares the
caption with the training split's captions by the frozen encoder's sentence embeddings
(mean-pooled, L2-normalised: what all-MiniLM-L6-v2 was trained to give) and hands the method
the closest one instead. Modes (``harness generate --snap``):

* ``off``: the caption as typed;
* ``caption``: the single nearest training caption;
* ``family``: the nearest family first (the mean embedding of each family's captions), then
  that family's caption nearest the typed one (needs family labels: the procedural library
  has them, HumanML3D has not).

It is a front end of ``harness generate`` shared by every method, never of ``harness run``:
the benchmark's captions are read as they are. Which mode is the default was chosen on
``results/generate/val_phrasings.toml`` (docs/generate.md).

The vocabulary is a file made from a collection's train split by ``harness vocabulary``
(``OUT.npz``: captions, families, their float16 sentence embeddings and the data hash), so a
generate call does not embed thousands of captions (about a minute on one core).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.io import atomic_path

MODES = ("off", "caption", "family")
#: chosen on the val phrasings (docs/generate.md)
DEFAULT_SNAP = "off"
FILE = "vocabulary.npz"


@dataclass(frozen=True)
class Snapped:
    typed: str
    text: str  # what the method reads
    similarity: float  # cosine of the two sentence embeddings (1.0 when not snapped)
    family: str | None = None


@dataclass(frozen=True)
class Vocabulary:
    """Captions (N,), their families (N,; "" when unlabelled) and sentence embeddings
    (N, D) float32, unit norm."""

    captions: tuple[str, ...]
    families: tuple[str, ...]
    embeddings: np.ndarray
    backbone: str
    data_hash: str
    meta: dict

    @classmethod
    def from_data(cls, data_dir: str | Path, backbone: str = "minilm") -> Vocabulary:
        """The distinct captions of the train split's successful episodes of a collection."""
        from harness.data.episodes import load_dataset
        from harness.text import load_backbone

        ds = load_dataset(data_dir, verify=False)
        fam_of: dict[str, str] = {}
        train = ds.split_episodes("train")
        for fam, caps in zip(train["family"], train["captions"], strict=True):
            for c in caps:
                fam_of.setdefault(str(c), str(fam))
        if not fam_of:
            raise ValueError(f"{data_dir}: the train split has no captioned episode")
        captions = tuple(sorted(fam_of))
        emb = load_backbone(backbone).sentences(list(captions))
        return cls(captions, tuple(fam_of[c] for c in captions), emb, backbone, ds.data_hash,
                   {"data": str(data_dir)})  # fmt: skip

    def save(self, path: str | Path, provenance: dict | None = None) -> Path:
        path = Path(path)
        meta = {**self.meta, "backbone": self.backbone, "data_hash": self.data_hash, "provenance": provenance}
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, captions=np.array(self.captions), families=np.array(self.families),
                                embeddings=self.embeddings.astype(np.float16), meta=np.array(json.dumps(meta)))  # fmt: skip
        return path

    @classmethod
    def load(cls, path: str | Path) -> Vocabulary:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                caps, fams = [str(c) for c in z["captions"]], [str(f) for f in z["families"]]
                emb, meta = z["embeddings"].astype(np.float32), json.loads(str(z["meta"]))
        except (OSError, KeyError, ValueError) as err:
            raise ValueError(
                f"{path}: not a caption vocabulary (make one with `harness vocabulary`): {err}"
            ) from None
        if emb.shape[0] != len(caps) or len(fams) != len(caps):
            raise ValueError(f"{path}: {len(caps)} captions, {len(fams)} families, {emb.shape[0]} embeddings")
        emb /= np.linalg.norm(emb, axis=1, keepdims=True).clip(1e-6)  # float16 rounding
        return cls(tuple(caps), tuple(fams), emb, meta["backbone"], meta["data_hash"], meta)


class Snapper:
    """``snapper(captions) -> [Snapped]``: each caption read as the vocabulary's (see the
    module docstring for the modes)."""

    def __init__(self, vocabulary: Vocabulary | None, mode: str = "family"):
        if mode not in MODES:
            raise ValueError(f"--snap {mode!r}: expected one of {', '.join(MODES)}")
        if mode != "off" and vocabulary is None:
            raise ValueError(
                f"--snap {mode} needs a caption vocabulary (--vocabulary FILE, made by `harness vocabulary`)"
            )
        self.mode, self.vocab = mode, vocabulary
        if mode == "family":
            fams = np.array(vocabulary.families)
            self.names = sorted(set(vocabulary.families) - {""})
            if not self.names:
                raise ValueError("--snap family: the vocabulary's captions have no families (HumanML3D has none); "
                                 "use --snap caption")  # fmt: skip
            self.member = [np.flatnonzero(fams == f) for f in self.names]
            cent = np.stack([vocabulary.embeddings[m].mean(0) for m in self.member])
            self.centroids = cent / np.linalg.norm(cent, axis=1, keepdims=True)

    def __call__(self, captions: Sequence[str]) -> list[Snapped]:
        if self.mode == "off" or not captions:
            return [Snapped(c, c, 1.0) for c in captions]
        from harness.text import load_backbone

        q = load_backbone(self.vocab.backbone).sentences(list(captions))
        sim = q @ self.vocab.embeddings.T  # (B, N)
        if self.mode == "caption":
            best = sim.argmax(1)
        else:
            fam = (q @ self.centroids.T).argmax(1)
            best = [self.member[f][sim[i, self.member[f]].argmax()] for i, f in enumerate(fam)]
        return [
            Snapped(c, self.vocab.captions[j], float(sim[i, j]), self.vocab.families[j] or None)
            for i, (c, j) in enumerate(zip(captions, best, strict=True))
        ]


def default_vocabulary() -> Path | None:
    """runs/vocabulary.npz (``harness vocabulary``'s default output) when it exists. None is
    shipped: off is the default mode, and the file is 4 MB per collection."""
    path = Path("runs") / FILE
    return path if path.exists() else None


def make_snapper(mode: str, path: str | None, data_hash: str | None = None) -> tuple[Snapper, str | None]:
    """The snapper for ``--snap MODE --vocabulary PATH`` (default: ``default_vocabulary()``);
    warns when the vocabulary comes from other data than the checkpoint (``data_hash``)."""
    import warnings

    if mode == "off":
        return Snapper(None, "off"), None
    where = Path(path) if path else default_vocabulary()
    if where is None:
        raise ValueError(f"--snap {mode}: no caption vocabulary (runs/{FILE}); make one with "
                         "`harness vocabulary --data runs/physgt`, or pass --vocabulary FILE or --snap off")  # fmt: skip
    vocab = Vocabulary.load(where)
    if data_hash and vocab.data_hash != data_hash:
        warnings.warn(f"{where}: the vocabulary comes from data {vocab.data_hash}, the checkpoint from {data_hash}",
                      stacklevel=2)  # fmt: skip
    return Snapper(vocab, mode), str(where)


def _main(args: argparse.Namespace) -> int:
    from harness.cli_args import print_json, torch_threads
    from harness.provenance import provenance

    torch_threads()
    vocab = Vocabulary.from_data(args.data)
    prov = provenance({"data": args.data, "backbone": vocab.backbone}, vocab.data_hash, None)
    out = vocab.save(args.out, prov)
    print_json({"out": str(out), "captions": len(vocab.captions), "families": len(set(vocab.families) - {""}),
                "data_hash": vocab.data_hash}, None)  # fmt: skip
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "vocabulary",
        help="the train split's captions and their sentence embeddings, for harness generate --snap",
        description="Write the distinct captions of a collection's train split, their families and their frozen "
        "MiniLM sentence embeddings to OUT (npz), for `harness generate --snap`: a caption in one's own words "
        "is read as the nearest of these before the method sees it.",
    )  # fmt: skip
    p.add_argument("--data", default="runs/physgt", metavar="DIR", help="collection (default runs/physgt)")
    p.add_argument("--out", default=f"runs/{FILE}", metavar="FILE", help=f"output (default runs/{FILE})")
    p.set_defaults(func=_main)
