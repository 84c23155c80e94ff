"""``harness generate``: captions of one's own (and sequences of them) rolled out in physics
from the neutral pose, recorded, and judged by the evaluator when there is one.

A prompt is a caption, an episode length, and optional switches ``(at seconds, caption)``:
the caption in force changes at the first chunk boundary at or after that time, without
resetting the body (a method must be able to change its text mid-episode). Outputs in DIR:
the rollouts in the store format (``harness replay``, ``harness eval`` and ``harness render``
read them), ``rollouts.rrd`` (the body, the caption in force at each frame, the root's path,
falls) and ``summary.json``: per rollout and caption segment, whether and when it fell, and
the evaluator's judgement (``evaluators.judge``).
"""

from __future__ import annotations

import argparse
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.cli_args import add_device_argument, positive_int, print_json, torch_threads
from harness.io import write_json_atomic
from harness.snap import DEFAULT_SNAP, MODES

FPS = 30.0


@dataclass(frozen=True)
class Prompt:
    text: str
    seconds: float
    switches: tuple[tuple[float, str], ...] = ()


def make_prompt(texts: list[str], ats: list[float], seconds: float, where: str) -> Prompt:
    """``texts[0]`` from the start, ``texts[i]`` from ``ats[i - 1]`` seconds on."""
    if seconds <= 0:
        raise ValueError(f"{where}: --seconds {seconds} must be > 0")
    if not texts:
        raise ValueError(f"{where}: no caption (--text CAPTION)")
    if len(ats) != len(texts) - 1:
        raise ValueError(f"{where}: {len(texts)} captions need {len(texts) - 1} --at times (the first starts at 0), "
                         f"got {len(ats)}")  # fmt: skip
    from harness.text import check_caption  # torch and the backbones load only when captions are read

    texts = [check_caption(t, f"{where}, caption {i + 1}") for i, t in enumerate(texts)]
    previous = 0.0
    for i, at in enumerate(ats):
        if not previous < at < seconds:
            raise ValueError(f"{where}: --at {at:g} (caption {i + 2}) must be after {previous:g} s and before the "
                             f"episode's end at {seconds:g} s")  # fmt: skip
        previous = at
    return Prompt(texts[0], float(seconds), tuple(zip(map(float, ats), texts[1:], strict=True)))


def read_prompts(path: str | Path, seconds: float) -> list[Prompt]:
    """A text file (one caption per line; blank lines and ``#`` comments skipped) or a TOML
    file of ``[[prompt]]`` tables: ``text``, optional ``seconds`` and ``sequence = [{at = S,
    text = "..."}, ...]``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--texts {path}: no such file")
    if path.suffix == ".toml":
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"{path}: invalid TOML ({err})") from None
        entries = doc.get("prompt")
        if not isinstance(entries, list) or not entries:
            raise ValueError(f"{path}: expected [[prompt]] tables with a text each")
        out = []
        for i, e in enumerate(entries, start=1):
            where = f"{path}, prompt {i}"
            unknown = sorted(set(e) - {"text", "seconds", "sequence"})
            if unknown:
                raise ValueError(f"{where}: unknown field(s) {unknown}; known: text, seconds, sequence")
            seq = e.get("sequence", [])
            if not isinstance(seq, list) or not all(
                isinstance(s, dict) and {"at", "text"} <= set(s) for s in seq
            ):
                raise ValueError(f"{where}: sequence must be a list of {{at = SECONDS, text = CAPTION}}")
            out.append(make_prompt([e.get("text", "")] + [s["text"] for s in seq], [float(s["at"]) for s in seq],
                                   float(e.get("seconds", seconds)), where))  # fmt: skip
        return out
    lines = [
        (n, line.strip()) for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
    ]
    out = [
        make_prompt([text], [], seconds, f"{path}, line {n}")
        for n, text in lines
        if text and not text.startswith("#")
    ]
    if not out:
        raise ValueError(f"{path}: no caption in it")
    return out


@dataclass(frozen=True)
class GenerateOptions:
    prompts: tuple[Prompt, ...]
    method: str = "mind"
    ckpt: str | None = None
    evaluator: str | None = None
    no_evaluator: bool = False
    reps: int = 1
    seed: int = 0
    batch: int = 128
    out: str = "runs/generate"
    sampling: dict = field(default_factory=dict)
    progress: bool = True
    device: str = "cpu"  # harness.device: cpu | cuda | cuda:N | auto
    snap: str = DEFAULT_SNAP  # harness.snap: off | caption | family
    vocabulary: str | None = None  # default harness.snap.default_vocabulary()


def _segments(roll, frames: int) -> list[tuple[int, int, str]]:
    segs = roll.segments or [(0, roll.caption)]
    ends = [s for s, _ in segs[1:]] + [frames]
    return [(s, e, c) for (s, c), e in zip(segs, ends, strict=True)]


def run_generate(opts: GenerateOptions) -> dict:
    from harness import device

    with device.on(device.resolve(opts.device)):
        return _run_generate(opts)


def _run_generate(opts: GenerateOptions) -> dict:
    from evaluators.evaluator import Evaluator
    from evaluators.judge import Judge
    from harness.methods import capable
    from harness.provenance import provenance
    from harness.resolve import default_evaluator, resolve_policy
    from harness.rollout.loop import Item, rollout
    from harness.rollout.replay import log_rollout_set
    from harness.rollout.store import load_rollouts, write_rollouts
    from harness.snap import make_snapper

    t0 = time.perf_counter()
    if opts.reps < 1:
        raise ValueError(f"--reps must be >= 1, got {opts.reps}")
    resolved = resolve_policy(opts.method, opts.ckpt, opts.sampling)
    policy, ckpt = resolved.policy, resolved.checkpoint
    if any(p.switches for p in opts.prompts) and not capable(policy, "can_change_text"):
        raise ValueError(
            f"method {opts.method} cannot change its text mid-episode, so it cannot follow a caption sequence"
        )
    ev_dir = None if opts.no_evaluator else (Path(opts.evaluator) if opts.evaluator else default_evaluator())
    if ev_dir is not None and ev_dir.name == "evaluator.pt":
        ev_dir = ev_dir.parent
    snapper, vocab = make_snapper(opts.snap, opts.vocabulary, policy.checkpoint.get("data_hash"))
    typed = [[p.text, *(c for _, c in p.switches)] for p in opts.prompts]
    read = {s.typed: s for s in snapper(sorted({c for caps in typed for c in caps}))}
    items = [
        Item(
            read[p.text].text,
            int(round(p.seconds * FPS)) + 1,
            switches=tuple((int(round(at * FPS)), read[c].text) for at, c in p.switches),
        )
        for p in opts.prompts
    ]
    recorded = {"method": opts.method, "checkpoint": str(ckpt), "evaluator": str(ev_dir) if ev_dir else None,
                "snap": opts.snap, "vocabulary": vocab,
                "reps": opts.reps, "seed": opts.seed, "batch": opts.batch, "sampling": opts.sampling,
                "prompts": [{"text": p.text, "seconds": p.seconds, "switches": [list(s) for s in p.switches]}
                            for p in opts.prompts]}  # fmt: skip
    prov = provenance(recorded, policy.checkpoint.get("data_hash"), opts.seed)
    rolls = rollout(
        policy, [items] * opts.reps, batch=opts.batch, seed=opts.seed, group="main", progress=opts.progress
    )
    out = Path(opts.out)
    write_rollouts(out, rolls, {"method": opts.method, "label": resolved.label, "checkpoint": str(ckpt),
                                "generated": True, "config": policy.checkpoint.get("config"),
                                "data_hash": policy.checkpoint.get("data_hash"), "sampling": dict(policy.options),
                                "provenance": prov})  # fmt: skip
    judge = None
    if ev_dir is not None:
        judge = Judge(Evaluator.load(ev_dir))
    rows, seg_states, seg_caps, shown = [], [], [], {}
    for r in rolls:
        frames = len(r.states)
        segs, display = [], []
        # the segments in order are the prompt's captions as typed (a switch past the end never comes)
        for (start, end, _), caption in zip(_segments(r, frames), typed[r.item], strict=False):
            fell = r.fallen and start <= r.fall_frame < end
            seg = {"caption": caption, "start_s": round(start / FPS, 3), "end_s": round(end / FPS, 3),
                   "fallen": bool(fell), "fall_time_s": round(r.fall_frame / FPS, 3) if fell else None}  # fmt: skip
            if opts.snap != "off":
                said = read[caption]
                seg.update(read_as=said.text, similarity=round(said.similarity, 4))
                display.append(
                    (start, caption if said.text == caption else f"{caption}  (read as: {said.text})")
                )
            segs.append(seg)
            seg_states.append(r.states[start:end])
            seg_caps.append(caption)
        if display:
            shown[f"main_{r.rep:03d}_{r.item:05d}"] = display
        rows.append({"rep": r.rep, "prompt": r.item, "fallen": r.fallen,
                     "fall_time_s": round(r.fall_frame / FPS, 3) if r.fallen else None, "segments": segs})  # fmt: skip
    if judge is not None:
        verdicts = iter(judge(seg_states, seg_caps))
        for row in rows:
            for seg in row["segments"]:
                seg["judgement"] = next(verdicts)
    rs = load_rollouts(out)
    segments = shown or {
        f"main_{r.rep:03d}_{r.item:05d}": r.segments for r in rolls if r.segments and len(r.segments) > 1
    }
    rrd = log_rollout_set(
        rs, out / "rollouts.rrd", limit=len(rolls), rep=None, segments=segments, root_path=True
    )
    summary = {
        "method": opts.method, "checkpoint": str(ckpt), "sampling": dict(policy.options),
        "snap": opts.snap, "vocabulary": vocab,
        "evaluator": str(ev_dir) if ev_dir else None, "judged": judge is not None,
        "rollouts": rows, "fall_rate": float(np.mean([r["fallen"] for r in rows])), "rrd": str(rrd),
        "wall_seconds": time.perf_counter() - t0, "provenance": prov,
    }  # fmt: skip
    write_json_atomic(out / "summary.json", summary)
    return summary


def _main(args: argparse.Namespace) -> int:
    from harness.resolve import sampling_given

    torch_threads()
    if args.interactive:
        from harness.interactive import run_interactive

        if args.texts or args.at:
            raise ValueError(
                "--interactive takes captions as you type them (one --text to start with at most)"
            )
        return run_interactive(args)
    if args.texts and args.text:
        raise ValueError("give captions with --text or --texts FILE, not both")
    if args.texts:
        prompts = read_prompts(args.texts, args.seconds)
    else:
        prompts = [make_prompt(args.text or [], args.at or [], args.seconds, "the command line")]
    sampling = sampling_given(args)
    opts = GenerateOptions(tuple(prompts), args.method, args.ckpt, args.evaluator, args.no_evaluator, args.reps,
                           args.seed, args.batch, args.out, sampling, not args.quiet, args.device, args.snap,
                           args.vocabulary)  # fmt: skip
    summary = run_generate(opts)
    if not summary["judged"]:
        print("no evaluator: rolled out without judgement (train one with `harness train-evaluator`)")
    print_json(summary, ("method", "sampling", "fall_rate", "rollouts", "rrd", "wall_seconds"))
    return 0


def add_parser(sub, argv: list[str] | None = None) -> None:
    from harness.methods import method_help
    from harness.resolve import add_sampling_flags

    p = sub.add_parser(
        "generate",
        help="roll out captions of your own (or caption sequences) from the neutral pose, recorded and judged",
        description="Roll out --text CAPTION (repeat --text with --at SECONDS for a sequence: each later caption "
        "takes over at the first chunk boundary after its time, the body is not reset) or every prompt of "
        "--texts FILE, from the neutral pose in physics. Writes DIR/rollouts.rrd (body, caption in force, root "
        "path, falls), the rollouts in the store format, and DIR/summary.json: per rollout and caption "
        "segment, falls and, with an evaluator, the rank of its caption among the test captions and the "
        "nearest Phys-GT families of its motion. --interactive: a live session, one caption typed at a time.",
    )  # fmt: skip
    p.add_argument("--method", default="mind", help=method_help())
    p.add_argument(
        "--ckpt", metavar="PATH", help="checkpoint (default runs/<method>/cpu, else the shipped one)"
    )
    p.add_argument("--text", action="append", metavar="CAPTION", help="a caption (repeatable: a sequence)")
    p.add_argument("--at", action="append", type=float, metavar="SECONDS",
                   help="when the next --text takes over (one per --text after the first, increasing)")  # fmt: skip
    p.add_argument("--texts", metavar="FILE", help="captions, one per line, or TOML [[prompt]] tables")
    p.add_argument("--seconds", type=float, default=6.0, help="episode length in seconds (default 6)")
    p.add_argument("--reps", type=positive_int, default=1, help="rollouts per prompt (default 1)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--batch", type=positive_int, default=128, help="parallel environments (default 128)")
    p.add_argument(
        "--evaluator",
        metavar="DIR",
        help="evaluator for the judgement (default runs/evaluator or the shipped one)",
    )
    p.add_argument("--no-evaluator", action="store_true", help="no judgement")
    p.add_argument("--snap", choices=MODES, default=DEFAULT_SNAP,
                   help="read each caption as the nearest training caption before the method sees it: off | caption "
                   "(the nearest caption) | family (the nearest family's nearest caption); default %(default)s, "
                   "chosen on val phrasings (docs/generate.md)")  # fmt: skip
    p.add_argument("--vocabulary", metavar="FILE",
                   help="the training captions to snap to (default runs/vocabulary.npz, made by `harness vocabulary`)")  # fmt: skip
    p.add_argument(
        "--out", default="runs/generate", metavar="DIR", help="output directory (default runs/generate)"
    )
    p.add_argument("--interactive", action="store_true", help="a live session: type captions, watch in rerun")
    p.add_argument(
        "--port", type=positive_int, default=9876, help="--interactive: the rerun port (default 9876)"
    )
    p.add_argument(
        "--no-viewer", action="store_true", help="--interactive: serve the stream, do not spawn a viewer"
    )
    add_device_argument(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_sampling_flags(p, argv)
    p.set_defaults(func=_main)
