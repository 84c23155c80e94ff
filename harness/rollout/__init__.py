"""Closed-loop rollouts: the on-disk format shared by ``harness run`` and ``harness eval``."""
