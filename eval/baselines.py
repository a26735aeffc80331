"""Classical baselines: OMPL sampling planners on a Dubins state space with the exact footprint check.

The ``-rs`` baselines plan on OMPL's ``ReedsSheppStateSpace`` instead (the car may reverse); their poses
carry a fifth column, the direction of travel (+1 forward, -1 reverse), and ``kappa`` is the steering
curvature (the heading changes by kappa times the signed distance); they are sampled on the shortest
Reeds-Shepp curves between OMPL's states, so the cusps are exact. They get 1 s: on the parking split at 100 ms they rarely find anything.
:func:`plan_reeds_shepp` is the obstacle-blind shortest Reeds-Shepp path, a sanity row.

The state space is OMPL's ``DubinsStateSpace`` with turning radius ``1 / kappa_max`` and the map's
extent as bounds. A state is valid when it lies in the bounds and the footprint rectangle lies inside
the map and touches no occupied cell (the same python-fcl world as the feasibility checker). Motions
are checked by OMPL along the Dubins curves at most ``check_spacing`` metres apart. OMPL 2.x
(nanobind) needs the validity callback to return a Python ``bool`` and yaw in [-pi, pi).

The solution is interpolated along its Dubins curves at most ``max_spacing`` metres apart and
returned as poses ``(M, 4)`` (x, y, theta, kappa) whose kappa is the curvature of the curve just
after each pose: ``+-kappa_max`` on arcs, 0 on straights (a Dubins path is G1).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from nnwarmstart.errors import InputError, check_finite_scalar
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose, wrap_angle
from nnwarmstart.grid import OccupancyGrid

from .collision import CollisionWorld

_FINE_STEP = 0.01  # [m] interpolation step used to read the curvature off the Dubins curves


@dataclass(frozen=True)
class PlannerSpec:
    """An OMPL planner as a baseline: ``planner`` class name in ``ompl.geometric``, default time limit [s],
    whether to stop at the first exact solution (otherwise optimise path length until the limit), and
    whether to set the planner's range (longest extension) to the whole state space's extent."""

    planner: str
    time_limit_s: float
    stop_on_first: bool
    full_range: bool = False
    space: str = "dubins"


#: The baselines of the evaluation. BIT* has the 100 ms budget of the paper's comparison (Bench-MR);
#: BIT* and RRT-Connect stop at their first solution, RRT* improves its path for the whole budget.
#: RRT-Connect grows its goal tree by interpolating forward from goal-tree states but connects them
#: backwards, which on the asymmetric Dubins space only works in single steps: with OMPL's default range
#: (a fifth of the extent) it never connected its trees on our maps, so it gets the full extent.
BASELINES: dict[str, PlannerSpec] = {
    "bitstar-dubins": PlannerSpec("BITstar", 0.1, True),
    "rrtstar-dubins": PlannerSpec("RRTstar", 0.1, False),
    "rrtconnect-dubins": PlannerSpec("RRTConnect", 0.1, True, full_range=True),
    "bitstar-rs": PlannerSpec("BITstar", 1.0, True, space="reeds-shepp"),
    "rrtstar-rs": PlannerSpec("RRTstar", 1.0, False, space="reeds-shepp"),
}


@dataclass(frozen=True)
class BaselineResult:
    """Outcome of one baseline call: ``poses`` (M, 4) x, y, theta, kappa in the grid's frame [m, rad, 1/m]
    or None when no path came back; OMPL's ``status`` ("exact solution", "approximate solution", "timeout",
    ...) or "invalid start" / "invalid goal" when that footprint is off the map or in collision; ``time_ms``: wall time of the whole call including setup and interpolation;
    ``planner``: the baseline's name."""

    poses: np.ndarray | None
    status: str
    time_ms: float
    planner: str

    @property
    def exact(self) -> bool:
        """Whether OMPL reports an exact solution (the judge still decides feasibility)."""
        return self.status == "exact solution" and self.poses is not None


def _ompl() -> tuple[Any, Any, Any]:
    from ompl import base as ob, geometric as og, util as ou

    return ob, og, ou


def _interpolate_rs(states: list[Any], rho: float, max_spacing: float) -> np.ndarray:
    """Poses (M, 5) x, y, theta, kappa, direction along the shortest Reeds-Shepp curves between consecutive
    states (the curves OMPL's motion checks followed, equal in length: ``tests/test_reeds_shepp.py``), at most
    ``max_spacing`` apart, with exact cusps."""
    from nnwarmstart.reeds_shepp import rs_shortest, sample_pieces

    pieces = []
    for a, b in zip(states[:-1], states[1:]):
        qa, qb = (a.getX(), a.getY(), a.getYaw()), (b.getX(), b.getY(), b.getYaw())
        pieces += [p for p in rs_shortest(qa, qb, rho).pieces(qa) if abs(p[4]) > 1e-9]
    last = states[-1]
    if not pieces:
        pieces = [(last.getX(), last.getY(), last.getYaw(), 0.0, 0.0)]
    poses = sample_pieces(pieces, max_spacing)
    poses[-1, :3] = (last.getX(), last.getY(), last.getYaw())
    return poses


def _interpolate(space: Any, si: Any, states: list[Any], kappa_max: float, max_spacing: float) -> np.ndarray:
    """Poses (M, 4) along the Dubins curves between consecutive states, at most ``max_spacing`` apart."""
    out = si.allocState()
    rows: list[tuple[float, float, float]] = []
    for a, b in zip(states[:-1], states[1:]):
        length = space.distance(a, b)
        n = max(int(math.ceil(length / _FINE_STEP)), 1)
        for k in range(n):
            space.interpolate(a, b, k / n, out)
            rows.append((out.getX(), out.getY(), out.getYaw()))
    last = states[-1]
    rows.append((last.getX(), last.getY(), last.getYaw()))
    fine = np.array(rows)
    dth = wrap_angle(np.diff(fine[:, 2]))
    ds = np.hypot(*np.diff(fine[:, :2], axis=0).T)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(ds > 0, dth / ds, 0.0)
    # Each fine step lies on one arc or straight, or straddles a joint; round to the nearest Dubins curvature.
    kappa = np.where(np.abs(rate) < 0.5 * kappa_max, 0.0, np.sign(rate) * kappa_max)
    kappa = np.append(kappa, kappa[-1] if kappa.size else 0.0)
    stride = max(int(math.floor(max_spacing / _FINE_STEP)) - 1, 1)
    keep = np.unique(np.append(np.arange(0, fine.shape[0], stride), fine.shape[0] - 1))
    return np.column_stack([fine[keep], kappa[keep]])


def plan_ompl(name: str, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None,
              time_limit_s: float | None = None, seed: int = 0, *, check_spacing: float = 0.05,
              max_spacing: float = 0.1) -> BaselineResult:
    """Plan from ``start`` to ``goal`` (grid frame) with the baseline ``name`` (a key of :data:`BASELINES`).

    ``time_limit_s`` defaults to the baseline's budget; ``seed`` makes the sampling reproducible (OMPL's
    global seed is set before the planner is built); ``check_spacing`` [m] is OMPL's motion-check step.
    A failed search is a result with ``poses=None`` and OMPL's status, not an exception.
    """
    t0 = time.perf_counter()
    if name not in BASELINES:
        raise InputError(f"unknown baseline {name!r}; choose from {', '.join(BASELINES)}")
    spec = BASELINES[name]
    vehicle = Vehicle() if vehicle is None else vehicle
    if not isinstance(vehicle, Vehicle):
        raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
    for label, p in (("start", start), ("goal", goal)):
        if not isinstance(p, Pose):
            raise InputError(f"{label} must be a Pose, got {type(p).__name__}")
    limit = spec.time_limit_s if time_limit_s is None else check_finite_scalar(time_limit_s, "time_limit_s")
    if limit <= 0:
        raise InputError(f"time_limit_s must be positive, got {limit}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or not 0 <= seed < 2**32 - 1:
        raise InputError(f"seed must be an integer in [0, 2**32 - 1), got {seed!r}")
    # The planner builds its own collision world (timed as part of the call), not the judge's cached one.
    world = CollisionWorld(grid)
    for label, p in (("start", start), ("goal", goal)):
        if not world.pose_free(vehicle, p.x, p.y, p.theta):
            return BaselineResult(None, f"invalid {label}", (time.perf_counter() - t0) * 1e3, name)
    ob, og, ou = _ompl()

    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) + 1)  # OMPL rejects seed 0; re-seeding warns but is deterministic for new RNGs
        reversing = spec.space == "reeds-shepp"
        space = (ob.ReedsSheppStateSpace if reversing else ob.DubinsStateSpace)(vehicle.min_turning_radius)
        bounds = ob.RealVectorBounds(2)
        xmin, xmax, ymin, ymax = grid.extent
        bounds.setLow(0, xmin)
        bounds.setHigh(0, xmax)
        bounds.setLow(1, ymin)
        bounds.setHigh(1, ymax)
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        free = world.pose_free

        def valid(state: Any) -> bool:
            return bool(space.satisfiesBounds(state)) and free(vehicle, state.getX(), state.getY(), state.getYaw())

        setup.setStateValidityChecker(valid)
        si = setup.getSpaceInformation()
        si.setStateValidityCheckingResolution(check_spacing / space.getMaximumExtent())
        s, g = si.allocState(), si.allocState()
        for st, p in ((s, start), (g, goal)):
            st.setXY(p.x, p.y)
            st.setYaw(wrap_angle(p.theta))
        setup.setStartAndGoalStates(s, g)
        planner_cls: Callable[[Any], Any] = getattr(og, spec.planner)
        planner = planner_cls(si)
        if spec.stop_on_first and hasattr(planner, "setStopOnSolnImprovement"):
            planner.setStopOnSolnImprovement(True)  # BIT*: return at the first solution
        if spec.full_range:
            planner.setRange(space.getMaximumExtent())
        setup.setPlanner(planner)
        setup.setup()
        ptc = ob.timedPlannerTerminationCondition(limit)
        if spec.stop_on_first:
            ptc = ob.plannerOrTerminationCondition(ptc, ob.exactSolnPlannerTerminationCondition(setup.getProblemDefinition()))
        status = setup.solve(ptc)
        text = status.asString().lower()
        poses = None
        if setup.haveSolutionPath():
            path = setup.getSolutionPath()
            states = [path.getState(i) for i in range(path.getStateCount())]
            if len(states) >= 2:
                poses = (_interpolate_rs(states, vehicle.min_turning_radius, max_spacing) if reversing
                         else _interpolate(space, si, states, vehicle.kappa_max, max_spacing))
    finally:
        ou.setLogLevel(previous_level)
    return BaselineResult(poses, text, (time.perf_counter() - t0) * 1e3, name)


def plan_reeds_shepp(grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None,
                     max_spacing: float = 0.1) -> BaselineResult:
    """The shortest Reeds-Shepp path from ``start`` to ``goal``, blind to obstacles (a sanity row: the
    judge decides whether it happens to be free): poses (M, 5) x, y, theta, kappa, direction."""
    from nnwarmstart.reeds_shepp import rs_shortest, sample_pieces

    t0 = time.perf_counter()
    vehicle = Vehicle() if vehicle is None else vehicle
    path = rs_shortest((start.x, start.y, start.theta), (goal.x, goal.y, goal.theta), vehicle.min_turning_radius)
    poses = sample_pieces(path.pieces((start.x, start.y, start.theta)), max_spacing)
    poses[-1, :3] = (goal.x, goal.y, goal.theta)
    return BaselineResult(poses, "exact solution", (time.perf_counter() - t0) * 1e3, "reeds-shepp")
