"""``harness collect``: its options, parser and the command behind it (arguments checked here)."""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from harness.cli_args import parse_sets, positive_int, print_json
from harness.io import write_json_atomic

if TYPE_CHECKING:
    from harness.expert.collect import CollectConfig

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


@dataclass(frozen=True)
class CollectOptions:
    """What ``harness collect`` is asked to do (the CLI's flags, typed). ``retries`` None
    takes the expert's ``default_retries`` (``()``: one attempt per episode); ``rewind`` /
    ``max_attempts`` None the expert's ``default_search`` (without retries: 0)."""

    motions: str
    out: str
    workers: int = 2
    noisy: int = 2
    noise_std: float = 0.01
    seed: int = 0
    expert: str = "id_tracker"
    expert_config: dict = field(default_factory=dict)
    limit: int | None = None
    progress: bool = True
    families: tuple[str, ...] | None = None
    per_family: int | None = None
    split: str | None = None
    retries: tuple[dict, ...] | None = None
    rewind: int | None = None
    max_attempts: int | None = None
    dagger_checkpoints: tuple[str, ...] = ()
    dagger_method: str = "mind"
    dagger_share: float = 0.25
    dagger_segment: int = 8
    dagger_max_attempts: int = 4
    dagger_keep_prefix: int = 0
    joins: int = 0
    join_blend: int = 15
    noisy_train: int = 0
    noise_train_std: float = 0.0
    base: str | None = None
    executor: str = "local"  # where the episodes are rolled out (harness.executors); the data is the same
    ray_address: str | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> CollectOptions:
        if args.no_retries:
            retries: tuple[dict, ...] | None = ()
        elif args.retry:
            retries = tuple(parse_sets(r.split(",")) for r in args.retry)
        else:
            retries = None
        return cls(
            motions=args.motions, out=args.out, workers=args.workers, noisy=args.noisy, noise_std=args.noise_std,
            seed=args.seed, expert=args.expert, expert_config=parse_sets(args.set), limit=args.clips,
            progress=not args.quiet, families=tuple(args.families.split(",")) if args.families else None,
            per_family=args.per_family, split=args.split, retries=retries, rewind=args.rewind,
            max_attempts=args.max_attempts, dagger_checkpoints=tuple(args.dagger_ckpt or ()),
            dagger_method=args.dagger_method, dagger_share=args.dagger_share, dagger_segment=args.dagger_segment,
            dagger_max_attempts=args.dagger_attempts, dagger_keep_prefix=args.dagger_keep_prefix, joins=args.joins,
            join_blend=args.join_blend, noisy_train=args.noisy_train, noise_train_std=args.noise_train_std,
            base=args.base,
            executor=args.executor, ray_address=args.ray_address,
        )  # fmt: skip


def resolve_config(opts: CollectOptions) -> CollectConfig:
    """The collection's config: the options checked, the expert's default search filled in
    (``retries`` / ``rewind`` / ``max_attempts`` None), every expert config loaded once."""
    from harness.expert.base import default_retries, default_search, load_expert
    from harness.expert.collect import CollectConfig
    from harness.sim.model import build_model

    retries, rewind, max_attempts = opts.retries, opts.rewind, opts.max_attempts
    if opts.noisy < 0:
        raise ValueError(f"--noisy must be >= 0, got {opts.noisy}")
    if opts.noise_std < 0:
        raise ValueError(f"--noise-std must be >= 0, got {opts.noise_std}")
    for flag, value in (("--rewind", rewind), ("--max-attempts", max_attempts)):
        if value is not None and value < 0:
            raise ValueError(f"{flag} must be >= 0, got {value}")
    dagger_fields = _check_dagger(
        list(opts.dagger_checkpoints), opts.dagger_method, opts.dagger_share, opts.dagger_segment,
        opts.dagger_max_attempts, opts.dagger_keep_prefix,
    )  # fmt: skip
    if opts.joins < 0:
        raise ValueError(f"--joins must be >= 0, got {opts.joins}")
    if opts.join_blend < 0:
        raise ValueError(f"--join-blend must be >= 0, got {opts.join_blend}")
    if opts.noisy_train < 0:
        raise ValueError(f"--noisy-train must be >= 0, got {opts.noisy_train}")
    if opts.noisy_train and opts.noise_train_std <= 0:
        raise ValueError(
            f"--noisy-train {opts.noisy_train} needs --noise-train-std > 0, got {opts.noise_train_std}"
        )
    if not opts.noisy_train and opts.noise_train_std:
        raise ValueError(
            f"--noise-train-std {opts.noise_train_std} without --noisy-train K: no episode uses it"
        )
    model = build_model()
    load_expert(opts.expert, model, opts.expert_config)  # fail early on a bad name or config
    if retries is None:
        retries = default_retries(opts.expert)
    # one config has nothing to search over: a collection without retries stays as before them
    search = default_search(opts.expert) if retries else {}
    rewind = search.get("rewind", 0) if rewind is None else rewind
    if max_attempts is None:  # restarting from frame 0 tries each config once, as before rewinds
        max_attempts = search.get("max_attempts", 0) if rewind else 0
    for k, override in enumerate(retries):
        try:
            load_expert(opts.expert, model, {**opts.expert_config, **override})
        except ValueError as err:
            raise ValueError(f"retry {k + 1} {override}: {err}") from err
    return CollectConfig(
        noisy=opts.noisy,
        noise_std=opts.noise_std,
        seed=opts.seed,
        expert=opts.expert,
        expert_config=dict(opts.expert_config),
        retries=tuple(dict(r) for r in retries),
        rewind=rewind,
        max_attempts=max_attempts,
        **dagger_fields,
        joins=int(opts.joins),
        join_blend=int(opts.join_blend),
        noisy_train=int(opts.noisy_train),
        noise_train_std=float(opts.noise_train_std) if opts.noisy_train else 0.0,
    )


def run_collect(opts: CollectOptions) -> dict:
    """Collect (or resume) a dataset. ``opts.base``: a finished collection of the same job
    but fewer DAgger rounds, whose episodes are linked in instead of collected again
    (``link_base``)."""
    from harness.data.episodes import load_dataset
    from harness.expert.collect import collect, episode_plan, summarise
    from harness.motion.store import load_library, verify_library
    from harness.provenance import package_versions, provenance
    from harness.sim.model import SimConfig

    cfg = resolve_config(opts)
    families = list(opts.families) if opts.families else None
    lib_manifest = verify_library(opts.motions)
    clips = select_clips(load_library(opts.motions), families, opts.per_family, opts.split, opts.motions)
    if opts.limit is not None:
        clips = clips[: opts.limit]
    out = Path(opts.out)
    extra = {
        "motion_library": str(Path(opts.motions).resolve()),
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
    if opts.base is not None:
        planned = [eid for clip in clips for eid, _, _ in episode_plan(clip, cfg)]
        extra["base"], linked = link_base(opts.base, out, job, planned)
    # provenance is taken before the run: the code that ran, not the code at the end
    prov = provenance(
        {
            "collect": cfg.to_dict(),
            "motions": str(opts.motions),
            "limit": opts.limit,
            "families": families,
            "per_family": opts.per_family,
            "split": opts.split,
            "base": str(opts.base) if opts.base is not None else None,
        },  # fmt: skip
        data_hash=lib_manifest["data_hash"],
        seed=opts.seed,
    )
    t0 = time.perf_counter()
    run = collect(clips, out, cfg, workers=opts.workers, progress=opts.progress, manifest_extra=extra,
                  executor=opts.executor, address=opts.ray_address)  # fmt: skip
    seconds = time.perf_counter() - t0
    data = load_dataset(out)
    summary = summarise(data, run, seconds, opts.workers)
    if opts.base is not None:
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
    checkpoints (by hash) and settings that are a prefix of this job's. Joined episodes
    (``--joins``) are added the same way to a base that has none: the base's episodes are
    this job's, the ``_j<k>`` ones are collected; and so are the train split's noisier
    episodes (``--noisy-train``, ``_n<k>``) to a base that has none."""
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
    if "joins" not in theirs:  # a base without joined episodes: this job adds them
        mine = {k: v for k, v in mine.items() if k not in ("joins", "join_blend")}
    if "noisy_train" not in theirs:  # nor the train split's noisier ones: this job adds them
        mine = {k: v for k, v in mine.items() if k not in ("noisy_train", "noise_train_std")}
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


def _main(args: argparse.Namespace) -> int:
    # one BLAS thread per process: the worker processes already use every core
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    print_json(run_collect(CollectOptions.from_args(args)))
    return 0


def add_parser(sub) -> None:
    col = sub.add_parser(
        "collect",
        help="track a motion library in physics: the state-action-text dataset (Phys-GT)",
        description="Roll out every clip of a motion library with the tracking expert: one clean "
        "rollout (Phys-GT) and K noisy ones per clip (noise on the executed PD targets, the clean "
        "action recorded). Finished episodes are kept on disk, so an interrupted run resumes where "
        "it stopped; the consolidated dataset (states/actions/body positions as .npy, episodes.parquet, "
        "stats.json, manifest.json) and summary.json are written at the end.",
    )
    col.add_argument("--motions", required=True, metavar="DIR", help="motion library (from `harness data`)")
    col.add_argument("--out", required=True, metavar="DIR2", help="dataset directory")
    col.add_argument("--workers", type=positive_int, default=2, help="worker processes (default 2)")
    col.add_argument("--noisy", type=int, default=2, metavar="K", help="noisy rollouts per clip (default 2)")
    col.add_argument(
        "--noise-std", type=float, default=0.01, metavar="RAD", help="action noise std (default 0.01 rad)"
    )
    col.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    col.add_argument(
        "--expert", default="id_tracker", help="expert plugin (entry-point group harness.experts)"
    )
    col.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="expert config override (repeatable)"
    )
    col.add_argument(
        "--retry", action="append", metavar="KEY=VALUE[,KEY=VALUE]",
        help="expert config override to roll a failed episode out again with (repeatable, tried in "
        "order); replaces the expert's default retries (id_tracker: docs/expert.md)",
    )  # fmt: skip
    col.add_argument("--no-retries", action="store_true", help="one attempt per episode")
    col.add_argument(
        "--rewind", type=int, default=None, metavar="FRAMES",
        help="after a failure, back up to a checkpoint FRAMES..2 FRAMES frames before it and go on with "
        "the next retry config; 0: start over from frame 0 (default: the expert's; id_tracker: docs/expert.md)",
    )  # fmt: skip
    col.add_argument(
        "--max-attempts", type=int, default=None, metavar="N",
        help="rollouts per episode at most, the first included; 0: one per expert config (default: the expert's)",
    )  # fmt: skip
    col.add_argument(
        "--clips", type=positive_int, default=None, metavar="N", help="only the first N clips (quick runs)"
    )
    col.add_argument(
        "--families", metavar="F1,F2", help="only clips of these families (quick runs of an expert change)"
    )
    col.add_argument(
        "--per-family", type=positive_int, metavar="N",
        help="only N clips of each family, spread evenly over it in library order",
    )  # fmt: skip
    col.add_argument("--split", choices=("train", "val", "test"), help="only clips of this split")
    col.add_argument(
        "--dagger-ckpt", action="append", metavar="PATH",
        help="DAgger round (repeatable, in order): one more episode per train clip, <clip>_d<j>, in which "
        "the policy of the j-th checkpoint drives segments of the rollout and the expert's action is "
        "recorded at every frame (docs/expert.md, DAgger data)",
    )  # fmt: skip
    col.add_argument(
        "--base", metavar="DIR",
        help="a finished collection of the same job with fewer DAgger rounds (e.g. the one without "
        "--dagger-ckpt): its episodes are hard-linked into --out, only the new rounds are collected",
    )  # fmt: skip
    col.add_argument("--dagger-method", default="mind", help="method of --dagger-ckpt (default mind)")
    col.add_argument(
        "--dagger-share", type=float, default=0.25, metavar="P",
        help="probability that the policy drives a segment (default 0.25)",
    )  # fmt: skip
    col.add_argument(
        "--dagger-segment", type=int, default=8, metavar="FRAMES", help="frames per segment (default 8)"
    )
    col.add_argument(
        "--dagger-attempts",
        type=int,
        default=4,
        metavar="N",
        help="rollouts per DAgger episode at most (default 4)",
    )
    col.add_argument(
        "--dagger-keep-prefix", type=int, default=0, metavar="FRAMES",
        help="keep a DAgger episode the expert cannot save up to FRAMES frames before its failure "
        "(its rows are DAgger labels too; kept if 32 rows or more remain); default 0: dropped",
    )  # fmt: skip
    col.add_argument(
        "--joins", type=int, default=0, metavar="K",
        help="K joined episodes per train clip, <clip>_j<k>: the clip, a transition and a clip of another "
        "family re-anchored where it ended, tracked clean (training windows in which the caption changes; "
        "docs/expert.md, Joined episodes); default 0",
    )  # fmt: skip
    col.add_argument(
        "--join-blend",
        type=int,
        default=15,
        metavar="FRAMES",
        help="frames of the pose transition between a joined episode's two clips (default 15)",
    )
    col.add_argument(
        "--noisy-train", type=int, default=0, metavar="K",
        help="K more noisy episodes per train clip, <clip>_n<k>, under --noise-train-std (recovery data under a "
        "larger noise; the val and test episodes stay those of --noise-std; docs/expert.md); default 0",
    )  # fmt: skip
    col.add_argument(
        "--noise-train-std",
        type=float,
        default=0.0,
        metavar="RAD",
        help="action noise std of the --noisy-train episodes (rad)",
    )
    col.add_argument(
        "--executor", choices=("local", "ray"), default="local",
        help="local: worker processes here (default); ray: actors on a Ray cluster (--ray-address or RAY_ADDRESS, "
        "else a local Ray instance); the dataset is the same",
    )  # fmt: skip
    col.add_argument("--ray-address", metavar="ADDR", help="Ray cluster to connect to (with --executor ray)")
    col.add_argument("--quiet", action="store_true", help="no progress bar")
    col.set_defaults(func=_main)
