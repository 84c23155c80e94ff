"""``harness generate --interactive``: one episode kept running while you type captions.

Every line typed becomes the caption in force at the next chunk boundary (the body is not
reset); ``reset`` starts again from the neutral pose; ``quit`` (or the end of the input)
saves and ends. The episode runs in real time when the policy is fast enough, otherwise as
fast as it can, and says so. It streams to a rerun viewer: spawned when a display is
available, otherwise served at an address printed at the start; it is always saved to
``OUT/interactive.rrd`` as well. ``OUT/session.json`` lists each caption, when it was typed
and the latency from the typed line to the first action computed under it.
"""

from __future__ import annotations

import argparse
import os
import queue
import sys
import threading
import time
from pathlib import Path

import numpy as np

from harness.io import write_json_atomic

FPS = 30.0


def _reader(lines: queue.Queue) -> None:
    for line in sys.stdin:
        lines.put((time.perf_counter(), line.strip()))
    lines.put((time.perf_counter(), "quit"))


def _stream(out: Path, port: int, viewer: bool):
    """A recording streamed to a viewer (spawned) or served on ``port``, and saved to a file."""
    import rerun as rr

    rec = rr.RecordingStream("harness-generate")
    path = out / "interactive.rrd"
    if viewer:
        rr.spawn(port=port, connect=False, recording=rec)
        rr.set_sinks(
            rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"), rr.FileSink(str(path)), recording=rec
        )
        where = "a rerun viewer (spawned)"
    else:
        rr.set_sinks(rr.GrpcServerSink(port=port), rr.FileSink(str(path)), recording=rec)
        where = f"rerun --connect rerun+http://127.0.0.1:{port}/proxy"
    return rec, path, where


def run_interactive(args: argparse.Namespace) -> int:
    from harness import device

    with device.on(device.resolve(args.device)):
        return _run_interactive(args)


def _run_interactive(args: argparse.Namespace) -> int:
    import rerun as rr
    import torch

    from harness.methods import capable
    from harness.resolve import resolve_policy, sampling_given
    from harness.rollout.loop import act
    from harness.sim.env import HumanoidEnv
    from harness.sim.skeleton import BODY_NAMES
    from harness.snap import make_snapper
    from harness.text import check_caption
    from harness.viz.rerun_log import _log_geoms

    resolved = resolve_policy(args.method, args.ckpt, sampling_given(args))
    policy, ckpt = resolved.policy, resolved.checkpoint
    if not capable(policy, "can_change_text"):
        raise ValueError(
            f"method {args.method} cannot change its text mid-episode, so it cannot run interactively"
        )
    snapper, _ = make_snapper(args.snap, args.vocabulary, policy.checkpoint.get("data_hash"))

    def read(text: str) -> str:
        s = snapper([text])[0]
        if s.text != s.typed:
            print(f"read as: {s.text!r} (similarity {s.similarity:.2f})", flush=True)
        return s.text

    typed = check_caption(args.text[0] if args.text else "a person stands still", "the first caption")
    caption = read(typed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    viewer = bool(os.environ.get("DISPLAY")) and not args.no_viewer
    rec, rrd, where = _stream(out, args.port, viewer)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/floor", rr.Boxes3D(half_sizes=[[20, 20, 0.005]], centers=[[0, 0, -0.005]], colors=[(128, 128, 128)]),
            static=True)  # fmt: skip
    _log_geoms(rec, "world/env_0")
    env = HumanoidEnv(1)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_reader, args=(lines,), daemon=True).start()
    print(f"streaming to {where}; saving to {rrd}", flush=True)
    print("type a caption (or: reset, quit)", flush=True)
    log: list[dict] = []
    frame, started, slow_said = 0, time.perf_counter(), False
    pending: tuple[float, str, str] | None = None  # (typed at, typed, read as)

    def start(text: str) -> np.ndarray:
        s0 = env.reset()
        with torch.inference_mode():
            policy.begin([text], s0, args.seed)
        rec.log("world/env_0/caption", rr.TextDocument(text))
        return np.repeat(s0[:, None], policy.history, axis=1)

    hist = start(caption)
    while True:
        while not lines.empty():
            typed_at, text = lines.get()
            if text == "quit":
                pending = None
                break
            if text == "reset":
                hist = start(caption)
                print("reset to the neutral pose", flush=True)
                continue
            if text:
                try:
                    checked = check_caption(text, "the typed caption")
                    pending = (typed_at, checked, read(checked))
                except ValueError as err:
                    print(f"ignored: {err}", flush=True)
        else:
            text = None
        if text == "quit":
            break
        applied = None
        if pending is not None:
            typed, caption = pending[1:]
            with torch.inference_mode():
                policy.change_text([caption], np.ones(1, bool))
            rec.set_time("frame", sequence=frame)
            rec.log("world/env_0/caption", rr.TextDocument(caption))
            applied, pending = pending, None
        t_act = time.perf_counter()
        with torch.inference_mode():
            actions = act(policy, hist, env)
        if applied is not None:
            latency = (time.perf_counter() - applied[0]) * 1000
            log.append({"caption": typed, "read_as": caption, "frame": frame, "latency_ms": round(latency, 1),
                        "act_ms": round((time.perf_counter() - t_act) * 1000, 1)})  # fmt: skip
            print(f"now: {typed!r} (first action {latency:.0f} ms after it was typed)", flush=True)
        for j in range(actions.shape[1]):
            step = env.step(actions[:, j])
            hist = np.concatenate([hist[:, 1:], step.states[:, None]], axis=1)
            frame += 1
            rec.set_time("frame", sequence=frame)
            pos, quat = env.body_positions()[0], env.body_quaternions()[0]
            for b, name in enumerate(BODY_NAMES):
                rec.log(
                    f"world/env_0/bodies/{name}",
                    rr.Transform3D(translation=pos[b], quaternion=quat[b, [1, 2, 3, 0]]),
                )
            if step.fallen[0]:
                rec.log("world/env_0/fall", rr.TextLog(f"fallen at frame {frame}", level="WARN"))
        ahead = started + frame / FPS - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -1.0 and not slow_said:
            rate = frame / FPS / (time.perf_counter() - started)
            print(f"slower than real time ({rate:.2f}x): running as fast as it can", flush=True)
            slow_said = True
    rec.flush()
    rr.disconnect(recording=rec)
    session = {"method": args.method, "checkpoint": str(ckpt), "snap": args.snap, "frames": frame, "seconds": round(frame / FPS, 2),
               "wall_seconds": round(time.perf_counter() - started, 2), "captions": log, "rrd": str(rrd)}  # fmt: skip
    write_json_atomic(out / "session.json", session)
    print(f"saved {rrd} and {out / 'session.json'}", flush=True)
    return 0
