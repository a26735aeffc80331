"""Evaluation: exact feasibility checker, metrics, baselines, evaluation and ablation runs."""

from .baselines import BASELINES, BaselineResult, plan_ompl
from .feasibility import Feasibility, check_feasible
from .metrics import PathMetrics, path_metrics

__all__ = ["BASELINES", "BaselineResult", "Feasibility", "PathMetrics", "check_feasible", "path_metrics", "plan_ompl"]
