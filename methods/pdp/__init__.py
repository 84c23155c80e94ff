"""PDP (Truong et al., SIGGRAPH Asia 2024) as a method plugin: diffusion over actions only,
with the text variant the MIND paper compares against (docs/pdp.md)."""
