"""Evaluation: the published conditions on held-out seeds (runner) and metrics with known
answers (metrics)."""
