"""MIND: multi-scale intent diffusion (intent VAE, HIP, IIP, ADiT); docs/mind.md."""
