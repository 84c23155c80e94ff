"""Where the procedural library's composition clips change behaviour, and the words for the
part after the change.

A composition family (``kind == "composition"`` in ``harness.motion.procedural.families``:
walk_then_wave, turn_then_walk, squat_then_jump) performs one behaviour of another family and
then a second one. Its captions describe both; a model that should follow a caption that
changes mid-episode (``harness generate --text A --text B --at S``) also needs windows in which
the part after the change is described alone. ``later_segments(family, params)`` gives, for a
clip's parameters (the library stores them, seed included), the frame where its second
behaviour begins and captions of that behaviour in the words of the family it belongs to,
written by that family's own caption templates (``Family.captions``) with the parameters the
composition used for it.

The boundary is read from the clip's own builder (rebuilt from its seed: the same timeline the
library realised), then mapped to frames through the library's tempo scaling
(``library.build_clip``); nothing is realised, so a clip costs about a millisecond. This module
lives outside ``procedural/``: the library's data hash does not change.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.motion.captions import mirror_caption
from harness.motion.clip import FPS
from harness.motion.library import MAX_SECONDS, MIN_SECONDS
from harness.motion.procedural.builder import Builder
from harness.motion.procedural.families import FAMILIES, TEMPO


@dataclass(frozen=True)
class Segment:
    """A part of a clip from frame ``start`` (clip frames, which are the episode's frames) to
    the clip's end, performing a behaviour of ``family``, described by ``captions``."""

    start: int
    family: str
    captions: tuple[str, ...]


def _walk_end(b: Builder) -> float:
    # walk_then_wave: every step is the walk's (the wave moves no foot); the last is its closing step
    return max(s.t_land for s in b.steps)


def _turn_end(b: Builder) -> float:
    # turn_then_walk: the turn on the spot is ``b.walk(0.9, 4, ...)``: 4 steps and a closing one
    return sorted(s.t_land for s in b.steps)[4]


def _squat_end(b: Builder) -> float:
    # squat_then_jump: the squat is the only crouch before the jumps (their crouch comes from the
    # flights, at plan time); it ends where the pelvis is back up after its lowest point
    low = int(np.argmin(b.pelvis_dz))
    up = np.flatnonzero(b.pelvis_dz[low:] > -1e-3)
    return float(b.t[low + int(up[0])]) if len(up) else float(b.t[-1])


_SPEED_OF_TEMPO = {"slow": "slow", "normal": "normal", "fast": "fast"}

#: composition -> (end of its first behaviour in builder seconds, the second behaviour's family,
#: that family's parameters from the composition's); each mirrors the composition's function
#: in families.py
COMPOSITIONS: dict[str, tuple[Callable[[Builder], float], str, Callable[[dict], dict]]] = {
    # _wave(b, side, end + 0.6, 3, "high"): three waves, hand high, at the clip's tempo
    "walk_then_wave": (_walk_end, "wave_one_hand",
                       lambda p: {"side": p["side"], "reps": 3, "height": "high", "tempo": p.get("tempo", "normal")}),
    # b.walk(end + 0.4, p["steps"], step_len=0.3): a straight walk of that many steps; walk_forward
    # has no tempo parameter, its speed words say the clip's tempo
    "turn_then_walk": (_turn_end, "walk_forward",
                       lambda p: {"speed": _SPEED_OF_TEMPO[p.get("tempo", "normal")], "steps": p["steps"]}),
    # b.jump(...) p["reps"] times with jump_in_place's flight for p["height"]
    "squat_then_jump": (_squat_end, "jump_in_place", lambda p: {"reps": p["reps"], "height": p["height"]}),
}  # fmt: skip


def time_factor(b: Builder, tempo: str) -> float:
    """``library.build_clip``'s tempo scaling of a clip's timeline (``Plan.time_scaled``: a
    builder time t lands at t x factor), clamped as there so the clip stays within the
    library's length bounds; it makes ``round((b.T - 1) x factor) + 1`` frames."""
    factor = TEMPO[tempo]
    if factor == 1.0:
        return 1.0
    dur = (b.T - 1) / FPS
    return min(factor, MAX_SECONDS / dur) if factor > 1 else max(factor, MIN_SECONDS / dur)


def later_segments(family: str, params: dict) -> list[Segment]:
    """The segments after the first of a clip of ``family`` with the library's ``params``
    (its grid values and ``seed``; ``mirrored`` swaps the captions' sides as the clip's own
    are); ``[]`` for a family that is not a composition."""
    if family not in COMPOSITIONS:
        return []
    if "seed" not in params:
        raise ValueError(f"later_segments: params of a {family} clip need its 'seed' (the library stores it)")
    end_of, then, then_params = COMPOSITIONS[family]
    b = FAMILIES[family].build(dict(params), np.random.default_rng(int(params["seed"])))
    start = int(round(end_of(b) * FPS * time_factor(b, params.get("tempo", "normal"))))
    seg_family = FAMILIES[then]
    seg_params = then_params(params)
    # every template of the later family once, with the library's subjects and tempo words
    rng = np.random.default_rng([int(params["seed"]) % (1 << 63), 17])
    captions = seg_family.captions(seg_params, rng, k=len(seg_family.templates(seg_params)))
    if params.get("mirrored", False):
        captions = [mirror_caption(c) for c in captions]
    return [Segment(start, then, tuple(captions))]


def library_segments(motions: str | Path) -> dict[str, list[Segment]]:
    """clip id -> later segments of every composition clip of the library at ``motions``
    (mirrors included when the library mirrors), read from its clip table."""
    import pandas as pd

    from harness.motion.clip import _mirror_id
    from harness.motion.store import TABLE_FILE, read_manifest

    manifest = read_manifest(motions)
    table = pd.read_parquet(Path(motions) / TABLE_FILE, columns=["clip_id", "family", "params"])
    out = {}
    for row in table[table["family"].isin(list(COMPOSITIONS))].itertuples(index=False):
        params = json.loads(row.params)
        out[row.clip_id] = later_segments(row.family, params)
        if manifest.get("mirror", False):
            out[_mirror_id(row.clip_id)] = later_segments(row.family, dict(params, mirrored=True))
    return out
