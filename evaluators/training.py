"""Training the contrastive evaluator on Phys-GT, with checkpoint selection on validation
retrieval, resume after an interruption, and the Phys-GT test row of the tables.

Only successful clean rollouts (Phys-GT) of the train split are trained on
(``include_noisy`` adds the noisy ones); the val split selects the epoch; the test split is
embedded once with the selected weights and becomes the FID reference.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from evaluators import t2m_metrics
from evaluators.contrastive import ContrastiveEvaluator, EvaluatorConfig, info_nce
from evaluators.evaluator import CHECKPOINT, LAST, REFERENCE, SUMMARY, TEST_ITEMS, Evaluator, pad_batch
from evaluators.protocol import random_pairing_top1, t2m_table
from harness.data.episodes import PhysDataset
from harness.device import here
from harness.io import atomic_path, torch_load_safe, write_json_atomic, write_torch_atomic
from harness.text import load_backbone

#: validation retrieval replications per epoch (selection score: mean of top-1..3)
VAL_REPS = 5


class Pool:
    """Normalised state sequences of one split with caption ids into a shared caption table."""

    def __init__(self, data: PhysDataset, split: str, clean_only: bool, caption_index: dict[str, int],
                 ev: Evaluator):  # fmt: skip
        rows = data.split_episodes(split, clean_only=clean_only)
        if len(rows) == 0:
            raise ValueError(
                f"{data.root}: no successful episodes in the {split} split to train or evaluate on"
            )
        self.episode_ids = list(rows["episode_id"])
        self.clip_ids = np.unique(rows["clip_id"].to_numpy(), return_inverse=True)[1]
        self.captions = [np.array([caption_index[c] for c in caps]) for caps in rows["captions"]]
        self.states = [ev.normalise(data.states[data.episode_rows(e)]) for e in self.episode_ids]

    def __len__(self) -> int:
        return len(self.states)

    def sample_captions(self, rng: np.random.Generator) -> np.ndarray:
        """One random caption id per episode (HumanML3D pairs each motion with one of its texts)."""
        return np.array([c[rng.integers(len(c))] for c in self.captions])


def _crop(s: np.ndarray, rng: np.random.Generator, crop_min: float) -> np.ndarray:
    n = len(s)
    keep = int(rng.integers(max(1, math.ceil(crop_min * n)), n + 1))
    start = int(rng.integers(0, n - keep + 1))
    return s[start : start + keep]


def _lr(step: int, total: int, cfg: EvaluatorConfig) -> float:
    """Linear warm-up, then cosine decay to 10% of ``cfg.lr``."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    frac = (step - cfg.warmup_steps) / max(1, total - cfg.warmup_steps)
    return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0))))


def _pairs(ev: Evaluator, pool: Pool, tokens, mask, reps: int, seed: int) -> tuple[list, np.ndarray]:
    """Embeddings for ``reps`` replications: each pairs every motion with a random caption."""
    motion = ev.embed_motions_normalised(pool.states)
    text_all = ev.embed_tokens(tokens, mask)
    rng = np.random.default_rng(seed)
    return [(text_all[pool.sample_captions(rng)], motion) for _ in range(reps)], motion


def _val_score(ev: Evaluator, pool: Pool, tokens, mask, seed: int) -> dict:
    pairs, _ = _pairs(ev, pool, tokens, mask, VAL_REPS, seed)
    children = np.random.SeedSequence(seed).spawn(VAL_REPS)
    top = np.mean([t2m_metrics.r_precision(t, mo, np.random.default_rng(c)) for (t, mo), c in zip(pairs, children, strict=True)], 0)  # fmt: skip
    return {"top1": float(top[0]), "top2": float(top[1]), "top3": float(top[2]), "score": float(top.mean())}


def train_evaluator(
    data: PhysDataset, out: str | Path, cfg: EvaluatorConfig, reps: int = 20, progress: bool = True,
    restart: bool = False, provenance: dict | None = None,
) -> dict:  # fmt: skip
    """Train, select on val, embed the test split; writes the evaluator directory
    (see ``evaluators.evaluator``) and returns its summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    torch.manual_seed(cfg.seed)
    mean = np.asarray(data.stats["state_mean"], np.float32)
    std = np.asarray(data.stats["state_std"], np.float32)

    all_caps = sorted({c for caps in data.episodes["captions"] for c in caps})
    caption_index = {c: i for i, c in enumerate(all_caps)}
    backbone = load_backbone("minilm")
    tokens, mask = backbone.token_table(all_caps)
    sent = here(torch.from_numpy(backbone.sentences(all_caps)))

    model = ContrastiveEvaluator(cfg)
    ev = Evaluator(model, mean, std, data.data_hash)
    train = Pool(data, "train", not cfg.include_noisy, caption_index, ev)
    val = Pool(data, "val", True, caption_index, ev)
    test = Pool(data, "test", True, caption_index, ev)
    for name, pool in (("val", val), ("test", test)):
        if len(pool) < t2m_metrics.BATCH:
            raise ValueError(
                f"{data.root}: the {name} split has {len(pool)} Phys-GT episodes, fewer than one "
                f"R-Precision batch of {t2m_metrics.BATCH}"
            )
    if len(train) < cfg.batch:
        raise ValueError(f"{data.root}: {len(train)} train episodes, fewer than one batch of {cfg.batch}")

    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = len(train) // cfg.batch
    total = steps_per_epoch * cfg.epochs
    state = {"epoch": 0, "best": -1.0, "best_epoch": -1, "history": [], "train_seconds": 0.0}
    best_weights = None
    last = out / LAST
    key = {"config": asdict(cfg), "data_hash": data.data_hash}
    if last.exists() and not restart:
        try:
            ckpt = torch_load_safe(last)
        except ValueError as err:
            raise ValueError(f"{err}; pass --restart to train from the start") from None
        if ckpt.get("key") != key:
            raise ValueError(
                f"{last}: an interrupted run of another config or dataset; pass --restart or use a new --out"
            )
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["opt"])
        state, best_weights = ckpt["state"], ckpt["best_weights"]
        torch.set_rng_state(ckpt["torch_rng"])
        if progress:
            print(f"resuming {out} after epoch {state['epoch']}")

    bar = tqdm(total=cfg.epochs, initial=state["epoch"], desc="evaluator", unit="epoch", disable=not progress)
    while state["epoch"] < cfg.epochs:
        epoch = state["epoch"]
        t0 = time.perf_counter()
        rng = np.random.default_rng([cfg.seed, epoch])
        model.train()
        order = rng.permutation(len(train))
        losses = []
        for b in range(steps_per_epoch):
            idx = order[b * cfg.batch : (b + 1) * cfg.batch]
            cap = np.array([train.captions[i][rng.integers(len(train.captions[i]))] for i in idx])
            x, m = here(pad_batch([_crop(train.states[i], rng, cfg.crop_min) for i in idx], cfg.max_frames))
            tok = here(torch.from_numpy(tokens[cap].astype(np.float32)))
            tmask = here(torch.from_numpy(mask[cap]))
            s = sent[cap]
            clip = here(torch.from_numpy(train.clip_ids[idx]))
            no_neg = (s @ s.T > cfg.dup_threshold) | (clip[:, None] == clip[None, :])
            for g in opt.param_groups:
                g["lr"] = _lr(epoch * steps_per_epoch + b, total, cfg)
            loss = info_nce(model.text(tok, tmask), model.motion(x, m), no_neg, cfg.temperature)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            losses.append(loss.item())
        model.eval()
        score = _val_score(ev, val, tokens, mask, seed=cfg.seed + 1)
        state["train_seconds"] += time.perf_counter() - t0
        state["history"].append({"epoch": epoch + 1, "loss": float(np.mean(losses)), **score})
        if score["score"] > state["best"]:
            state["best"], state["best_epoch"] = score["score"], epoch + 1
            best_weights = {k: v.detach().clone() for k, v in model.state_dict().items()}
        state["epoch"] = epoch + 1
        resume = {"key": key, "model": model.state_dict(), "opt": opt.state_dict(), "state": state,
                  "best_weights": best_weights, "torch_rng": torch.get_rng_state()}  # fmt: skip
        write_torch_atomic(last, resume)  # the resume point, every epoch
        bar.update(1)
        bar.set_postfix(
            loss=f"{np.mean(losses):.3f}", val_top1=f"{score['top1']:.3f}", val_top3=f"{score['top3']:.3f}"
        )
    bar.close()

    model.load_state_dict(best_weights)
    model.eval()
    pairs, test_motion = _pairs(ev, test, tokens, mask, reps, seed=cfg.seed + 2)
    phys_gt = t2m_table(pairs, test_motion, seed=cfg.seed + 3)
    chance = random_pairing_top1(pairs[0][0], test_motion, reps, seed=cfg.seed + 4)
    best = state["history"][state["best_epoch"] - 1]
    with atomic_path(out / REFERENCE) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, motion=test_motion, episode_id=np.array(test.episode_ids))
    # what a method must answer: every Phys-GT test episode's captions and length
    rows = data.episodes.set_index("episode_id").loc[test.episode_ids]
    items = [
        {
            "episode_id": eid,
            "clip_id": r.clip_id,
            "family": r.family,
            "captions": list(r.captions),
            "frames": int(r.row_count),
        }
        for eid, r in zip(test.episode_ids, rows.itertuples(), strict=True)
    ]
    write_json_atomic(out / TEST_ITEMS, {"data_hash": data.data_hash, "items": items})
    write_torch_atomic(out / CHECKPOINT, ev.checkpoint(epoch=state["best_epoch"], val=best))
    summary = {
        "data_hash": data.data_hash,
        "config": asdict(cfg),
        "episodes": {"train": len(train), "val": len(val), "test": len(test)},
        "captions": len(all_caps),
        "selected_epoch": state["best_epoch"],
        "val": best,
        "phys_gt_test": phys_gt,
        "random_pairing_top1": chance,
        "train_seconds": state["train_seconds"],
        "wall_seconds_this_run": time.perf_counter() - t_start,
        "torch_threads": torch.get_num_threads(),
        "history": state["history"],
        "provenance": provenance,
    }
    write_json_atomic(out / SUMMARY, summary)
    last.unlink(missing_ok=True)
    return summary
