"""The reversing stage: a maneuver with cusps when no forward plan will do (docs/reversing.md).

:func:`reverse_stage` runs the reversing hybrid A* (:func:`nnwarmstart.search.reverse.search_maneuver`) on the
caller's cells (the whole grid when the process has it: a maneuver may need room behind the start, outside the
network's window; the crop in a worker) and checks what it found the way the forward pipeline checks its
search path (:func:`~nnwarmstart.planning.seeds.search_path_reasons`), segment by segment, each driven
backwards in time when it is a reverse segment, plus the cusps' continuity. The maneuver is returned as the
search found it (circular arcs and straights, G1 within a segment): status ``search_only``; or, given the
pipeline's refiner and budget left, refined into verified B-spline segments (:func:`refine_found`): ``refined``.

Before the search, given a maneuver network (:class:`~nnwarmstart.maneuver_net.ManeuverNet`, the learned
reversing seed), :func:`network_stage` gives its best-scored maneuver the multi-segment refiner's exact
verification (and, with ``PlannerOptions.reverse_network_ms`` > 0, refines it when it fails): a maneuver
that passes is the plan (``refined``, seed source ``network_reverse``) and the search does not run.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PoseError
from ..footprint import Vehicle
from ..geometry import Pose, wrap_angle
from ..maneuver import Maneuver
from ..search.reverse import ReverseSearchConfig, search_maneuver
from .problem import Problem
from .seeds import END_TOLERANCE, search_path_reasons

if TYPE_CHECKING:
    from optimizer import Refiner

    from ..maneuver_net import ManeuverNet


@dataclass(frozen=True, eq=False)
class ReverseOutcome:
    """``maneuver`` (caller's frame) when the stage found a valid one, else None; ``search_status``
    (``found``, ``no_path``, ``exhausted``, ``time_limit``, ``blocked``, ``rejected``, ``not_run``); ``reasons``
    when it found none; ``cpu_ms``: CPU time of the stage; ``refined``: ``maneuver`` is a maneuver refined
    into verified B-spline segments (:func:`refine_found`, :func:`network_stage`); ``refine_ms``: CPU time of
    the refinements (0 when none ran), part of ``cpu_ms``; ``source``: the seed of ``maneuver``
    (``reverse_search`` or ``network_reverse``); ``network_ms``: CPU time of :func:`network_stage` (its
    inference and refinement), part of ``cpu_ms``."""

    maneuver: Maneuver | None
    search_status: str
    reasons: tuple[str, ...]
    cpu_ms: float
    refined: bool = False
    refine_ms: float = 0.0
    source: str = "reverse_search"
    network_ms: float = 0.0


def maneuver_reasons(maneuver: Maneuver, start: Pose, goal: Pose, vehicle: Vehicle) -> tuple[str, ...]:
    """Why ``maneuver`` is not a valid plan from ``start`` to ``goal`` apart from collisions: empty when it is."""
    reasons: list[str] = []
    segs = maneuver.segments
    for i, seg in enumerate(segs):
        p = np.asarray(seg.poses(), dtype=float)
        if seg.direction < 0:
            # backwards in time: a forward path; each row's kappa is that of the step after it
            k = np.append(p[-2::-1, 3], p[0, 3])
            p = np.column_stack([p[::-1, :3], k])
        a = Pose(*(float(v) for v in p[0, :3]))
        b = Pose(*(float(v) for v in p[-1, :3]))
        reasons.extend(f"segment {i}: {r}" for r in search_path_reasons(p, a, b, vehicle))
        if i + 1 < len(segs):
            e, f = seg.last, segs[i + 1].first
            if math.hypot(e[0] - f[0], e[1] - f[1]) > END_TOLERANCE or abs(wrap_angle(float(e[2] - f[2]))) > END_TOLERANCE:
                reasons.append(f"cusp {i}: the segments do not meet")
    for name, pose, row in (("start", start, segs[0].first), ("goal", goal, segs[-1].last)):
        if math.hypot(row[0] - pose.x, row[1] - pose.y) > END_TOLERANCE or abs(wrap_angle(float(row[2] - pose.theta))) > END_TOLERANCE:
            reasons.append(f"the maneuver does not {'start' if name == 'start' else 'end'} at the {name} pose")
    return tuple(reasons)


def network_stage(problem: Problem, network: "ManeuverNet", refiner: "Refiner", limit_ms: float,
                  refine_ms: float = 0.0, min_score: float = 0.0,
                  max_cusps: int | None = None) -> tuple[ReverseOutcome | None, tuple[str, ...], float]:
    """The learned reversing seed: ``network``'s best-scored maneuver given the multi-segment refiner's exact
    verification as it is (on ``refiner``'s geometry; of the patterns with at most ``max_cusps`` cusps),
    unless its score is below ``min_score``: when it
    passes it is the plan; when not and
    ``refine_ms`` > 0, it is refined for at most ``refine_ms`` (within ``limit_ms`` of CPU time, the
    inference included). Only the best-scored one: the others of the pattern set pass where it does not on 1
    parking problem in 90, not worth their verification (a few ms each). Returns the outcome when a maneuver
    passed (else None), the reasons when none did, and the CPU time [ms] spent."""
    from optimizer.segments import segment_refiner

    t0 = time.thread_time()

    def spent() -> float:
        return (time.thread_time() - t0) * 1e3

    grid = problem.crop if problem.grid is None else problem.grid
    proposals = network.propose(grid, problem.start, problem.goal, top=1, max_cusps=max_cusps)
    if not proposals:
        return None, ("network_reverse: the goal lies outside the maneuver network's window",), spent()
    best, score = proposals[0]
    if score < min_score:
        return None, (f"network_reverse: its best-scored maneuver scored {score:.2f} < {min_score:g}: not "
                      "verified",), spent()
    seg = segment_refiner(refiner)
    if seg.verify(grid, problem.start, problem.goal, best).solved:
        return ReverseOutcome(best, "not_run", (), spent(), True, 0.0, "network_reverse", spent()), (), spent()
    reasons = ("network_reverse: its best-scored maneuver did not pass the exact verification",)
    left = min(refine_ms, limit_ms - spent()) - REFINE_RESERVE_MS * len(best.segments)
    if refine_ms <= 0 or left < MIN_REFINE_MS:
        return None, reasons, spent()
    r0 = time.thread_time()
    out = seg.refine(grid, problem.start, problem.goal, best, left)
    if out.solved:
        cpu = spent()
        return ReverseOutcome(out.maneuver, "not_run", (), cpu, True, (time.thread_time() - r0) * 1e3,
                              "network_reverse", cpu), (), cpu
    return None, reasons + (f"network_reverse: refinement of the best-scored maneuver ended {out.status}",), spent()


def reverse_stage(problem: Problem, vehicle: Vehicle, budget_ms: float,
                  config: ReverseSearchConfig | None = None, refiner: "Refiner | None" = None,
                  network: "ManeuverNet | None" = None, network_refiner: "Refiner | None" = None,
                  network_ms: float = 0.0, network_min_score: float = 0.0,
                  network_max_cusps: int | None = None) -> ReverseOutcome:
    """The reversing search within ``budget_ms`` of CPU time, on the caller's cells, and its checks; with a
    ``refiner``, the found maneuver refined in what is left of the budget (:func:`refine_found`). Given a
    maneuver ``network`` and a ``network_refiner``, :func:`network_stage` runs first (its best maneuver
    verified unless it scores below ``network_min_score``, of the patterns with at most ``network_max_cusps``
    cusps, and refined for ``network_ms`` when that is
    positive; within half the budget), and the search
    only when it gave no verified maneuver."""
    t0 = time.thread_time()

    def spent() -> float:
        return (time.thread_time() - t0) * 1e3

    if budget_ms <= 0:
        return ReverseOutcome(None, "not_run", ("reverse: no budget left for the reversing search",), 0.0)
    grid = problem.crop if problem.grid is None else problem.grid
    net_reasons: tuple[str, ...] = ()
    net_ms = 0.0
    checker = network_refiner if network_refiner is not None else refiner
    why = None if checker is None else checker.unverifiable_ends(grid, problem.start, problem.goal)
    if why is not None:  # no segment from or to that end can pass the verification: the search alone
        net_reasons = (f"reverse refinement: not tried: {why}",)
        network = refiner = None
    if network is not None and network_refiner is not None:
        found, net_reasons, net_ms = network_stage(problem, network, network_refiner, 0.5 * budget_ms, network_ms,
                                                   network_min_score, network_max_cusps)
        if found is not None:
            return found
    try:
        res = search_maneuver(grid, problem.start, problem.goal, vehicle, budget_ms - spent(), config)
    except PoseError as exc:
        return ReverseOutcome(None, "blocked", net_reasons + (f"reverse: {exc}",), spent(), network_ms=net_ms)
    if not res.found:
        why = {"no_path": "no maneuver exists: the goal is unreachable even for the disc the footprint contains",
               "exhausted": f"every lattice was exhausted ({res.levels} tried): no proof that no maneuver exists",
               "time_limit": f"out of budget after {res.expansions} expansions"}.get(res.status, res.status)
        return ReverseOutcome(None, res.status, net_reasons + (f"reverse: {res.status}: {why}",), spent(),
                              network_ms=net_ms)
    maneuver = res.maneuver()
    problems = maneuver_reasons(maneuver, problem.start, problem.goal, vehicle)
    if problems:
        return ReverseOutcome(None, "rejected", net_reasons + tuple(f"reverse: {r}" for r in problems), spent(),
                              network_ms=net_ms)
    found = ReverseOutcome(maneuver, "found", (), spent(), network_ms=net_ms)
    if refiner is None:
        return found
    return refine_found(found, problem, refiner, budget_ms - found.cpu_ms)


# ---------------------------------------------------------------------------- the multi-segment refinement
#: CPU time [ms] that must be left of the stage's budget for a found maneuver to be refined.
MIN_REFINE_MS = 10.0
#: CPU time [ms] per segment kept back from the refinement's time limit for what follows the deadline: the
#: solver iteration running then, the exact verification of every segment and the refined maneuver's poses.
REFINE_RESERVE_MS = 8.0


def prepare_refinement(refiner: "Refiner") -> None:
    """Build the multi-segment programs on ``refiner``'s geometry ahead of the first reversing plan (a few
    seconds, once per process, car and refiner configuration: :func:`optimizer.segments.segment_refiner`)."""
    from optimizer.segments import segment_refiner

    segment_refiner(refiner).warm()


def refine_found(found: ReverseOutcome, problem: Problem, refiner: "Refiner", budget_ms: float) -> ReverseOutcome:
    """``found`` with its maneuver refined into B-spline segments (:class:`optimizer.segments.SegmentRefiner`,
    on ``refiner``'s geometry) within ``budget_ms`` of CPU time, when the refinement passed its exact
    verification (``refined``); else ``found`` as it was, its CPU time added. A program not built ahead
    (:func:`prepare_refinement`) is built here first, and its build counts."""
    if found.maneuver is None:
        return found
    reserve = REFINE_RESERVE_MS * len(found.maneuver.segments)
    if budget_ms < MIN_REFINE_MS + reserve:
        return found
    from optimizer.segments import segment_refiner

    t0 = time.thread_time()
    grid = problem.crop if problem.grid is None else problem.grid
    out = segment_refiner(refiner).refine(grid, problem.start, problem.goal, found.maneuver,
                                          budget_ms - reserve)
    refine_ms = (time.thread_time() - t0) * 1e3
    if out.solved:
        return replace(found, maneuver=out.maneuver, cpu_ms=found.cpu_ms + refine_ms, refined=True, refine_ms=refine_ms)
    return replace(found, cpu_ms=found.cpu_ms + refine_ms, refine_ms=refine_ms)
