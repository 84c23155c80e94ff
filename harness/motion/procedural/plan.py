"""From a kinematic intent (feet, pelvis, upper body) to a balanced whole-body motion.

A family describes *what* happens: where each foot is and whether it bears weight,
the pelvis height and orientation, and the trunk / arm / head hinge angles. ``realise``
makes it dynamically consistent and kinematically exact:

1. the ZMP reference is the load-weighted centre of the supporting soles (a weight
   shift onto the stance foot precedes every step because the loads say so);
2. the CoM trajectory follows it by the cart-table model (``balance.plan_com_xy``),
   ballistic in flight; jumps also prescribe the vertical CoM;
3. the pelvis is moved until the whole-body CoM (all 24 bodies' masses) matches the
   plan, with analytic leg IK keeping every planted foot exactly where it is, and the
   pelvis lowered where a leg would otherwise over-extend.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import interp1d
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from harness.motion.procedural.balance import multibody_zmp, plan_com_xy
from harness.motion.procedural.momentum import MomentumConfig, flight_windows, pitch_momentum, pitch_offset
from harness.motion.procedural.rig import SIDES, leg_ik, rig, row, rpy_to_mat
from harness.sim import rotations as rot
from harness.sim.pose import qpos_to_local_rotations

FPS = 30.0
#: keep legs this fraction short of fully straight (the neutral pose is straight)
REACH_MARGIN = 0.999
DEFAULT_MOMENTUM = MomentumConfig()


@dataclass
class FootTrack:
    """One foot over T frames.

    pos: (T, 3) ankle-origin target, world frame.
    yaw: (T,) foot heading; pitch: (T,) foot pitch (positive: toes down).
    contact: (T,) sole flat on the floor and able to bear weight.
    load: (T,) share of the body weight on this foot (0..1; both feet sum to 1 in
          stance, 0 in flight). Drives the ZMP reference.
    """

    pos: np.ndarray
    yaw: np.ndarray
    contact: np.ndarray
    load: np.ndarray
    pitch: np.ndarray | None = None
    roll: np.ndarray | None = None

    def mat(self) -> np.ndarray:
        t = len(self.yaw)
        zero = np.zeros(t)
        pitch = zero if self.pitch is None else self.pitch
        roll = zero if self.roll is None else self.roll
        return rpy_to_mat(roll, pitch, self.yaw)


@dataclass
class Plan:
    """Kinematic intent of one clip (T frames at 30 fps)."""

    feet: dict[str, FootTrack]
    pelvis_z: np.ndarray  # (T,) desired pelvis height (an upper bound: reach may lower it)
    pelvis_rpy: np.ndarray  # (T, 3) roll, pitch, yaw of the pelvis
    angles: np.ndarray  # (T, 23, 3) hinge angles; leg rows are replaced by IK
    com_z: np.ndarray | None = None  # (T,) vertical CoM plan (jumps); else from pelvis_z
    flight: np.ndarray | None = None  # (T,) bool: no foot on the ground
    com_shift: np.ndarray | None = None  # (T, 2) extra CoM offset, heading frame (style)
    conserve_flight_momentum: bool = False  # pelvis-pitch offset around flights (momentum.py)
    info: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return len(self.pelvis_z)

    def time_scaled(self, factor: float) -> Plan:
        """The same intent performed ``factor`` times slower (>1) or faster (<1).

        Every trajectory is resampled in time before balancing, so the CoM plan of the
        result is consistent with its new timing. Not for plans with flight phases
        (a ballistic arc does not stretch).
        """
        if self.com_z is not None or (self.flight is not None and self.flight.any()):
            raise ValueError("time_scaled: plans with flight phases cannot be time-scaled")
        t_old = np.arange(self.num_frames) / FPS
        n_new = int(round((self.num_frames - 1) * factor)) + 1
        t_new = np.arange(n_new) / FPS / factor
        f = interp1d(
            t_old, np.arange(self.num_frames), bounds_error=False, fill_value=(0, self.num_frames - 1)
        )
        x = f(t_new)

        def rs(a):
            if a is None:
                return None
            return interp1d(np.arange(self.num_frames), np.asarray(a, dtype=np.float64), axis=0)(x)

        feet = {
            side: FootTrack(
                pos=rs(tr.pos),
                yaw=rs(tr.yaw),
                contact=rs(tr.contact.astype(float)) > 0.5,
                load=rs(tr.load),
                pitch=rs(tr.pitch),
                roll=rs(tr.roll),
            )  # fmt: skip
            for side, tr in self.feet.items()
        }
        for tr in feet.values():
            tr.load = tr.load * tr.contact
        return Plan(
            feet=feet, pelvis_z=rs(self.pelvis_z), pelvis_rpy=rs(self.pelvis_rpy), angles=rs(self.angles),
            com_z=None, flight=np.zeros(n_new, bool), com_shift=rs(self.com_shift), info=dict(self.info),
        )  # fmt: skip


def sole_centres(track: FootTrack, side: str) -> np.ndarray:
    """(T, 2) world xy of the sole centre."""
    r = rig()
    c = r.sole_centre[side]
    mats = track.mat()
    return (track.pos + mats @ np.array([c[0], c[1], -r.ankle_height[side]]))[:, :2]


def zmp_reference(plan: Plan) -> np.ndarray:
    ref = np.zeros((plan.num_frames, 2))
    total = np.zeros(plan.num_frames)
    for side, track in plan.feet.items():
        ref += track.load[:, None] * sole_centres(track, side)
        total += track.load
    return ref / np.maximum(total, 1e-9)[:, None]


def _legs(pelvis_pos, pelvis_mat, plan: Plan, angles: np.ndarray, foot_mats: dict) -> None:
    for side in SIDES:
        track = plan.feet[side]
        hip, knee, ankle = leg_ik(side, pelvis_pos, pelvis_mat, track.pos, foot_mats[side])
        angles[:, row(f"{side}_Hip")] = hip
        angles[:, row(f"{side}_Knee")] = knee
        angles[:, row(f"{side}_Ankle")] = ankle
        angles[:, row(f"{side}_Toe")] = 0.0


def _reach_drop(pelvis_pos, pelvis_mat, plan: Plan) -> np.ndarray:
    """(T,) how far the pelvis must come down so that no leg over-extends."""
    r = rig()
    drop = np.zeros(len(pelvis_pos))
    for side in SIDES:
        hip = pelvis_pos + np.einsum("tij,j->ti", pelvis_mat, r.hip_offset[side])
        vec = plan.feet[side].pos - hip
        d_max = np.linalg.norm(r.thigh[side] + r.shank[side]) * REACH_MARGIN
        horiz2 = np.sum(vec[:, :2] ** 2, -1)
        allowed = np.sqrt(np.maximum(d_max**2 - horiz2, 1e-6))
        drop = np.maximum(drop, -vec[:, 2] - allowed)
    return np.maximum(drop, 0.0)


def realise(
    plan: Plan,
    iterations: int = 3,
    zmp_iterations: int = 2,
    momentum: MomentumConfig | None = DEFAULT_MOMENTUM,
) -> np.ndarray:
    """Plan -> (T, 76) qpos of a balanced, foot-exact motion.

    Plans that ask for it (``conserve_flight_momentum``: two-foot jumps) then get a
    pelvis-pitch offset that makes the pitch angular momentum around each flight nearly
    conserved (``momentum.py``; ``momentum=None`` skips it). ``plan.pelvis_rpy`` is left
    as given; the offset is in ``plan.info["pitch_offset"]``.
    """
    qpos = _realise_balanced(plan, plan.pelvis_rpy, iterations, zmp_iterations)
    if (
        momentum is None
        or not plan.conserve_flight_momentum
        or plan.flight is None
        or not np.any(plan.flight)
    ):
        return qpos
    r = rig()
    windows = flight_windows(np.asarray(plan.flight, bool), momentum.window_s, FPS)
    offset = np.zeros(plan.num_frames)
    for _ in range(momentum.iterations):
        ly, iyy = pitch_momentum(r.model, r.data, qpos, FPS)
        offset = pitch_offset(ly, iyy, windows, momentum, FPS, current=offset)
        rpy = plan.pelvis_rpy.copy()
        rpy[:, 1] += offset
        qpos = _realise_balanced(plan, rpy, iterations, zmp_iterations)
    plan.info["pitch_offset"] = offset
    return qpos


#: take-off / landing drops below this (m) leave a jump's CoM plan as it is
REACH_TOL = 0.005
#: frames around a flight over which its take-off and landing drops are taken, and
#: seconds over which the lowered CoM blends in (during the crouch) and out again
REACH_FRAMES, REACH_BLEND_S = 8, 0.3


def reachable_flights(com_z: np.ndarray, flight: np.ndarray, drop: np.ndarray) -> np.ndarray:
    """A jump's vertical CoM plan lowered where its legs cannot reach the floor.

    A forward jump leaves the floor with the CoM ahead of the feet, so the legs are
    inclined and the planned take-off height is out of their reach; placing the pelvis
    then drops it by several centimetres for the take-off frames alone, which puts into
    the clip a CoM that falls (faster than gravity, feet on the floor) and then shoots up
    at twice the take-off speed: a push-off no body can make (the far forward jumps of
    the default library dipped by 6 cm; the tracker's first attempt kept 1 of 8 sampled
    single far jumps, 4 of 8 with this). So
    every flight whose take-off or landing drop (``drop``: the frames ``REACH_FRAMES``
    around it) exceeds ``REACH_TOL`` gets its whole CoM arc, take-off to landing,
    lowered by that drop, blending in and out over ``REACH_BLEND_S`` in the crouches
    before and after: the flight stays ballistic (a constant shift) and its duration,
    hence its take-off speed, is unchanged. Flights closer than ``2 REACH_FRAMES`` share
    one window (``momentum.flight_windows``). Other flights, and plans without any, are
    left exactly as they are.
    """
    t = np.arange(len(com_z)) / FPS
    lowered = np.zeros(len(com_z))
    for seg in flight_windows(np.asarray(flight, bool), REACH_FRAMES / FPS, FPS):
        depth = float(drop[seg].max())
        if depth <= REACH_TOL:
            continue
        t0, t1 = t[seg[0]], t[seg[-1]]
        w = np.clip((t - (t0 - REACH_BLEND_S)) / REACH_BLEND_S, 0, 1)
        w = np.minimum(w, np.clip(((t1 + REACH_BLEND_S) - t) / REACH_BLEND_S, 0, 1))
        w = w**3 * (10 - 15 * w + 6 * w**2)  # minimum-jerk blends
        lowered = np.maximum(lowered, depth * w)
    return com_z - lowered


def _realise_balanced(plan: Plan, pelvis_rpy: np.ndarray, iterations: int, zmp_iterations: int) -> np.ndarray:
    """Balance and place ``plan`` with the pelvis orientation ``pelvis_rpy`` (T, 3).

    The cart-table model ignores the angular momentum of swinging legs and arms, which
    moves the true ZMP by several centimetres in brisk walking. So after a first
    placement the true (multibody, ``mj_inverse``) ZMP is measured and the cart-table
    reference is shifted by the error, ``zmp_iterations`` times (a fixed-point
    iteration on the ZMP, as in multibody corrections of preview control).
    """
    r = rig()
    t = plan.num_frames
    flight = np.zeros(t, bool) if plan.flight is None else np.asarray(plan.flight, bool)
    pelvis_mat = rpy_to_mat(pelvis_rpy[:, 0], pelvis_rpy[:, 1], pelvis_rpy[:, 2])
    pelvis_offset_z = r.pelvis_height - r.neutral_com[2]
    com_z = plan.com_z if plan.com_z is not None else plan.pelvis_z - pelvis_offset_z
    target = zmp_reference(plan)
    if plan.com_shift is not None:
        target = target + np.einsum(
            "tij,tj->ti", rot.yaw_mat(plan.pelvis_rpy[:, 2])[:, :2, :2], plan.com_shift
        )
    supported = ~flight
    zmp_in = target.copy()
    weight = r.kin.total_mass * 9.81
    if plan.com_z is not None and flight.any():
        com_xy = plan_com_xy(zmp_in, com_z, flight, target[0], FPS)
        _, drop = _place(plan, com_xy, com_z, pelvis_mat, iterations)
        com_z = reachable_flights(com_z, flight, drop)
    for it in range(zmp_iterations + 1):
        com_xy = plan_com_xy(zmp_in, com_z, flight, target[0], FPS)
        qpos, _ = _place(plan, com_xy, com_z, pelvis_mat, iterations)
        if it == zmp_iterations:
            break
        true_zmp, fz = multibody_zmp(r.model, qpos, FPS, r.data)
        ok = supported & (fz > 0.3 * weight)  # take-off / landing frames carry no reliable ZMP
        err = np.where(ok[:, None], true_zmp - target, 0.0)
        err = gaussian_filter1d(np.clip(err, -0.1, 0.1), sigma=1.0, axis=0, mode="nearest")
        zmp_in = zmp_in - err
    plan.info["zmp_ref"] = target
    plan.info["com_plan"] = np.c_[com_xy, com_z]
    return qpos


def _place(plan: Plan, com_xy, com_z, pelvis_mat, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Move the pelvis until the whole-body CoM follows (com_xy, com_z); legs by IK.

    Returns the qpos (T, 76) and the (T,) drop the last step still had to take off the
    pelvis (unsmoothed) so that no leg over-extends: where it is not 0 the CoM does not
    follow ``com_z``."""
    r = rig()
    pelvis_offset_z = r.pelvis_height - r.neutral_com[2]
    angles = plan.angles.copy()
    foot_mats = {side: track.mat() for side, track in plan.feet.items()}
    # first guess: the pelvis sits over the CoM as in the neutral pose
    neutral_off = r.neutral_qpos[:2] - r.neutral_com[:2]
    yaw = rot.yaw_mat(plan.pelvis_rpy[:, 2])[:, :2, :2]
    pelvis = np.c_[com_xy + np.einsum("tij,j->ti", yaw, neutral_off), plan.pelvis_z]
    if plan.com_z is not None:
        pelvis[:, 2] = com_z + pelvis_offset_z
    for _ in range(iterations):
        drop = _reach_drop(pelvis, pelvis_mat, plan)
        if drop.any():  # smooth, but never less than needed nearby
            drop = gaussian_filter1d(maximum_filter1d(drop, size=9), sigma=2.0, mode="nearest")
            pelvis[:, 2] -= drop * 1.02
        _legs(pelvis, pelvis_mat, plan, angles, foot_mats)
        qpos = _assemble(pelvis, pelvis_mat, angles)
        root, local = qpos_to_local_rotations(qpos)
        pos, mats = r.kin.forward(root, local)
        com = r.kin.center_of_mass(pos, mats)
        pelvis[:, :2] += com_xy - com[:, :2]
        if plan.com_z is not None:
            pelvis[:, 2] += com_z - com[:, 2]
    drop = _reach_drop(pelvis, pelvis_mat, plan)
    pelvis[:, 2] -= drop
    _legs(pelvis, pelvis_mat, plan, angles, foot_mats)
    return _assemble(pelvis, pelvis_mat, angles), drop


def _assemble(pelvis, pelvis_mat, angles) -> np.ndarray:
    t = len(pelvis)
    qpos = np.zeros((t, 76))
    qpos[:, :3] = pelvis
    qpos[:, 3:7] = rot.mat_to_quat(pelvis_mat)
    qpos[:, 7:] = angles.reshape(t, 69)
    return qpos
