"""``harness collect``: the command behind the CLI (arguments checked here)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from harness.io import write_json_atomic

#: the job an interrupted collection belongs to (motion library hash and collect config)
JOB_FILE = "collect_job.json"


def select_clips(clips, families=None, per_family=None, split=None, where="the library"):
    """The clips of ``families`` (all when None) of ``split`` (all when None); with
    ``per_family``, N of each family spread evenly over its clips in library order (the
    first and the last included). The library orders a family by its parameter grid (slow
    before fast, a clip next to its mirror image), so the first N would all be alike: this
    is a quick, reproducible sample for measuring an expert change on the families it targets."""
    import numpy as np

    known = sorted({c.family for c in clips})
    unknown = sorted(set(families or []) - set(known))
    if unknown:
        raise ValueError(f"{where}: no clips of family {', '.join(unknown)}; known: {', '.join(known)}")
    pool = [c for c in clips if (not families or c.family in families) and (not split or c.split == split)]
    if not pool:
        raise ValueError(f"{where}: no clips match (families {families}, split {split})")
    if per_family is None:
        return pool
    keep = set()
    for fam in sorted({c.family for c in pool}):
        idx = [i for i, c in enumerate(pool) if c.family == fam]
        if len(idx) <= per_family:
            keep.update(idx)
        else:
            keep.update(idx[int(j)] for j in np.round(np.linspace(0, len(idx) - 1, per_family)))
    return [c for i, c in enumerate(pool) if i in keep]


def run_collect(
    motions: str | Path, out: str | Path, workers: int = 2, noisy: int = 2, noise_std: float = 0.01, seed: int = 0,
    expert: str = "id_tracker", expert_config: dict | None = None, limit: int | None = None, progress: bool = True,
    families: list[str] | None = None, per_family: int | None = None, split: str | None = None,
    retries: list[dict] | None = None, rewind: int | None = None, max_attempts: int | None = None,
    dagger_checkpoints: list[str | Path] | None = None, dagger_method: str = "mind",
    dagger_share: float = 0.25, dagger_segment: int = 8, dagger_max_attempts: int = 4,
    dagger_keep_prefix: int = 0, base: str | Path | None = None,
) -> dict:  # fmt: skip
    """Collect (or resume) a dataset. ``retries`` None takes the expert's ``default_retries``;
    ``rewind`` / ``max_attempts`` None the expert's ``default_search`` (without retries: 0).
    ``base``: a finished collection of the same job but fewer DAgger rounds, whose episodes
    are linked in instead of collected again (``link_base``)."""
    from harness.data.episodes import load_dataset
    from harness.expert.base import default_retries, default_search, load_expert
    from harness.expert.collect import CollectConfig, collect, episode_plan, summarise
    from harness.motion.store import load_library, verify_library
    from harness.provenance import package_versions, provenance
    from harness.sim.model import SimConfig, build_model

    if noisy < 0:
        raise ValueError(f"--noisy must be >= 0, got {noisy}")
    if noise_std < 0:
        raise ValueError(f"--noise-std must be >= 0, got {noise_std}")
    for flag, value in (("--rewind", rewind), ("--max-attempts", max_attempts)):
        if value is not None and value < 0:
            raise ValueError(f"{flag} must be >= 0, got {value}")
    dagger_fields = _check_dagger(
        dagger_checkpoints or [], dagger_method, dagger_share, dagger_segment, dagger_max_attempts,
        dagger_keep_prefix,
    )  # fmt: skip
    model = build_model()
    load_expert(expert, model, expert_config)  # fail early on a bad name or config
    if retries is None:
        retries = default_retries(expert)
    # one config has nothing to search over: a collection without retries stays as before them
    search = default_search(expert) if retries else {}
    rewind = search.get("rewind", 0) if rewind is None else rewind
    if max_attempts is None:  # restarting from frame 0 tries each config once, as before rewinds
        max_attempts = search.get("max_attempts", 0) if rewind else 0
    for k, override in enumerate(retries):
        try:
            load_expert(expert, model, {**(expert_config or {}), **override})
        except ValueError as err:
            raise ValueError(f"retry {k + 1} {override}: {err}") from err
    lib_manifest = verify_library(motions)
    clips = select_clips(load_library(motions), families, per_family, split, motions)
    if limit is not None:
        clips = clips[:limit]
    cfg = CollectConfig(
        noisy=noisy,
        noise_std=noise_std,
        seed=seed,
        expert=expert,
        expert_config=expert_config or {},
        retries=tuple(dict(r) for r in retries),
        rewind=rewind,
        max_attempts=max_attempts,
        **dagger_fields,
    )
    out = Path(out)
    extra = {
        "motion_library": str(Path(motions).resolve()),
        "motion_data_hash": lib_manifest["data_hash"],
        "clips": len(clips),
        "sim": SimConfig().to_dict(),
        "packages": package_versions(),
    }
    # Resuming must be the same job. A finished dataset says so in its manifest; an
    # interrupted one, which has no manifest yet, in JOB_FILE, written before the first episode.
    job = {"motion_data_hash": extra["motion_data_hash"], "collect_config": cfg.to_dict()}
    for path in (out / "manifest.json", out / JOB_FILE):
        if path.exists():
            old = json.loads(path.read_text())
            if {k: old.get(k) for k in job} != job:
                raise ValueError(
                    f"{out}: holds a dataset of another motion library or collect config ({path.name}); "
                    "use a new --out directory"
                )
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / JOB_FILE, job)
    if base is not None:
        planned = [eid for clip in clips for eid, _, _ in episode_plan(clip, cfg)]
        extra["base"], linked = link_base(base, out, job, planned)
    # provenance is taken before the run: the code that ran, not the code at the end
    prov = provenance(
        {
            "collect": cfg.to_dict(),
            "motions": str(motions),
            "limit": limit,
            "families": families,
            "per_family": per_family,
            "split": split,
            "base": str(base) if base is not None else None,
        },  # fmt: skip
        data_hash=lib_manifest["data_hash"],
        seed=seed,
    )
    t0 = time.perf_counter()
    run = collect(clips, out, cfg, workers=workers, progress=progress, manifest_extra=extra)
    seconds = time.perf_counter() - t0
    data = load_dataset(out)
    summary = summarise(data, run, seconds, workers)
    if base is not None:
        summary["base_episodes_linked"] = linked  # by this call (0 when a resumed one had linked them)
    summary["provenance"] = prov
    write_json_atomic(out / "summary.json", summary)
    return summary


def link_base(base: str | Path, out: Path, job: dict, planned: list[str]) -> tuple[dict, int]:
    """Hard-link (copy across file systems) into ``out/episodes`` the episode files of the
    finished collection ``base`` that ``planned`` names and ``out`` lacks; returns (what the
    manifest records of the base, how many files this call linked).

    A DAgger round adds one episode per train clip and changes none of the others (each
    episode's rollout depends only on its clip, its id and the config), so round j+1 needs
    only the new ``_d<j+1>`` episodes. The base must be the same job up to its DAgger rounds:
    the same motion library, the same collect config without the DAgger fields, and DAgger
    checkpoints (by hash) and settings that are a prefix of this job's."""
    import os
    import shutil

    from harness.data.episodes import EPISODES_DIR, MANIFEST_FILE, episode_path
    from harness.io import atomic_path

    base = Path(base)
    path = base / MANIFEST_FILE
    if not path.is_file():
        raise ValueError(f"--base {base}: no {MANIFEST_FILE}; it takes a finished collection")
    old = json.loads(path.read_text())
    if old.get("motion_data_hash") != job["motion_data_hash"]:
        raise ValueError(
            f"--base {base}: collected from another motion library ({old.get('motion_data_hash')})"
        )
    theirs, mine = dict(old.get("collect_config", {})), dict(job["collect_config"])
    t_hashes, m_hashes = theirs.get("dagger_checkpoint_hashes", []), mine.get("dagger_checkpoint_hashes", [])
    if list(t_hashes) != list(m_hashes[: len(t_hashes)]):  # a longer base never matches the slice
        raise ValueError(
            f"--base {base}: its DAgger checkpoints {list(t_hashes)} are not the first of this job's {list(m_hashes)}"
        )
    for cfg in (theirs, mine):
        cfg.pop("dagger_checkpoints", None)
        cfg.pop("dagger_checkpoint_hashes", None)
    if not t_hashes:  # no DAgger round in the base: its config has no DAgger settings at all
        mine = {k: v for k, v in mine.items() if not k.startswith("dagger")}
    diff = sorted(k for k in set(theirs) | set(mine) if theirs.get(k) != mine.get(k))
    if diff:
        raise ValueError(f"--base {base}: another collect config ({', '.join(diff)} differ)")
    (out / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
    linked = 0
    for eid in planned:
        a, b = episode_path(base, eid), episode_path(out, eid)
        if not a.is_file() or b.exists():
            continue
        try:
            # atomic: the name appears with the whole file behind it; a later write of that
            # episode (write_episode: a new file renamed over it) leaves the base's file as it was
            os.link(a, b)
        except OSError:
            with atomic_path(b) as tmp:
                shutil.copyfile(a, tmp)
        linked += 1
    return {"path": str(base.resolve()), "data_hash": old.get("data_hash")}, linked


def _check_dagger(
    checkpoints: list, method: str, share: float, segment: int, attempts: int, keep_prefix: int = 0
) -> dict:
    """The CollectConfig fields of DAgger episodes, after loading each policy once here, so
    that a bad checkpoint fails before any worker starts."""
    if not checkpoints:
        if keep_prefix:
            raise ValueError("--dagger-keep-prefix needs --dagger-ckpt: it applies to DAgger episodes only")
        return {}
    if keep_prefix < 0:
        raise ValueError(f"--dagger-keep-prefix must be >= 0, got {keep_prefix}")
    if not 0 < share <= 1:
        raise ValueError(f"--dagger-share must be in (0, 1], got {share}")
    if segment < 1:
        raise ValueError(f"--dagger-segment must be >= 1, got {segment}")
    if attempts < 1:
        raise ValueError(f"--dagger-attempts must be >= 1, got {attempts}")
    from harness.expert.dagger import checkpoint_hash
    from harness.methods import load_method

    for ckpt in checkpoints:
        load_method(method).load(ckpt)
    return {
        "dagger_checkpoints": tuple(str(Path(c).resolve()) for c in checkpoints),
        "dagger_checkpoint_hashes": tuple(checkpoint_hash(c) for c in checkpoints),
        "dagger_method": method,
        "dagger_share": float(share),
        "dagger_segment": int(segment),
        "dagger_max_attempts": int(attempts),
        "dagger_keep_prefix": int(keep_prefix),
    }
