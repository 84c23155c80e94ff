"""The behaviour families of the procedural library: parameters, motion, captions.

Each family is a function ``(params, rng) -> Builder`` registered with its parameter
grid (every combination of the listed values is one *parameter combination*) and a
caption function giving several HumanML3D-style paraphrases. Parameters change both
the motion and the words. ``side`` always names the body side the caption names.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from harness.motion.captions import number_word, times_word
from harness.motion.procedural.builder import Builder, direction, lateral, slerp_dirs
from harness.motion.procedural.rig import unit

SUBJECTS = ["a person", "a person", "someone", "a man", "a woman", "the person", "a human", "somebody"]


@dataclass(frozen=True)
class Family:
    name: str
    kind: str  # "locomotion" | "in_place" | "composition"
    grid: dict[str, tuple]
    build: Callable[[dict, np.random.Generator], Builder]
    templates: Callable[[dict], list[str]]

    def combinations(self) -> list[dict]:
        keys = list(self.grid)
        return [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*self.grid.values())]

    def captions(self, params: dict, rng: np.random.Generator, k: int = 3) -> list[str]:
        """``k`` distinct paraphrases, each with a randomly chosen subject (and tempo words)."""
        pool = self.templates(params)
        idx = rng.choice(len(pool), size=min(k, len(pool)), replace=False)
        out = []
        tempo = TEMPO_WORDS.get(params.get("tempo", "normal"), [])
        for j, i in enumerate(idx):
            subject = SUBJECTS[rng.integers(len(SUBJECTS))]
            text = pool[i].format(s=subject)
            if tempo:
                text += tempo[(j + int(rng.integers(len(tempo)))) % len(tempo)]
            out.append(text[0].upper() + text[1:] if rng.random() < 0.3 else text)
        return out


#: Families whose motion has no flight phase get a tempo parameter: the whole plan is
#: performed slower or faster (``Plan.time_scaled``), and the captions say so.
TEMPO = {"slow": 1.35, "normal": 1.0, "fast": 0.75}
TEMPO_WORDS = {
    "slow": [" slowly", " at a slow pace", ", moving slowly", " in a slow and controlled way"],
    "fast": [" quickly", " rapidly", ", moving fast", " at a brisk pace"],
}


FAMILIES: dict[str, Family] = {}


def family(
    name: str, kind: str, grid: dict[str, tuple], templates: Callable[[dict], list[str]], tempo: bool = True
):
    """Register a family; ``tempo`` adds the tempo parameter (slow / normal / fast)."""

    def register(fn):
        full = dict(grid, tempo=tuple(TEMPO)) if tempo else grid
        FAMILIES[name] = Family(name, kind, full, fn, templates)
        return fn

    return register


def _other(side: str) -> str:
    return "R" if side == "L" else "L"


def _word(side: str) -> str:
    return "left" if side == "L" else "right"


# ====================================================================== locomotion
_SPEED = {"slow": (0.24, 0.6, 0.25), "normal": (0.3, 0.5, 0.2), "fast": (0.36, 0.45, 0.15)}
_SPEED_WORDS = {"slow": ["slowly", "at a slow pace", "leisurely"], "normal": ["", "at a normal pace", "steadily"],
                "fast": ["quickly", "briskly", "at a fast pace"]}  # fmt: skip


def _walk_dur(n, speed):
    _, sw, ds = _SPEED[speed]
    return 0.9 + (n + 1) * (sw + ds) + 1.0


def _sp(p, i):
    w = _SPEED_WORDS[p["speed"]][i % 3]
    return f" {w}" if w else ""


@family("walk_forward", "locomotion", {"speed": ("slow", "normal", "fast"), "steps": (4, 6, 8)},
        lambda p: [
            "{s} walks forward" + _sp(p, 0) + f" for {number_word(p['steps'])} steps",
            "{s} walks straight ahead" + _sp(p, 1),
            "{s} takes " + number_word(p["steps"]) + " steps forward" + _sp(p, 2),
            "{s} moves forward" + _sp(p, 0) + " in a straight line",
            "walking forward" + _sp(p, 1) + ", {s} covers a short distance",
            "{s} strolls ahead" + _sp(p, 2) + " and stops",
        ], tempo=False)  # fmt: skip
def walk_forward(p, rng):
    step, sw, ds = _SPEED[p["speed"]]
    b = Builder(_walk_dur(p["steps"], p["speed"]), rng)
    b.walk(0.9, p["steps"], step_len=step * b.jitter(0.08), t_swing=sw, t_ds=ds, first=rng.choice(["L", "R"]))
    return b


@family("walk_backward", "locomotion", {"speed": ("slow", "normal"), "steps": (3, 4, 6)},
        lambda p: [
            "{s} walks backward" + _sp(p, 0),
            "{s} takes " + number_word(p["steps"]) + " steps backwards",
            "{s} steps back" + _sp(p, 1) + " several times",
            "{s} moves backwards" + _sp(p, 2) + " while facing forward",
            "{s} retreats by walking backward",
        ], tempo=False)  # fmt: skip
def walk_backward(p, rng):
    step, sw, ds = _SPEED[p["speed"]]
    b = Builder(_walk_dur(p["steps"], p["speed"]) + 0.3, rng)
    b.walk(0.9, p["steps"], step_len=-0.2 * b.jitter(0.08), t_swing=sw + 0.1, t_ds=ds, height=0.05)
    return b


_TURN_WORDS = {45: "slightly", 90: "", 180: "all the way around"}


@family("walk_turn", "locomotion", {"side": ("L", "R"), "angle": (45, 90, 180)},
        lambda p: [
            "{s} walks forward and turns " + _word(p["side"]),
            "{s} walks in a curve to the " + _word(p["side"]),
            ("{s} walks in a half circle to the " + _word(p["side"])) if p["angle"] == 180
            else ("{s} walks and gradually bends " + _word(p["side"]) + f" by about {p['angle']} degrees"),
            "{s} curves " + _word(p["side"]) + " while walking",
            "{s} walks, veering to the " + _word(p["side"]),
            "walking along an arc, {s} heads " + _word(p["side"]),
        ])  # fmt: skip
def walk_turn(p, rng):
    n = 6 if p["angle"] < 180 else 8
    sign = 1.0 if p["side"] == "L" else -1.0
    b = Builder(_walk_dur(n, "normal"), rng)
    b.walk(
        0.9,
        n,
        step_len=0.26,
        turn=sign * np.radians(p["angle"]) / n * b.jitter(0.05),
        first=_other(p["side"]),
    )
    return b


@family("turn_in_place", "locomotion", {"side": ("L", "R"), "angle": (90, 180)},
        lambda p: [
            "{s} turns to the " + _word(p["side"]) + (" and faces the other way" if p["angle"] == 180 else ""),
            "{s} turns around" if p["angle"] == 180 else "{s} turns " + _word(p["side"]) + " on the spot",
            "{s} rotates " + ("half a turn" if p["angle"] == 180 else "a quarter turn") + " to the " + _word(p["side"]),
            "standing in place, {s} pivots " + _word(p["side"]),
            "{s} shuffles their feet to turn " + _word(p["side"]),
        ])  # fmt: skip
def turn_in_place(p, rng):
    n = 3 if p["angle"] == 90 else 5
    sign = 1.0 if p["side"] == "L" else -1.0
    b = Builder(0.9 + (n + 1) * 0.75 + 1.0, rng)
    b.walk(
        0.9, n, step_len=0.0, turn=sign * np.radians(p["angle"]) / n, t_swing=0.5, t_ds=0.25, first=p["side"]
    )
    return b


@family("side_step", "locomotion", {"side": ("L", "R"), "steps": (2, 3, 4)},
        lambda p: [
            "{s} side steps to the " + _word(p["side"]),
            "{s} steps sideways to their " + _word(p["side"]) + " " + times_word(p["steps"]),
            "{s} shuffles to the " + _word(p["side"]),
            "{s} moves " + _word(p["side"]) + " with " + number_word(p["steps"]) + " side steps",
            "{s} takes small steps to the " + _word(p["side"]) + " without turning",
        ])  # fmt: skip
def side_step(p, rng):
    b = Builder(0.9 + p["steps"] * 1.5 + 1.0, rng)
    b.side_steps(0.9, p["steps"], dist=0.2 * b.jitter(0.1), side=p["side"])
    return b


@family("march_in_place", "locomotion", {"steps": (4, 6, 8), "knees": ("low", "high")},
        lambda p: [
            "{s} marches in place" + (" lifting their knees high" if p["knees"] == "high" else ""),
            "{s} steps on the spot " + number_word(p["steps"]) + " times",
            "{s} walks in place" + (" with high knees" if p["knees"] == "high" else ""),
            "{s} stomps their feet alternately without moving",
            "{s} marches on the spot, raising " + ("the knees up high" if p["knees"] == "high" else "each foot a little"),
        ])  # fmt: skip
def march_in_place(p, rng):
    b = Builder(0.9 + p["steps"] * 0.7 + 1.0, rng)
    b.step_in_place(0.9, p["steps"], height=(0.2 if p["knees"] == "high" else 0.1) * b.jitter(0.1))
    return b


@family("jog", "locomotion", {"mode": ("forward", "in_place"), "steps": (6, 8, 10)},
        lambda p: [
            "{s} jogs forward" if p["mode"] == "forward" else "{s} jogs in place",
            "{s} runs slowly" + (" ahead" if p["mode"] == "forward" else " on the spot"),
            "{s} does a light jog" + (" forward" if p["mode"] == "forward" else " without going anywhere"),
            "{s} jogs for " + number_word(p["steps"]) + " strides",
            "jogging" + (" forward" if p["mode"] == "forward" else " in place") + ", {s} bounces lightly",
        ], tempo=False)  # fmt: skip
def jog(p, rng):
    b = Builder(1.0 + p["steps"] * 0.4 + 1.4, rng)
    b.jog(1.0, p["steps"], stride=0.25 * b.jitter(0.1) if p["mode"] == "forward" else 0.0)
    return b


@family("jump_in_place", "locomotion", {"reps": (1, 2, 3), "height": ("low", "high")},
        lambda p: [
            "{s} jumps in place " + times_word(p["reps"]),
            "{s} jumps " + ("high " if p["height"] == "high" else "a little ") + "up and down" + (" once" if p["reps"] == 1 else " " + times_word(p["reps"])),
            "{s} hops with both feet " + times_word(p["reps"]),
            "{s} bends their knees and jumps straight up" + ("" if p["reps"] == 1 else ", " + times_word(p["reps"])),
            "{s} does " + number_word(p["reps"]) + (" big" if p["height"] == "high" else " small") + " vertical jump" + ("s" if p["reps"] > 1 else ""),
        ], tempo=False)  # fmt: skip
def jump_in_place(p, rng):
    b = Builder(1.4 + p["reps"] * 1.6 + 1.0, rng)
    flight = 0.32 if p["height"] == "high" else 0.24
    for k in range(p["reps"]):
        b.jump(1.4 + k * 1.6, flight * b.jitter(0.06))
    return b


_JUMP_DIST = {"short": 0.2, "medium": 0.275, "far": 0.35}  # m per jump
_JUMP_DIST_WORDS = {"short": ("a little", "small"), "medium": ("a fair distance", "medium"),
                    "far": ("a long way", "long")}  # fmt: skip


@family("jump_forward", "locomotion", {"reps": (1, 2), "dist": ("short", "medium", "far")},
        lambda p: [
            "{s} jumps forward" + ("" if p["reps"] == 1 else " " + times_word(p["reps"])),
            "{s} leaps ahead " + _JUMP_DIST_WORDS[p["dist"]][0] + " with both feet",
            "{s} does a " + _JUMP_DIST_WORDS[p["dist"]][1] + " forward jump" + ("" if p["reps"] == 1 else " twice"),
            "{s} jumps forwards " + times_word(p["reps"]) + ", landing on both feet",
            "with both feet together, {s} jumps to the front",
        ], tempo=False)  # fmt: skip
def jump_forward(p, rng):
    b = Builder(1.4 + p["reps"] * 1.7 + 1.0, rng)
    d = _JUMP_DIST[p["dist"]] * b.jitter(0.08)
    for k in range(p["reps"]):
        b.jump(1.4 + k * 1.7, 0.3, forward=d)
    return b


@family("hop_one_foot", "locomotion", {"side": ("L", "R"), "reps": (2, 3, 4, 5, 6)},
        lambda p: [
            "{s} hops on their " + _word(p["side"]) + " foot " + times_word(p["reps"]),
            "{s} hops on the " + _word(p["side"]) + " leg",
            "standing on one leg, {s} hops " + times_word(p["reps"]),
            "{s} lifts their " + _word(_other(p["side"])) + " foot and hops on the " + _word(p["side"]) + " one",
            "{s} jumps on one foot, the " + _word(p["side"]) + ", " + times_word(p["reps"]),
        ], tempo=False)  # fmt: skip
def hop_one_foot(p, rng):
    stance, free = p["side"], _other(p["side"])
    start, period = 1.6, 0.6
    end = start + p["reps"] * period
    b = Builder(end + 1.8, rng)
    b.lift_foot(free, 0.9, end + 0.8, via=(-0.12, 0.0, 0.18), rise=0.5, pitch=0.6)
    for k in range(p["reps"]):
        b.hop(stance, start + k * period, 0.2)
    b.flight_crouch = 0.06
    for s in ("L", "R"):
        b.set_arm(s, 0.7, end + 1.0, lateral(s, 10, -45), lateral(s, 10, -45))
    return b


# ====================================================================== in place
_HEIGHT = {"high": 35.0, "low": 5.0}


def _wave(b: Builder, side: str, t0: float, reps: int, height: str, period: float = 0.55) -> float:
    """Upper arm out in front of the shoulder, forearm up, the hand swinging sideways
    (the forward wave keeps the shoulder hinges away from gimbal lock, see arm_angles)."""
    raise_t, t_end = 0.6, t0 + 0.6 + reps * period
    sign = 1.0 if side == "L" else -1.0
    up = direction(sign * 40.0, _HEIGHT[height])
    phi = np.radians(12.0) + np.radians(22.0) * b.osc(t0 + raise_t, t_end, reps)
    fore = np.stack([np.full_like(phi, 0.25), sign * np.sin(phi), np.cos(phi)], -1)
    b.set_arm(side, t0, t_end + 0.6, up, fore, rise=raise_t)
    return t_end + 0.6


@family("wave_one_hand", "in_place", {"side": ("L", "R"), "reps": (2, 3, 4), "height": ("high", "low")},
        lambda p: [
            "{s} waves their " + _word(p["side"]) + " hand " + times_word(p["reps"]),
            "{s} raises the " + _word(p["side"]) + " arm and waves" + (" high above the head" if p["height"] == "high" else ""),
            "{s} waves hello with the " + _word(p["side"]) + " hand",
            "{s} greets someone by waving " + _word(p["side"]) + "-handed",
            "{s} lifts their " + _word(p["side"]) + " hand " + ("up high" if p["height"] == "high" else "to shoulder height") + " and waves",
            "with the " + _word(p["side"]) + " hand, {s} waves goodbye",
        ])  # fmt: skip
def wave_one_hand(p, rng):
    b = Builder(0.6 + 1.2 + p["reps"] * 0.55 + 0.8, rng)
    _wave(b, p["side"], 0.5, p["reps"], p["height"], period=0.55 * b.jitter(0.1))
    return b


@family("wave_both_hands", "in_place", {"reps": (2, 3, 4), "height": ("high", "low")},
        lambda p: [
            "{s} waves both hands " + times_word(p["reps"]),
            "{s} raises both arms and waves" + (" above their head" if p["height"] == "high" else ""),
            "{s} waves with both hands excitedly",
            "{s} lifts two hands and waves them side to side",
            "using both arms, {s} waves hello",
        ])  # fmt: skip
def wave_both_hands(p, rng):
    b = Builder(0.6 + 1.2 + p["reps"] * 0.55 + 0.8, rng)
    period = 0.55 * b.jitter(0.1)
    for s in ("L", "R"):
        _wave(b, s, 0.5, p["reps"], p["height"], period)
    return b


_RAISE = {"forward": (0.0, 0.0), "sideways": (90.0, 0.0), "up": (80.0, 82.0)}


def _raise_dir(side, how):
    az, el = _RAISE[how]
    return lateral(side, 90.0 - az, el)


@family("raise_one_arm", "in_place", {"side": ("L", "R"), "how": ("forward", "sideways", "up")},
        lambda p: [
            "{s} raises their " + _word(p["side"]) + " arm " + {"forward": "in front of them", "sideways": "out to the side", "up": "above the head"}[p["how"]],
            "{s} lifts the " + _word(p["side"]) + " arm " + {"forward": "forward", "sideways": "sideways", "up": "straight up"}[p["how"]] + " and lowers it",
            "{s} holds their " + _word(p["side"]) + " arm " + {"forward": "out in front", "sideways": "out to the side", "up": "up in the air"}[p["how"]],
            "{s} puts the " + _word(p["side"]) + " hand " + {"forward": "forward at shoulder height", "sideways": "out horizontally", "up": "up high"}[p["how"]],
            "raising one arm, the " + _word(p["side"]) + ", {s} points " + {"forward": "ahead", "sideways": "to the side", "up": "upward"}[p["how"]],
        ])  # fmt: skip
def raise_one_arm(p, rng):
    hold = 1.2 * b_jitter(rng)
    b = Builder(0.5 + 0.8 + hold + 0.8 + 0.6, rng)
    d = _raise_dir(p["side"], p["how"])
    b.set_arm(p["side"], 0.5, 0.5 + 1.6 + hold, d, d, rise=0.8)
    return b


def b_jitter(rng, scale=0.15):
    return float(1.0 + rng.uniform(-scale, scale))


@family("raise_both_arms", "in_place", {"how": ("forward", "sideways", "up"), "hold": ("short", "long")},
        lambda p: [
            "{s} raises both arms " + {"forward": "in front of the body", "sideways": "out to the sides", "up": "over the head"}[p["how"]],
            "{s} lifts their arms " + {"forward": "forward", "sideways": "sideways into a t pose", "up": "up toward the sky"}[p["how"]] + (" and holds them there" if p["hold"] == "long" else ""),
            "{s} puts both hands " + {"forward": "straight out in front", "sideways": "out horizontally", "up": "up in the air"}[p["how"]],
            "{s} stretches both arms " + {"forward": "forward", "sideways": "wide", "up": "upward"}[p["how"]] + " and then lowers them",
            "with both arms " + {"forward": "forward", "sideways": "spread", "up": "raised"}[p["how"]] + ", {s} stands still" + (" for a while" if p["hold"] == "long" else ""),
        ])  # fmt: skip
def raise_both_arms(p, rng):
    hold = (0.8 if p["hold"] == "short" else 2.2) * b_jitter(rng, 0.1)
    b = Builder(0.5 + 0.8 + hold + 0.8 + 0.6, rng)
    for s in ("L", "R"):
        d = _raise_dir(s, p["how"])
        b.set_arm(s, 0.5, 0.5 + 1.6 + hold, d, d, rise=0.8)
    return b


@family("clap", "in_place", {"reps": (2, 3, 4, 5), "where": ("chest", "overhead")},
        lambda p: [
            "{s} claps their hands " + times_word(p["reps"]) + (" above the head" if p["where"] == "overhead" else ""),
            "{s} applauds" + (" with hands raised high" if p["where"] == "overhead" else " in front of the chest"),
            "{s} brings both hands together " + number_word(p["reps"]) + " times",
            "{s} claps" + (" overhead" if p["where"] == "overhead" else "") + ", " + times_word(p["reps"]),
            "clapping " + times_word(p["reps"]) + ", {s} stands in place",
        ])  # fmt: skip
def clap(p, rng):
    period = 0.45 * b_jitter(rng, 0.1)
    t0, t1 = 0.5, 0.5 + 0.6 + p["reps"] * period
    b = Builder(t1 + 1.2, rng)
    open_ = 0.5 * (1 - b.osc(t0 + 0.6, t1, p["reps"]))  # 1 = apart, 0 = together
    for s in ("L", "R"):
        sign = 1.0 if s == "L" else -1.0
        if p["where"] == "chest":
            # hands just meet at the midline when together (open_ = 0)
            up = direction(sign * 25.0, -30.0)
            fore = direction(sign * (-50.0 + 60.0 * open_), 10.0)
        else:  # elbows clearly bent so that the flexion plane is well defined
            up = direction(sign * 45.0, 45.0)
            fore = direction(sign * (-60.0 + 70.0 * open_), 60.0)
        b.set_arm(s, t0, t1 + 0.6, up, fore, rise=0.6)
    return b


@family("punch", "in_place", {"side": ("L", "R"), "reps": (1, 2, 3)},
        lambda p: [
            "{s} punches " + times_word(p["reps"]) + " with the " + _word(p["side"]) + " fist",
            "{s} throws " + ("a " if p["reps"] == 1 else number_word(p["reps"]) + " ") + _word(p["side"]) + " punch" + ("es" if p["reps"] > 1 else "") + " forward",
            "{s} boxes, jabbing with the " + _word(p["side"]) + " hand",
            "in a fighting stance, {s} strikes forward with the " + _word(p["side"]) + " arm",
            "{s} jabs " + times_word(p["reps"]) + " using their " + _word(p["side"]) + " hand",
        ])  # fmt: skip
def punch(p, rng):
    period = 0.6 * b_jitter(rng, 0.1)
    t0 = 1.0
    t1 = t0 + p["reps"] * period
    b = Builder(t1 + 1.3, rng)
    side = p["side"]
    for s in ("L", "R"):
        sign = 1.0 if s == "L" else -1.0
        b.set_arm(s, 0.4, t1 + 0.8, direction(sign * 30.0, -55.0), direction(-sign * 15.0, 50.0), rise=0.5)
    sign = 1.0 if side == "L" else -1.0
    pulse = np.zeros(b.T)
    for k in range(p["reps"]):
        pulse = np.maximum(pulse, _pulse(b.t, t0 + k * period, 0.5))
    strike = direction(-sign * 6.0, 8.0)
    w = pulse[:, None]
    b.upper[side] = slerp_dirs(b.upper[side], np.broadcast_to(strike, (b.T, 3)), w)
    b.fore[side] = slerp_dirs(b.fore[side], np.broadcast_to(strike, (b.T, 3)), w)
    b.trunk[:, 2] += -sign * 0.25 * pulse  # the shoulder drives the punch
    return b


def _pulse(t, t0, dur):
    """0 -> 1 -> 0 over [t0, t0 + dur], quick out, slower back."""
    x = np.clip((t - t0) / dur, 0, 1)
    return np.where(x < 0.4, np.sin(np.pi / 2 * x / 0.4) ** 2, np.cos(np.pi / 2 * (x - 0.4) / 0.6) ** 2) * (
        (t >= t0) & (t <= t0 + dur)
    )


@family("kick", "in_place", {"side": ("L", "R"), "reps": (1, 2), "height": ("low", "high")},
        lambda p: [
            "{s} kicks " + ("forward " if p["reps"] == 1 else "twice ") + "with the " + _word(p["side"]) + " leg",
            "{s} does a " + p["height"] + " " + _word(p["side"]) + " kick" + ("" if p["reps"] == 1 else ", two times"),
            "{s} kicks their " + _word(p["side"]) + " foot " + ("up high" if p["height"] == "high" else "out in front"),
            "standing on the " + _word(_other(p["side"])) + " foot, {s} kicks with the " + _word(p["side"]),
            "{s} swings the " + _word(p["side"]) + " leg forward in a kick " + times_word(p["reps"]),
        ])  # fmt: skip
def kick(p, rng):
    dur_k = 1.0 * b_jitter(rng, 0.1)
    t0 = 1.0
    b = Builder(t0 + p["reps"] * (dur_k + 0.9) + 0.8, rng)
    via = (0.4, 0.0, 0.18) if p["height"] == "low" else (0.45, 0.0, 0.3)
    for k in range(p["reps"]):
        tk = t0 + k * (dur_k + 0.9)
        b.lift_foot(p["side"], tk, tk + dur_k, via=via, rise=0.4, pitch=0.5)
    for s in ("L", "R"):
        b.set_arm(s, 0.6, b.duration - 0.4, lateral(s, -10, -55), lateral(s, -10, -55))
    b.bend(0.6, b.duration - 0.4, trunk_pitch=-0.1)
    return b


@family("squat", "in_place", {"reps": (1, 2, 3), "depth": ("half", "deep")},
        lambda p: [
            "{s} squats down " + times_word(p["reps"]),
            "{s} does " + number_word(p["reps"]) + (" deep" if p["depth"] == "deep" else "") + " squat" + ("s" if p["reps"] > 1 else ""),
            "{s} bends the knees and lowers their body" + (" all the way down" if p["depth"] == "deep" else " halfway") + ", then stands up",
            "{s} crouches down and rises again" + ("" if p["reps"] == 1 else ", " + times_word(p["reps"])),
            "{s} performs " + ("a squat" if p["reps"] == 1 else number_word(p["reps"]) + " squats") + " with arms " + ("stretched forward" if p["depth"] == "deep" else "at the sides"),
        ])  # fmt: skip
def squat(p, rng):
    per = 2.0 * b_jitter(rng, 0.1)
    b = Builder(0.5 + p["reps"] * per + 0.6, rng)
    # the deep squat stops short of 90 degrees of hip flexion, where the hip's three
    # hinges lock (arm_angles explains the same for the shoulder)
    depth = (0.18 if p["depth"] == "half" else 0.25) * b_jitter(rng, 0.05)
    for k in range(p["reps"]):
        t0 = 0.5 + k * per
        b.crouch(t0, t0 + per, depth, rise=per * 0.45)
        b.bend(
            t0,
            t0 + per,
            trunk_pitch=0.25 if p["depth"] == "half" else 0.45,
            pelvis_pitch=0.2 if p["depth"] == "half" else 0.4,
            rise=per * 0.45,
        )
    if p["depth"] == "deep":
        for s in ("L", "R"):
            d = lateral(s, 80, 0)
            b.set_arm(s, 0.3, b.duration - 0.3, d, d, rise=0.6)
    return b


@family("lunge", "in_place", {"side": ("L", "R"), "reps": (1, 2)},
        lambda p: [
            "{s} lunges forward with the " + _word(p["side"]) + " leg",
            "{s} steps forward on the " + _word(p["side"]) + " foot into a lunge and steps back" + ("" if p["reps"] == 1 else ", twice"),
            "{s} does " + ("a lunge" if p["reps"] == 1 else "two lunges") + " leading with the " + _word(p["side"]) + " leg",
            "{s} takes a big step forward with their " + _word(p["side"]) + " foot and bends both knees",
            "leading with the " + _word(p["side"]) + " leg, {s} lunges " + times_word(p["reps"]),
        ])  # fmt: skip
def lunge(p, rng):
    from harness.motion.procedural.steps import Step

    per = 3.0
    b = Builder(0.8 + p["reps"] * per + 0.6, rng)
    side = p["side"]
    xy0, yaw = b.feet_now[side]
    dist = 0.5 * b_jitter(rng, 0.08)
    for k in range(p["reps"]):
        t0 = 0.8 + k * per
        fwd = xy0 + np.array([dist, 0.0])
        b.steps.append(Step(side, t0, t0 + 0.6, fwd, yaw, 0.06))
        b.crouch(t0 + 0.6, t0 + 2.1, 0.18, rise=0.5)
        b.steps.append(Step(side, t0 + 2.1, t0 + 2.7, xy0.copy(), yaw, 0.06))
    return b


@family("bow", "in_place", {"depth": ("slight", "deep"), "reps": (1, 2)},
        lambda p: [
            "{s} bows " + ("slightly" if p["depth"] == "slight" else "deeply") + ("" if p["reps"] == 1 else " twice"),
            "{s} bends forward at the waist " + ("a little" if p["depth"] == "slight" else "a lot") + " and straightens up",
            "{s} takes a " + ("small nod of a" if p["depth"] == "slight" else "deep") + " bow",
            "{s} leans the upper body forward in a bow " + times_word(p["reps"]),
            "politely, {s} bows" + ("" if p["reps"] == 1 else " two times"),
        ])  # fmt: skip
def bow(p, rng):
    per = 2.2 * b_jitter(rng, 0.1)
    b = Builder(0.5 + p["reps"] * per + 0.6, rng)
    tp = 0.3 if p["depth"] == "slight" else 0.6
    for k in range(p["reps"]):
        t0 = 0.5 + k * per
        b.bend(t0, t0 + per, trunk_pitch=tp, pelvis_pitch=tp * 0.5, rise=per * 0.4)
        b.head(t0, t0 + per, pitch=0.2, rise=per * 0.4)
    return b


@family("touch_toes", "in_place", {"reps": (1, 2), "speed": ("slow", "normal")},
        lambda p: [
            "{s} bends down and touches their toes" + ("" if p["reps"] == 1 else " twice"),
            "{s} reaches down toward the feet" + (" slowly" if p["speed"] == "slow" else ""),
            "{s} bends over to touch the toes and stands back up",
            "{s} folds forward at the hips, hands toward the ground",
            "keeping the legs straight, {s} reaches for their toes " + times_word(p["reps"]),
        ], tempo=False)  # fmt: skip
def touch_toes(p, rng):
    per = (3.4 if p["speed"] == "slow" else 2.6) * b_jitter(rng, 0.08)
    b = Builder(0.5 + p["reps"] * per + 0.6, rng)
    for k in range(p["reps"]):
        t0 = 0.5 + k * per
        b.bend(t0, t0 + per, trunk_pitch=0.65, pelvis_pitch=0.95, rise=per * 0.4)
        b.head(t0, t0 + per, pitch=0.3, rise=per * 0.4)
        for s in ("L", "R"):
            d = direction((1.0 if s == "L" else -1.0) * 20.0, -70.0)
            b.set_arm(s, t0, t0 + per, d, d, rise=per * 0.4)
    return b


@family("arm_circles", "in_place", {"arms": ("L", "R", "both"), "way": ("forward", "backward")},
        lambda p: [
            "{s} makes circles with " + ("both arms" if p["arms"] == "both" else "the " + _word(p["arms"]) + " arm") + " " + ("forwards" if p["way"] == "forward" else "backwards"),
            "{s} rotates " + ("their arms" if p["arms"] == "both" else "the " + _word(p["arms"]) + " arm") + " in circles",
            "{s} swings " + ("both arms" if p["arms"] == "both" else "their " + _word(p["arms"]) + " arm") + " around in " + ("forward" if p["way"] == "forward" else "backward") + " circles",
            "with " + ("arms" if p["arms"] == "both" else "the " + _word(p["arms"]) + " arm") + " stretched out, {s} draws circles in the air",
            "{s} does arm circles" + ("" if p["arms"] == "both" else " with the " + _word(p["arms"]) + " arm"),
        ])  # fmt: skip
def arm_circles(p, rng):
    reps = int(rng.integers(3, 5))
    per = 0.8 * b_jitter(rng, 0.1)
    t0, t1 = 0.5, 0.5 + 0.6 + reps * per
    b = Builder(t1 + 1.1, rng)
    arms = ("L", "R") if p["arms"] == "both" else (p["arms"],)
    sgn = 1.0 if p["way"] == "forward" else -1.0
    x = np.clip((b.t - t0 - 0.6) / (t1 - t0 - 0.6), 0, 1)
    theta = 2 * np.pi * reps * x
    for s in arms:
        base = lateral(s, 0, 0)
        circ = 0.45 * (
            np.sin(sgn * theta)[:, None] * np.array([1.0, 0, 0])
            + (np.cos(theta) - 1)[:, None] * np.array([0, 0, 1.0]) * -1
        )
        d = unit(base + circ)
        b.set_arm(s, t0, t1 + 0.6, d, d, rise=0.6)
    return b


@family("stretch_up", "in_place", {"lean": ("none", "L", "R")},
        lambda p: [
            "{s} stretches both arms up" + ("" if p["lean"] == "none" else " and leans to the " + _word(p["lean"])),
            "{s} reaches toward the ceiling" + ("" if p["lean"] == "none" else ", bending " + _word(p["lean"])),
            "{s} raises their arms overhead to stretch" + ("" if p["lean"] == "none" else " the side, tilting " + _word(p["lean"])),
            "{s} does a standing stretch with hands up high",
            "arms up, {s} stretches" + (" upward" if p["lean"] == "none" else " toward the " + _word(p["lean"])),
        ])  # fmt: skip
def stretch_up(p, rng):
    hold = 1.5 * b_jitter(rng, 0.15)
    b = Builder(0.5 + 1.0 + hold + 1.0 + 0.5, rng)
    t0, t1 = 0.5, 0.5 + 2.0 + hold
    for s in ("L", "R"):
        d = lateral(s, 15, 80)
        b.set_arm(s, t0, t1, d, d, rise=1.0)
    # a positive roll tilts the trunk toward -y (the right side)
    roll = 0.0 if p["lean"] == "none" else (-0.3 if p["lean"] == "L" else 0.3)
    b.bend(t0 + 0.3, t1 - 0.3, trunk_pitch=-0.12, trunk_roll=roll, rise=0.8)
    return b


@family("stand_one_leg", "in_place", {"side": ("L", "R"), "hold": ("short", "long")},
        lambda p: [
            "{s} stands on the " + _word(p["side"]) + " leg" + (" for a while" if p["hold"] == "long" else ""),
            "{s} balances on their " + _word(p["side"]) + " foot",
            "{s} lifts the " + _word(_other(p["side"])) + " foot and balances on the " + _word(p["side"]) + " one",
            "{s} raises one knee, the " + _word(_other(p["side"])) + ", and holds the pose",
            "on one leg, the " + _word(p["side"]) + ", {s} keeps their balance",
        ])  # fmt: skip
def stand_one_leg(p, rng):
    hold = (1.2 if p["hold"] == "short" else 3.0) * b_jitter(rng, 0.1)
    b = Builder(1.0 + hold + 1.8, rng)
    free = _other(p["side"])
    b.lift_foot(free, 1.0, 1.0 + hold + 1.0, via=(0.12, 0.0, 0.25), rise=0.5)
    for s in ("L", "R"):
        b.set_arm(s, 0.6, 1.0 + hold + 1.4, lateral(s, 0, -30), lateral(s, 0, -30))
    return b


@family("sway", "in_place", {"style": ("sway", "dance"), "reps": (2, 3, 4)},
        lambda p: [
            ("{s} sways from side to side" if p["style"] == "sway" else "{s} dances in place"),
            ("{s} rocks their body left and right " + times_word(p["reps"])) if p["style"] == "sway" else "{s} does a simple dance, swaying and waving the arms",
            "{s} shifts their weight back and forth between the feet",
            ("{s} gently sways to music" if p["style"] == "sway" else "{s} grooves to the music, moving the arms up and down"),
            "moving rhythmically, {s} " + ("sways side to side" if p["style"] == "sway" else "dances on the spot"),
        ])  # fmt: skip
def sway(p, rng):
    per = 1.3 * b_jitter(rng, 0.1)
    t0, t1 = 0.6, 0.6 + p["reps"] * per
    b = Builder(t1 + 1.0, rng)
    w = np.sin(2 * np.pi * np.clip((b.t - t0) / per, 0, p["reps"])) * b.mask(t0, t1)
    from harness.motion.procedural.steps import window as _window

    env = _window(b.t, t0 - 0.2, t1 + 0.2, 0.5)
    b.com_shift[:, 1] += 0.045 * w * env
    b.pelvis_roll += 0.05 * w * env
    b.trunk[:, 0] -= 0.08 * w * env
    if p["style"] == "dance":
        b.pelvis_dz -= 0.03 * (1 - np.cos(4 * np.pi * np.clip((b.t - t0) / per, 0, p["reps"]))) * env
        for s in ("L", "R"):
            sign = 1.0 if s == "L" else -1.0
            phase = 0.0 if s == "L" else np.pi
            el = 20.0 + 35.0 * np.sin(2 * np.pi * np.clip((b.t - t0) / per, 0, p["reps"]) + phase)
            up = direction(sign * 60.0, el)
            fore = direction(sign * 30.0, el + 40.0)
            b.set_arm(s, t0 - 0.3, t1 + 0.5, up, fore, rise=0.5)
    return b


@family("look_around", "in_place", {"first": ("L", "R"), "reps": (1, 2)},
        lambda p: [
            "{s} looks to the " + _word(p["first"]) + " and then to the " + _word(_other(p["first"])),
            "{s} turns their head " + _word(p["first"]) + " then " + _word(_other(p["first"])) + ("" if p["reps"] == 1 else ", twice"),
            "{s} looks around, first " + _word(p["first"]),
            "{s} glances over the " + _word(p["first"]) + " shoulder and then the other",
            "standing still, {s} scans the surroundings starting on the " + _word(p["first"]),
        ])  # fmt: skip
def look_around(p, rng):
    per = 2.6 * b_jitter(rng, 0.1)
    b = Builder(0.5 + p["reps"] * per + 0.6, rng)
    sign = 1.0 if p["first"] == "L" else -1.0
    for k in range(p["reps"]):
        t0 = 0.5 + k * per
        b.head(t0, t0 + per / 2, yaw=sign * 1.0, rise=0.4)
        b.head(t0 + per / 2, t0 + per, yaw=-sign * 1.0, rise=0.4)
        b.bend(t0, t0 + per / 2, trunk_yaw=sign * 0.3, rise=0.4)
        b.bend(t0 + per / 2, t0 + per, trunk_yaw=-sign * 0.3, rise=0.4)
    return b


# ==================================================================== compositions
@family("walk_then_wave", "composition", {"side": ("L", "R"), "steps": (3, 5)},
        lambda p: [
            "{s} walks forward and then waves with the " + _word(p["side"]) + " hand",
            "{s} takes a few steps and waves their " + _word(p["side"]) + " hand",
            "after walking ahead, {s} raises the " + _word(p["side"]) + " arm and waves",
            "{s} walks up and greets someone with a " + _word(p["side"]) + "-handed wave",
            "{s} strolls forward, stops, and waves " + _word(p["side"]) + " hand",
        ])  # fmt: skip
def walk_then_wave(p, rng):
    b = Builder(_walk_dur(p["steps"], "normal") + 2.4, rng)
    end = b.walk(0.9, p["steps"], step_len=0.3, first=rng.choice(["L", "R"]))
    _wave(b, p["side"], end + 0.6, 3, "high")
    return b


@family("turn_then_walk", "composition", {"side": ("L", "R"), "steps": (3, 4)},
        lambda p: [
            "{s} turns around to the " + _word(p["side"]) + " and walks forward",
            "{s} turns " + _word(p["side"]) + " on the spot and then walks away",
            "after turning to the " + _word(p["side"]) + ", {s} takes " + number_word(p["steps"]) + " steps",
            "{s} spins around " + _word(p["side"]) + " and walks in the new direction",
            "{s} faces the other way, turning " + _word(p["side"]) + ", and walks",
        ])  # fmt: skip
def turn_then_walk(p, rng):
    sign = 1.0 if p["side"] == "L" else -1.0
    b = Builder(0.9 + 5 * 0.75 + 0.4 + (p["steps"] + 1) * 0.7 + 1.0, rng)
    end = b.walk(0.9, 4, step_len=0.0, turn=sign * np.pi / 4, t_swing=0.5, t_ds=0.25, first=p["side"])
    b.walk(end + 0.4, p["steps"], step_len=0.3)
    return b


@family("squat_then_jump", "composition", {"reps": (1, 2, 3), "height": ("low", "high")},
        lambda p: [
            "{s} squats down and then jumps up" + ("" if p["reps"] == 1 else " " + times_word(p["reps"])),
            "{s} crouches low before jumping " + ("high " if p["height"] == "high" else "") + "in place",
            "{s} does a squat followed by " + ("a" if p["reps"] == 1 else number_word(p["reps"])) + (" big" if p["height"] == "high" else " small") + " jump" + ("s" if p["reps"] > 1 else ""),
            "from a squat, {s} springs " + ("high " if p["height"] == "high" else "") + "up into the air",
            "{s} bends the knees deeply, stands, and jumps " + times_word(p["reps"]),
        ], tempo=False)  # fmt: skip
def squat_then_jump(p, rng):
    b = Builder(0.5 + 2.2 + 1.2 + p["reps"] * 1.6 + 0.9, rng)
    b.crouch(0.5, 2.5, 0.24, rise=0.9)
    b.bend(0.5, 2.5, trunk_pitch=0.4, pelvis_pitch=0.05, rise=0.9)
    # the flights of jump_in_place's two heights
    flight = 0.32 if p["height"] == "high" else 0.24
    for k in range(p["reps"]):
        b.jump(3.6 + k * 1.6, flight)
    return b
