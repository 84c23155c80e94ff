"""MIND: multi-scale intent diffusion (intent VAE, HIP, IIP, ADiT): issue 6."""
