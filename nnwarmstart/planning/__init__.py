"""The stages behind :class:`nnwarmstart.Planner` (part of the facade), in the order a plan runs them.

``options``   :class:`PlannerOptions`: checks, the CPU-time budget and how the pipeline spends it.
``problem``   input checks -> a :class:`Problem`: poses, the network's window, the crop of the user's cells.
``seeds``     where seeds come from: the network's scored hypotheses (or its one path) in the planner's
              order (the best-scored one with clear sampled footprints first), the fallback search
              (:mod:`nnwarmstart.search`) and the exact check of a search path.
``pipeline``  the ordered stages under one budget: hypotheses refined in that order, then a search
              seed refined, then the decision (``refined``, ``search_only``, ``failed``).

Each stage takes and returns frozen dataclasses, so a test can feed any stage by hand. Data flows one
way: ``Planner.plan`` -> :func:`prepare` -> :func:`planner_seeds` -> :meth:`Pipeline.run` ->
``PlanResult``. Nothing here imports ``optimizer`` or ``eval`` at module level (docs/design.md §12).
"""

from .options import PlannerOptions
from .pipeline import PLAN_STATUSES, Attempt, Outcome, Pipeline
from .problem import Problem, prepare
from .seeds import Seed, network_seeds, planner_seeds, rank_seeds, search_path_reasons

__all__ = ["PLAN_STATUSES", "Attempt", "Outcome", "Pipeline", "PlannerOptions", "Problem", "Seed", "network_seeds",
           "planner_seeds", "prepare", "rank_seeds", "search_path_reasons"]
