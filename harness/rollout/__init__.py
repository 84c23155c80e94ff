"""Closed-loop rollouts: the on-disk format shared by ``harness run`` and ``harness eval``, and what a saved set is replayed in (rerun) and drawn as (pictures, videos)."""
