"""UniPhys's options. Defaults follow its public code (``config/diffusion_forcing``:
``df_humanoid.yaml``) and the MIND paper's description; ``configs/uniphys/*.toml`` set sizes."""

from __future__ import annotations

from dataclasses import dataclass

from methods.common.config import Need, TrainingConfig


@dataclass
class UniPhysConfig(TrainingConfig):
    # ------------------------------------------------------------ tokens
    # "latent": a token's action part is the 32-d latent of a frozen state-conditioned action
    # decoder (UniPhys uses PULSE's; ours is trained first on the same data, action_vae.py);
    # "raw": the 69 PD targets themselves (the public code supports both)
    action_space: str = "latent"
    # ------------------------------------------------------------ action VAE (latent only; ours)
    vae_latent: int = 32
    vae_width: int = 512
    vae_layers: int = 3
    vae_kl: float = 1e-3
    vae_iters: int = 20000
    vae_batch: int = 1024
    vae_lr: float = 1e-3
    # ------------------------------------------------------------ network (public code)
    width: int = 768
    layers: int = 12
    heads: int = 8
    ffn: int = 2048
    dropout: float = 0.1
    k_emb: int = 64  # sinusoidal noise-level embedding, concatenated to each token's input
    window: int = 32  # training window, frames (one token per frame)
    # ------------------------------------------------------------ diffusion forcing
    train_steps: int = 50  # noise levels; every token draws its own in training
    snr_clip: float = 5.0  # loss weight min(SNR, 5) (x0 prediction)
    clip_noise: float = 1.0  # noise clamped to [-1, 1] (training and sampling)
    # ------------------------------------------------------------ text
    # "token": the pooled sentence embedding, projected, is one cross-attention memory token
    # (the public code); "adaln": it scales and shifts every token's features (the MIND
    # paper's description, "AdaLN"; ours: one FiLM layer after the input MLP)
    text_cond: str = "token"
    cond_dropout: float = 0.1
    guidance: float = 2.5
    # ------------------------------------------------------------ inference (public code)
    context: int = 4  # executed frames the next chunk is conditioned on
    horizon: int = 8  # frames predicted per chunk; all of their actions are executed
    sample_steps: int = 5  # DDIM steps, eta 0
    # "pyramid": a frame starts denoising once the previous one is clean (the public code's
    # autoregressive scheduling matrix); "full": all frames of a chunk denoised together
    schedule: str = "pyramid"
    stabilization: int = 2  # the clean context is shown at this noise level (of train_steps)
    warmup_steps: int = 2  # neutral-hold steps at an episode's start (zero latent / neutral targets)
    # ------------------------------------------------------------ training (public code)
    include_noisy: bool = True
    batch: int = 512
    iters: int = 80000
    weight_decay: float = 1e-4
    warmup: int = 10000
    grad_clip: float = 1.0

    method = "uniphys"
    positive = "width layers heads ffn k_emb window train_steps context horizon sample_steps vae_latent vae_width vae_layers vae_batch"

    def check(self, need: Need) -> None:
        need(self.width % self.heads == 0, f"width {self.width} is not divisible by heads {self.heads}")
        need(self.action_space in ("latent", "raw"), f"action_space {self.action_space!r}: 'latent' or 'raw'")
        need(self.text_cond in ("token", "adaln"), f"text_cond {self.text_cond!r}: 'token' or 'adaln'")
        need(self.schedule in ("pyramid", "full"), f"schedule {self.schedule!r}: 'pyramid' or 'full'")
        need(self.context + self.horizon <= self.window, "context + horizon must fit in the training window")
        need(self.sample_steps <= self.train_steps, "sample_steps must be <= train_steps")
        need(
            0 <= self.stabilization < self.train_steps,
            f"stabilization {self.stabilization} not in [0, train_steps)",
        )
        need(0.0 <= self.cond_dropout < 1.0, f"cond_dropout {self.cond_dropout} not in [0, 1)")
        need(self.vae_iters >= 0 and self.warmup_steps >= 0, "vae_iters and warmup_steps must be >= 0")

    @property
    def action_width(self) -> int:
        return self.vae_latent if self.action_space == "latent" else 69
