"""UniPhys (Wu et al., ICCV 2025) as a method plugin: diffusion forcing over joint
action-state tokens, with a latent action space (docs/uniphys.md)."""
