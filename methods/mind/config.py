"""MIND's typed config. Field comments say where a value comes from: the paper (MIND,
appendix A), or our choice where the paper is silent (documented in methods/mind/README.md)."""

from __future__ import annotations

from dataclasses import dataclass

from methods.common.config import Need, TrainingConfig


@dataclass
class MINDConfig(TrainingConfig):
    # --- architecture (paper: 6 DiT blocks, width 768, 8 heads per module)
    width: int = 768
    depth: int = 6
    heads: int = 8
    dropout: float = 0.1  # ours
    text_encoder: str = "minilm"  # paper: CLIP ViT-L/14 ("clip:DIR"); offline default MiniLM
    text_layers: int = 2  # paper: two-layer transformer text adapter
    text_cond: str = "crossattn"  # paper; "adaln" is row R1 of its ablation (the paper's Table 2)
    use_hip: bool = True
    use_iip: bool = True
    use_vae: bool = True  # False: HIP/IIP work on raw (z-scored) states
    # --- intent VAE (paper: 1D causal ResNet, downsampling 4, latent 32, lambda_KL 1e-5)
    latent_dim: int = 32
    downsample: int = 4
    vae_width: int = 256  # ours
    vae_blocks: int = 1  # ResNet blocks per resolution; ours
    kl_weight: float = 1e-5
    vae_iters: int = 20000  # ours
    vae_batch: int = 256  # ours
    vae_lr: float = 2e-4  # ours
    vae_whole_fraction: float = 0.25  # share of VAE batches from HIP's resampled sequences; ours
    # --- horizons (paper: h = 16, L = 16, action chunk 4, HIP sequences resampled to 16)
    history: int = 16
    future: int = 16
    chunk: int = 4
    # actions of each chunk executed before the policy is asked again (receding horizon);
    # None: all of them. The paper gives the prediction horizon (4), not how many of the
    # predicted actions run; ours, see methods/mind/README.md
    execute: int | None = None
    # leading actions of each new chunk fixed to the previous chunk's actions that were
    # predicted but not executed (needs execute + overlap <= chunk), the rest sampled to agree
    # with them by inpainting: consecutive chunks then continue one plan instead of being
    # independent draws; ours, 0 = off (the paper's independent chunks). See
    # methods/mind/README.md.
    overlap: int = 0
    hip_frames: int = 16
    # --- diffusion (paper silent on steps: ours)
    train_steps: int = 100
    sample_steps: int = 10
    guidance: float = 3.5  # paper
    # ADiT's own scale; None: the same as ``guidance``. The paper gives one scale "during
    # diffusion sampling" without saying whether the action model is guided too.
    action_guidance: float | None = None
    # std of the Gaussian DDIM starts from in HIP, IIP and ADiT: 1 samples the trained
    # distribution, below 1 leans towards its denser modes (a "temperature"); ours, the
    # paper samples at 1. Measured on val in methods/mind/README.md.
    temperature: float = 1.0
    text_mask_prob: float = 0.1  # paper
    hip_hidden: str = "clean"  # how HIP/IIP hidden states are taken in training (README); ours
    # --- training (paper: batch 448, 80K iterations)
    iters: int = 80000
    batch: int = 448
    lr: float = 1e-4  # ours
    weight_decay: float = 1e-4
    warmup: int = 1000
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    # further EMA decays tracked in the same training, each written next to the model as
    # ``model_ema<decay>.pt``: the checkpoint that training with ``ema_decay = <decay>`` would
    # give (the extra averages draw no random numbers), so one training compares several
    # decays on the same weights' path. Ours; () = none.
    ema_extra: tuple[float, ...] = ()
    include_noisy: bool = True  # PDP-style noisy-state / clean-action episodes
    # how training windows are drawn: "frames" uniformly over every frame of the train split
    # (families weigh by their frames), "family" a family uniformly, then a frame within it
    # (short or scarce families, e.g. a one-foot hop at 1.6 % of the default frames, weigh as
    # much as any other). Ours; the paper does not say.
    sampling: str = "frames"
    # what ADiT diffuses (ours; the paper says "actions"): "absolute" PD targets scaled to
    # [-1, 1] by the data's range, or "delta": targets minus the current joint angles (read
    # from the last state of the history), z-scored. See methods/mind/README.md.
    action_space: str = "absolute"
    # std of Gaussian noise added in training to the z-scored state history that conditions
    # IIP (through the VAE) and ADiT, so the policy sees states a little off the expert's
    # and learns to act from them (closed loop drifts there); ours, 0 = off (the paper's)
    history_noise: float = 0.0
    # ADiT's adaptive norms also receive an MLP embedding of the newest state of the history
    # (the state the chunk is chosen in), next to the whole history by cross-attention: every
    # block is modulated by the exact current state instead of reading it through one
    # ``width``-wide token (358 -> 128 at the cpu size). Ours; false = the paper's
    # cross-attention only. See methods/mind/README.md.
    state_adaln: bool = False
    # IIP's and ADiT's adaptive norms also receive the elapsed time of the episode (the
    # current frame index, sinusoidal features through an MLP). The paper is silent on how
    # the policy knows where it is in HIP's whole-episode plan; from the history alone it
    # cannot tell during a held pose (16 frames of a still lunge look alike whether it began
    # 0.5 s or 1.5 s ago), so it must guess when to move on. Ours; false = the paper's
    # (no clock). The policy counts the frames it has acted for since ``begin``. Measured
    # with the cpu config: much better text matching, no fewer falls (methods/mind/README.md).
    elapsed_time: bool = False
    # IIP's loss leaves out the intent tokens of future frames past an episode's end (the
    # windows repeat the last state there, so without it IIP learns to hold still near the
    # end). false: every token counts, as the trainer did before this field (ours)
    iip_future_mask: bool = True
    # --- the words of training captions (ours; both off: the recipe shipped before them).
    # Probability that a window's caption is replaced by one of its paraphrases
    # (harness.motion.paraphrase: the library's templates in other words; the library and its
    # data hash stay as they are), drawn from (seed, epoch, window)
    paraphrase: float = 0.0
    # paraphrases per caption the draw chooses from, by index: a fixed set, all in the token
    # cache before training starts
    paraphrases_per_caption: int = 8
    # probability that a window whose frame lies in the later segment of a composition clip
    # (the wave of walk_then_wave, the walk of turn_then_walk, the jumps of squat_then_jump)
    # takes a caption of that segment's behaviour, its HIP target then that segment alone: windows
    # in which the caption has just changed, as in ``harness generate --text A --text B --at S``
    # (harness.motion.segments; docs/mind.md). Needs the motion library the data was collected from
    switch_captions: float = 0.0

    method = "mind"
    positive = (
        "width depth heads latent_dim history future chunk hip_frames train_steps sample_steps vae_batch "
        "text_layers paraphrases_per_caption"
    )

    def check(self, need: Need) -> None:
        need(self.width % self.heads == 0, f"width {self.width} is not divisible by heads {self.heads}")
        need(
            self.text_cond in ("crossattn", "adaln"), f"text_cond {self.text_cond!r}: 'crossattn' or 'adaln'"
        )
        need(self.hip_hidden in ("clean", "noisy"), f"hip_hidden {self.hip_hidden!r}: 'clean' or 'noisy'")
        need(
            self.action_space in ("absolute", "delta"),
            f"action_space {self.action_space!r}: 'absolute' or 'delta'",
        )
        need(self.sampling in ("frames", "family"), f"sampling {self.sampling!r}: 'frames' or 'family'")
        try:
            self.ema_extra = tuple(float(d) for d in self.ema_extra)
        except (TypeError, ValueError):
            need(False, f"ema_extra {self.ema_extra!r}: a list of decays")
        need(all(0.0 < d < 1.0 for d in self.ema_extra), f"ema_extra {self.ema_extra}: decays in (0, 1)")
        need(self.ema_decay not in self.ema_extra, f"ema_extra repeats ema_decay {self.ema_decay}")
        need(self.downsample in (1, 2, 4, 8), f"downsample {self.downsample}: 1, 2, 4 or 8")
        for name in ("history", "future", "hip_frames"):
            need(
                getattr(self, name) % self.downsample == 0,
                f"{name} {getattr(self, name)} is not a multiple of downsample {self.downsample}",
            )
        need(
            self.execute is None or 1 <= self.execute <= self.chunk,
            f"execute {self.execute}: between 1 and chunk ({self.chunk}), or unset (all of the chunk)",
        )
        need(self.overlap >= 0, f"overlap {self.overlap} must be >= 0")
        need(
            self.overlap <= self.chunk - (self.execute or self.chunk),
            f"overlap {self.overlap}: at most chunk - execute ({self.chunk} - {self.execute or self.chunk}) "
            "actions of a chunk are left unexecuted to overlap the next",
        )
        need(self.sample_steps <= self.train_steps, "sample_steps must be <= train_steps")
        need(0.0 <= self.text_mask_prob < 1.0, f"text_mask_prob {self.text_mask_prob} not in [0, 1)")
        need(self.vae_iters >= 0, "vae_iters must be >= 0")
        need(self.history_noise >= 0, f"history_noise {self.history_noise} must be >= 0")
        for name in ("paraphrase", "switch_captions"):
            value = getattr(self, name)
            need(0.0 <= value <= 1.0, f"{name} {value}: a probability in [0, 1]")
        need(self.temperature >= 0, f"temperature {self.temperature} must be >= 0")
        need(
            self.action_guidance is None or self.action_guidance >= 0,
            f"action_guidance {self.action_guidance} must be >= 0 (or unset: the same as guidance)",
        )

    def to_dict(self) -> dict:
        """The fields, less those added after the shipped checkpoint that are at their defaults:
        a config that leaves them off keeps the key (training resume points, the pipeline's
        stages) it had before they existed."""
        out = super().to_dict()
        for name, default in _LATER_DEFAULTS.items():
            if out[name] == default:
                del out[name]
        return out

    @property
    def intent_tokens(self) -> tuple[int, int, int]:
        """(HIP, IIP target, IIP history) token counts."""
        d = self.downsample if self.use_vae else 1
        return self.hip_frames // d, self.future // d, self.history // d


#: fields added after the shipped checkpoint's config, at the values that train what it trained
_LATER_DEFAULTS = {"paraphrase": 0.0, "paraphrases_per_caption": 8, "switch_captions": 0.0}
