"""Timelines for procedural motions: smooth profiles, footstep schedules, vertical plans.

All functions work on a time grid ``t`` (T,) in seconds at 30 fps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.motion.procedural.balance import G
from harness.motion.procedural.plan import FPS, FootTrack
from harness.motion.procedural.rig import SIDES, rig


def time_grid(duration: float) -> np.ndarray:
    return np.arange(int(round(duration * FPS)) + 1) / FPS


def smoothstep(x: np.ndarray) -> np.ndarray:
    """Minimum-jerk 0 -> 1 on [0, 1] (zero velocity and acceleration at both ends)."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return smoothstep((t - t0) / max(t1 - t0, 1e-9))


def bump(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """0 -> 1 -> 0 on [t0, t1] (sin^2), zero outside, smooth at both ends."""
    x = np.clip((t - t0) / max(t1 - t0, 1e-9), 0.0, 1.0)
    return np.sin(np.pi * x) ** 2


def window(t: np.ndarray, t0: float, t1: float, rise: float = 0.4) -> np.ndarray:
    """Smoothly 0 -> 1 from t0 over ``rise`` s, 1 until t1 - rise, back to 0 at t1."""
    rise = min(rise, (t1 - t0) / 2)
    return ramp(t, t0, t0 + rise) * (1.0 - ramp(t, t1 - rise, t1))


def keyframes(t: np.ndarray, times, values) -> np.ndarray:
    """Piecewise minimum-jerk interpolation through (time, value) keys, held outside."""
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    out = np.full(t.shape + values.shape[1:], values[0], dtype=np.float64)
    for i in range(len(times) - 1):
        s = ramp(t, times[i], times[i + 1])
        mask = t >= times[i]
        seg = values[i] + (values[i + 1] - values[i]) * (s[:, None] if values.ndim > 1 else s)
        out[mask] = seg[mask]
    return out


def hermite(t: np.ndarray, keys: list[tuple[float, float, float]]) -> np.ndarray:
    """Cubic Hermite spline through (time, value, derivative) keys; held outside."""
    keys = sorted(keys)
    out = np.full(t.shape, keys[0][1])
    for (t0, p0, v0), (t1, p1, v1) in zip(keys[:-1], keys[1:], strict=True):
        h = t1 - t0
        m = (t >= t0) & (t <= t1)
        s = (t[m] - t0) / h
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        out[m] = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    out[t > keys[-1][0]] = keys[-1][1]
    return out


@dataclass
class Step:
    """One foot moving from its current planted pose to a new one."""

    side: str
    t_lift: float
    t_land: float
    xy: np.ndarray  # landing ankle xy (world)
    yaw: float  # landing foot yaw
    height: float = 0.06  # swing apex above the floor (ankle rise)
    via: np.ndarray | None = None  # excursion (world offset at the hold) instead of a bump
    rise: float = 0.45  # seconds to reach / leave the excursion
    pitch: float = 0.0  # foot pitch at the excursion (+: toes down)


def neutral_foot(side: str) -> tuple[np.ndarray, float]:
    r = rig()
    return r.neutral_ankle[side].copy(), 0.0


def foot_tracks(
    t: np.ndarray,
    steps: list[Step],
    start: dict[str, tuple[np.ndarray, float]] | None = None,
    settle: float = 0.5,
    shift: float = 0.45,
) -> dict[str, FootTrack]:
    """Feet that stay planted except during their steps, with weight-bearing loads.

    Before each lift-off the weight moves onto the other (stance) foot over ``shift``
    seconds (or over the whole double support between steps); after the last landing
    it returns to both feet over ``settle`` seconds.
    """
    r = rig()
    start = start or {s: neutral_foot(s) for s in SIDES}
    tracks = {}
    for side in SIDES:
        pos = np.tile(start[side][0], (len(t), 1))
        yaw = np.full(len(t), start[side][1])
        contact = np.ones(len(t), bool)
        cur_xy, cur_yaw = start[side][0][:2].copy(), start[side][1]
        pitch = np.zeros(len(t))
        for st in sorted((s for s in steps if s.side == side), key=lambda s: s.t_lift):
            s = ramp(t, st.t_lift, st.t_land)
            swing = (t > st.t_lift) & (t < st.t_land)
            after = t >= st.t_lift
            pos[after, :2] = (cur_xy + (st.xy - cur_xy) * s[:, None])[after]
            yaw[after] = (cur_yaw + (st.yaw - cur_yaw) * s)[after]
            if st.via is None:
                lift = st.height * bump(t, st.t_lift, st.t_land)
                pos[:, 2] = np.where(swing, r.neutral_ankle[side][2] + lift, pos[:, 2])
            else:
                w = window(t, st.t_lift, st.t_land, st.rise)
                pos[swing] += (w[:, None] * np.asarray(st.via))[swing]
                pitch += st.pitch * w
            contact &= ~swing
            cur_xy, cur_yaw = np.asarray(st.xy, dtype=np.float64), st.yaw
        tracks[side] = FootTrack(pos=pos, yaw=yaw, contact=contact, load=np.zeros(len(t)), pitch=pitch)

    # share of the weight on the left foot: 1 while the right swings, 0 while the left does,
    # and 1/2 into a two-foot jump (both feet lift together: no weight shift onto either;
    # treated as two one-foot steps, the jump pushed off the right foot alone and landed
    # on the left, 3-9 cm to the side in every jump of the default library)
    keys_t, keys_v = [0.0], [0.5]
    ordered = sorted(steps, key=lambda s: s.t_lift)
    lifts = {(s.side, s.t_lift) for s in ordered}
    prev_land = None
    for st in ordered:
        both = ("R" if st.side == "L" else "L", st.t_lift) in lifts
        if both and st.side == "R":  # the left foot's step stands for the jump
            continue
        target = 0.5 if both else 0.0 if st.side == "L" else 1.0
        begin = st.t_lift - shift if prev_land is None else max(prev_land, st.t_lift - shift)
        begin = max(begin, keys_t[-1])
        keys_t += [begin, st.t_lift]
        keys_v += [keys_v[-1], target]
        prev_land = st.t_land
    if ordered:
        end = max(s.t_land for s in ordered)
        keys_t += [end, end + settle]
        keys_v += [keys_v[-1], 0.5]
    share_l = keyframes(t, keys_t, keys_v)
    cl, cr = tracks["L"].contact, tracks["R"].contact
    load_l, load_r = share_l * cl, (1 - share_l) * cr
    total = load_l + load_r
    # a single supporting foot carries everything, whatever the share says
    load_l = np.where(total > 1e-9, load_l / np.maximum(total, 1e-9), cl * 1.0)
    load_r = np.where(total > 1e-9, load_r / np.maximum(total, 1e-9), cr * 1.0)
    both_off = ~cl & ~cr
    load_l[both_off] = load_r[both_off] = 0.0
    tracks["L"].load, tracks["R"].load = load_l, load_r
    return tracks


def vertical_com(
    t: np.ndarray, flights: list[tuple[float, float]], z_stand: float, crouch: float = 0.12, prep: float = 0.5
) -> np.ndarray:
    """CoM height for jumps and hops: crouch, push-off, ballistic flight, landing.

    Flights are (takeoff, landing) times; between consecutive flights closer than
    0.7 s the landing absorption flows directly into the next push-off. In flight
    the CoM is exactly ballistic (z'' = -g), so no contact force is needed there.
    """
    keys: list[tuple[float, float, float]] = [(0.0, z_stand, 0.0)]
    z_to = z_stand - 0.02  # legs still slightly bent when the feet leave the floor
    for i, (t_to, t_ld) in enumerate(flights):
        v0 = G * (t_ld - t_to) / 2
        prev_ld = flights[i - 1][1] if i else None
        if prev_ld is None or t_to - prev_ld > 0.7:
            keys += [(t_to - prep - 0.3, z_stand, 0.0), (t_to - 0.25, z_stand - crouch, 0.0)]
        else:
            keys += [((prev_ld + t_to) / 2, z_stand - crouch * 0.6, 0.0)]
        keys.append((t_to, z_to, v0))
        keys.append((t_ld, z_to, -v0))
        nxt = flights[i + 1][0] if i + 1 < len(flights) else None
        if nxt is None or nxt - t_ld > 0.7:
            keys += [(t_ld + 0.3, z_stand - crouch * 0.8, 0.0), (t_ld + 0.8, z_stand, 0.0)]
    z = hermite(t, keys)
    for t_to, t_ld in flights:
        v0 = G * (t_ld - t_to) / 2
        m = (t >= t_to) & (t <= t_ld)
        tau = t[m] - t_to
        z[m] = z_to + v0 * tau - 0.5 * G * tau**2
    return z
