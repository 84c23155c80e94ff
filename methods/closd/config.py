"""The planner's and the loop's options. Defaults follow CLoSD's public code (DiP: MDM's
trans_dec, 10 diffusion steps, x0 prediction, 10 % text dropout, CFG 5, a 1 s prefix and 2 s
horizon); ``configs/closd/*.toml`` set sizes."""

from __future__ import annotations

from dataclasses import dataclass, field

from methods.common.config import Need, TrainingConfig


@dataclass
class ClosdConfig(TrainingConfig):
    # ------------------------------------------------------------ frames
    # the planner works at 30 / frame_step fps (DiP: 20 fps); plans are interpolated to 30 fps
    # for the tracker. Ours: 15 fps, so a 3 s crop is 45 tokens on a CPU
    frame_step: int = 2
    prefix_s: float = 1.0  # clean prefix of recent frames
    horizon_s: float = 2.0  # frames planned per call; the loop replans every horizon_s
    # ------------------------------------------------------------ network (DiP)
    width: int = 512
    layers: int = 8
    heads: int = 4
    ffn: int = 1024
    dropout: float = 0.1
    # ------------------------------------------------------------ diffusion (DiP)
    train_steps: int = 10
    text_dropout: float = 0.1
    guidance: float = 5.0
    # ------------------------------------------------------------ tracker (the harness's expert)
    expert: str = "id_tracker"
    expert_config: dict = field(default_factory=dict)  # one gain set for every rollout
    # ------------------------------------------------------------ training (DiP)
    batch: int = 64
    iters: int = 200000
    weight_decay: float = 0.0
    warmup: int = 100
    ema_decay: float = 0.9999
    grad_clip: float = 1.0

    method = "closd"
    positive = "frame_step width layers heads ffn train_steps"

    def check(self, need: Need) -> None:
        need(self.width % self.heads == 0, f"width {self.width} is not divisible by heads {self.heads}")
        need(self.prefix_frames >= 1 and self.horizon_frames >= 1, "prefix and horizon of at least one frame")
        need(abs(self.horizon_s * 30 / self.frame_step - self.horizon_frames) < 1e-6,
             f"horizon_s {self.horizon_s} is not a whole number of planner frames")  # fmt: skip
        need(0.0 <= self.text_dropout < 1.0, f"text_dropout {self.text_dropout} not in [0, 1)")

    @property
    def prefix_frames(self) -> int:
        return int(round(self.prefix_s * 30 / self.frame_step))

    @property
    def horizon_frames(self) -> int:
        return int(round(self.horizon_s * 30 / self.frame_step))

    @property
    def replan_every(self) -> int:
        """Control steps (30 Hz) between plans."""
        return self.horizon_frames * self.frame_step
