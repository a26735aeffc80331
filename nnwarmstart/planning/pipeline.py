"""The planning pipeline: every stage under one CPU-time budget, and the decision (docs/design.md §12).

Order, cheapest first
    1. the network's hypotheses, refined in the planner's order (the best-scored one whose sampled
       footprints are clear first, then the others by score: :func:`~nnwarmstart.planning.seeds.rank_seeds`;
       the names ``network[k]`` keep the network's score order) until one is solved; a hypothesis within
       ``PlannerOptions.distinct_m`` of one already refined is skipped;
    2. if none is solved: the fallback search (exact rectangle, ``kappa_max``) on the crop of the
       caller's cells, then its path fitted and refined as a seed (``search``);
    3. the decision: ``refined`` (a solved refinement; ``seed_source`` says which seed), ``search_only``
       (the search found a path that refinement could not turn into a solved spline: the search path
       itself is the plan), or ``failed`` (nothing feasible within the budget: the best attempt is
       attached, with the reasons).
The budget
    ``PlannerOptions.budget_ms`` of CPU time of the calling thread (``time.thread_time``), counted from
    the start of ``Planner.plan`` (input checks and network included; ``spent_ms`` carries them into
    :meth:`Pipeline.run`). The hypotheses may use the budget up to ``(1 - search_share)`` of it, the rest
    is the search stage's; every refinement is capped at ``refine_ms`` and told to stop
    ``stop_margin_ms`` before its stage ends (the refiner's deadline callback: any limit costs nothing,
    ``optimizer.refine``); the search gets what is left of the budget and checks its clock at every
    expansion. A plan therefore ends within a few ms of the budget (what a refinement overruns its limit
    by, one IPOPT iteration and the exact verification, is up to about 15 ms, of which the margin takes
    10); ``tests/test_pipeline.py`` holds it to the budget + 10 ms.
Why nothing but ``failed`` can be infeasible
    ``refined`` needs a refinement whose path passed the refiner's exact verification
    (``RefineResult.verified``): the footprint rectangle, grown to cover the sweep between poses, passed
    a zero-tolerance test against the caller's cells, ``|kappa| <= kappa_max`` and no reversal at the
    dense parameters (``Refiner._verify``); the start and goal poses hold by construction. IPOPT's
    convergence is not required: an iterate cut by the time limit that passes the verification is as
    feasible (IPOPT's status stays in ``Attempt.status``), and on the test split that rescues plans
    whose solve needs longer than ``refine_ms``. ``search_only`` needs a found search path (exact rectangle grown by 0.03 m
    against the cells, whole motions covered) that also passes
    :func:`~nnwarmstart.planning.seeds.search_path_reasons` (ends, spacing, forward motion, arcs,
    curvature). Neither pays the independent checker (``eval``), which ``check=True`` adds.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from ..bspline import BSplinePath
from ..footprint import Vehicle
from ..maneuver import Maneuver
from ..reeds_shepp import rs_distance
from ..search import SearchConfig, SearchResult, SearchSession, dubins_distance
from .options import PlannerOptions
from .problem import Problem
from .schedule import Budget, anytime, sequential
from .seeds import Seed, fit_search_seed, search_path_reasons, search_session

if TYPE_CHECKING:
    from optimizer import RefineResult, Refiner

    from ..geometry import Pose
    from ..grid import OccupancyGrid

    from ..maneuver_net import ManeuverNet

#: Statuses of a plan: the pipeline's three, and ``network`` for ``refine=False``.
PLAN_STATUSES = ("refined", "search_only", "failed", "network")


@dataclass(frozen=True, eq=False)
class Attempt:
    """One refinement the pipeline ran: ``source`` of its seed (``network[k]`` or ``search``), the refiner's
    ``status`` and ``iterations``, its CPU time ``cpu_ms`` (the budget's clock), the time limit it was
    given ``limit_ms``, the refiner's ``clearance_violation`` [m of arc] and ``curvature_violation``
    [1/m], ``verified`` (``RefineResult.verified``: the path passed the refiner's exact verification on the
    caller's cells) and its ``path`` (caller's frame; the seed after an error)."""

    source: str
    status: str
    iterations: int
    cpu_ms: float
    limit_ms: float
    clearance_violation: float
    curvature_violation: float
    verified: bool
    path: BSplinePath

    @property
    def solved(self) -> bool:
        """The pipeline can report this path as ``refined``: the exact verification passed. IPOPT's own
        status may still be ``time_limit`` or ``max_iter`` (an iterate that is exactly feasible before the
        NLP's stricter disc margins hold), which ``status`` keeps."""
        return self.verified


@dataclass(frozen=True, eq=False)
class Outcome:
    """What :meth:`Pipeline.run` decided, in the caller's frame.

    ``status``: ``refined``, ``search_only`` or ``failed``; ``path``: the solved spline (``refined``), the
    best attempt's spline (``failed``; the first hypothesis when nothing was refined) or None
    (``search_only``); ``search_poses`` (M, 4): the search's path when it found one (the plan itself for
    ``search_only``); ``g1``: the search path's curvature jumps (it is G1, not G2); ``seed_source``:
    where the plan's seed came from (``network[k]``, ``search``; for ``failed`` the best attempt's);
    ``attempts``: every refinement in order; ``search_status``: the search's status (``found``,
    ``no_path``, ``time_limit``), ``not_run`` or ``blocked`` (an end within the search's margin of an
    obstacle); ``reasons``: why a ``failed`` plan failed (empty otherwise); ``stage_ms``: CPU time [ms]
    of each stage run here (``refine_network``, ``search``, ``refine_search``); ``cpu_ms``: CPU time of
    the whole plan, ``spent_ms`` included; ``wall_ms``: wall time of :meth:`Pipeline.run` alone;
    ``maneuver``: the plan when the reversing stage made it (``search_only``: the search's; ``refined``: its
    multi-segment refinement; ``search_poses`` are then its poses without the direction column), else None.
    """

    status: str
    path: BSplinePath | None
    search_poses: np.ndarray | None
    g1: bool
    seed_source: str | None
    attempts: tuple[Attempt, ...]
    search_status: str
    reasons: tuple[str, ...]
    stage_ms: dict[str, float]
    cpu_ms: float
    wall_ms: float
    maneuver: Maneuver | None = None


def _describe(a: Attempt) -> str:
    """One line on a failed refinement: its status and how far its path is from feasible."""
    parts = [f"{a.source}: refinement {a.status} after {a.iterations} iterations ({a.cpu_ms:.0f} ms)"]
    if math.isfinite(a.clearance_violation) and a.clearance_violation > 0:
        parts.append(f"footprint in collision or off the map over {a.clearance_violation:.2f} m of arc")
    if math.isfinite(a.curvature_violation) and a.curvature_violation > 1e-4:
        parts.append(f"curvature {a.curvature_violation:.3f} 1/m above kappa_max")
    return ", ".join(parts)


class Pipeline:
    """The stages after the network, for one refiner and vehicle; thread-safe (it holds no per-call state).

    :meth:`run` takes the checked problem and the network's seeds, so a worker process that never runs
    the network (``nnwarmstart.workers``) runs exactly the same stages as :meth:`Planner.plan`."""

    def __init__(self, refiner: "Refiner", vehicle: Vehicle, options: PlannerOptions,
                 search_config: SearchConfig | None = None, maneuver_network: "ManeuverNet | None" = None) -> None:
        self.refiner, self.vehicle, self.options = refiner, vehicle, options
        self.search_config = SearchConfig() if search_config is None else search_config
        #: the learned reversing seed (None: the reversing stage searches at once)
        self.maneuver_network = maneuver_network if options.reverse_network else None
        if options.reverse != "never" and (options.refine_reverse or self.maneuver_network is not None):
            from .reverse import prepare_refinement

            prepare_refinement(refiner)

    @property
    def _maneuver_refiner(self) -> "Refiner | None":
        """The refiner whose geometry refines found maneuvers (``PlannerOptions.refine_reverse``), else None."""
        return self.refiner if self.options.refine_reverse else None

    def _reverse(self, forward: "Outcome | None", problem: Problem, total_ms: float, spent_ms: float) -> "Outcome":
        return reverse_after(forward, problem, self.vehicle, total_ms, spent_ms, self._maneuver_refiner,
                             self.maneuver_network, self.refiner, self.options.reverse_network_ms,
                             self.options.reverse_network_min_score, self.options.reverse_network_max_cusps)

    def run(self, problem: Problem, seeds: Sequence[Seed], spent_ms: float = 0.0, budget_ms: float | None = None,
            time_limit_ms: float | None = None, reverse: str | None = None) -> Outcome:
        """The forward stages (:meth:`forward`), then under ``reverse`` (default ``PlannerOptions.reverse``)
        the reversing stage (:func:`reverse_after`): after a failed forward plan (``auto``) or alone
        (``prefer``). Under ``auto`` a goal that :func:`needs_reversing` is planned the other way round: the
        reversing stage until ``reverse_budget_ms - budget_ms`` has passed, then, if it failed, the forward
        stages until ``reverse_budget_ms``."""
        mode = self.options.reverse if reverse is None else reverse
        if mode == "prefer":
            return self._reverse(None, problem, self.options.reverse_budget_ms, spent_ms)
        forward_ms = self.options.budget_ms if budget_ms is None else float(budget_ms)
        total = max(self.options.reverse_budget_ms, forward_ms)
        c0 = time.thread_time()
        first_reverse = mode == "auto" and needs_reversing(problem, self.vehicle, self.options.reverse_first_ratio,
                                                           self.options.reverse_first_entry_m)
        spent_ms += (time.thread_time() - c0) * 1e3  # the test counts in the budget
        if first_reverse:
            # the reversing search first, with what the forward stages would leave it; they get the rest
            first = self._reverse(None, problem, total - forward_ms, spent_ms)
            if first.status != "failed":
                return first
            out = self.forward(problem, seeds, first.cpu_ms, total, time_limit_ms)
            stage = {**out.stage_ms, **first.stage_ms}
            return dataclasses.replace(out, reasons=out.reasons + first.reasons if out.status == "failed" else (),
                                       stage_ms=stage, wall_ms=out.wall_ms + first.wall_ms)
        out = self.forward(problem, seeds, spent_ms, budget_ms, time_limit_ms)
        if mode == "auto" and out.status == "failed":
            return self._reverse(out, problem, total, out.cpu_ms)
        return out

    def forward(self, problem: Problem, seeds: Sequence[Seed], spent_ms: float = 0.0, budget_ms: float | None = None,
                time_limit_ms: float | None = None) -> Outcome:
        """The forward stages: refine ``seeds`` and run the search on ``PlannerOptions.schedule`` within
        ``budget_ms`` (default ``PlannerOptions.budget_ms``) on ``PlannerOptions.budget_clock``, of which ``spent_ms`` of CPU time
        is already gone (input checks, network); ``time_limit_ms`` caps each refinement of the
        ``sequential`` schedule (default ``PlannerOptions.refine_ms``) and, given, is every refinement's
        slice in the ``anytime`` one (default ``PlannerOptions.slice_ms``) and the least of its search slices."""
        opt = self.options
        budget = Budget(opt.budget_ms if budget_ms is None else float(budget_ms), spent_ms, opt.budget_clock,
                        opt.work_ms_per_iteration, opt.work_ms_per_expansion)
        cap = opt.refine_ms if time_limit_ms is None else float(time_limit_ms)
        run = Run(self, problem, budget, cap, time_limit_ms is not None)
        # an end too close to an obstacle for any refined path to pass the verification: the search alone
        # (the test counts in the budget)
        run.unrefinable = self.refiner.unverifiable_ends(problem.crop, problem.start, problem.goal)
        if run.unrefinable is not None:
            seeds = ()
        return (sequential if opt.schedule == "sequential" else anytime)(run, seeds)

    def _refine(self, problem: Problem, seed: Seed, limit_ms: float, budget: Budget) -> Attempt:
        """Refine one seed on the problem's crop with a time limit [ms] on the budget's clock."""
        t = time.thread_time()
        r: RefineResult = self.refiner.refine(problem.crop, problem.start, problem.goal, seed.path,
                                              time_limit_ms=limit_ms, clock=budget.refine_clock)
        return Attempt(seed.source, r.status, int(r.iterations), (time.thread_time() - t) * 1e3, float(limit_ms),
                       float(r.clearance_violation), float(r.curvature_violation), bool(r.verified), r.path)



class Run:
    """One call of :meth:`Pipeline.run`: the problem, its budget and what the stages have done so far
    (attempts, stage times, the search), with the steps a schedule (:mod:`.schedule`) combines."""

    def __init__(self, pipeline: Pipeline, problem: Problem, budget: Budget, cap_ms: float, capped: bool) -> None:
        self.pipeline, self.problem, self.budget, self.cap = pipeline, problem, budget, float(cap_ms)
        self.capped = capped  # the caller gave a time limit per refinement: no refinement runs longer
        self.options = pipeline.options
        self.least = min(self.options.min_refine_ms, self.cap)  # a smaller cap, asked for, is a smaller minimum
        self.margin = self.options.stop_margin_ms
        self.w0 = time.perf_counter()
        self.stage = {"refine_network": 0.0, "search": 0.0, "refine_search": 0.0}
        self.attempts: list[Attempt] = []
        self.tried: list[np.ndarray] = []
        self.session: SearchSession | None = None
        self.search_status, self.search_reason = "not_run", "no budget left for the search"
        if not self.options.search:
            self.search_status, self.search_reason = "disabled", "the search stage is off (PlannerOptions.search=False)"
        self.found: SearchResult | None = None
        #: why no refinement can pass the verification (None: refinements run)
        self.unrefinable: str | None = None

    # ------------------------------------------------------------------ steps
    def room(self, end_ms: float | None = None) -> float:
        """The longest refinement limit [ms] that still ends by ``end_ms`` (default the budget's end)."""
        end = self.budget.budget_ms if end_ms is None else end_ms
        return end - self.budget.elapsed() - self.margin

    def is_new(self, seed: Seed) -> bool:
        """Whether ``seed`` is not within ``distinct_m`` of a seed already refined (and remember it)."""
        cp = seed.path.control_points
        if any(c.shape == cp.shape and np.max(np.abs(c - cp)) <= self.options.distinct_m for c in self.tried):
            return False
        self.tried.append(cp)
        return True

    def refine(self, seed: Seed, limit_ms: float) -> Attempt:
        """Refine ``seed`` with ``limit_ms``; the attempt is recorded and its time booked to its stage."""
        a = self.pipeline._refine(self.problem, seed, limit_ms, self.budget)
        self.attempts.append(a)
        self.stage["refine_search" if seed.source == "search" else "refine_network"] += a.cpu_ms
        return a

    @property
    def search_open(self) -> bool:
        """The search may still be advanced: enabled, not blocked, not finished."""
        if not self.options.search or self.found is not None:
            return False
        return self.search_status in ("not_run", "time_limit") and (self.session is None or self.session.result is None)

    def search(self, slice_ms: float) -> bool:
        """Advance the search by ``slice_ms`` (started on first use); True once it is finished (found,
        proven impossible, exhausted, blocked or rejected)."""
        ts = time.thread_time()
        try:
            if self.session is None:
                cfg = self.pipeline.search_config
                self.session, why = search_session(self.problem, self.pipeline.vehicle, cfg, self.budget.search_clock)
                if self.session is None:
                    self.search_status, self.search_reason = "blocked", why
                    return True
            result = self.session.advance(max(slice_ms, 1e-3))
        finally:
            self.stage["search"] += (time.thread_time() - ts) * 1e3
        if result is None:
            self.search_status = "time_limit"
            self.search_reason = f"out of budget after {self.session.expansions} expansions"
            return False
        self.search_status = result.status
        self.search_reason = {"no_path": "no path exists: the goal is unreachable even for the disc the footprint "
                                         "contains",
                              "exhausted": f"every lattice was exhausted ({result.levels} tried): no proof that no "
                                           "path exists"}.get(result.status, "")
        if result.found:
            problems = search_path_reasons(result.poses, self.problem.start, self.problem.goal, self.pipeline.vehicle)
            if problems:
                self.search_status, self.search_reason = "rejected", "; ".join(problems)
            else:
                self.found = result
        return True

    # ------------------------------------------------------------------ endings
    def refined(self, a: Attempt) -> Outcome:
        poses = self.found.poses if a.source == "search" and self.found is not None else None
        return self.outcome("refined", a.path, poses, False, a.source)

    def finish_found(self, capped: bool) -> Outcome:
        """The search found a path: its seed refined with what is left of the budget (at most the cap when
        ``capped``) if there is room, else the search path itself (``search_only``)."""
        found = self.found
        assert found is not None

        def limit() -> float:
            return min(self.cap, self.room()) if capped else self.room()

        if self.unrefinable is None and limit() >= self.least:
            seed = Seed("search", fit_search_seed(found, self.problem, self.pipeline.refiner.config), math.nan)
            if limit() >= self.least:  # the fit took its share
                a = self.refine(seed, limit())
                if a.solved:
                    return self.refined(a)
        return self.outcome("search_only", None, found.poses, found.g1, "search")

    def failed(self, seeds: Sequence[Seed]) -> Outcome:
        """Nothing feasible: the best attempt, with the reasons."""
        if self.session is not None and self.session.result is None:
            self.session.stop()
        reasons = tuple(_describe(a) for a in self.attempts) + (f"search: {self.search_status}: {self.search_reason}",)
        if self.unrefinable is not None:
            reasons = (f"refinement: not tried: {self.unrefinable}",) + reasons
        if self.attempts:
            best = min(self.attempts, key=lambda a: (a.clearance_violation, a.curvature_violation))
            path, source = best.path, best.source
        elif seeds:
            path, source = seeds[0].path, seeds[0].source
        else:
            path, source = None, None
        return self.outcome("failed", path, None, False, source, reasons)

    def outcome(self, status: str, path: BSplinePath | None, poses: np.ndarray | None, g1: bool, source: str | None,
                reasons: tuple[str, ...] = ()) -> Outcome:
        cpu = self.budget.cpu_ms()
        return Outcome(status, path, poses, bool(g1), source, tuple(self.attempts), self.search_status, reasons,
                       dict(self.stage), float(cpu), (time.perf_counter() - self.w0) * 1e3)


def needs_reversing(problem: Problem, vehicle: Vehicle, ratio: float | None, entry_m: float | None = None) -> bool:
    """Whether the goal is one a car reaches by reversing: the obstacle-free forward shortest path (Dubins)
    longer than ``ratio`` times the one with reversing (Reeds-Shepp), both at ``kappa_max``; or, with
    ``entry_m``, the goal's forward entry blocked (:func:`goal_entry_blocked`). False when ``ratio`` is
    None. On the test and hard splits the ratio is at most 1.18 (200 problems each); on the parking split
    it is 1.6-5 except where the goal lies ahead (half the parallel gaps, the angled bays nosed into), and
    there the entry test finds the parallel gaps."""
    if ratio is None:
        return False
    s, g, rho = problem.start, problem.goal, 1.0 / vehicle.kappa_max
    q0, q1 = np.array([[s.x, s.y, s.theta]]), np.array([g.x, g.y, g.theta])
    forward = float(dubins_distance(q0, q1, rho)[0])
    # the straight line is a lower bound of the Reeds-Shepp distance: no need to compute it below it
    if forward > ratio * math.hypot(g.x - s.x, g.y - s.y) and forward > ratio * float(rs_distance(q0, q1, rho)[0]):
        return True
    return entry_m is not None and goal_entry_blocked(problem.crop if problem.grid is None else problem.grid,
                                                      g, vehicle, entry_m)


#: Curvatures of the arcs :func:`goal_entry_blocked` tries (as fractions of ``kappa_max``, straight first).
ENTRY_ARCS = (0.0, 0.25, -0.25, 0.5, -0.5, 0.75, -0.75, 1.0, -1.0)
#: Arc-length spacing [m] of the footprints it places along each arc.
ENTRY_STEP_M = 0.25


def goal_entry_blocked(grid: "OccupancyGrid", goal: "Pose", vehicle: Vehicle, reach_m: float) -> bool:
    """Whether the car cannot drive forward into ``goal`` along any arc of constant curvature: for each of
    :data:`ENTRY_ARCS` (``|kappa| <= kappa_max``) a footprint holds the centre of an occupied cell or leaves
    the map somewhere over the last ``reach_m`` [m] before the goal (every :data:`ENTRY_STEP_M`; the straight
    arc as the one rectangle its footprints sweep). The test only orders the stages, so it is optimistic
    rather than exact (a cell whose centre lies outside a footprint does not block it: a goal it misses is
    planned forward first, as without it) and tests arcs, not every path (the reversing search that then
    goes first drives forward too). One look at the occupied cells of the box the arc covers, then a
    vectorised point-in-rectangle test: about 0.1 ms where the straight arc is free. With ``reach_m = 3`` it holds for every
    parallel gap and backed-into bay of the parking split and for none of 1,000 test, 600 hard and 200
    world-frame problems (docs/reversing.md)."""
    from ..footprint import place_body_points
    from ..geometry import to_local
    from ..search.lattice import arc_poses

    w, r, (ox, oy) = vehicle.width / 2.0, grid.resolution, grid.origin
    xmin, xmax, ymin, ymax = grid.extent

    def cells(corners: np.ndarray) -> np.ndarray:
        """Centres (K, 2) [m] of the occupied cells in the box around ``corners`` (..., 2)."""
        lo, hi = corners.reshape(-1, 2).min(0), corners.reshape(-1, 2).max(0)
        j0, j1 = max(int((lo[0] - ox) / r), 0), min(int(math.ceil((hi[0] - ox) / r)), grid.width)
        i0, i1 = max(int((lo[1] - oy) / r), 0), min(int(math.ceil((hi[1] - oy) / r)), grid.height)
        rows, cols = np.nonzero(grid.occupied[i0:i1, j0:j1])
        return np.column_stack([ox + (cols + j0 + 0.5) * r, oy + (rows + i0 + 0.5) * r])

    def off_map(corners: np.ndarray) -> bool:
        x, y = corners[..., 0], corners[..., 1]
        return bool(x.min() < xmin or x.max() > xmax or y.min() < ymin or y.max() > ymax)

    # the straight arc: one rectangle from the goal's front to reach_m behind its rear
    body = vehicle.body_corners()
    body[2:, 0] -= reach_m
    swept = place_body_points(body, np.array([goal.x, goal.y, goal.theta]))
    if not off_map(swept):
        local = to_local(cells(swept), goal)
        if not np.any((local[:, 0] <= vehicle.front) & (local[:, 0] >= -vehicle.rear - reach_m)
                      & (np.abs(local[:, 1]) <= w)):
            return False
    s = -np.arange(ENTRY_STEP_M, reach_m + 1e-9, ENTRY_STEP_M)
    kappa = np.asarray(ENTRY_ARCS[1:])[:, None] * vehicle.kappa_max
    for poses in arc_poses(goal.x, goal.y, goal.theta, kappa, s):  # (steps, 3) per arc
        corners = vehicle.corners(poses)
        if off_map(corners):
            continue
        pts = cells(corners)
        ca, sa = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        dx, dy = pts[:, 0] - poses[:, 0:1], pts[:, 1] - poses[:, 1:2]
        u, v = ca * dx + sa * dy, -sa * dx + ca * dy  # (steps, K): the cells in each footprint's frame
        if not np.any((u <= vehicle.front) & (u >= -vehicle.rear) & (np.abs(v) <= w)):
            return False
    return True


def reverse_after(forward: Outcome | None, problem: Problem, vehicle: Vehicle, total_ms: float,
                  spent_ms: float, refiner: "Refiner | None" = None, network: "ManeuverNet | None" = None,
                  network_refiner: "Refiner | None" = None, network_ms: float = 0.0,
                  network_min_score: float = 0.0, network_max_cusps: int | None = None) -> Outcome:
    """The reversing stage (:func:`~nnwarmstart.planning.reverse.reverse_stage`) with what is left of
    ``total_ms`` after ``spent_ms``: an outcome with the maneuver (``refined`` when it was refined into
    verified B-spline segments: the maneuver network's seed on ``network_refiner``, or the search's by
    ``refiner``; else the search's own, ``search_only``), or ``forward`` (failed) with the stage's reasons
    added (a ``failed`` outcome of its own when there was no forward stage)."""
    from .reverse import reverse_stage

    w0 = time.perf_counter()
    rev = reverse_stage(problem, vehicle, total_ms - spent_ms - 1.0, refiner=refiner, network=network,
                        network_refiner=network_refiner, network_ms=network_ms, network_min_score=network_min_score,
                        network_max_cusps=network_max_cusps)
    attempts = () if forward is None else forward.attempts
    stage = {} if forward is None else dict(forward.stage_ms)
    stage["reverse"] = rev.cpu_ms
    if rev.refine_ms > 0:
        stage["refine_reverse"] = rev.refine_ms  # part of "reverse"
    if rev.network_ms > 0:
        stage["network_reverse"] = rev.network_ms  # part of "reverse"
    wall = (0.0 if forward is None else forward.wall_ms) + (time.perf_counter() - w0) * 1e3
    cpu = spent_ms + rev.cpu_ms
    if rev.maneuver is not None:
        m = rev.maneuver
        return Outcome("refined" if rev.refined else "search_only", None, np.array(m.poses[:, :4]), not rev.refined,
                       rev.source, tuple(attempts), rev.search_status, (), stage, cpu, wall, m)
    if forward is None:
        return Outcome("failed", None, None, False, None, (), rev.search_status, rev.reasons, stage, cpu, wall)
    return dataclasses.replace(forward, reasons=forward.reasons + rev.reasons, stage_ms=stage, cpu_ms=cpu, wall_ms=wall)
