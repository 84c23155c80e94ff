"""Evaluators: physics metrics (physics.py) and T2M metrics with 95% CIs (t2m_metrics.py);
the contrastive text-state evaluator follows."""
