"""Evaluation: exact feasibility checker, metrics, baselines, evaluation and ablation runs."""
