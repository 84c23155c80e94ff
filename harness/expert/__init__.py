"""Tracking experts and the collection of the state-action-text dataset."""
