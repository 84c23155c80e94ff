"""A timeline builder for procedural motions: locomotion and gestures placed in time.

A family builds its motion by calling primitives on a ``Builder`` (walk, wave, squat,
jump, ...), each acting in a time window; compositions simply call several. Arm
poses are given as directions in the *heading frame* (x forward, y left, z up: a
"raised" arm points up whatever the trunk does) and converted to hinge angles at the
end, through the trunk's actual rotation. ``plan()`` returns the kinematic intent that
``plan.realise`` turns into a balanced motion.
"""

from __future__ import annotations

import numpy as np

from harness.motion.procedural.plan import FPS, Plan
from harness.motion.procedural.rig import SIDES, arm_angles, rig, row, rpy_to_mat, unit
from harness.motion.procedural.steps import (
    Step,
    bump,
    foot_tracks,
    ramp,
    time_grid,
    vertical_com,
    window,
)
from harness.sim import rotations as rot

TRUNK = ("Torso", "Spine", "Chest")
_SIGN = {"L": 1.0, "R": -1.0}  # +y is the left side


def direction(az_deg, el_deg) -> np.ndarray:
    """Unit vector(s) from azimuth (0 = forward, +90 = left) and elevation (+90 = up)."""
    az, el = np.radians(az_deg), np.radians(el_deg)
    return np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), -1)


def slerp_dirs(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Great-circle interpolation of unit directions (T, 3) by weights (T, 1).

    Linear blending of opposite-ish directions passes near zero length (an arm going
    from hanging down to pointing up would swing wildly); slerp keeps a steady arc.
    """
    a, b = unit(a), unit(b)
    cos = np.clip(np.sum(a * b, -1, keepdims=True), -1.0, 1.0)
    ang = np.arccos(cos)
    sin = np.sin(ang)
    small = sin < 1e-6
    wa = np.where(small, 1 - w, np.sin((1 - w) * ang) / np.where(small, 1.0, sin))
    wb = np.where(small, w, np.sin(w * ang) / np.where(small, 1.0, sin))
    return unit(wa * a + wb * b)


def lateral(side: str, az_from_side: float = 0.0, el: float = 0.0) -> np.ndarray:
    """Direction pointing out of ``side`` rotated forward by az_from_side degrees."""
    return direction(_SIGN[side] * (90.0 - az_from_side), el)


class Builder:
    """Accumulates the intent of one clip of ``duration`` seconds."""

    def __init__(self, duration: float, rng: np.random.Generator):
        self.rng = rng
        self.t = time_grid(duration)
        self.T = len(self.t)
        self.duration = self.t[-1]
        r = rig()
        self.steps: list[Step] = []
        self.feet_now = {s: (r.neutral_ankle[s][:2].copy(), 0.0) for s in SIDES}
        self.heading = 0.0  # yaw after the last locomotion primitive
        self.yaw = np.zeros(self.T)
        self.pelvis_dz = np.zeros(self.T)
        self.pelvis_roll = np.zeros(self.T)
        self.pelvis_pitch = np.zeros(self.T)
        self.trunk = np.zeros((self.T, 3))  # roll, pitch, yaw spread over torso/spine/chest
        self.neck = np.zeros((self.T, 3))  # roll, pitch, yaw spread over neck/head
        self.com_shift = np.zeros((self.T, 2))
        self.flights: list[tuple[float, float]] = []
        #: two-foot jumps get their flight pitch momentum cancelled (``momentum.py``); it
        #: made hops and jogs (short, one-foot flights) track worse, so they do not
        self.conserve_flight_momentum = False
        self.flight_crouch = 0.12  # crouch depth before / after flights (jumps)
        self.walk_dip = 0.035
        neutral = {s: lateral(s, 0.0, -80.0) for s in SIDES}
        self.upper = {s: np.tile(neutral[s], (self.T, 1)) for s in SIDES}
        self.fore = {s: np.tile(neutral[s], (self.T, 1)) for s in SIDES}
        self.wrist = {s: np.zeros((self.T, 3)) for s in SIDES}

    # ------------------------------------------------------------ utilities
    def mask(self, t0, t1):
        return (self.t >= t0) & (self.t <= t1)

    def set_arm(self, side, t0, t1, upper, fore, rise=0.4):
        """Blend the arm toward directions ``upper``/``fore`` ((3,) or (T, 3)) in [t0, t1]."""
        w = window(self.t, t0, t1, rise)[:, None]
        up = np.broadcast_to(upper, (self.T, 3))
        fo = np.broadcast_to(fore, (self.T, 3))
        self.upper[side] = slerp_dirs(self.upper[side], up, w)
        self.fore[side] = slerp_dirs(self.fore[side], fo, w)

    def osc(self, t0, t1, reps, phase=0.0):
        """(T,) cosine oscillation with ``reps`` full cycles inside [t0, t1], 0 outside."""
        x = np.clip((self.t - t0) / max(t1 - t0, 1e-9), 0, 1)
        return np.cos(2 * np.pi * reps * x + phase) * self.mask(t0, t1)

    def jitter(self, scale=0.1):
        """A random factor 1 +- scale, for per-clip variation."""
        return float(1.0 + self.rng.uniform(-scale, scale))

    # ----------------------------------------------------------- locomotion
    def _foot_offset(self, side, heading):
        """Ankle xy of a foot at nominal stance width relative to the body path point."""
        r = rig()
        y = r.neutral_ankle[side][1]
        x = r.neutral_ankle[side][0]
        c, s = np.cos(heading), np.sin(heading)
        return np.array([c * x - s * y, s * x + c * y])

    def walk(
        self,
        t0,
        n_steps,
        step_len=0.3,
        lateral_step=0.0,
        turn=0.0,
        t_swing=0.5,
        t_ds=0.2,
        height=0.06,
        first="R",
    ) -> float:
        """Walk ``n_steps`` steps (plus a closing step) from t0; returns the end time.

        step_len: forward progress per step (negative: backward); lateral_step: sideways
        progress per step (+: left); turn: heading change per step (rad, +: left).
        """  # fmt: skip
        centre = (self.feet_now["L"][0] + self.feet_now["R"][0]) / 2
        centre = centre - (self._foot_offset("L", self.heading) + self._foot_offset("R", self.heading)) / 2
        heading = self.heading
        side = first
        tt = t0
        yaw_keys = [(t0, heading)]
        for k in range(n_steps + 1):
            closing = k == n_steps
            heading_new = heading + (0.0 if closing else turn)
            mid = (heading + heading_new) / 2
            fwd = np.array([np.cos(mid), np.sin(mid)])
            left = np.array([-np.sin(mid), np.cos(mid)])
            if not closing:
                centre = centre + fwd * step_len + left * lateral_step
            target = centre + self._foot_offset(side, heading_new)
            self.steps.append(Step(side, tt, tt + t_swing, target, heading_new, height))
            self.feet_now[side] = (target, heading_new)
            heading = heading_new
            yaw_keys.append((tt + t_swing, heading))
            tt += t_swing + t_ds
            side = "L" if side == "R" else "R"
            if closing:
                break
        self._yaw_keys(yaw_keys)
        self.heading = heading
        end = tt - t_ds
        # knees stay slightly bent while walking
        self.pelvis_dz -= self.walk_dip * window(self.t, t0 - 0.3, end + 0.3, 0.4)
        self._arm_swing(t0, end, t_swing + t_ds, first, amp=18.0 if abs(step_len) > 0.05 else 8.0)
        return end

    def _yaw_keys(self, keys):
        times = np.array([k[0] for k in keys])
        vals = np.array([k[1] for k in keys])
        after = self.t >= times[0]
        yaw = np.interp(self.t, times, vals)
        self.yaw[after] = yaw[after]
        self.yaw[self.t > times[-1]] = vals[-1]

    def _arm_swing(self, t0, t1, step_period, first, amp):
        """Arms swing opposite to the legs: the arm of the stepping side swings back."""
        w = window(self.t, t0, t1, 0.4)
        phase = 2 * np.pi * (self.t - t0) / (2 * step_period)
        swing = amp * np.sin(phase) * w
        for side in SIDES:
            sign = 1.0 if side == first else -1.0
            base = lateral(side, 0.0, -80.0)
            up = unit(base + np.radians(sign * swing)[:, None] * np.array([1.0, 0.0, 0.0]))
            self.upper[side] = up
            bend = np.radians(15.0) * w
            self.fore[side] = unit(up + np.tan(bend)[:, None] * np.array([1.0, 0.0, 0.0]))

    def side_steps(self, t0, n_steps, dist=0.22, side="L", t_swing=0.5, t_ds=0.25, height=0.05) -> float:
        """Step-close sideways toward ``side``: the lead foot steps out, the other closes."""
        other = "R" if side == "L" else "L"
        c, s = np.cos(self.heading), np.sin(self.heading)
        out = _SIGN[side] * dist * np.array([-s, c])
        tt = t0
        for _ in range(n_steps):
            for foot in (side, other):
                xy, yaw = self.feet_now[foot]
                target = xy + out
                self.steps.append(Step(foot, tt, tt + t_swing, target, yaw, height))
                self.feet_now[foot] = (target, yaw)
                tt += t_swing + t_ds
        end = tt - t_ds
        self._arm_swing(t0, end, t_swing + t_ds, side, amp=5.0)
        return end

    def jog(self, t0, n_steps, stride=0.0, t_stance=0.3, t_flight=0.1, height=0.1, first="L") -> float:
        """Alternating stances with a flight between them (jogging); returns the end time.

        The first stance foot ``first`` carries the weight from t0 while the other swings;
        after the last flight the runner lands and the trailing foot closes beside it.
        """
        fwd = np.array([np.cos(self.heading), np.sin(self.heading)])
        period = t_stance + t_flight
        stance = [first if k % 2 == 0 else ("R" if first == "L" else "L") for k in range(n_steps + 1)]
        for k in range(1, n_steps + 1):  # landing of stance k ends the swing of that foot
            foot = stance[k]
            xy, yaw = self.feet_now[foot]
            lift = t0 if k == 1 else t0 + (k - 2) * period + t_stance
            land = t0 + k * period
            target = xy + fwd * (stride * (1 if k == 1 else 2))
            self.steps.append(Step(foot, lift, land, target, yaw, height))
            self.feet_now[foot] = (target, yaw)
            self.flights.append((t0 + (k - 1) * period + t_stance, land))
        # the trailing foot closes beside the last stance foot
        last, trail = stance[n_steps], stance[n_steps - 1]
        xy_last, yaw = self.feet_now[last]
        t_lift = t0 + (n_steps - 1) * period + t_stance
        offset = self._foot_offset(trail, self.heading) - self._foot_offset(last, self.heading)
        target = xy_last + offset
        t_close = t0 + n_steps * period + 0.35
        self.steps.append(Step(trail, t_lift, t_close, target, yaw, height))
        self.feet_now[trail] = (target, yaw)
        self.flight_crouch = 0.05
        self._arm_swing(t0, t_close, period, "R" if first == "L" else "L", amp=25.0)
        for s_ in SIDES:  # jogging arms are bent
            self.fore[s_] = unit(
                self.upper[s_] + window(self.t, t0 - 0.3, t_close + 0.3)[:, None] * np.array([1.2, 0.0, 0.6])
            )
        return t_close

    def step_in_place(self, t0, n_steps, height=0.1, t_swing=0.5, t_ds=0.15, first="R") -> float:
        end = t0
        tt = t0
        side = first
        for _ in range(n_steps):
            xy, yaw = self.feet_now[side]
            self.steps.append(Step(side, tt, tt + t_swing, xy.copy(), yaw, height))
            tt += t_swing + t_ds
            end = tt - t_ds
            side = "L" if side == "R" else "R"
        self._arm_swing(t0, end, t_swing + t_ds, first, amp=15.0)
        return end

    def lift_foot(self, side, t0, t1, via=(0.1, 0.0, 0.2), rise=0.45, pitch=0.0):
        """Raise one foot off the floor along an excursion ``via`` (heading frame) and put
        it back where it was (stand on one leg, kicks, knee raises)."""
        xy, yaw = self.feet_now[side]
        c, s = np.cos(yaw), np.sin(yaw)
        v = np.array([c * via[0] - s * via[1], s * via[0] + c * via[1], via[2]])
        self.steps.append(Step(side, t0, t1, xy.copy(), yaw, 0.0, via=v, rise=rise, pitch=pitch))

    def jump(self, t_to, t_fl, forward=0.0, height=0.08) -> float:
        """Both feet leave the floor at t_to for t_fl seconds, landing ``forward`` m ahead."""
        fwd = np.array([np.cos(self.heading), np.sin(self.heading)])
        for side in SIDES:
            xy, yaw = self.feet_now[side]
            target = xy + fwd * forward
            self.steps.append(Step(side, t_to, t_to + t_fl, target, yaw, height))
            self.feet_now[side] = (target, yaw)
        self.flights.append((t_to, t_to + t_fl))
        self.conserve_flight_momentum = True
        return t_to + t_fl

    def hop(self, side, t_to, t_fl, height=0.05):
        """The stance foot ``side`` leaves the floor and lands in place (the other is lifted)."""
        xy, yaw = self.feet_now[side]
        self.steps.append(Step(side, t_to, t_to + t_fl, xy.copy(), yaw, height))
        self.flights.append((t_to, t_to + t_fl))

    # ------------------------------------------------------------- posture
    def crouch(self, t0, t1, depth, rise=0.5):
        self.pelvis_dz -= depth * window(self.t, t0, t1, rise)

    def bend(self, t0, t1, trunk_pitch=0.0, pelvis_pitch=0.0, trunk_roll=0.0, trunk_yaw=0.0, rise=0.6):
        w = window(self.t, t0, t1, rise)
        self.trunk += np.stack([trunk_roll * w, trunk_pitch * w, trunk_yaw * w], -1)
        self.pelvis_pitch += pelvis_pitch * w

    def head(self, t0, t1, yaw=0.0, pitch=0.0, roll=0.0, rise=0.4):
        w = window(self.t, t0, t1, rise)
        self.neck += np.stack([roll * w, pitch * w, yaw * w], -1)

    # -------------------------------------------------------------- output
    def plan(self) -> Plan:
        r = rig()
        feet = foot_tracks(self.t, self.steps)
        angles = np.tile(r.neutral_angles, (self.T, 1, 1))
        angles[:, [row(b) for b in ("L_Hip", "R_Hip", "Torso")], 0] = 0.0  # neutral pelvis roll undone
        for name in TRUNK:
            angles[:, row(name)] = self.trunk / len(TRUNK)
        angles[:, row("Neck")] = self.neck * 0.4
        angles[:, row("Head")] = self.neck * 0.6
        pelvis_rpy = np.stack([self.pelvis_roll, self.pelvis_pitch, self.yaw], -1)
        self._arms_to_angles(angles, pelvis_rpy)
        flight = np.zeros(self.T, bool)
        com_z = None
        pelvis_z = r.pelvis_height + self.pelvis_dz
        if self.flights:
            for t0, t1 in self.flights:
                flight |= (self.t > t0) & (self.t < t1)
            com_z = (
                vertical_com(self.t, sorted(self.flights), r.neutral_com[2], crouch=self.flight_crouch)
                + self.pelvis_dz
            )
            # airborne feet rise with the body so that the legs can follow the ballistic CoM
            for t0, t1 in self.flights:
                m = (self.t > t0) & (self.t < t1)
                z_to = np.interp(t0, self.t, com_z)
                for side in SIDES:
                    feet[side].pos[m, 2] += np.maximum(com_z[m] - z_to, 0.0)
        return Plan(
            feet=feet, pelvis_z=pelvis_z, pelvis_rpy=pelvis_rpy, angles=angles,
            com_z=com_z, flight=flight, com_shift=self.com_shift,
            conserve_flight_momentum=self.conserve_flight_momentum,
        )  # fmt: skip

    def _arms_to_angles(self, angles, pelvis_rpy):
        """Heading-frame arm directions -> shoulder / elbow hinges through the trunk's rotation."""
        pelvis = rpy_to_mat(pelvis_rpy[:, 0], pelvis_rpy[:, 1], np.zeros(self.T))
        chest = pelvis
        for name in TRUNK:
            chest = chest @ rot.euler_xyz_to_mat(angles[:, row(name)])
        for side in SIDES:
            thorax = chest @ rot.euler_xyz_to_mat(angles[:, row(f"{side}_Thorax")])
            inv = np.swapaxes(thorax, -1, -2)
            up = np.einsum("tij,tj->ti", inv, self.upper[side])
            fo = np.einsum("tij,tj->ti", inv, self.fore[side])
            shoulder, elbow = arm_angles(side, up, fo)
            angles[:, row(f"{side}_Shoulder")] = shoulder
            angles[:, row(f"{side}_Elbow")] = elbow
            angles[:, row(f"{side}_Wrist")] = self.wrist[side]


__all__ = ["Builder", "direction", "lateral", "bump", "ramp", "FPS"]
