"""A clock that counts work instead of time, so that a budgeted search or refinement repeats exactly.

The search reads its clock once per expansion and per analytic shot, the refiner once per solver
iteration; given a :class:`WorkClock` instead of ``time.thread_time``, their time limits become budgets of
expansions or iterations, and what they return depends on the problem alone, not on the machine or its
load. The planner's ``budget_clock="work"`` (:mod:`nnwarmstart.planning.schedule`) and the admission
search of the ``city`` split (:mod:`nnwarmstart.scenarios.city_split`) use it.
"""

from __future__ import annotations


class WorkClock:
    """A clock that counts work: every call is one unit of work costing ``unit_ms`` and returns the work
    done so far in seconds (so a deadline ``clock() + limit`` allows about ``limit / unit_ms`` calls).

    The refiner reads its clock once per solver iteration, the search once per expansion and per Dubins
    word, so given to them it turns a time limit into an iteration or expansion budget, and the result
    depends on nothing but the problem."""

    def __init__(self, unit_ms: float) -> None:
        self.unit_ms = float(unit_ms)
        self.calls = 0

    def __call__(self) -> float:
        self.calls += 1
        return self.calls * self.unit_ms / 1e3

    @property
    def ms(self) -> float:
        """Work done so far [ms]."""
        return self.calls * self.unit_ms
