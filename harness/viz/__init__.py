"""Rerun logging of rollouts."""
