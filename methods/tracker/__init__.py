"""A learned tracker in PHC's role: an MLP from (simulator state, the next reference frames) to
the env's 69 PD targets, distilled from the inverse-dynamics expert by behaviour cloning on
Phys-GT and DAgger rounds on its own rollouts (docs/tracker.md). It is reached through the
``harness.experts`` registry as ``learned_tracker`` (``methods.tracker.expert``)."""
