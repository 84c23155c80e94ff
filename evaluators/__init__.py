"""Contrastive text-state evaluator, T2M metrics with CIs, physics metrics: issue 5."""
