"""A trained evaluator on disk and the embedding of state sequences and captions with it.

Directory written by ``harness train-evaluator``:

* ``evaluator.pt``   the selected checkpoint: config, weights, normalisation statistics,
                     dataset hash, epoch and validation retrieval;
* ``reference.npz``  Phys-GT test motion embeddings (the FID reference) with episode ids;
* ``summary.json``   Phys-GT test metrics, random-pairing R-Precision, training history;
* ``test_items.json`` the Phys-GT test episodes (captions, frames) every method must answer;
* ``last.pt``        the latest epoch with optimiser state (resume); removed when done.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from evaluators.contrastive import ContrastiveEvaluator, EvaluatorConfig
from harness.data.windows import resample
from harness.device import here
from harness.io import torch_load_safe
from harness.sim.state import STATE_DIM
from harness.text import TextBackbone, load_backbone

CHECKPOINT, REFERENCE, SUMMARY, LAST = "evaluator.pt", "reference.npz", "summary.json", "last.pt"
TEST_ITEMS = "test_items.json"
KIND = "harness.contrastive_evaluator/1"


class EvaluatorError(ValueError):
    """A missing or foreign evaluator directory, or input it cannot embed."""


def check_sequences(states: Sequence[np.ndarray], what: str = "rollout") -> list[np.ndarray]:
    """Each item a finite (T >= 1, 358) array; the error names the first bad one."""
    out = []
    for i, s in enumerate(states):
        s = np.asarray(s)
        if s.ndim != 2 or s.shape[1] != STATE_DIM or len(s) < 1:
            raise EvaluatorError(f"{what} {i}: states have shape {s.shape}, expected (T>=1, {STATE_DIM})")
        if not np.isfinite(s).all():
            bad = int(np.argwhere(~np.isfinite(s))[0, 0])
            raise EvaluatorError(f"{what} {i}: states contain NaN or inf (first at frame {bad})")
        out.append(s)
    return out


def pad_batch(seqs: Sequence[np.ndarray], max_frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised (T_i, 358) sequences -> (B, T, 358) float32 and (B, T) mask; a sequence longer
    than ``max_frames`` is resampled to ``max_frames`` frames."""
    seqs = [resample(s, max_frames) if len(s) > max_frames else s for s in seqs]
    t = max(len(s) for s in seqs)
    x = np.zeros((len(seqs), t, STATE_DIM), np.float32)
    m = np.zeros((len(seqs), t), bool)
    for i, s in enumerate(seqs):
        x[i, : len(s)] = s
        m[i, : len(s)] = True
    return torch.from_numpy(x), torch.from_numpy(m)


class Evaluator:
    """A trained contrastive evaluator: ``embed_motions`` and ``embed_texts`` give unit vectors
    in one space; ``reference`` holds the Phys-GT test motion embeddings."""

    def __init__(self, model: ContrastiveEvaluator, mean: np.ndarray, std: np.ndarray, data_hash: str,
                 reference: np.ndarray | None = None, root: Path | None = None):  # fmt: skip
        self.model = model.eval()
        self.cfg = model.cfg
        self.mean, self.std = np.asarray(mean, np.float32), np.asarray(std, np.float32)
        self.data_hash = data_hash
        self.reference = reference
        self.root = root

    @property
    def backbone(self) -> TextBackbone:
        return load_backbone("minilm")

    @classmethod
    def load(cls, directory: str | Path) -> Evaluator:
        root = Path(directory)
        path = root / CHECKPOINT
        if not path.is_file():
            hint = (
                " (training was interrupted: rerun `harness train-evaluator` to resume)"
                if (root / LAST).exists()
                else ""
            )
            raise EvaluatorError(f"{root}: no {CHECKPOINT}; not a trained evaluator{hint}")
        try:
            ckpt = torch_load_safe(path)
        except ValueError as err:
            raise EvaluatorError(str(err)) from None
        if not isinstance(ckpt, dict) or ckpt.get("kind") != KIND:
            raise EvaluatorError(
                f"{path}: not an evaluator checkpoint (kind {ckpt.get('kind') if isinstance(ckpt, dict) else None!r})"
            )
        model = ContrastiveEvaluator(EvaluatorConfig(**ckpt["config"]))
        model.load_state_dict(ckpt["model"])
        ref = None
        if (root / REFERENCE).is_file():
            with np.load(root / REFERENCE, allow_pickle=False) as z:
                ref = np.asarray(z["motion"])
        return cls(model, ckpt["state_mean"], ckpt["state_std"], ckpt["data_hash"], ref, root)

    def test_items(self) -> list[dict]:
        """The Phys-GT test episodes (captions, frames, clip, family) the reference embeds."""
        import json

        path = (self.root or Path(".")) / TEST_ITEMS
        if not path.is_file():
            raise EvaluatorError(f"{path}: missing; retrain the evaluator with this version")
        return json.loads(path.read_text())["items"]

    def checkpoint(self, **extra) -> dict:
        return {
            "kind": KIND,
            "config": asdict(self.cfg),
            "model": self.model.state_dict(),
            # tensors, not arrays: the checkpoint loads with weights_only (no code run)
            "state_mean": torch.from_numpy(self.mean),
            "state_std": torch.from_numpy(self.std),
            "data_hash": self.data_hash,
            **extra,
        }

    def check_data_hash(self, data_hash: str | None, what: str) -> bool:
        """Warn loudly when ``what`` comes from other data than the evaluator was trained on."""
        if data_hash is None or data_hash == self.data_hash:
            return True
        warnings.warn(
            f"{what} comes from dataset {data_hash}, the evaluator was trained on {self.data_hash}: "
            "its metrics are NOT comparable with results on the evaluator's data",
            stacklevel=2,
        )
        return False

    def normalise(self, states: np.ndarray) -> np.ndarray:
        return ((np.asarray(states, np.float32) - self.mean) / self.std).astype(np.float32)

    @torch.inference_mode()
    def embed_motions(self, states: Sequence[np.ndarray], batch: int = 128) -> np.ndarray:
        """Raw (T_i, 358) state sequences -> (N, latent) float64 unit vectors."""
        return self.embed_motions_normalised([self.normalise(s) for s in check_sequences(states)], batch)

    @torch.inference_mode()
    def embed_motions_normalised(self, states: Sequence[np.ndarray], batch: int = 128) -> np.ndarray:
        """Already z-scored (T_i, 358) sequences -> (N, latent) float64 unit vectors. Sequences
        are batched in order of length, so little of each batch is padding."""
        order = np.argsort([len(s) for s in states], kind="stable")
        out = np.zeros((len(states), self.cfg.latent))
        for i in range(0, len(states), batch):
            idx = order[i : i + batch]
            x, m = here(pad_batch([states[j] for j in idx], self.cfg.max_frames))
            out[idx] = self.model.motion(x, m).double().cpu().numpy()
        return out

    @torch.inference_mode()
    def embed_tokens(self, tokens: np.ndarray, mask: np.ndarray, batch: int = 512) -> np.ndarray:
        """Cached backbone token features (N, L, 384), mask (N, L) -> (N, latent) unit vectors."""
        out = []
        for i in range(0, len(tokens), batch):
            t = here(torch.from_numpy(np.asarray(tokens[i : i + batch], np.float32)))
            out.append(self.model.text(t, here(torch.from_numpy(mask[i : i + batch]))).double().cpu().numpy())
        return np.concatenate(out) if out else np.zeros((0, self.cfg.latent))

    def embed_texts(self, captions: Sequence[str]) -> np.ndarray:
        """Captions -> (N, latent) float64 unit vectors (duplicates embedded once)."""
        unique = sorted(set(captions))
        if not unique:
            return np.zeros((0, self.cfg.latent))
        tokens, mask = self.backbone.token_table(unique)
        emb = self.embed_tokens(tokens, mask)
        index = {c: i for i, c in enumerate(unique)}
        return emb[[index[c] for c in captions]]
