"""The built-in procedural motion library: deterministic generation, splits, caching.

``generate(config)`` enumerates every (family, parameter combination) of
``procedural.families``, spreads ``config.clips`` clips evenly over the families and
then over each family's combinations (per-clip variation
comes from a random generator seeded by the clip's own key, so the result does not
depend on the number of workers), realises each one, and measures it.

Splits are assigned per *canonical* parameter combination: the combination with its
side (left/right) removed, so a clip, its mirror and its other-side twin always share
a split, and no parameter combination appears in two splits. Within each family the
canonical combinations are ordered by a hash and taken for test, then for val, until
each split holds ``max(min_split_clips, fraction x the family's clips)`` clips (mirrors
counted), the last combination always staying in train. In the default library every
family has at least 12 test and 12 val clips (tested), so no per-family figure rests on a
handful of clips, and no family is a large share of the test split (split by counts of
combinations instead, a family with two of them put half its clips in test). A small
library gives its val and test splits what its combinations allow.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from harness.motion.clip import MotionClip
from harness.motion.procedural.families import FAMILIES, TEMPO
from harness.motion.procedural.plan import realise

SIDE_KEYS = ("side", "first", "lean", "arms")
GENERATOR_VERSION = 1
MIN_SECONDS, MAX_SECONDS = 2.1, 9.9  # clip length bounds: 2-10 s clips, as HumanML3D's


@dataclass(frozen=True)
class LibraryConfig:
    """What determines a procedural library (its content hash covers all of it)."""

    seed: int = 0
    clips: int = 2000  # source clips, before mirroring
    mirror: bool = True  # add the left/right mirror of every clip on load
    min_captions: int = 3
    max_captions: int = 4
    val_fraction: float = 0.08
    test_fraction: float = 0.08
    #: clips (mirrors counted) each family's val and test splits hold at least
    min_split_clips: int = 12

    def to_dict(self) -> dict:
        return asdict(self)


def _source_hash() -> str:
    """Hash of the generator's source files: changing the generator invalidates caches."""
    root = Path(__file__).resolve().parent
    files = sorted((root / "procedural").glob("*.py")) + [
        Path(__file__),
        root / "clip.py",
        root / "captions.py",
    ]
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def config_hash(cfg: LibraryConfig) -> str:
    payload = {"config": cfg.to_dict(), "generator_version": GENERATOR_VERSION, "source": _source_hash()}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def canonical(params: dict) -> str:
    """The parameter combination with its side removed, as a stable string."""
    return json.dumps(
        {k: ("X" if k in SIDE_KEYS and v in ("L", "R") else v) for k, v in sorted(params.items())}
    )


def _hash_int(*parts) -> int:
    return int.from_bytes(hashlib.sha256("|".join(map(str, parts)).encode()).digest()[:8], "little")


def clips_per_combination(cfg: LibraryConfig) -> dict[str, list[tuple[dict, int]]]:
    """family -> [(parameter combination, source clips)]: ``cfg.clips`` spread evenly over
    the families, then over each family's combinations (so small families are not starved)."""
    names = list(FAMILIES)
    per_family = [
        cfg.clips // len(names) + (1 if i < cfg.clips % len(names) else 0) for i in range(len(names))
    ]
    out = {}
    for name, n_fam in zip(names, per_family, strict=True):
        combos = FAMILIES[name].combinations()
        out[name] = [
            (p, n_fam // len(combos) + (1 if ci < n_fam % len(combos) else 0)) for ci, p in enumerate(combos)
        ]
    return out


def assign_splits(cfg: LibraryConfig) -> dict[tuple[str, str], str]:
    """(family, canonical combination) -> split: in a per-family hash order, canonical
    combinations go to test until it holds its target of clips, then to val, the rest to
    train (see the module docstring)."""
    mirror = 2 if cfg.mirror else 1
    out = {}
    for name, combos in clips_per_combination(cfg).items():
        sizes: dict[str, int] = {}
        for p, n in combos:
            sizes[canonical(p)] = sizes.get(canonical(p), 0) + n * mirror
        total = sum(sizes.values())
        canon = sorted((c for c in sizes if sizes[c]), key=lambda c: _hash_int("split", name, c))
        # the last combination always stays in train, and test leaves one for val too, so
        # every family keeps training data (a small library gives val and test what it can)
        pos, n = 0, len(canon)
        for split, fraction, keep in (("test", cfg.test_fraction, 2), ("val", cfg.val_fraction, 1)):
            target, held = max(cfg.min_split_clips, math.ceil(fraction * total)), 0
            limit = n - keep if n > keep else max(n - 1, 0)
            while held < target and pos < limit:
                out[(name, canon[pos])] = split
                held += sizes[canon[pos]]
                pos += 1
        out.update({(name, c): "train" for c in sizes if (name, c) not in out})
    return out


@dataclass(frozen=True)
class _Job:
    index: int
    family: str
    params: tuple  # sorted items, hashable
    variant: int
    split: str
    seed: int


def plan_jobs(cfg: LibraryConfig) -> list[_Job]:
    """Every clip to generate, family by family and combination by combination
    (``clips_per_combination``)."""
    splits = assign_splits(cfg)
    jobs = []
    for name, combos in clips_per_combination(cfg).items():
        for p, n in combos:
            for v in range(n):
                seed = _hash_int(cfg.seed, name, json.dumps(p, sort_keys=True), v)
                jobs.append(
                    _Job(len(jobs), name, tuple(sorted(p.items())), v, splits[(name, canonical(p))], seed)
                )
    return jobs


def build_clip(job: _Job, cfg: LibraryConfig) -> MotionClip:
    fam = FAMILIES[job.family]
    params = dict(job.params)
    rng = np.random.default_rng(job.seed)
    builder = fam.build(params, rng)
    plan = builder.plan()
    factor = TEMPO[params.get("tempo", "normal")]
    if factor != 1.0:  # keep every clip within 2-10 s
        dur = (plan.num_frames - 1) / 30.0
        factor = min(factor, MAX_SECONDS / dur) if factor > 1 else max(factor, MIN_SECONDS / dur)
        plan = plan.time_scaled(factor)
    qpos = realise(plan)
    k = int(rng.integers(cfg.min_captions, cfg.max_captions + 1))
    captions = fam.captions(params, rng, k=k)
    meta = dict(params, kind=fam.kind, variant=job.variant, seed=job.seed, mirrored=False)
    return MotionClip.from_qpos(
        f"P{job.index:05d}",
        qpos,
        captions,
        source="procedural",
        family=job.family,
        params=meta,
        split=job.split,
    )


def _work(args) -> list[tuple[MotionClip, dict]]:
    jobs, cfg = args
    from harness.motion.quality import ClipMeter
    from harness.sim.model import build_model

    meter = ClipMeter(build_model())
    out = []
    for job in jobs:
        clip = build_clip(job, cfg)
        out.append((clip, meter.measure(clip)))
    return out


def generate(
    cfg: LibraryConfig, workers: int = 2, progress: bool = True
) -> tuple[list[MotionClip], list[dict]]:
    """All source clips (not mirrored) and their plausibility measurements, in job order."""
    jobs = plan_jobs(cfg)
    chunk = max(1, math.ceil(len(jobs) / (workers * 8)))
    batches = [(jobs[i : i + chunk], cfg) for i in range(0, len(jobs), chunk)]
    results: list[tuple[MotionClip, dict]] = []
    bar = tqdm(total=len(jobs), desc="procedural clips", unit="clip", disable=not progress)
    if workers <= 1:
        for b in batches:
            results.extend(_work(b))
            bar.update(len(b[0]))
    else:
        with ProcessPoolExecutor(workers) as pool:
            for res in pool.map(_work, batches):
                results.extend(res)
                bar.update(len(res))
    bar.close()
    return [r[0] for r in results], [r[1] for r in results]


def summarise(clips: list[MotionClip], measures: list[dict], mirror: bool) -> dict:
    """Counts and plausibility figures of a library (mirrors counted when present)."""
    factor = 2 if mirror else 1
    splits: dict[str, int] = {}
    for c in clips:
        splits[c.split] = splits.get(c.split, 0) + factor
    families = sorted({c.family for c in clips if c.family})
    skate_frames = sum(m["skate_frames"] for m in measures)
    frames = sum(m["frames"] for m in measures)
    zmp_frames = sum(m["zmp_frames"] for m in measures)
    by_family: dict[str, dict] = {}
    for c, m in zip(clips, measures, strict=True):
        f = by_family.setdefault(c.family, {"clips": 0, "zmp_inside": 0, "zmp_frames": 0, "speed": 0.0})
        f["clips"] += factor
        f["zmp_inside"] += m["zmp_inside"]
        f["zmp_frames"] += m["zmp_frames"]
        f["speed"] = max(f["speed"], m["max_hinge_speed"])
    return {
        "clips": len(clips) * factor,
        "source_clips": len(clips),
        "mirrored": mirror,
        "families": len(families),
        "family_names": families,
        "min_captions_per_clip": min(len(c.captions) for c in clips) if clips else 0,
        "splits": splits,
        "duration_s": {
            "min": round(min(c.duration for c in clips), 3) if clips else 0.0,
            "max": round(max(c.duration for c in clips), 3) if clips else 0.0,
            "total": round(sum(c.duration for c in clips) * factor, 1),
        },
        # means over all stance (foot-contact) frames / all frames of the kinematic clips
        "foot_skate_mm": round(
            sum(m["foot_skate_mm"] * m["skate_frames"] for m in measures) / max(skate_frames, 1), 4
        ),
        "penetration_mm": round(sum(m["penetration_mm"] * m["frames"] for m in measures) / max(frames, 1), 4),
        "max_penetration_mm": round(max((m["max_penetration_mm"] for m in measures), default=0.0), 4),
        "max_hinge_speed_rad_s": round(max((m["max_hinge_speed"] for m in measures), default=0.0), 2),
        "range_violation_frame_fraction": round(
            sum(m["range_violation_frames"] for m in measures) / max(frames, 1), 5
        ),
        "zmp_inside_support_fraction": round(sum(m["zmp_inside"] for m in measures) / max(zmp_frames, 1), 4),
        "zmp_inside_by_family": {
            k: round(v["zmp_inside"] / max(v["zmp_frames"], 1), 4) for k, v in sorted(by_family.items())
        },
        "clips_by_family": {k: v["clips"] for k, v in sorted(by_family.items())},
        "clips_by_split_and_family": _split_family_counts(clips, factor),
        "max_hinge_speed_by_family": {k: round(v["speed"], 2) for k, v in sorted(by_family.items())},
    }


def _split_family_counts(clips: list[MotionClip], factor: int) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for c in clips:
        per = out.setdefault(c.split, {})
        per[c.family] = per.get(c.family, 0) + factor
    return {split: dict(sorted(out[split].items())) for split in ("train", "val", "test") if split in out}


def build_procedural_library(
    out_dir: str | Path, cfg: LibraryConfig, workers: int = 2, progress: bool = True, force: bool = False
) -> tuple[dict, bool]:
    """Generate (or reuse) the library in ``out_dir``. Returns (summary, reused)."""
    from harness.motion.store import LibraryError, verify_library, write_library
    from harness.provenance import provenance

    out_dir = Path(out_dir)
    chash = config_hash(cfg)
    if not force and (out_dir / "manifest.json").exists():
        try:
            manifest = verify_library(out_dir)
            if manifest.get("config_hash") == chash:
                return json.loads((out_dir / "summary.json").read_text()), True
        except (LibraryError, OSError, json.JSONDecodeError):
            pass  # incomplete or stale: regenerate
    prov = provenance({"source": "procedural", **cfg.to_dict()}, seed=cfg.seed)  # the code that runs
    t0 = time.perf_counter()
    clips, measures = generate(cfg, workers=workers, progress=progress)
    seconds = time.perf_counter() - t0
    summary = summarise(clips, measures, cfg.mirror)
    summary["generation_seconds"] = round(seconds, 2)
    summary["workers"] = workers
    summary["config_hash"] = chash
    summary["provenance"] = prov
    manifest = {"source": "procedural", "config": cfg.to_dict(), "config_hash": chash, "mirror": cfg.mirror,
                "generator_version": GENERATOR_VERSION}  # fmt: skip
    manifest = write_library(out_dir, clips, manifest, summary)
    summary["data_hash"] = manifest["data_hash"]
    return summary, False
