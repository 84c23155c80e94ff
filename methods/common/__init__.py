"""Shared diffusion core (DiT blocks, schedulers, text encoders, EMA), used by every method."""
