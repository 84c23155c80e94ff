"""Pushes: random horizontal shoves during a rollout, identical for every method.

``harness run --perturb SPEC`` makes the rollout loop push every episode at random times in
random horizontal directions. SPEC is a short string or a JSON object:

    push:dv=0.5,every=2        {"kind": "push", "dv": 0.5, "every": 2}

* ``dv`` (m/s, > 0, required): the size of each push, a change of the root's horizontal
  linear velocity;
* ``every`` (s, > 0, default 2): one push in every window of this length, at a uniformly
  random frame of the window (the first window starts at frame 1).

What a push is, physically: between two control steps the free joint's linear velocity
(``qvel[0:2]``) gets ``dv * (cos a, sin a)`` added, the joint velocities unchanged, so every body
of the humanoid gains the same horizontal velocity ``dv``: an instantaneous impulse of
``M * dv`` through the centre of mass (63.3 kg x 0.5 m/s = 31.6 N s for ``dv = 0.5``), no
angular momentum added. It is applied by ``HumanoidEnv.snapshot`` / ``restore`` (both
backends), so the envs that are not pushed go on bit for bit as if nothing happened.

The schedule of an episode (frames and directions) is drawn from (run seed, group, rep, item)
alone: the same seed pushes the same episode the same way for every method, whatever the
batch size or the order of the batches. The state recorded at a push frame is the pushed one
(same pose, new velocity), which is the state the policy sees next, as do the qpos / qvel a
policy with ``needs_sim_state`` gets.
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import asdict, dataclass

import numpy as np

from harness.motion.clip import FPS

KINDS = ("push",)


@dataclass(frozen=True)
class Push:
    """One push of an episode: at frame ``frame`` (after its state is computed, before the next
    step), the root's horizontal velocity changes by ``dv * (dx, dy)``."""

    frame: int
    dx: float
    dy: float

    @property
    def angle_deg(self) -> float:
        return math.degrees(math.atan2(self.dy, self.dx))


@dataclass(frozen=True)
class PushSpec:
    """Random horizontal pushes of size ``dv`` (m/s), one in every ``every`` seconds."""

    dv: float
    every: float = 2.0
    kind: str = "push"

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"push field kind {self.kind!r}: one of {', '.join(KINDS)}")
        for name in ("dv", "every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"push field {name}: a finite number, got {value!r}")
            if value <= 0:
                raise ValueError(f"push field {name}: must be > 0, got {value!r}")
        object.__setattr__(self, "dv", float(self.dv))
        object.__setattr__(self, "every", float(self.every))

    def to_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        return f"push:dv={self.dv:g},every={self.every:g}"

    @property
    def window(self) -> int:
        """Frames per window (at least 1)."""
        return max(1, round(self.every * FPS))

    def schedule(self, frames: int, seed: int, rep: int, item: int, group: str = "main") -> list[Push]:
        """The pushes of the episode (group, rep, item) of a run with ``seed``, ``frames`` long:
        one per window of ``window`` frames at a random frame of it, those before ``frames``."""
        rng = np.random.default_rng(
            [int(seed) & 0xFFFFFFFF, 13, zlib.crc32(group.encode()), int(rep), int(item)]
        )
        w = self.window
        pushes = []
        for k in range(max(0, math.ceil((frames - 1) / w))):
            frame = k * w + 1 + int(rng.integers(w))
            a = float(rng.uniform(0.0, 2.0 * math.pi))
            if frame < frames:
                pushes.append(Push(frame, math.cos(a), math.sin(a)))
        return pushes


def parse_perturb(text: str | dict | PushSpec | None) -> PushSpec | None:
    """``push:dv=0.5,every=2``, its JSON form, a dict or a PushSpec -> PushSpec (None: None).
    A bad spec raises ValueError naming the field."""
    if text is None or isinstance(text, PushSpec):
        return text
    if isinstance(text, dict):
        fields = dict(text)
    else:
        text = text.strip()
        if text.startswith("{"):
            try:
                fields = json.loads(text)
            except json.JSONDecodeError as err:
                raise ValueError(f"--perturb {text!r}: invalid JSON ({err})") from None
            if not isinstance(fields, dict):
                raise ValueError(f"--perturb {text!r}: a JSON object of fields")
        else:
            kind, _, rest = text.partition(":")
            fields = {"kind": kind.strip()}
            for part in filter(None, (p.strip() for p in rest.split(","))):
                key, eq, value = part.partition("=")
                key = key.strip()
                if not eq:
                    raise ValueError(f"--perturb {text!r}: field {key!r} needs a value (name=value)")
                try:
                    fields[key] = float(value)
                except ValueError:
                    raise ValueError(
                        f"--perturb {text!r}: field {key}: a number, got {value.strip()!r}"
                    ) from None
    fields.setdefault("kind", "push")
    known = ("kind", "dv", "every")
    unknown = sorted(set(fields) - set(known))
    if unknown:
        raise ValueError(f"--perturb: unknown field(s) {', '.join(unknown)}; known: {', '.join(known)}")
    if "dv" not in fields:
        raise ValueError("--perturb: field dv (the push size, m/s) is required, e.g. push:dv=0.5,every=2")
    return PushSpec(**fields)


def apply_pushes(env, pushes: list[tuple[int, Push]], dv: float) -> np.ndarray:
    """Push envs ``[(env index, push), ...]`` now: their root's horizontal velocity changes by
    ``dv`` in the push's direction, the other envs untouched (their solver warm start kept, so
    they go on bit for bit). Frozen (unstable) envs stay frozen. Returns the (B, 358) states."""
    snap = env.snapshot()
    nq = env.model.nq
    for k, p in pushes:
        snap[k, nq] += dv * p.dx
        snap[k, nq + 1] += dv * p.dy
    frozen = np.array(env.unstable, copy=True)
    states = env.restore(snap)
    env.unstable[:] = frozen
    return states
