"""How a plan's budget is shared between the seeds and the search (docs/design.md §14).

Two schedules (``PlannerOptions.schedule``)
    ``sequential``: the hypotheses refined one after another in the planner's order, each up to ``refine_ms``,
    until ``(1 - search_share)`` of the budget has passed; then the search with what is left, then its
    seed refined. A refinement that will fail takes its whole cap, and later hypotheses and the search
    wait for it.
    ``anytime`` (the default): every seed gets a short turn early and the search runs interleaved:
        1. the hypotheses in the planner's order, ``slice_ms`` each (at most ``slice_share`` of the budget, not under
           ``min_refine_ms``: under a short budget a failing refinement, which overruns its slice by up to
           about 13 ms, leaves the search enough of it), taking turns with slices of
           ``search_slice_ms`` of the search (:class:`~nnwarmstart.search.SearchSession` keeps its
           open list between slices, so no slice is wasted); with ``promising_m`` > 0 a hypothesis whose
           slice ends close to feasible gets a second slice at once, from its last iterate (off by default:
           measured, an iterate restarted as a seed mostly stalls where it stopped);
        2. when the search finds a path, its seed is refined with what is left (``search_only`` if that
           refinement does not succeed);
        3. when the hypotheses have had their turn and the search is finished or stopped, the failed
           refinements go on from their last iterates (the iterate becomes the new seed), the least
           violating first, with what is left.
    What chose these: ``nnws ablate --studies pipeline`` puts both (and their slice lengths) side by
    side on the same problems (``docs/anytime.md``).
The clock (``PlannerOptions.budget_clock``)
    ``cpu``: CPU time of the calling thread (``time.thread_time``), from the start of ``Planner.plan``.
    ``work``: a deterministic budget that counts work instead of time: every solver iteration of a
    refinement costs ``work_ms_per_iteration`` and every search expansion ``work_ms_per_expansion``
    (:class:`WorkClock`); input checks, the network, field set-up and verification are not counted.
    Two runs on the same problem then give the same plan on any machine, at any load.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import TYPE_CHECKING, Callable, Sequence

from ..workclock import WorkClock  # noqa: F401  (re-exported: the work clock belongs to the schedules)
from .options import BUDGET_CLOCKS, SCHEDULES  # noqa: F401  (the schedules' and clocks' names, re-exported)
from .seeds import Seed

if TYPE_CHECKING:
    from .pipeline import Attempt, Outcome, Run


class Budget:
    """One plan's budget on its clock: :meth:`elapsed` and :meth:`left` [ms], and the clocks the
    refiner (:attr:`refine_clock`) and the search (:attr:`search_clock`) measure their limits on.

    ``spent_ms``: CPU time already gone before the pipeline (input checks, network), counted only by the
    ``cpu`` clock."""

    def __init__(self, budget_ms: float, spent_ms: float, clock: str, ms_per_iteration: float,
                 ms_per_expansion: float) -> None:
        self.budget_ms = float(budget_ms)
        self.work = clock == "work"
        self._t0 = time.thread_time()
        self._cpu_spent = float(spent_ms)
        self._spent = 0.0 if self.work else float(spent_ms)
        if self.work:
            self.refine_clock: Callable[[], float] = WorkClock(ms_per_iteration)
            self.search_clock: Callable[[], float] = WorkClock(ms_per_expansion)
        else:
            self.refine_clock = self.search_clock = time.thread_time

    def elapsed(self) -> float:
        """Budget used so far [ms]."""
        if self.work:
            return self.refine_clock.ms + self.search_clock.ms  # type: ignore[attr-defined]
        return self._spent + (time.thread_time() - self._t0) * 1e3

    def cpu_ms(self) -> float:
        """CPU time [ms] of the calling thread since the plan began (``spent_ms`` included), on any clock."""
        return self._cpu_spent + (time.thread_time() - self._t0) * 1e3

    def left(self) -> float:
        """Budget left [ms] (negative once overrun)."""
        return self.budget_ms - self.elapsed()


def _promising(a: "Attempt", within_m: float) -> bool:
    """A failed refinement close enough to feasible to go on with at once: footprint in collision over at
    most ``within_m`` of arc and curvature within 0.01 1/m of the limit."""
    return a.status != "error" and a.clearance_violation <= within_m and a.curvature_violation <= 0.01


def sequential(run: "Run", seeds: Sequence["Seed"]) -> "Outcome":
    """The hypotheses in the planner's order, each up to the cap, within ``(1 - search_share)`` of the budget; then
    the search with the rest (less 1 ms), then its seed refined."""
    opt, budget = run.options, run.budget
    hyp_end = (1.0 - opt.search_share) * budget.budget_ms if opt.search else budget.budget_ms
    for seed in seeds:
        limit = min(run.cap, run.room(hyp_end))
        if limit < run.least:
            break
        if not run.is_new(seed):
            continue
        a = run.refine(seed, limit)
        if a.solved:
            return run.refined(a)
    if run.search_open and budget.left() - 1.0 > 0:
        if not run.search(budget.left() - 1.0):
            run.session.stop()  # type: ignore[union-attr]
    if run.found is not None:
        return run.finish_found(capped=True)
    return run.failed(seeds)


def anytime(run: "Run", seeds: Sequence["Seed"]) -> "Outcome":
    """Every hypothesis a slice, taking turns with slices of the search; a found search path refined with
    what is left; then the failed refinements continued from their iterates (module docstring)."""
    opt, budget = run.options, run.budget
    pending = deque(seeds)
    # a time limit per refinement given by the caller is every refinement's slice, and the search's
    # slices are at least as long (with a long limit, the order of turns then depends on no clock)
    slice_ms = run.cap if run.capped else max(min(opt.slice_ms, opt.slice_share * budget.budget_ms), run.least)
    search_ms = max(opt.search_slice_ms, run.cap) if run.capped else opt.search_slice_ms

    search_turn = False
    while run.found is None:
        if search_turn and run.search_open:
            left = budget.left() - 1.0
            if left <= 0:
                break
            run.search(min(search_ms, left) if pending else left)
        else:
            while pending and not run.is_new(pending[0]):
                pending.popleft()
            if pending and min(slice_ms, run.room()) < run.least:
                pending.clear()  # no room for another refinement: the search gets what is left
            if pending:
                a = run.refine(pending.popleft(), min(slice_ms, run.room()))
                if not a.solved and _promising(a, opt.promising_m) and min(slice_ms, run.room()) >= run.least:
                    a = run.refine(Seed(a.source, a.path, math.nan), min(slice_ms, run.room()))  # nearly there
                if a.solved:
                    return run.refined(a)
            elif not run.search_open:
                break
        search_turn = not search_turn

    def rest() -> float:  # the budget's rest, or the caller's limit per refinement
        return min(run.cap, run.room()) if run.capped else run.room()

    if run.found is not None:
        return run.finish_found(run.capped)
    if run.session is not None and run.session.result is None:
        run.session.stop()
    # the hypotheses had their turn and the search is over: go on from the failed iterates, best first

    tried = {id(a) for a in run.attempts if a.source == "search"}
    while True:
        open_ = [a for a in run.attempts if id(a) not in tried and a.status != "error"]
        limit = rest()
        if not open_ or limit < run.least:
            break
        best = min(open_, key=lambda a: (a.clearance_violation, a.curvature_violation))
        tried.add(id(best))
        a = run.refine(Seed(best.source, best.path, math.nan), limit)
        tried.add(id(a))
        if a.solved:
            return run.refined(a)
    return run.failed(seeds)
