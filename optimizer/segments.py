"""The multi-segment refinement of a maneuver with cusps (docs/reversing.md, docs/design.md §15).

One CasADi/IPOPT program per segment count ``S``, built once per :class:`~optimizer.Refiner` and cached
(:meth:`SegmentRefiner.program`); the map, the poses, the directions and the seeds are parameter data, so
one program serves every maneuver of ``S`` segments in either order of directions.

The program
    every segment is the one-segment refiner's B-spline (``Refiner._expressions``: its control points from
    the end poses, its disc samples against the smooth field, its curvature samples, its objective): a
    forward curve in the car's heading, which for a reverse segment runs from the segment's end to its
    start (``nnwarmstart.maneuver.Segment`` stores a reverse spline time-reversed), so the car's heading
    points away from the motion. Its end poses are the maneuver's nodes: node 0 the start and node ``S``
    the goal (fixed), the cusp poses ``(x, y, theta)`` in between variables. Segment ``i`` joins nodes
    ``i`` and ``i + 1`` in the order its direction flag (a parameter) says, so position and heading are
    continuous at every cusp by construction, while each segment has its own start curvature (a variable
    within the curvature bound; the start's own ``kappa`` where the first segment is driven forward), so
    the curvature may jump at a cusp. Every segment keeps ``|kappa| <= (1 - kappa_margin) kappa_max`` and
    its discs' clearance, with the end allowances of the one-segment refiner at its two end poses.
Seeds
    each segment's poses of the given maneuver (the reversing search's arcs and straights), driven
    forward in time, fitted by :func:`optimizer.fit.fit_reference` as :func:`optimizer.search_seed.search_seed`
    fits a forward search path; a segment that is already a spline of the refiner's form (the maneuver
    network's) is taken as it is.
Verification
    a result is ``solved`` only if every segment passes the one-segment refiner's exact verification on the
    caller's grid (``Refiner._verify``: footprint rectangles against the cells, curvature, no reversal
    inside a segment) and the segments meet the start, the goal and each other within 1e-6 m / rad; the
    refined maneuver is then one the exact checker accepts.
Solving
    IPOPT (MUMPS) on the lifted NLP with the segments' own derivative functions (interpreted; compiled with
    ``RefinerConfig.compile`` and ``compile_fallback``, as the one-segment IPOPT's), first with a
    quasi-Newton Hessian, then, if that ends early without a verified maneuver, with the exact one from the
    seed again (see ``_STAGES``).
The start point
    IPOPT never stops at its start point, however feasible, and its first steps away from a seed that
    already meets every constraint (the maneuver network's often does) take 6-20 iterations to come back
    within the constraint tolerance. So the first solve's deadline callback checks the start point at
    IPOPT's iteration 0: when it meets every constraint of the program within ``constr_viol_tol`` and its
    segments pass the exact verification, it is the refined maneuver (0 iterations).
Time limit
    the one-segment refiner's deadline callback, from the start of the call (seeding included), on the
    calling thread's CPU clock by default or the caller's ``clock``.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import casadi as ca
import numpy as np

from nnwarmstart.bspline import BSplinePath, clamped_knots
from nnwarmstart.errors import GoalError, InputError, check_finite_scalar
from nnwarmstart.geometry import Pose, as_pose, wrap_angle
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.maneuver import Maneuver, Segment

from .build import _N_SMALL, _compiled_or_not, _Deadline, _Solver, ipopt_options
from .field import gather, patch_values, pooled_grid
from .fit import fit_reference
from .refine import Refiner

#: Statuses of a :class:`ManeuverRefineResult`: the one-segment refiner's, and ``no_seed`` (a segment that
#: the one-segment spline cannot follow: its end does not lie ahead of its start, driven forward in time).
MANEUVER_STATUSES = ("solved", "max_iter", "time_limit", "infeasible", "error", "no_seed")

#: The most segments a program is built for; a longer maneuver is not refined (status ``no_seed``).
MAX_SEGMENTS = 6

_JOIN_TOLERANCE = 1e-6  # [m, rad] how closely refined segments meet each other, the start and the goal
_INPUT_TOLERANCE = 1e-3  # [m, rad] how closely a given maneuver must meet the start, the goal and itself
_PER_SEGMENT = 3  # parameters of a segment before its seed and allowances: direction flag, seed length, seed jerk
#: The solves of a call: IPOPT's Hessian and the share of the call's time limit by which the solve must end.
#: Quasi-Newton iterations cost a fraction of exact ones and solve most of the search's maneuvers in 2-12 of
#: them; when that solve ends without a verified maneuver before the limit, the exact Hessian gets the rest.
#: Measured on the 17 maneuvers the planner's reversing search finds on the first 45 parking scenarios
#: (limits of 100 / 150 / 300 ms CPU): quasi-Newton alone 13 / 12 / 14 verified, three quarters of the
#: limit to it and the rest to the exact Hessian 10 / 13 / 13, half and half 8 / 9 / -, the exact Hessian
#: alone slower still (shared 2-core machine; figures vary by one or two between runs).
_STAGES = (("limited-memory", 1.0), ("exact", 1.0))
_LATER_STAGE_MS = 25.0  # [ms CPU per segment] a later solve of _STAGES starts only with more than this left
SEED_SMOOTH = 0.05  # the fit's weight of the control polygon's second differences (optimizer.fit.fit_reference)


@dataclass(frozen=True, eq=False)
class ManeuverRefineResult:
    """The outcome of one :meth:`SegmentRefiner.refine` call; never raised for a failed solve.

    ``maneuver``: the refined maneuver (B-spline segments, caller's frame) when ``solved``, else the given
    one; ``candidate``: the solver's last iterate as a maneuver (None when it gave none); ``status``: one
    of :data:`MANEUVER_STATUSES` (``solved``: every segment passed the exact verification and the segments
    meet); ``iterations``; ``solve_ms`` / ``total_ms``: wall time of the solver call and of the whole call
    [ms]; ``clearance_violation`` [m of arc] and ``curvature_violation`` [1/m]: per segment, as
    :class:`~optimizer.RefineResult` defines them (infinite where nothing was verified); ``ipopt_status``:
    IPOPT's own status (or why no solve ran); ``seed``: the maneuver as given."""

    maneuver: Maneuver
    status: str
    iterations: int
    solve_ms: float
    total_ms: float
    clearance_violation: tuple[float, ...]
    curvature_violation: tuple[float, ...]
    ipopt_status: str
    seed: Maneuver
    candidate: Maneuver | None = None

    @property
    def solved(self) -> bool:
        """Every refined segment passed the exact verification on the caller's grid and they meet."""
        return self.status == "solved"


class _SegmentFunctions:
    """One segment's NLP as SX functions of its own variables ``v`` = (node it starts from in driving order
    (3), node it ends at (3), start curvature of its forward curve, its spline and lifted variables) and
    parameters ``p`` = (field origin x, y, resolution, direction flag, seed length, seed jerk, seed
    variables, clearance allowances of the disc samples, clearance allowances of the discs at the forward
    curve's first and last pose): the one-segment refiner's expressions (``Refiner._expressions``) and
    their derivatives, differentiated once per Refiner and called once per segment by every program.

    Beyond the one-segment program, the discs at both end poses keep the field's clearance too (``radius +
    margin`` less their allowance, which is the seed's shortfall there): a cusp pose is a variable, and the
    disc samples are interior, so without them a cusp could move into an obstacle that the allowances of
    the samples next to it let pass."""

    def __init__(self, refiner: Refiner) -> None:
        r, cfg = refiner, refiner.config
        nx, m, n_d = r.n_variables, cfg.n_samples, cfg.n_discs
        self.n_p = 3 + _PER_SEGMENT + nx + n_d * m + 2 * n_d
        a, b = ca.SX.sym("a", 3), ca.SX.sym("b", 3)
        kappa0, x, p = ca.SX.sym("kappa0"), ca.SX.sym("x", nx), ca.SX.sym("p", self.n_p)
        fwd = p[3]
        # a forward segment's curve runs from a to b; a reverse segment's, driven backwards in time, from b to a
        first, last = fwd * a + (1 - fwd) * b, fwd * b + (1 - fwd) * a
        n_spline = 3 + _PER_SEGMENT + nx + n_d * m
        ps = ca.vertcat(first, kappa0, last, p[4], p[0:3], p[5], p[3 + _PER_SEGMENT:n_spline])
        e = r._expressions(x, ps, m, lifted=True, shape=r.field_shape)
        ox, oy, res = p[0], p[1], p[2]
        ends = ca.horzcat(first, last)
        ct, st = ca.cos(ends[2, :]), ca.sin(ends[2, :])
        px = ca.horzcat(*[ends[0, :] + cx * ct - cy * st for cx, cy in r._disc_body])
        py = ca.horzcat(*[ends[1, :] + cx * st + cy * ct for cx, cy in r._disc_body])
        end_cells = ca.vertcat(px / res - ox / res - 0.5, py / res - oy / res - 0.5)      # (2, 2 n_d), disc-major
        end_fl, end_c16 = ca.SX.sym("end_fl", 2, 2 * n_d), ca.SX.sym("end_c16", 16, 2 * n_d)
        end_allow = ca.reshape(p[n_spline:], 2, n_d)                                       # (first, last) x disc
        end_clear = (patch_values(end_cells, end_fl, end_c16, r.field_shape, res)
                     - (r.disc_radius + cfg.margin) + ca.vec(end_allow))
        v = ca.vertcat(a, b, kappa0, e["w"])
        obj, g = e["obj"], ca.vertcat(e["g"], end_clear)
        fl, c16 = ca.horzcat(e["fl"], end_fl), ca.horzcat(e["c16"], end_c16)
        self.n_v, self.n_g = int(v.shape[0]), int(g.shape[0])
        self.lbg = np.concatenate([e["lbg"], np.zeros(2 * n_d)])
        self.ubg = np.concatenate([e["ubg"], np.full(2 * n_d, np.inf)])
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self.n_g)
        sx_in = [v, p, fl, c16]
        self.cells = ca.Function("segment_cells", [v, p], [ca.horzcat(e["cells"], end_cells)])
        self.nlp = ca.Function("segment_nlp", sx_in, [obj, g])
        self.grad = ca.Function("segment_grad", sx_in, [obj, ca.gradient(obj, v)])
        self.jac = ca.Function("segment_jac", sx_in, [g, ca.jacobian(g, v)])
        self.hess = ca.Function("segment_hess", [*sx_in, lam_f, lam_g],
                                [ca.triu(ca.hessian(lam_f * obj + ca.dot(lam_g, g), v)[0])])
        if cfg.compile and cfg.compile_fallback:
            # gcc-compiled (minutes once, cached on disk), as the one-segment IPOPT's with compile_fallback
            self.grad, self.jac, self.hess = _compiled_or_not([self.grad, self.jac, self.hess], "segments")


class _Program:
    """The NLP of ``n_segments`` segments and its pool of IPOPT instances (one per concurrent call).

    Variables ``w`` = (nodes (3, S + 1) column by column, start curvatures (S), each segment's spline and
    lifted variables); parameters = (field origin and resolution, each segment's parameters of
    :class:`_SegmentFunctions`, the field's coefficients). The derivatives are the segments' own, placed by
    constant selection matrices (each segment's variables are increasing in ``w``, so upper triangles stay
    upper triangles)."""

    def __init__(self, refiner: Refiner, fns: _SegmentFunctions, n_segments: int) -> None:
        t0 = time.perf_counter()
        s_count = n_segments
        self.refiner, self.n_segments = refiner, s_count
        n_own = fns.n_v - 7  # a segment's spline and lifted variables
        self.n_seg_w = [n_own] * s_count
        self.n_w = 4 * s_count + 3 + n_own * s_count
        per = fns.n_p - 3
        self.n_params = 3 + per * s_count
        hp, wp = refiner.field_shape
        W = ca.MX.sym("w", self.n_w)
        PS = ca.MX.sym("ps", self.n_params)
        C = ca.MX.sym("coeffs", hp * wp)
        P = ca.vertcat(PS, C)
        LF = ca.MX.sym("lam_f")
        LG = ca.MX.sym("lam_g", fns.n_g * s_count)
        first_own = 3 * (s_count + 1) + s_count
        obj = grad = hess = 0
        objs, gs, grad_gs, jacs = [], [], [], []
        for i in range(s_count):
            own = first_own + n_own * i
            idx = [*range(3 * i, 3 * i + 6), 3 * (s_count + 1) + i, *range(own, own + n_own)]
            sel = ca.DM(ca.Sparsity.triplet(fns.n_v, self.n_w, list(range(fns.n_v)), idx), 1.0)
            v = W[idx]
            p = ca.vertcat(PS[0:3], PS[3 + per * i:3 + per * (i + 1)])
            fl, c16 = gather(fns.cells(v, p), C, refiner.field_shape)
            f_i, g_i = fns.nlp(v, p, fl, c16)
            objs.append(f_i)
            gs.append(g_i)
            f_i, gr_i = fns.grad(v, p, fl, c16)
            obj = obj + f_i
            grad = grad + ca.mtimes(sel.T, gr_i)
            g_i, j_i = fns.jac(v, p, fl, c16)
            grad_gs.append(g_i)
            jacs.append(ca.mtimes(j_i, sel))
            h_i = fns.hess(v, p, fl, c16, LF, LG[fns.n_g * i:fns.n_g * (i + 1)])
            hess = hess + ca.mtimes(sel.T, ca.mtimes(h_i, sel))
        self.custom = {
            "grad_f": ca.Function("grad_f", [W, P], [obj, grad], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("jac_g", [W, P], [ca.vertcat(*grad_gs), ca.vertcat(*jacs)], ["x", "p"],
                                 ["g", "jac_g_x"]),
            "hess_lag": ca.Function("hess_lag", [W, P, LF, LG], [hess], ["x", "p", "lam_f", "lam_g"],
                                    ["triu_hess_gamma_x_x"]),
        }
        # the oracle (objective and constraints alone) from the segments' own functions, not their derivatives'
        self.nlp = {"x": W, "p": P, "f": sum(objs[1:], objs[0]), "g": ca.vertcat(*gs)}
        self.lbg, self.ubg = np.tile(fns.lbg, s_count), np.tile(fns.ubg, s_count)
        # the Refiner's own lock guards the pool: building IPOPT instances is not thread-safe, so this program's
        # and the one-segment refiner's are never built at the same time
        self._lock = refiner._lock
        self._solvers: dict[str, list[_Solver]] = {}
        for hessian, _ in _STAGES:
            self._release(hessian, self._checkout(hessian))
        self.build_s = time.perf_counter() - t0

    def _checkout(self, hessian: str) -> _Solver:
        """An IPOPT instance (``hessian``: ``exact`` or ``limited-memory``) this call alone uses until
        :meth:`_release` (as ``Refiner._checkout``)."""
        with self._lock:
            pool = self._solvers.setdefault(hessian, [])
            if pool:
                return pool.pop()
            cfg = dataclasses.replace(self.refiner.config, hessian=hessian)
            clock = time.thread_time if cfg.time_limit_clock == "cpu" else time.perf_counter
            hp, wp = self.refiner.field_shape
            deadline = _Deadline(self.n_w, self.lbg.size, self.n_params + hp * wp, clock)
            solver = ca.nlpsol(f"segments{self.n_segments}", "ipopt", self.nlp, ipopt_options(cfg, deadline, self.custom))
            return _Solver(solver, self.lbg, self.ubg, self.n_w, deadline)

    def _release(self, hessian: str, solver: _Solver) -> None:
        with self._lock:
            pool = self._solvers.setdefault(hessian, [])
            if len(pool) < 16:
                pool.append(solver)

    def solve(self, hessian: str, inputs: dict[str, np.ndarray], deadline: float, clock: Callable[[], float],
              at_start: Callable[[np.ndarray, np.ndarray], bool] | None = None
              ) -> tuple[np.ndarray, str, str, int, float]:
        """One IPOPT solve from ``inputs`` (x0, lbx, ubx, p) until ``deadline`` on ``clock``: the point, the
        refiner's status, IPOPT's, its iterations and the call's wall time [ms]. ``at_start``: the deadline
        callback's check of the start point (``_Deadline.at_start``)."""
        solver = self._checkout(hessian)
        solver.deadline.deadline = deadline
        solver.deadline.clock = clock
        solver.deadline.at_start = at_start
        for name, values in inputs.items():
            solver.inputs[name][:] = values
        t_solve = time.perf_counter()
        try:
            w, _, ipopt_status, iterations, status = solver.run()
        finally:
            solver.deadline.at_start = None
            self._release(hessian, solver)
        return w, status, ipopt_status, iterations, (time.perf_counter() - t_solve) * 1e3


@dataclass(frozen=True)
class _Seeded:
    """One segment's seed, forward in time: its end poses, the spline variables and their numeric small
    parameters in the one-segment refiner's layout (``ps[:_N_SMALL]`` without the field entries)."""

    first: Pose
    last: Pose
    path: BSplinePath
    x0: np.ndarray
    length: float
    jerk: float


class SegmentRefiner:
    """Refines maneuvers with cusps on the geometry of one :class:`~optimizer.Refiner` (its spline, field,
    constraints, deadline callback and exact verification); one program per segment count, built on first
    use (:meth:`program`) and shared by every later call. Safe to share between threads once the programs it
    will run are built (:meth:`warm`; the planner builds them when it is constructed): each call checks out its
    own IPOPT instance, as :class:`~optimizer.Refiner` does."""

    def __init__(self, refiner: Refiner) -> None:
        if not isinstance(refiner, Refiner):
            raise InputError(f"refiner must be an optimizer.Refiner, got {type(refiner).__name__}")
        self.refiner = refiner
        self.vehicle = refiner.vehicle
        self._programs: dict[int, _Program] = {}
        self._functions: _SegmentFunctions | None = None
        self._lock = threading.Lock()
        #: how many programs this instance has built (one per segment count)
        self.builds = 0

    def program(self, n_segments: int) -> _Program:
        """The compiled program for ``n_segments`` segments (built on the first call, then cached)."""
        if not isinstance(n_segments, (int, np.integer)) or isinstance(n_segments, bool) \
                or not 1 <= n_segments <= MAX_SEGMENTS:
            raise InputError(f"n_segments must be an integer in [1, {MAX_SEGMENTS}], got {n_segments!r}")
        n = int(n_segments)
        with self._lock:
            prog = self._programs.get(n)
            if prog is None:
                if self._functions is None:
                    self._functions = _SegmentFunctions(self.refiner)
                prog = self._programs[n] = _Program(self.refiner, self._functions, n)
                self.builds += 1
        return prog

    def ready(self, n_segments: int) -> bool:
        """Whether the program for ``n_segments`` segments is built (:meth:`refine` then starts at once)."""
        return int(n_segments) in self._programs

    def warm(self, up_to: int = MAX_SEGMENTS) -> None:
        """Build the programs for 1 .. ``up_to`` segments now (the first costs the segment's derivatives,
        about 2.5 s; each further one tens of ms)."""
        for n in range(1, int(up_to) + 1):
            self.program(n)

    # ------------------------------------------------------------------ per call
    def _check(self, grid: Any, start: Any, goal: Any, maneuver: Any) -> tuple[OccupancyGrid, Pose, Pose, Maneuver]:
        if not isinstance(grid, OccupancyGrid):
            raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        start, goal = as_pose(start, "start"), as_pose(goal, "goal")
        if not isinstance(maneuver, Maneuver):
            raise InputError(f"maneuver must be a Maneuver, got {type(maneuver).__name__}")
        segs = maneuver.segments
        for i in range(len(segs) - 1):
            if segs[i].direction == segs[i + 1].direction:
                raise InputError(f"segments {i} and {i + 1} have the same direction: consecutive segments meet at "
                                 "cusps, where the direction changes")
            if _gap(segs[i].last, segs[i + 1].first) > _INPUT_TOLERANCE:
                raise InputError(f"segments {i} and {i + 1} do not meet")
        if _gap(segs[0].first, start.as_array()) > _INPUT_TOLERANCE:
            raise InputError("the maneuver does not start at the start pose")
        if _gap(segs[-1].last, goal.as_array()) > _INPUT_TOLERANCE:
            raise InputError("the maneuver does not end at the goal pose")
        return grid, start, goal, maneuver

    def _own_form(self, path: Any) -> bool:
        """Whether ``path`` is a spline of the refiner's form: clamped uniform knots, ``n_control`` points,
        ``degree``."""
        cfg = self.refiner.config
        return (isinstance(path, BSplinePath) and path.degree == cfg.degree and path.n_control == cfg.n_control
                and np.allclose(path.knots, clamped_knots(cfg.n_control, cfg.degree)))

    def _spline_seed(self, path: BSplinePath, kappa0: float | None) -> _Seeded | None:
        """The seed of a segment that is already a spline of the refiner's own form (clamped uniform knots,
        ``n_control`` points, ``degree``; the maneuver network's segments): its control points as they are,
        with no fit (a fit needs its end ahead of its start, which a network's iterate need not have).
        None for another spline."""
        r, cfg = self.refiner, self.refiner.config
        if not self._own_form(path):
            return None
        cp = path.control_points
        kmax = (1.0 - cfg.kappa_margin) * self.vehicle.kappa_max
        k0 = float(np.clip(path.sample(16).kappa[0], -kmax, kmax)) if kappa0 is None else float(kappa0)
        first = Pose(float(cp[0, 0]), float(cp[0, 1]), math.atan2(*(cp[1] - cp[0])[::-1]), k0)
        last = Pose(float(cp[-1, 0]), float(cp[-1, 1]), math.atan2(*(cp[-1] - cp[-2])[::-1]))
        cp = path.insert_knots(cfg.extra_knots).control_points
        x0 = r._initial(cp, first, last)
        length = max(r.seed_length(cp), 1e-3)
        jerk = max(float(np.sum(cp * (r._jerk_q @ cp))), 1e-9 * length ** 2)
        return _Seeded(first, last, path, x0, length, jerk)

    def _seed(self, seg: Segment, kappa0: float | None) -> _Seeded:
        """The seed of ``seg`` driven forward in time: a spline of the refiner's own form as it is
        (:meth:`_spline_seed`), else its poses fitted (raises GoalError when the spline cannot follow them);
        ``kappa0``: the start curvature to fit (None: the segment's own)."""
        r, cfg = self.refiner, self.refiner.config
        if isinstance(seg.path, BSplinePath):
            own = self._spline_seed(seg.path, kappa0)
            if own is not None:
                return own
        p = np.asarray(seg.poses(), dtype=float)
        if seg.direction < 0:
            # backwards in time: a forward path; each row's kappa is that of the step after it
            p = np.column_stack([p[::-1, :3], np.append(p[-2::-1, 3], p[0, 3])])
        kmax = (1.0 - cfg.kappa_margin) * self.vehicle.kappa_max
        k0 = float(np.clip(p[0, 3], -kmax, kmax)) if kappa0 is None else float(kappa0)
        first = Pose(float(p[0, 0]), float(p[0, 1]), float(p[0, 2]), k0)
        last = Pose(float(p[-1, 0]), float(p[-1, 1]), float(p[-1, 2]))
        path = fit_reference(first, last, p[:, :2], n_control=cfg.n_control, degree=cfg.degree, smooth=SEED_SMOOTH)
        cp = path.insert_knots(cfg.extra_knots).control_points
        x0 = r._initial(cp, first, last)
        length = max(r.seed_length(cp), 1e-3)
        jerk = max(float(np.sum(cp * (r._jerk_q @ cp))), 1e-9 * length ** 2)
        return _Seeded(first, last, path, x0, length, jerk)

    def verify(self, grid: OccupancyGrid, start: Pose, goal: Pose, maneuver: Maneuver) -> ManeuverRefineResult:
        """The refiner's exact verification of ``maneuver`` as it is, no solve: ``solved`` (0 iterations) when
        every segment is a spline of the refiner's form (:meth:`_spline_seed`) that passes ``Refiner._verify``
        on ``grid`` and the segments meet the start, the goal and each other, else ``infeasible`` (or
        ``no_seed`` for a segment of another form). Bad input raises as :meth:`refine` does."""
        grid, start, goal, maneuver = self._check(grid, start, goal, maneuver)
        t_start = time.perf_counter()
        r, cfg = self.refiner, self.refiner.config
        segs = maneuver.segments
        if not all(self._own_form(seg.path) for seg in segs):
            return _unrefined(maneuver, "no_seed", "a segment that is not a spline of the refiner's form", t_start)
        # the refinement's distance field over the segments' region: it only lets the exact test skip poses
        boxes = np.array([r.region(grid, seg.path) for seg in segs])
        region = (float(boxes[:, 0].min()), float(boxes[:, 1].max()), float(boxes[:, 2].min()), float(boxes[:, 3].max()))
        near, _ = r._near_field(grid, pooled_grid(grid, region, cfg.grid_shape, cfg.field_spacing))
        ends = [_ends(seg.path.control_points, seg.direction) for seg in segs]
        clear, curv = [math.inf] * len(segs), [math.inf] * len(segs)
        ok = _joined(ends, start, goal)
        for i, seg in enumerate(segs):
            if not ok:
                break  # the first segment that fails decides; the rest stay unverified (infinite)
            clear[i], _, curv[i] = r._verify(seg.path.insert_knots(cfg.extra_knots).control_points, grid, near)
            ok = clear[i] == 0.0 and curv[i] <= 1e-4
        return ManeuverRefineResult(maneuver, "solved" if ok else "infeasible", 0, 0.0,
                                    (time.perf_counter() - t_start) * 1e3, tuple(clear), tuple(curv), "not run",
                                    maneuver, maneuver)

    def refine(self, grid: OccupancyGrid, start: Pose, goal: Pose, maneuver: Maneuver,
               time_limit_ms: float | None = None, clock: Callable[[], float] | None = None) -> ManeuverRefineResult:
        """Refine ``maneuver`` (from ``start`` to ``goal``, all in ``grid``'s frame) into B-spline segments.

        ``time_limit_ms`` (default ``RefinerConfig.time_limit``) bounds the call from its start on ``clock``
        (default ``RefinerConfig.time_limit_clock``); the program for the maneuver's segment count is built
        first if it is not yet (not counted). Bad input (not a grid, poses or a Maneuver; segments that do not
        alternate direction or meet each other, the start and the goal within 1 mm / 1 mrad; a non-positive
        time limit) raises a typed :mod:`nnwarmstart.errors` error; a failed refinement is a result whose
        ``maneuver`` is the one given; more than :data:`MAX_SEGMENTS` segments are not refined (``no_seed``)."""
        grid, start, goal, maneuver = self._check(grid, start, goal, maneuver)
        r, cfg = self.refiner, self.refiner.config
        limit = cfg.time_limit if time_limit_ms is None else check_finite_scalar(time_limit_ms, "time_limit_ms") / 1e3
        if limit <= 0:
            raise InputError(f"time_limit_ms must be positive, got {time_limit_ms}")
        segs = maneuver.segments
        n_seg = len(segs)
        if n_seg > MAX_SEGMENTS:
            return _unrefined(maneuver, "no_seed", f"{n_seg} segments: programs are built for at most {MAX_SEGMENTS}",
                              time.perf_counter())
        prog = self.program(n_seg)
        t_start = time.perf_counter()
        if clock is None:
            clock = time.thread_time if cfg.time_limit_clock == "cpu" else time.perf_counter
        t_clock = clock()
        try:
            seeds = [self._seed(s, start.kappa if i == 0 and s.direction > 0 else None) for i, s in enumerate(segs)]
        except GoalError as exc:
            return _unrefined(maneuver, "no_seed", f"a segment the spline cannot follow: {exc}", t_start)
        # one field for the whole maneuver: the union of the segments' regions
        boxes = np.array([r.region(grid, s.path) for s in seeds])
        region = (float(boxes[:, 0].min()), float(boxes[:, 1].max()), float(boxes[:, 2].min()), float(boxes[:, 3].max()))
        pooled = pooled_grid(grid, region, cfg.grid_shape, cfg.field_spacing)
        near, own_sdf = r._near_field(grid, pooled)
        field = r._ipopt_field(pooled, own_sdf)
        res = pooled.resolution
        hp, wp = r.field_shape
        ox, oy = pooled.origin[0] - cfg.pad_cells * res, pooled.origin[1] - cfg.pad_cells * res
        x_hi, y_hi = ox + wp * res, oy + hp * res
        nx, m, n_d = r.n_variables, cfg.n_samples, cfg.n_discs

        # nodes (start, cusps, goal), start curvatures, then per segment its spline and lifted variables
        node0 = np.array([start.x, start.y, start.theta]
                         + [v for i in range(n_seg - 1) for v in _cusp(segs[i].last, segs[i + 1].first)]
                         + [goal.x, goal.y, goal.theta])
        inf = np.inf
        node_lo = np.concatenate([node0[:3], np.tile([ox, oy, -inf], n_seg - 1), node0[-3:]])
        node_hi = np.concatenate([node0[:3], np.tile([x_hi, y_hi, inf], n_seg - 1), node0[-3:]])
        kmax = (1.0 - cfg.kappa_margin) * self.vehicle.kappa_max
        k_lo, k_hi = np.full(n_seg, -kmax), np.full(n_seg, kmax)
        if segs[0].direction > 0:
            k_lo[0] = k_hi[0] = start.kappa
        k0 = np.clip([s.first.kappa for s in seeds], k_lo, k_hi)
        x0s, lbs, ubs, params = [node0, k0], [node_lo, k_lo], [node_hi, k_hi], [np.array([ox, oy, res])]
        small = []
        for i, (seg, sd) in enumerate(zip(segs, seeds)):
            l0 = sd.length
            lbx = np.concatenate([[0.01 * l0, 0.0, 0.01 * l0], np.tile([ox, oy], nx // 2 - 1)])
            ubx = np.concatenate([[0.5 * l0, l0, 0.5 * l0], np.tile([x_hi, y_hi], nx // 2 - 1)])
            x0 = np.clip(sd.x0, lbx, ubx)
            ps = np.concatenate([[*sd.first.xy, sd.first.theta, k0[i], *sd.last.xy, sd.last.theta, l0, ox, oy, res,
                                  sd.jerk], x0, np.zeros(n_d * m)])
            nk = prog.n_seg_w[i] - nx - 4 * m
            z_lo = np.concatenate([np.tile([ox, oy, -inf, -inf], m), np.full(nk, -inf)])
            z_hi = np.concatenate([np.tile([x_hi, y_hi, inf, inf], m), np.full(nk, inf)])
            z0 = np.clip(r._lifted(x0, ps), z_lo, z_hi)
            end_clear, growth = r._end_clearance(near, sd.first, sd.last)
            allow = r._allowance(z0[:4 * m].reshape(-1, 4)[:, :2], sd.first, sd.last, end_clear, growth).ravel()
            ps[_N_SMALL + nx:] = allow
            small.append(ps)
            x0s += [x0, z0]
            lbs += [lbx, z_lo]
            ubs += [ubx, z_hi]
            # the end poses' discs keep what the seed has there, up to the margin (plus 1 mm, so that a fixed
            # end's constraint is never exactly active)
            end_allow = (np.maximum(0.0, cfg.margin - end_clear) + 1e-3).ravel(order="F")
            params.append(np.concatenate([[1.0 if seg.direction > 0 else 0.0, l0, sd.jerk], x0, allow, end_allow]))
        p_small = np.concatenate(params)
        inputs = {"x0": np.concatenate(x0s), "lbx": np.concatenate(lbs), "ubx": np.concatenate(ubs),
                  "p": np.concatenate([p_small, field.coeffs.ravel()])}
        # quasi-Newton first (cheap iterations; solves most seeds in a few), then, when it ended early without
        # a verified maneuver, the exact Hessian from the seed again with what is left
        iterations, solve_ms = 0, 0.0
        done = None
        tol = cfg.constr_viol_tol
        accepted: list[ManeuverRefineResult] = []

        def at_start(x: np.ndarray, g: np.ndarray) -> bool:
            # the seed as IPOPT starts from it: within every constraint of the program, and verified exactly
            if np.any(g < prog.lbg - tol) or np.any(g > prog.ubg + tol):
                return False
            out = self._outcome(x.copy(), prog, segs, small, grid, near, start, goal, maneuver, "solved",
                                "the start point meets the program's constraints", 0, 0.0, t_start)
            accepted.extend([out] if out.solved else [])
            return out.solved

        for hessian, share in _STAGES:
            deadline = t_clock + share * limit
            # a later solve only with time for a few of its iterations (its first one overruns otherwise)
            least = 0.0 if done is None else _LATER_STAGE_MS * n_seg / 1e3
            if deadline - clock() <= least:
                continue
            w, status, ipopt_status, its, ms = prog.solve(hessian, inputs, deadline, clock,
                                                          at_start if done is None else None)
            if accepted:
                return dataclasses.replace(accepted[0], solve_ms=ms, total_ms=(time.perf_counter() - t_start) * 1e3)
            iterations, solve_ms = iterations + its, solve_ms + ms
            if not np.all(np.isfinite(w)):
                done = _unrefined(maneuver, "error", ipopt_status, t_start, iterations, solve_ms)
                continue
            done = self._outcome(w, prog, segs, small, grid, near, start, goal, maneuver, status, ipopt_status,
                                 iterations, solve_ms, t_start)
            if done.solved:
                return done
        return done if done is not None else _unrefined(maneuver, "time_limit", "no time left to solve", t_start)

    def _outcome(self, w: np.ndarray, prog: _Program, segs: tuple[Segment, ...], small: list[np.ndarray],
                 grid: OccupancyGrid, near: Any, start: Pose, goal: Pose, seed: Maneuver, status: str,
                 ipopt_status: str, iterations: int, solve_ms: float, t_start: float) -> ManeuverRefineResult:
        """The solver's point ``w`` as a maneuver, every segment verified exactly on ``grid``."""
        r = self.refiner
        n_seg, nx = len(segs), r.n_variables
        nodes = w[:3 * (n_seg + 1)].reshape(n_seg + 1, 3)
        kappa0 = w[3 * (n_seg + 1):3 * (n_seg + 1) + n_seg]
        offset = 3 * (n_seg + 1) + n_seg
        out_segs, clear, curv, ends = [], [], [], []
        for i, seg in enumerate(segs):
            a, b = (nodes[i], nodes[i + 1]) if seg.direction > 0 else (nodes[i + 1], nodes[i])
            ps = small[i].copy()
            ps[:7] = [a[0], a[1], a[2], kappa0[i], b[0], b[1], b[2]]
            ctrl = r._ctrl_np(w[offset:offset + nx], ps)
            offset += prog.n_seg_w[i]
            c, _, k = r._verify(ctrl, grid, near)
            clear.append(c)
            curv.append(k)
            ends.append(_ends(ctrl, seg.direction))
            out_segs.append(Segment(BSplinePath(ctrl, r.config.degree, r.knots), seg.direction))
        candidate = Maneuver(tuple(out_segs), seed.spacing)
        verified = all(c == 0.0 for c in clear) and all(k <= 1e-4 for k in curv) and _joined(ends, start, goal)
        if verified:
            status = "solved"
        elif status == "solved":
            status = "infeasible"
        total_ms = (time.perf_counter() - t_start) * 1e3
        return ManeuverRefineResult(candidate if verified else seed, status, iterations, solve_ms, total_ms,
                                    tuple(clear), tuple(curv), ipopt_status, seed, candidate)


def _gap(a: Any, b: Any) -> float:
    """The larger of the position [m] and heading [rad] differences of poses ``a`` and ``b``."""
    return max(math.hypot(float(a[0]) - float(b[0]), float(a[1]) - float(b[1])),
               abs(float(wrap_angle(float(a[2]) - float(b[2])))))


def _cusp(a: np.ndarray, b: np.ndarray) -> list[float]:
    """The seed of a cusp node between the end ``a`` of one segment and the start ``b`` of the next."""
    theta = float(a[2]) + 0.5 * float(wrap_angle(float(b[2]) - float(a[2])))
    return [0.5 * (float(a[0]) + float(b[0])), 0.5 * (float(a[1]) + float(b[1])), theta]


def _ends(ctrl: np.ndarray, direction: int) -> tuple[np.ndarray, np.ndarray]:
    """First and last pose (x, y, theta) in driving order of a clamped spline segment with control points
    ``ctrl`` (a forward curve; a reverse segment is driven from its end to its start)."""
    a = np.array([*ctrl[0], math.atan2(*(ctrl[1] - ctrl[0])[::-1])])
    b = np.array([*ctrl[-1], math.atan2(*(ctrl[-1] - ctrl[-2])[::-1])])
    return (a, b) if direction > 0 else (b, a)


def _joined(ends: list[tuple[np.ndarray, np.ndarray]], start: Pose, goal: Pose) -> bool:
    """Segments with first and last poses ``ends`` meet each other, the start and the goal within
    ``_JOIN_TOLERANCE``."""
    pairs = [(ends[0][0], start.as_array()), (ends[-1][1], goal.as_array())]
    pairs += [(ends[i][1], ends[i + 1][0]) for i in range(len(ends) - 1)]
    return all(_gap(a, b) <= _JOIN_TOLERANCE for a, b in pairs)


def _unrefined(seed: Maneuver, status: str, why: str, t_start: float, iterations: int = 0,
               solve_ms: float = 0.0) -> ManeuverRefineResult:
    n = len(seed.segments)
    return ManeuverRefineResult(seed, status, iterations, solve_ms, (time.perf_counter() - t_start) * 1e3,
                                (math.inf,) * n, (math.inf,) * n, why, seed)


_SHARED: dict[tuple[Any, Any], SegmentRefiner] = {}
_SHARED_LOCK = threading.Lock()


def segment_refiner(refiner: Refiner) -> SegmentRefiner:
    """The process's :class:`SegmentRefiner` for ``refiner``'s vehicle and configuration (the geometry its
    programs are built from): every Refiner of the same car and :class:`~optimizer.RefinerConfig` shares
    one, so each program is built once per process."""
    if not isinstance(refiner, Refiner):
        raise InputError(f"refiner must be an optimizer.Refiner, got {type(refiner).__name__}")
    key = (refiner.vehicle, refiner.config)
    with _SHARED_LOCK:
        out = _SHARED.get(key)
        if out is None:
            out = _SHARED[key] = SegmentRefiner(refiner)
        return out


__all__ = ["MANEUVER_STATUSES", "MAX_SEGMENTS", "ManeuverRefineResult", "SegmentRefiner", "segment_refiner"]
