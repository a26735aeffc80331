"""The CasADi/IPOPT refinement of a B-spline seed (the network's path) into a feasible path.

One :class:`Refiner` compiles one NLP per :class:`RefinerConfig` and reuses it for every map and call:
the map, the start, the goal and the seed are all parameter data.

Decision variables (in the grid's frame)
    the tangent lengths ``a`` (``P1 = start + a h``) and ``d`` (``P_{N-2} = goal - d h_goal``), the
    distance ``b`` of ``P2`` along the start heading, and every inner control point ``P3 .. P_{N-3}``.
    ``P2``'s lateral offset follows from ``a`` and ``kappa0`` (``start_offset_for_curvature``), so the
    start position, heading and curvature and the goal position and heading hold exactly for any
    ``a, d > 0``.
    Lifted variables: position and first derivative (4 per sample) at every disc sample, tied to the
    control points by linear equalities, so each disc constraint depends on 4 variables and the
    Hessian stays sparse and cheap (without lifting, every disc constraint depends on all control
    points and the exact Hessian costs several ms per evaluation).
Constraints
    at ``n_samples`` interior parameters (uniform in t), the discs of ``Vehicle.disc_cover(n_discs)``
    keep smooth SDF >= radius + margin (one smooth-min constraint per sample, see
    ``RefinerConfig.softmin_beta``; outside the map counts as obstacle, so this also keeps the car on
    the map; near an end only as much as that fixed end pose has, see ``end_relax_length``) and
    ``|dr/dt|^2 >= (min_speed L0)^2`` with L0 the seed's length (no cusps, no reversing); at
    ``n_kappa_samples`` interior parameters (denser at the ends) and at the goal, ``|kappa| <= (1 -
    kappa_margin) kappa_max``, as ``kappa / kappa_max`` with both bounds.
The map
    the caller's own grid, in its own frame, axes and resolution: nothing is rotated or resampled.
    The field the NLP reads is built per call from the part of the grid under ``region`` (by default
    the seed's band: its disc cover plus ``RefinerConfig.user_field_slack`` on a user's grid,
    ``field_slack`` on the network's window; beyond it the field is obstacle), see
    :func:`optimizer.field.pooled_grid`;
    its distances by one feature transform (:func:`nnwarmstart.grid.region_sdf`), except on the network's
    own window, see :meth:`Refiner._near_field`.
Verification (exact, on the grid itself)
    a solution is ``solved`` only if the exact footprint rectangle overlaps no occupied cell of the
    grid and stays on it, at poses at most ``RefinerConfig.verify_spacing`` metres of arc length apart
    (tolerance 0; :func:`nnwarmstart.collision.polygons_overlap`), and ``|kappa| <= kappa_max`` at
    ``verify_samples`` parameters. The discs and the smooth field serve the optimizer only.
Objective
    distance from the seed + ``int |r'''|^2`` relative to the seed's (smoothness, convex) + length,
    optionally change of curvature and curvature (see :class:`RefinerConfig`). By default IPOPT stops
    at the first iterate that meets every constraint (feasibility first), which on near-feasible
    seeds takes 1-6 iterations.
Solving
    IPOPT (MUMPS) from the seed, with hand-built sparse derivative functions; the field's 83k spline
    coefficients are copied into a caller-owned buffer that the solver reads directly
    (``Function.buffer``), because converting them to a CasADi matrix costs about 2 ms per call.
    Such an instance is not re-entrant, so a Refiner keeps a small pool of them and each call checks
    one out: one Refiner is safe to share between threads.
Time limit (a deadline, not an IPOPT option)
    IPOPT fixes ``max_cpu_time`` when an instance is built (3-5 ms here), so a planner that passes its
    remaining budget, a new value on every call, would have to build an instance per call. Instead
    every instance has an iteration callback (:class:`_Deadline`) that stops IPOPT at the first
    iteration ending after the call's deadline (``time_limit_ms`` from the start of the call, on the
    calling thread's CPU clock by default), so one instance serves every limit. Cost, measured by
    ``python benchmarks/bench_deadline.py --n 100``: 2.8 us per check through CasADi's raw-buffer
    callback interface (``eval_buffer``; the ordinary ``eval`` builds a DM of every input, 0.2 ms per
    iteration with the field's 74k parameters), 4.1 checks per call on network seeds: 0.012 ms per
    call. Precision: a limited call returns 6.5-8.7 ms (median) and at most 15 ms past its limit: the
    iteration running at the limit (0.7-2.9 ms, median) and then IPOPT's finish and the exact
    verification (about 5.5 ms, the verification of a colliding iterate being the larger part). Alternatives
    weighed: instances per time bucket waste up to a bucket of budget and still multiply instances;
    IPOPT's own clock counts the CPU time of every thread of the process.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from nnwarmstart.bspline import BSplinePath, local_goal
from nnwarmstart.errors import InputError, ShapeError, as_float_array, check_finite_scalar
from nnwarmstart.footprint import Vehicle, place_body_points
from nnwarmstart.geometry import Pose, as_pose
from nnwarmstart.grid import OccupancyGrid, is_local_window, region_sdf

from .build import _N_SMALL, CompilerWarning, _Build
from .config import RefinerConfig
from .field import SplineField, padded_values, pooled_grid, spline_field
from .verify import _Verify

#: Statuses of a :class:`RefineResult` (the planner's are ``nnwarmstart.planner.PLAN_STATUSES``).
REFINE_STATUSES = ("solved", "max_iter", "time_limit", "infeasible", "error")

_SQP_PAD = 4  # nodes of outside-the-region distance around the SQP's field (its stencils reach 2 beyond a point)
_BACK_OFF = 0.25  # [m] how far an end pose is moved along its heading to see which way its discs' clearance grows


@dataclass(frozen=True, eq=False)
class RefineResult:
    """The outcome of one :meth:`Refiner.refine` call; never raised, always returned.

    ``path``: the refined path in the caller's frame (on failure IPOPT's last iterate, or the seed
    after an error); ``status``: one of ``solved``, ``max_iter``, ``time_limit``, ``infeasible``,
    ``error`` (``solved``: the path passed the dense verification below, and no status but ``solved``
    does: the solver met every NLP constraint within ``constr_viol_tol``, or its last point passed the
    verification though it missed the NLP's margins; otherwise the last solver's own outcome, ``infeasible``
    also covering a converged path that failed the verification); ``iterations``: solver iterations (SQP
    QPs and IPOPT iterations, added); ``solve_ms``: wall time of the solver calls [ms]; ``total_ms``:
    wall time of the whole call including input checks and the map's field [ms];
    ``clearance_violation`` [m]: arc length of ``path`` along which its exact footprint rectangle
    overlaps an occupied cell of the grid or leaves it (at the verification poses, at most
    ``RefinerConfig.verify_spacing`` apart); ``curvature_violation`` [1/m]: how far ``|kappa|`` exceeds
    ``kappa_max`` at ``RefinerConfig.verify_samples`` parameters, infinite where the direction of travel
    turns back between two of them (``max_violation`` is the larger of the two; ``solved`` needs a
    clearance violation of exactly 0 and a curvature violation within 1e-4, :attr:`verified` only that);
    ``first_collision_s`` [m]: arc length of the first colliding verification pose (None when clear);
    ``objective``: final objective value;
    ``ipopt_status``: the last solver's own return status (IPOPT's, or ``"sqp: ..."``); ``seed``: the seed
    as given.
    """

    path: BSplinePath
    status: str
    iterations: int
    solve_ms: float
    total_ms: float
    clearance_violation: float
    curvature_violation: float
    objective: float
    ipopt_status: str
    seed: BSplinePath
    first_collision_s: float | None = None

    @property
    def solved(self) -> bool:
        """The path passed the exact verification on the caller's grid (:attr:`verified`): a solver that
        met the NLP's own constraints, or whose last iterate passed the verification anyway."""
        return self.status == "solved"

    @property
    def verified(self) -> bool:
        """The path passed the exact verification, whatever IPOPT's status: its footprint overlaps no occupied
        cell and stays on the grid (``clearance_violation == 0``), ``|kappa|`` stays within 1e-4 of
        ``kappa_max`` and it never turns back. Every ``solved`` result is verified; an iterate cut by the
        time or iteration limit may be too (the exact rule does not need IPOPT's convergence, only the
        NLP's stricter disc margins do)."""
        return self.clearance_violation == 0.0 and self.curvature_violation <= 1e-4 and self.status != "error"

    @property
    def max_violation(self) -> float:
        """The larger of the clearance [m] and curvature [1/m] violations."""
        return max(self.clearance_violation, self.curvature_violation)


@dataclass(frozen=True)
class _Solve:
    """What one solver call left: variables ``w``, objective, the solver's own status text, iterations,
    the refiner's status before verification and the call's wall time [ms]."""

    w: np.ndarray
    objective: float
    solver_status: str
    iterations: int
    status: str
    solve_ms: float


class Refiner(_Build, _Verify):
    """Compiles the refinement NLP for ``vehicle`` and ``config`` once; :meth:`refine` solves it per call."""

    def __init__(self, vehicle: Vehicle | None = None, config: RefinerConfig | None = None) -> None:
        vehicle = Vehicle() if vehicle is None else vehicle
        config = RefinerConfig() if config is None else config
        if not isinstance(vehicle, Vehicle):
            raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
        if not isinstance(config, RefinerConfig):
            raise InputError(f"config must be a RefinerConfig, got {type(config).__name__}")
        self.vehicle = vehicle
        self.config = config
        probe = BSplinePath(np.column_stack([np.linspace(0.0, 1.0, config.n_control), np.zeros(config.n_control)]),
                            config.degree).insert_knots(config.extra_knots)
        self.knots = np.array(probe.knots)
        self.n_ctrl = probe.n_control
        self.field_shape = (config.grid_shape[0] + 2 * config.pad_cells, config.grid_shape[1] + 2 * config.pad_cells)
        self._lock = threading.Lock()  # guards the solver pool; never held during a solve
        t0 = time.perf_counter()
        self._build()
        self.build_s = time.perf_counter() - t0

    # ------------------------------------------------------------------ per call
    def field(self, grid: OccupancyGrid, region: tuple[float, float, float, float]) -> SplineField:
        """The smooth SDF the NLP sees: of ``grid`` under ``region`` ``(xmin, xmax, ymin, ymax)`` [m], in the
        grid's frame and axes, its nodes ``RefinerConfig.field_spacing`` or more apart (see
        :func:`optimizer.field.pooled_grid`) in the compiled ``RefinerConfig.grid_shape``; its distances by
        :func:`nnwarmstart.grid.region_sdf`, or ``OccupancyGrid.sdf`` on the network's own window."""
        cfg = self.config
        pooled = pooled_grid(grid, region, cfg.grid_shape, cfg.field_spacing)
        return self._ipopt_field(pooled, None if is_local_window(grid) else region_sdf(pooled.occupied, pooled.resolution))

    def _ipopt_field(self, pooled: OccupancyGrid, own_sdf: np.ndarray | None) -> SplineField:
        """IPOPT's field on the compiled ``grid_shape``: of ``pooled.sdf`` (the network's own window), or of
        the region's SDF ``own_sdf`` that the SQP's field was built from (:meth:`_near_field`)."""
        cfg = self.config
        if own_sdf is None:
            return spline_field(pooled, cfg.grid_shape, cfg.pad_cells)
        coeffs, corner = padded_values(own_sdf, pooled.origin, pooled.resolution, cfg.grid_shape, cfg.pad_cells)
        coeffs.setflags(write=False)
        return SplineField(coeffs, corner, pooled.resolution)

    def region(self, grid: OccupancyGrid, seed: BSplinePath,
               slack: float | None = None) -> tuple[float, float, float, float]:
        """The default field region: the bounding box of ``seed``'s disc cover widened by ``slack`` [m] on
        every side, within the grid. By default ``slack`` is ``RefinerConfig.field_slack`` on the network's
        own window and ``RefinerConfig.user_field_slack`` on any other grid (see there for why)."""
        b = seed.basis(64)  # the 64 uniform parameters of seed.sample(64), positions and headings only
        xy, d1 = b.b0 @ seed.control_points, b.b1 @ seed.control_points
        theta = np.arctan2(d1[:, 1], d1[:, 0])[:, None]
        c, s = np.cos(theta), np.sin(theta)
        bx, by = self._disc_body[:, 0], self._disc_body[:, 1]
        px, py = xy[:, :1] + c * bx - s * by, xy[:, 1:] + s * bx + c * by
        if slack is None:
            slack = self.config.field_slack if is_local_window(grid) else self.config.user_field_slack
        reach = self.disc_radius + float(slack)
        xmin, xmax, ymin, ymax = grid.extent
        return (max(xmin, float(px.min()) - reach), min(xmax, float(px.max()) + reach),
                max(ymin, float(py.min()) - reach), min(ymax, float(py.max()) + reach))

    def _check(self, grid: Any, start: Any, goal: Any, seed: Any) -> tuple[OccupancyGrid, Pose, Pose, BSplinePath]:
        if not isinstance(grid, OccupancyGrid):
            raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        start = as_pose(start, "start")
        goal = as_pose(goal, "goal")
        local_goal(start, goal)
        if not isinstance(seed, BSplinePath):
            raise InputError(f"seed must be a BSplinePath, got {type(seed).__name__}")
        cfg = self.config
        if seed.degree != cfg.degree or seed.n_control != cfg.n_control:
            raise ShapeError(f"seed has {seed.n_control} control points of degree {seed.degree}; this Refiner "
                             f"was compiled for {cfg.n_control} of degree {cfg.degree}")
        if not np.all(np.abs(seed.knots - self._clamped) <= 1e-12 + 1e-5 * np.abs(self._clamped)):  # np.allclose
            raise InputError("seed must have the clamped uniform knot vector")
        cp = seed.control_points
        scale = 1e-6 * max(1.0, start.distance_to(goal))
        if np.hypot(*(cp[0] - start.xy)) > scale or np.hypot(*(cp[-1] - goal.xy)) > scale:
            raise InputError("seed must start at the start position and end at the goal position")
        return grid, start, goal, seed

    def _initial(self, cp: np.ndarray, start: Pose, goal: Pose) -> np.ndarray:
        """Spline variables ``(a, b, d, P3 .. P_{N-3})`` of control points ``cp`` on the compiled knots."""
        hs = np.array([math.cos(start.theta), math.sin(start.theta)])
        hg = np.array([math.cos(goal.theta), math.sin(goal.theta)])
        a = float((cp[1] - cp[0]) @ hs)
        b = float((cp[2] - cp[0]) @ hs)
        d = float((cp[-1] - cp[-2]) @ hg)
        return np.concatenate([[a, b, d], cp[3:-2].ravel()])

    def seed_length(self, control_points: np.ndarray) -> float:
        """Arc length [m] of a spline on the compiled knots (16-point Gauss-Legendre per span)."""
        d1 = self._gl_b1 @ control_points
        return float(self._gl_w @ np.hypot(d1[:, 0], d1[:, 1]))

    def refine(self, grid: OccupancyGrid, start: Pose, goal: Pose, seed: BSplinePath,
               time_limit_ms: float | None = None,
               region: tuple[float, float, float, float] | None = None,
               clock: Callable[[], float] | None = None) -> RefineResult:
        """Refine ``seed`` (from ``start`` to ``goal``) on ``grid``; all four in the same frame.

        ``grid`` is the caller's own map at any size and resolution; ``region`` ``(xmin, xmax, ymin,
        ymax)`` [m] bounds the part of it the optimizer sees (default :meth:`region`); the result is
        verified exactly on ``grid`` itself.

        ``time_limit_ms`` overrides ``RefinerConfig.time_limit`` for this call: it bounds the whole call
        from its start, on ``RefinerConfig.time_limit_clock``, and any value costs nothing extra (every
        IPOPT instance serves every limit through its deadline callback; IPOPT stops at the first
        iteration that ends past the limit, and the verification after it is not interrupted). Safe to
        call from several threads at once: each call checks out its own IPOPT instance (one more is
        built, once, per concurrent call), and the compiled problem is shared. Bad input (non-finite poses, a goal behind the start, a seed of the wrong
        size or ends, a non-positive time limit) raises a typed :mod:`nnwarmstart.errors` error; a
        failed solve is a result. The start curvature is ``start.kappa`` whatever the seed's is.
        ``clock``: the clock [s] the time limit is measured on instead of ``RefinerConfig.time_limit_clock``
        (read once at the start and after every solver iteration; a work counter that advances per call
        makes the limit an iteration budget, so results repeat: ``nnwarmstart.workclock.WorkClock``).
        """
        t_start = time.perf_counter()
        if clock is None:
            clock = time.thread_time if self.config.time_limit_clock == "cpu" else time.perf_counter
        t_clock = clock()
        grid, start, goal, seed = self._check(grid, start, goal, seed)
        cfg = self.config
        if time_limit_ms is None:
            limit = cfg.time_limit
        else:
            limit = check_finite_scalar(time_limit_ms, "time_limit_ms") / 1e3
            if limit <= 0:
                raise InputError(f"time_limit_ms must be positive, got {time_limit_ms}")
        if region is None:
            region = self.region(grid, seed)
        else:
            region = tuple(float(v) for v in as_float_array(region, "region", shape=(4,)))  # type: ignore[assignment]
            if not (region[0] < region[1] and region[2] < region[3]):
                raise InputError(f"region must be (xmin, xmax, ymin, ymax) with xmin < xmax and ymin < ymax, got {region}")
        pooled = pooled_grid(grid, region, cfg.grid_shape, cfg.field_spacing)
        near, own_sdf = self._near_field(grid, pooled)
        cp_seed = seed.insert_knots(cfg.extra_knots).control_points
        x0 = self._initial(cp_seed, start, goal)
        l0 = max(self.seed_length(cp_seed), 1e-3)
        nx = self.n_variables
        hp, wp = self.field_shape
        res = pooled.resolution
        ox, oy = pooled.origin[0] - cfg.pad_cells * res, pooled.origin[1] - cfg.pad_cells * res  # IPOPT's field
        x_hi, y_hi = ox + wp * res, oy + hp * res
        lbx = np.concatenate([[0.01 * l0, 0.0, 0.01 * l0], np.tile([ox, oy], nx // 2 - 1)])
        ubx = np.concatenate([[0.5 * l0, l0, 0.5 * l0], np.tile([x_hi, y_hi], nx // 2 - 1)])
        x0 = np.clip(x0, lbx, ubx)
        jerk0 = max(float(np.sum(cp_seed * (self._jerk_q @ cp_seed))), 1e-9 * l0 ** 2)
        small = np.array([*start.as_array(), goal.x, goal.y, goal.theta, l0, ox, oy, res, jerk0])
        end_clear, growth = self._end_clearance(near, start, goal)
        ctrl0 = self._ctrl_np(x0, np.concatenate([small, x0]))
        first = None
        # the SQP; after a failure or a failed verification, the denser SQP from its last point (or the
        # seed); a time limit ends the call
        # the SQPs run in this thread: its CPU clock (the process's is slow to read), from the call's start
        deadline = t_clock + limit
        start_x, iterations, solve_ms = x0, 0, 0.0
        seen: dict[bytes, tuple[float, float | None, float]] = {}  # verdicts of this call, by control points
        for sqp, basis in self._sqps:
            ps_sqp = np.concatenate([small, x0, self._allowance(basis @ ctrl0, start, goal, end_clear, growth).ravel()])
            ps_sqp[8:10] = near.origin
            t_solve = time.perf_counter()
            out = sqp.solve(start_x, lbx, ubx, ps_sqp, near.coeffs, deadline, clock)
            iterations += out.iterations
            solve_ms += (time.perf_counter() - t_solve) * 1e3
            first = _Solve(out.x, out.objective, f"sqp: {out.reason}", iterations, out.status, solve_ms)
            done = self._outcome(first, ps_sqp, grid, seed, t_start, near, seen)
            if done.verified:
                return done if done.solved else dataclasses.replace(done, status="solved")
            if out.status == "time_limit":
                return done
            start_x = out.x if np.all(np.isfinite(out.x)) else x0
        field = self._ipopt_field(pooled, own_sdf)  # from the region's SDF the SQP used, not a second one
        ps = np.concatenate([small, x0, np.zeros(cfg.n_discs * cfg.n_samples)])
        nk = self.n_w - nx - 4 * cfg.n_samples
        z_lo = np.concatenate([np.tile([ox, oy, -np.inf, -np.inf], cfg.n_samples), np.full(nk, -np.inf)])
        z_hi = np.concatenate([np.tile([x_hi, y_hi, np.inf, np.inf], cfg.n_samples), np.full(nk, np.inf)])
        z0 = np.clip(self._lifted(x0, ps), z_lo, z_hi)
        reach_xy = z0[:4 * cfg.n_samples].reshape(-1, 4)[:, :2]
        ps[_N_SMALL + nx:] = self._allowance(reach_xy, start, goal, end_clear, growth).ravel()
        # this call's own IPOPT instance, from here until the solve returns (released in ``finally``)
        solver = self._checkout()
        solver.deadline.deadline = t_clock + limit
        solver.deadline.clock = clock
        buf = solver.inputs
        buf["x0"][:nx] = x0
        buf["x0"][nx:] = z0
        buf["lbx"][:nx], buf["lbx"][nx:] = lbx, z_lo
        buf["ubx"][:nx], buf["ubx"][nx:] = ubx, z_hi
        buf["p"][:ps.size] = ps
        buf["p"][ps.size:] = field.coeffs.ravel()
        t_solve = time.perf_counter()
        try:
            w, objective, ipopt_status, iterations, status = solver.run()
        finally:
            self._release(solver)
        solve_ms = (time.perf_counter() - t_solve) * 1e3
        if first is not None:
            iterations += first.iterations
            solve_ms += first.solve_ms
        done = self._outcome(_Solve(w, objective, ipopt_status, iterations, status, solve_ms), ps, grid, seed, t_start,
                             near, seen)
        return dataclasses.replace(done, status="solved") if done.verified else done

    def _outcome(self, run: "_Solve", ps: np.ndarray, grid: OccupancyGrid, seed: BSplinePath,
                 t_start: float, cover: SplineField | None = None,
                 seen: dict[bytes, tuple[float, float | None, float]] | None = None) -> RefineResult:
        """The result of solver output ``run``: its path verified exactly on ``grid`` (``solved`` only if it
        passes; ``cover`` only skips work, see :meth:`_verify`), or the seed when the solver gave no finite
        point. ``seen``: the verdicts already computed in this call, by control points (a later solver that
        stops at once where the previous one ended is not verified again)."""
        path, status = seed, run.status
        clearance_violation = curvature_violation = math.inf
        first_collision = None
        if np.all(np.isfinite(run.w)):
            ctrl = self._ctrl_np(run.w[:self.n_variables], ps)
            key = ctrl.tobytes()
            verdict = None if seen is None else seen.get(key)
            if verdict is None:
                verdict = self._verify(ctrl, grid, cover)
                if seen is not None:
                    seen[key] = verdict
            clearance_violation, first_collision, curvature_violation = verdict
            path = BSplinePath(ctrl, self.config.degree, self.knots)
        else:
            status = "error"
        if status == "solved" and (clearance_violation > 0.0 or curvature_violation > 1e-4):
            status = "infeasible"
        total_ms = (time.perf_counter() - t_start) * 1e3
        return RefineResult(path, status, run.iterations, run.solve_ms, total_ms, clearance_violation,
                            curvature_violation, run.objective, run.solver_status, seed, first_collision)

    def _near_field(self, grid: OccupancyGrid, pooled: OccupancyGrid) -> tuple[SplineField, np.ndarray | None]:
        """The SQP's field: the region's SDF in its own nodes plus ``_SQP_PAD``, as spline coefficients that
        are the SDF values themselves (``spline_field``'s quasi-interpolant), and the region's own SDF when
        it was computed here (None otherwise). When the region keeps the grid's cells and the grid's SDF is
        already computed (the network's input needs it when the grid is the local window), its cells are
        taken from there: the distances to the whole grid's obstacles and edges, never below the region's
        own. Else, on the network's own window (the paper's frame), the region's ``OccupancyGrid.sdf``; on
        any other grid (a user's map: a crop, often pooled) the region's field by one feature transform
        (:func:`nnwarmstart.grid.region_sdf`: ``OccupancyGrid.sdf``'s distances in free space, a depth within
        a cell inside obstacles), in half the time of the two transforms of ``pooled.sdf``."""
        res = pooled.resolution
        sdf = own = None
        if res == grid.resolution and "sdf" in grid.__dict__:
            j0 = int(round((pooled.origin[0] - grid.origin[0]) / res))
            i0 = int(round((pooled.origin[1] - grid.origin[1]) / res))
            rows, cols = pooled.shape
            if i0 >= 0 and j0 >= 0 and i0 + rows <= grid.height and j0 + cols <= grid.width:
                sdf = grid.sdf[i0:i0 + rows, j0:j0 + cols]
        if sdf is None and is_local_window(grid):
            sdf = pooled.sdf  # the network's own window: the two-transform field its results were measured with
        elif sdf is None:
            sdf = own = region_sdf(pooled.occupied, res)
        values, origin = padded_values(sdf, pooled.origin, res, sdf.shape, _SQP_PAD)
        values.setflags(write=False)
        return SplineField(values, origin, res), own

    def _allowance(self, xy: np.ndarray, start: Pose, goal: Pose, end_clear: np.ndarray,
                   growth: np.ndarray) -> np.ndarray:
        """Clearance allowances (n_samples, n_discs) [m] of the disc samples at ``xy`` (n_samples, 2): a disc
        of an end pose short of the margin keeps that shortfall near its end (see :meth:`_end_distances`)."""
        cfg = self.config
        reach = self._end_distances(xy, start, goal)
        deficit = np.maximum(0.0, cfg.margin - end_clear)                                   # (2, n_discs)
        # the allowance fades as fast as the disc's clearance grows when the end pose backs off along its
        # heading (a wall ahead of the goal: fast; a wall alongside: over end_relax_length)
        rate = cfg.end_relax_slope * np.clip(growth, 0.0, 1.0)
        fade = np.minimum(cfg.end_relax_length, deficit / np.maximum(rate, 1e-9))
        fade = np.maximum(fade, 1e-12)
        return np.max(np.clip(1.0 - reach[:, :, None] / fade[:, None, :], 0.0, 1.0) * deficit[:, None, :], axis=0)

    def _end_clearance(self, field: SplineField, start: Pose, goal: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Clearance [m] (field minus radius, no margin) of every disc (2, n_discs) of the fixed start
        and goal poses. The disc cover reaches beyond the car, so a feasible end pose close to an
        obstacle can have discs short of the margin or even of zero; near that end, each of those
        discs needs no more clearance than it has there, fading out with the distance from that end
        (the others keep the full margin). Also returns how fast (2, n_discs) [m/m] each disc's clearance
        grows as the end pose backs off along its heading by ``_BACK_OFF`` (start forward, goal backward)."""
        poses = np.array([[start.x, start.y, start.theta], [goal.x, goal.y, goal.theta]])
        step = _BACK_OFF * np.array([[1.0], [-1.0]])
        moved = poses + np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2]), np.zeros(2)]) * step
        both = field(place_body_points(self._disc_body, np.concatenate([poses, moved]))) - self.disc_radius
        clear, grown = both[:2], both[2:]
        return clear, (grown - clear) / _BACK_OFF

    def _end_distances(self, xy: np.ndarray, start: Pose, goal: Pose) -> np.ndarray:
        """For points ``xy`` (K, 2) along a path, (2, K) arc lengths [m] (polyline through the points) from
        the start and to the goal. A disc of an end pose short of the margin by ``deficit`` [m] may keep that
        shortfall at the end, fading linearly to none over ``min(end_relax_length, deficit / (end_relax_slope
        * growth))`` of arc length, ``growth`` being how fast its clearance grows as the end pose backs off
        (about 1 for a wall ahead of the goal, which the cover's 0.64 m beyond the bumpers reaches, about 0
        for a wall alongside): the allowance of a disc that reaches into a wall ahead shrinks nearly as fast
        as the car backs away from it, so it cannot carry it deep into a different obstacle that the end
        pose does not touch, such as a car parked alongside (the exact verification has the last word)."""
        pts = np.vstack([start.xy, xy, goal.xy])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        return np.stack([s[1:-1], s[-1] - s[1:-1]])


__all__ = ["REFINE_STATUSES", "CompilerWarning", "RefineResult", "Refiner"]
