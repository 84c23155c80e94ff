"""Method plugins (MIND and re-implemented baselines), found through the
``harness.methods`` entry-point group. A method maps (text, state history) to PD
targets and nothing else; the harness owns the simulator, rollout loop and metrics."""
