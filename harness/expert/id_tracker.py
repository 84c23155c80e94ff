"""The default tracking expert: contact-aware inverse dynamics, converted to PD targets.

At every 30 Hz control step, for the current simulator state (q, v):

1. desired accelerations a* = a_ref + kp (q_ref (-) q) + kd (v_ref - v) on every DoF,
   root included (``(-)`` is MuJoCo's differentiatePos on the free joint). The
   feed-forward a_ref is the *forward* difference (v_ref[k+1] - v_ref[k]) / dt: the
   acceleration that carries the reference over the coming control interval. The
   central difference lags it by half a frame, which on the default library cost
   the tracker most hops, jogs and fast walks (``feedforward = "central"`` keeps it).
   Around a jump (a reference flight of ``sync_min_frames`` or more) the reference
   frame follows the body's own ballistic clock rather than the wall clock, and the
   root is held over the feet where they stand rather than where the reference's do
   (``_sync_frame``, ``anchor_window``): a take-off a little off the reference's
   otherwise makes the tracker chase a still-airborne reference after landing;
2. contact forces at the current floor contacts in linearised friction cones
   (a pyramid of ``cone_edges`` edges, friction ``mu``): f = D beta, beta >= 0;
3. one bounded least-squares problem over x = (qacc, beta)

       min  w_root^2 |M_r qacc + h_r - J_r^T f|^2  +  |W (qacc - a*)|^2  +  eps^2 |beta|^2

   where the first term is the unactuated root's equations of motion (weighted far
   above tracking: the root can only be moved through the contacts), plus rows asking
   the contact points not to accelerate (no rolling over a sole edge) — solved by
   eliminating qacc (unconstrained) through its normal equations and an NNLS in beta;
4. joint torques from the remaining rows of the equations of motion,
   tau = M_j qacc + h_j - J_j^T f, clipped to the effort limit;
5. PD targets that produce tau at the middle of the control interval:
   target = q_mid + (tau + kd_pd v_mid) / kp_pd with (q_mid, v_mid) predicted from the
   solved qacc half an interval ahead. Without that lead the humanoid falls in seconds.

Only actuators and contacts act on the body; no external force is ever applied.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from scipy.optimize import nnls

from harness.expert.reference import Reference
from harness.sim import skeleton as sk
from harness.sim.model import SimConfig


@dataclass(frozen=True)
class TrackerConfig:
    """Gains and weights of the inverse-dynamics tracker (all documented choices)."""

    joint_omega: float = 14.0  # rad/s: critically damped joint tracking (kp = w^2, kd = 2 w)
    root_pos_omega: float = 8.0
    root_rot_omega: float = 10.0
    root_weight: float = 100.0  # weight of the root equations of motion vs tracking rows
    root_track_weight: float = 1.0  # weight of the root acceleration tracking rows
    joint_track_weight: float = 1.0
    leg_track_weight: float = 1.0
    force_reg: float = 1e-3  # regularisation of contact-force coefficients (per N)
    mu: float = 0.8  # friction used by the planner (the floor's is 1.0: a safety margin)
    cone_edges: int = 4
    lead: float = 0.5  # PD target predicted this fraction of a control interval ahead
    contact_weight: float = 5.0  # weight of "contact points do not accelerate" rows (0: off)
    contact_damping: float = 10.0  # 1/s: those rows ask for qacc = -damping * velocity
    feedforward: str = "forward"  # reference acceleration: "forward" or "central" differences
    flight_sync: bool = True  # follow the reference's flights by the body's own ballistic clock
    sync_window: int = 10  # frames around a reference flight in which that clock applies
    sync_min_frames: int = 6  # shorter flights (a jog's 2, a hop's 5) are not synchronised
    anchor_window: int = 48  # frames around such a flight in which the root follows the feet (0: off)

    def __post_init__(self):
        if self.feedforward not in ("forward", "central"):
            raise ValueError(
                f"id_tracker feedforward must be 'forward' or 'central', not {self.feedforward!r}"
            )

    def to_dict(self) -> dict:
        return asdict(self)


class InverseDynamicsTracker:
    """Maps (reference frame, simulator state) to the env's 69 PD targets.

    Keeps a scratch MjData of its own: it never writes to the simulator.
    """

    name = "id_tracker"
    #: gain sets ``harness collect`` goes on with after a failed rollout, in order. The first
    #: four were picked greedily on 12 train clips of each of the 12 hardest families (clean
    #: rollouts, restarting from frame 0): the defaults track 67.4 % of them, adding these in
    #: turn 79.9, 84.7, 87.5, 88.2 %; the last four raised walk forward most on that sample
    default_retries = (
        {"mu": 0.7}, {"contact_weight": 0.0}, {"lead": 0.4}, {"contact_damping": 20.0},
        {"contact_damping": 5.0}, {"contact_weight": 3.0}, {"joint_omega": 12.0}, {"leg_track_weight": 2.0},
    )  # fmt: skip
    #: and how: back up 30..60 frames (1-2 s, before a jump's take-off) rather than start
    #: over, at most 48 rollouts per episode. On 12 train clips of each of the five hardest
    #: families (README, "Retries and rewinds") this tracks 93 % against 72 % for starting over
    default_search = {"rewind": 30, "max_attempts": 48}

    def __init__(
        self, model: mujoco.MjModel, config: TrackerConfig = TrackerConfig(), sim: SimConfig = SimConfig()
    ):
        self.model = model
        self.cfg = config
        self.data = mujoco.MjData(model)
        self.dt = sim.substeps / sim.physics_hz
        self.nv = model.nv
        self.kp_pd = model.actuator_gainprm[:, 0].copy()
        self.kd_pd = -model.actuator_biasprm[:, 2].copy()
        self.effort = model.actuator_forcerange[:, 1].copy()
        self._M = np.zeros((self.nv, self.nv))
        self._jacp = np.zeros((3, self.nv))
        w = np.full(self.nv, config.joint_track_weight)
        w[:6] = config.root_track_weight
        leg_dofs = [
            6 + 3 * (sk.BODY_INDEX[n] - 1) + k
            for n in ("L_Hip", "L_Knee", "L_Ankle", "R_Hip", "R_Knee", "R_Ankle")
            for k in range(3)
        ]
        w[leg_dofs] = config.leg_track_weight
        self._w = w
        kp = np.full(self.nv, config.joint_omega**2)
        kd = np.full(self.nv, 2 * config.joint_omega)
        kp[:3], kd[:3] = config.root_pos_omega**2, 2 * config.root_pos_omega
        kp[3:6], kd[3:6] = config.root_rot_omega**2, 2 * config.root_rot_omega
        self._kp, self._kd = kp, kd
        angles = np.arange(config.cone_edges) * 2 * np.pi / config.cone_edges
        self._edges = np.stack([np.cos(angles), np.sin(angles)], -1)  # tangent-plane directions
        self._floor = 0  # geom 0 is the floor plane
        self._dq = np.zeros(self.nv)
        self._ankles = np.array([sk.BODY_INDEX["L_Ankle"], sk.BODY_INDEX["R_Ankle"]]) + 1  # MuJoCo body ids
        self.last_info: dict = {}

    def act(self, ref: Reference, k: int, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """PD targets (69,) for control step k (reference frame k) at state (qpos, qvel)."""
        m, d, cfg = self.model, self.data, self.cfg
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, self._M)
        M, h = self._M, d.qfrc_bias.copy()

        # floor contacts, grouped by body: one 6D Jacobian per touching body, and for
        # every contact point a friction pyramid (3 x edges) mapped to generalized forces
        points, dirs_all, bodies = [], [], []
        for c in range(d.ncon):
            con = d.contact[c]
            if con.geom1 != self._floor and con.geom2 != self._floor:
                continue
            other = con.geom2 if con.geom1 == self._floor else con.geom1
            frame = con.frame.reshape(3, 3)
            normal = frame[0] if con.geom1 == self._floor else -frame[0]
            dirs_all.append(
                normal[None]
                + cfg.mu * (self._edges[:, :1] * frame[1][None] + self._edges[:, 1:] * frame[2][None])
            )
            points.append(con.pos.copy())
            bodies.append(int(m.geom_bodyid[other]))
        nc = len(points)
        i = self._sync_frame(ref, k, nc) if cfg.flight_sync else ref.frame(k)
        mujoco.mj_differentiatePos(m, self._dq, 1.0, qpos, ref.qpos[i])
        if nc and cfg.anchor_window and self._jump_near(ref, k, cfg.anchor_window) is not None:
            # around a jump, hold the root over the feet where they landed rather than
            # where the reference's did: chasing the landing's offset drives the next take-off
            self._dq[:2] += d.xpos[self._ankles, :2].mean(0) - ref.body_pos[i, self._ankles - 1, :2].mean(0)
        a_ref = ref.qacc_next[i] if cfg.feedforward == "forward" else ref.qacc[i]
        a_des = a_ref + self._kp * self._dq + self._kd * (ref.qvel[i] - qvel)
        w_r = cfg.root_weight
        body_jac = {}
        for body in set(bodies):
            jp, jr = np.zeros((3, self.nv)), np.zeros((3, self.nv))
            mujoco.mj_jacBody(m, d, jp, jr, body)
            body_jac[body] = (jp, jr, d.xpos[body].copy())
        if nc:
            gen = np.empty((self.nv, nc * cfg.cone_edges))
            jc = np.empty((3 * nc, self.nv))
            for j, (point, dirs, body) in enumerate(zip(points, dirs_all, bodies, strict=True)):
                jp, jr, origin = body_jac[body]
                # Jacobian of the contact point: J_p - [r]x J_r, r from the body origin
                rx, ry, rz = point - origin
                jpt = jp - np.array([[0.0, -rz, ry], [rz, 0.0, -rx], [-ry, rx, 0.0]]) @ jr
                jc[3 * j : 3 * j + 3] = jpt
                gen[:, j * cfg.cone_edges : (j + 1) * cfg.cone_edges] = jpt.T @ dirs.T
        else:
            gen = np.zeros((self.nv, 0))
        nb = gen.shape[1]
        # rows: root dynamics (6), tracking (nv), [contact points at rest (3 nc)]
        a_q = np.concatenate([w_r * M[:6], np.diag(self._w)])
        a_b = np.concatenate([-w_r * gen[:6], np.zeros((self.nv, nb))])
        b = np.concatenate([-w_r * h[:6], self._w * a_des])
        if nc and cfg.contact_weight > 0:
            # contact points should not accelerate (no rolling or slipping): damp their
            # velocity instead of letting the tracking rows tip a foot over an edge
            wc = cfg.contact_weight
            a_q = np.concatenate([a_q, wc * jc])
            a_b = np.concatenate([a_b, np.zeros((3 * nc, nb))])
            b = np.concatenate([b, -wc * cfg.contact_damping * (jc @ qvel)])
        # eliminate qacc (unconstrained) through the normal equations of a_q, which the
        # diagonal tracking rows keep well conditioned; then an NNLS in beta alone
        rhs = np.column_stack([a_b, b])
        x = np.linalg.solve(a_q.T @ a_q, a_q.T @ rhs)  # (nv, nb + 1)
        proj = rhs - a_q @ x  # residuals of the best qacc, per column
        if nb:
            reg = cfg.force_reg * np.eye(nb)
            beta, _ = nnls(
                np.concatenate([proj[:, :nb], reg]),
                np.concatenate([proj[:, nb], np.zeros(nb)]),
                maxiter=50 * nb,
            )
            qacc = x[:, nb] - x[:, :nb] @ beta
            gen_f = gen @ beta
        else:  # airborne: only the joints can be controlled
            qacc = x[:, 0]
            gen_f = np.zeros(self.nv)
        tau_wanted = M[6:] @ qacc + h[6:] - gen_f[6:]
        tau = tau_wanted.clip(-self.effort, self.effort)

        lead = cfg.lead * self.dt
        v_mid = qvel[6:] + qacc[6:] * lead
        q_mid = qpos[7:] + qvel[6:] * lead + 0.5 * qacc[6:] * lead**2
        target = q_mid + (tau + self.kd_pd * v_mid) / self.kp_pd
        self.last_info = {
            "frame": i,
            "contacts": nc,
            "saturated": int(np.count_nonzero(tau != tau_wanted)),
            "root_residual": float(np.linalg.norm(M[:6] @ qacc + h[:6] - gen_f[:6])),
        }
        return np.clip(target, -np.pi, np.pi)

    def _sync_frame(self, ref: Reference, k: int, nc: int) -> int:
        """The reference frame to track at step k, with flights synchronised.

        A take-off a little short or long of the reference's shortens or stretches the
        flight, and the clock-driven reference then asks for the wrong thing at the wrong
        time: legs still tucked when the body lands early, and on the ground a root far
        below its airborne target, which the tracker chases by jumping again (the bounce
        that lost most double jumps). So near a reference flight (a, b):

        - while the body is airborne, track the flight frame with the same time to landing
          as the body's own ballistic arc (its CoM falling to the reference's landing CoM);
        - while it is on the floor but the reference is airborne, hold the take-off frame
          (a - 1: keep pushing) while its CoM still rises at half the reference's take-off
          speed or more, the landing frame b once it does not (it has landed).
        """
        flight = self._jump_near(ref, k, self.cfg.sync_window)
        if flight is None:
            return ref.frame(k)
        a, b = flight
        if nc and not a <= k < b:  # on the floor, and so is the reference
            return ref.frame(k)
        mujoco.mj_subtreeVel(self.model, self.data)
        vz = self.data.subtree_linvel[0, 2]
        if nc == 0:
            z = self.data.subtree_com[0, 2] - ref.com[ref.frame(b), 2]
            g = -self.model.opt.gravity[2]
            t_land = (vz + np.sqrt(max(vz * vz + 2 * g * z, 0.0))) / g
            return ref.frame(int(np.clip(b - round(t_land / self.dt), a, b)))
        # still pushing off (rising fast) or already landed
        v_takeoff = (ref.com[ref.frame(a), 2] - ref.com[ref.frame(a - 1), 2]) / self.dt
        return ref.frame(a - 1 if vz > 0.5 * v_takeoff else b)

    def _jump_near(self, ref: Reference, k: int, window: int) -> tuple[int, int] | None:
        """The first reference flight of ``sync_min_frames`` or more within ``window``
        frames of step k, as (first airborne frame, first frame back on the floor)."""
        return next(
            (
                (a, b)
                for a, b in ref.flights
                if b - a >= self.cfg.sync_min_frames and a - window <= k <= b + window
            ),
            None,
        )
