"""Shared diffusion core (DiT blocks, schedulers, text encoders, EMA): issue 6."""
