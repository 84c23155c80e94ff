"""PDP's options. The defaults are PDP's public code (``cfg/bumpem.yaml``: Diffusion Policy's
TransformerForDiffusion and DDPM settings) and the MIND paper's description of its text
variant; ``configs/pdp/paper.toml`` and ``cpu.toml`` set the sizes."""

from __future__ import annotations

from dataclasses import dataclass

from methods.common.config import Need, TrainingConfig


@dataclass
class PDPConfig(TrainingConfig):
    # ------------------------------------------------------------ network (PDP's public code)
    width: int = 256
    enc_layers: int = 2  # encoder over [diffusion-step token, one token per history frame]
    dec_layers: int = 4  # causal decoder over the noisy action tokens, cross-attending to the encoder
    # 4 heads in both. The public code builds its decoder with nhead = emb_dim (256 heads of
    # one dimension each), a bug we do not copy
    heads: int = 4
    p_drop_attn: float = 0.1
    p_drop_emb: float = 0.0
    # ------------------------------------------------------------ observation / action windows
    obs_history: int = 4  # T_obs states, the newest the current one; padded with the episode's first
    action_horizon: int = 2  # T_action: the current and the next action
    execute: int = 1  # actions run before replanning: PDP runs the first and replans every step
    # ------------------------------------------------------------ diffusion
    train_steps: int = 10  # DDPM levels, in training and in (ancestral) sampling
    clip_sample: bool = True  # the predicted x0 clipped to [-1, 1] at every sampling step
    # ------------------------------------------------------------ text
    # "film_obs": the pooled sentence embedding FiLM-modulates (scale and shift) the
    # observation tokens only, nothing reaches the decoder: the MIND paper's description of
    # PDP's text variant (the public code has no text path). "crossattn" (ours, a switch to
    # explain the row): the caption's tokens are also in the decoder's cross-attention memory
    text_cond: str = "film_obs"
    text_dropout: float = 0.0  # captions masked in training (0.1 with classifier-free guidance; ours)
    guidance: float = 1.0  # classifier-free guidance scale at sampling (1: conditional only)
    # ------------------------------------------------------------ training (Diffusion Policy / PDP)
    include_noisy: bool = True  # noisy-execution / clean-action episodes: PDP's own data regime
    batch: int = 512
    iters: int = 80000
    beta1: float = 0.9
    beta2: float = 0.95
    weight_decay: float = 1e-3  # on the weights of linear and attention layers only
    warmup: int = 100  # linear warm-up, then cosine to 0
    ema_power: float = 0.75
    ema_max: float = 0.9999

    method = "pdp"
    positive = "width enc_layers dec_layers heads obs_history action_horizon execute train_steps"

    def check(self, need: Need) -> None:
        need(self.width % self.heads == 0, f"width {self.width} is not divisible by heads {self.heads}")
        need(
            self.execute <= self.action_horizon,
            f"execute {self.execute}: at most action_horizon ({self.action_horizon})",
        )
        need(
            self.text_cond in ("film_obs", "crossattn"),
            f"text_cond {self.text_cond!r}: 'film_obs' or 'crossattn'",
        )
        need(0.0 <= self.text_dropout < 1.0, f"text_dropout {self.text_dropout} not in [0, 1)")
        need(
            0.0 <= self.p_drop_attn < 1.0 and 0.0 <= self.p_drop_emb < 1.0, "dropout probabilities in [0, 1)"
        )
        need(0.0 < self.ema_max < 1.0 and self.ema_power > 0, "ema_max in (0, 1) and ema_power > 0")
