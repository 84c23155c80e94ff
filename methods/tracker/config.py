"""The learned tracker's options: its input, its output, the expert it is distilled from, and
the behaviour cloning + DAgger schedule (docs/tracker.md). ``configs/tracker/*.toml`` set sizes.

``text_encoder`` and ``guidance`` come with ``TrainingConfig`` and are unused: a tracker reads
no text."""

from __future__ import annotations

from dataclasses import dataclass, field

from methods.common.config import Need, TrainingConfig

ACTIONS = ("residual", "absolute")
FLIGHTS = ("expert", "clock")


@dataclass
class LearnedTrackerConfig(TrainingConfig):
    # ------------------------------------------------------------ input
    #: reference frames k, k+1, ..., k+future-1 in the input (methods.tracker.features)
    future: int = 5
    # ------------------------------------------------------------ output
    #: "residual": PD targets = the joint angles of reference frame k + residual_frame plus the
    #: network's output; "absolute": the network's output is the PD targets themselves
    action: str = "residual"
    #: which frame the residual is over. The expert's PD targets lead the reference: on a
    #: 58-clip sample of Phys-GT their RMS distance to frame k's angles is 0.051 rad, to
    #: k+1's 0.036, k+2's 0.026, k+3's 0.028
    residual_frame: int = 2
    # ------------------------------------------------------------ network (an MLP, SiLU)
    width: int = 512
    layers: int = 3  # hidden layers
    # ------------------------------------------------------------ the expert that labels
    expert: str = "id_tracker"  # a harness.experts entry point
    expert_config: dict = field(default_factory=dict)  # its config over its defaults
    #: what the tracker learns at the reference's flights. "expert": the expert's labels as it
    #: gives them (id_tracker's flight clock and anchor around a jump); "clock": the reference
    #: followed by the wall clock, the labelling expert given the reference without its
    #: flights (no clock, no anchor), and the Phys-GT rows its flight logic labelled (within
    #: sync/anchor window of a synchronised flight) left out of behaviour cloning
    flights: str = "expert"
    # ------------------------------------------------------------ behaviour cloning (Phys-GT)
    include_noisy: bool = True  # the noisy-execution episodes too (their labels are clean)
    stats_rows: int = 100000  # rows the normalisers are fitted on (drawn from the seed)
    batch: int = 256
    iters: int = 24000  # behaviour-cloning iterations
    lr: float = 3e-4
    warmup: int = 200
    checkpoint_every: int = 1000
    grad_clip: float = 1.0
    # ------------------------------------------------------------ DAgger rounds
    #: rounds after behaviour cloning: each rolls the current tracker out from the neutral
    #: pose on ``dagger_episodes`` train clips, the expert labels every state it visits, the
    #: rows join the data and training goes on for ``dagger_iters`` iterations
    dagger_rounds: int = 4
    dagger_episodes: int = 96
    dagger_envs: int = 16  # episodes simulated together
    dagger_iters: int = 5000
    dagger_lr: float = 1e-4
    #: probability that the expert drives a segment of a round-1 episode (classic DAgger's
    #: beta), times ``dagger_beta_decay`` each round; the student drives the others
    dagger_beta: float = 0.5
    dagger_beta_decay: float = 0.5
    dagger_segment: int = 8  # frames per segment
    #: share of each batch drawn from the DAgger rows once there are some (the rest: Phys-GT)
    dagger_share: float = 0.5
    #: pushes during the DAgger rollouts (harness.rollout.perturb's spec; "" none)
    push: str = "push:dv=0.5,every=2"
    #: a DAgger episode stops when the mean body distance to its reference exceeds this (m;
    #: Phys-GT's failure criterion) or the root falls below 0.3 m; its rows up to then are kept
    fail_distance: float = 0.5
    # ------------------------------------------------------------ the planner's plans (ours)
    #: a CLoSD planner checkpoint: a share ``plan_share`` of each DAgger round's episodes
    #: track an open-loop plan of that planner (plan-then-track's reference, sampled with
    #: ``plan_guidance`` for a train clip's caption, as long as the clip) instead of a library
    #: clip, so the student also learns from the states imperfect plans lead it to; "" none
    plans_from: str = ""
    plan_share: float = 0.5
    plan_guidance: float = 1.0

    method = "tracker"
    positive = "future width layers stats_rows dagger_episodes dagger_envs dagger_segment"

    def check(self, need: Need) -> None:
        need(self.action in ACTIONS, f"action {self.action!r}: one of {', '.join(ACTIONS)}")
        need(self.flights in FLIGHTS, f"flights {self.flights!r}: one of {', '.join(FLIGHTS)}")
        need(self.residual_frame >= 0, f"residual_frame {self.residual_frame} must be >= 0")
        need(self.action != "residual" or self.residual_frame < self.future,
             f"residual_frame {self.residual_frame} must be one of the input's frames (< future {self.future})")  # fmt: skip
        need(self.dagger_rounds >= 0, f"dagger_rounds {self.dagger_rounds} must be >= 0")
        need(
            self.dagger_iters >= 1 or self.dagger_rounds == 0,
            f"dagger_iters {self.dagger_iters} must be >= 1",
        )
        for name in ("dagger_beta", "dagger_beta_decay", "dagger_share", "plan_share"):
            need(0.0 <= getattr(self, name) <= 1.0, f"{name} {getattr(self, name)} not in [0, 1]")
        need(self.fail_distance > 0, f"fail_distance {self.fail_distance} must be > 0")
        need(self.grad_clip >= 0, f"grad_clip {self.grad_clip} must be >= 0")
        need(isinstance(self.expert_config, dict), f"expert_config {self.expert_config!r}: a table of fields")
        if self.push:
            from harness.rollout.perturb import parse_perturb

            try:
                parse_perturb(self.push)
            except ValueError as err:
                need(False, f"push {self.push!r}: {err}")

    def to_dict(self) -> dict:
        """Without planner plans, the config (and so a training's key) as before their fields."""
        out = super().to_dict()
        if not self.plans_from:
            for name in ("plans_from", "plan_share", "plan_guidance"):
                del out[name]
        return out

    def round_beta(self, round_index: int) -> float:
        """The expert's share of the segments in DAgger round ``round_index`` (0-based)."""
        return self.dagger_beta * self.dagger_beta_decay**round_index
