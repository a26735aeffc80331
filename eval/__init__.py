"""Evaluation: exact feasibility checker, metrics, baselines, evaluation and ablation runs."""

from .feasibility import Feasibility, check_feasible

__all__ = ["Feasibility", "check_feasible"]
