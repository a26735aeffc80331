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
import warnings
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from nnwarmstart.bspline import BSplinePath, basis_at, clamped_knots, curvature, local_goal, start_offset_for_curvature
from nnwarmstart.errors import CompileError, InputError, ShapeError, as_float_array, check_finite_scalar
from nnwarmstart.footprint import Vehicle, place_body_points
from nnwarmstart.geometry import Pose, as_pose
from nnwarmstart.grid import SQUARE_SLACK, OccupancyGrid, is_local_window, region_sdf
from nnwarmstart.collision import CONTACT_TOLERANCE, grown_corners, polygons_overlap

from .compiled import compile_functions
from .config import RefinerConfig
from .field import SplineField, gather, padded_values, patch_values, pooled_grid, spline_field
from .sqp import DenseSQP

#: Statuses of a :class:`RefineResult` (the planner's are ``nnwarmstart.planner.PLAN_STATUSES``).
REFINE_STATUSES = ("solved", "max_iter", "time_limit", "infeasible", "error")

_IPOPT_STATUS = {
    "Solve_Succeeded": "solved",
    "Solved_To_Acceptable_Level": "solved",
    "Maximum_Iterations_Exceeded": "max_iter",
    "Maximum_CpuTime_Exceeded": "time_limit",
    "Maximum_WallTime_Exceeded": "time_limit",
    "Infeasible_Problem_Detected": "infeasible",
    "Restoration_Failed": "infeasible",
    "User_Requested_Stop": "time_limit",  # the deadline callback (_Deadline) is the only one that asks
}

_SQP_PAD = 4  # nodes of outside-the-region distance around the SQP's field (its stencils reach 2 beyond a point)
_VERIFY_DISCS = 8  # discs along the car in the verification's distance-field pre-test
_BACK_OFF = 0.25  # [m] how far an end pose is moved along its heading to see which way its discs' clearance grows
_N_SMALL = 12  # start (4), goal (3), seed length, field origin (2), resolution, seed jerk; then the seed's
#                 spline variables (nx) and the discs' clearance allowances (n_discs * n_samples)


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


def _compiled_or_not(functions: list[ca.Function], name: str) -> list[ca.Function]:
    """``functions`` compiled to C (``optimizer.compiled``, cached on disk), or as they are, with a
    :class:`CompilerWarning`, when there is no C compiler or it fails: CasADi's virtual machine evaluates
    the same functions, more slowly."""
    try:
        return compile_functions(functions, name)
    except CompileError as exc:
        warnings.warn(f"RefinerConfig.compile: {exc}; evaluating {name} interpreted", CompilerWarning, stacklevel=3)
        return functions


class CompilerWarning(UserWarning):
    """The refiner's functions could not be compiled and run interpreted (slower, same results)."""


def _derivative_gram(knots: np.ndarray, degree: int, deriv: int) -> np.ndarray:
    """``Q = int_0^1 B^(k)(t)^T B^(k)(t) dt`` (N, N), exact by Gauss-Legendre quadrature on every knot span,
    so ``int |r^(k)|^2 dt = x^T Q x + y^T Q y`` for control points ``(x, y)``."""
    gx, gw = np.polynomial.legendre.leggauss(degree + 1)
    breaks = np.unique(knots)
    lo, hi = breaks[:-1, None], breaks[1:, None]
    t = (0.5 * (hi - lo) * gx + 0.5 * (hi + lo)).ravel()
    w = (0.5 * (hi - lo) * gw).ravel()
    b = basis_at(knots, degree, t, deriv)
    return b.T @ (w[:, None] * b)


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


class _Deadline(ca.Callback):
    """IPOPT's iteration callback: asks IPOPT to stop once ``clock()`` has passed ``deadline`` [s].

    One per IPOPT instance (set ``deadline`` before each solve, while the instance is checked out).
    IPOPT calls it after every iteration, restoration iterations included, in the calling thread, so
    ``time.thread_time`` measures the calling thread's CPU time; ``time.perf_counter`` is the wall
    clock. Why a callback, its cost and its precision: the module docstring ("Time limit").
    """

    def __init__(self, n_w: int, n_g: int, n_p: int, clock: Any) -> None:
        ca.Callback.__init__(self)
        self._dims = {"x": n_w, "lam_x": n_w, "f": 1, "g": n_g, "lam_g": n_g, "lam_p": n_p}
        self.clock = clock
        self.deadline = math.inf
        self.construct("deadline", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._dims[ca.nlpsol_out(i)], 1)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: Any, res: Any) -> int:
        # the raw-buffer interface: CasADi hands over memoryviews instead of building a DM per input
        # (the field's 74k parameter multipliers made that about 0.2 ms per iteration)
        res[0].cast("d")[0] = 1.0 if self.clock() >= self.deadline else 0.0
        return 0


class _Solver:
    """An IPOPT solver with caller-owned numpy buffers for every input and for x, f, g, and its deadline
    callback (set :attr:`_Deadline.deadline` before each solve)."""

    def __init__(self, solver: ca.Function, lbg: np.ndarray, ubg: np.ndarray, n_w: int, deadline: _Deadline) -> None:
        self.solver = solver
        self.deadline = deadline
        self.buffer, self.evaluate = solver.buffer()
        self.inputs = {name: np.zeros(solver.nnz_in(i)) for i, name in enumerate(solver.name_in())}
        self.inputs["lbg"][:] = lbg
        self.inputs["ubg"][:] = ubg
        for i, name in enumerate(solver.name_in()):
            self.buffer.set_arg(i, memoryview(self.inputs[name]))
        self.outputs = {"x": np.zeros(n_w), "f": np.zeros(1), "g": np.zeros(lbg.size)}
        for i, name in enumerate(solver.name_out()):
            if name in self.outputs:
                self.buffer.set_res(i, memoryview(self.outputs[name]))


class Refiner:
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

    # ------------------------------------------------------------------ construction
    @property
    def n_variables(self) -> int:
        return 3 + 2 * (self.n_ctrl - 5)

    def _control_points(self, x: Any, ps: Any) -> Any:
        """Symbolic (N, 2) control points from variables ``x`` and small parameters ``ps``."""
        cfg = self.config
        a, b, d = x[0], x[1], x[2]
        sx, sy, sth, sk = ps[0], ps[1], ps[2], ps[3]
        gx, gy, gth = ps[4], ps[5], ps[6]
        ch, sh = ca.cos(sth), ca.sin(sth)
        c = start_offset_for_curvature(sk, a, self.knots, cfg.degree)
        rows = [ca.horzcat(sx, sy), ca.horzcat(sx + a * ch, sy + a * sh),
                ca.horzcat(sx + b * ch - c * sh, sy + b * sh + c * ch)]
        for k in range(self.n_ctrl - 5):
            rows.append(ca.horzcat(x[3 + 2 * k], x[4 + 2 * k]))
        rows += [ca.horzcat(gx - d * ca.cos(gth), gy - d * ca.sin(gth)), ca.horzcat(gx, gy)]
        return ca.vertcat(*rows)

    def _expressions(self, x: Any, ps: Any, m: int, lifted: bool, shape: Any = None) -> dict[str, Any]:
        """SX expressions of one NLP with ``m`` disc samples: its variables ``w``, objective, constraints
        (equalities first when ``lifted``) and the field's node coordinates of every disc (``cells``).
        Lifted (IPOPT), the field is the spline on an array of ``shape`` (Hp, Wp) nodes, from the gathered
        floors ``fl`` (2, K) and stencils ``c16`` (16, K); unlifted (SQP), its first-order model at node
        coordinates ``fl`` (2, K) with values and gradients ``c16`` (3, K)."""
        cfg, veh = self.config, self.vehicle
        nx, n_d, mk = self.n_variables, cfg.n_discs, cfg.n_kappa_samples
        ctrl = self._control_points(x, ps)
        kmax = veh.kappa_max
        l0, ox, oy, res, jerk0 = ps[7], ps[8], ps[9], ps[10], ps[11]
        seed_x = ps[_N_SMALL:_N_SMALL + nx]
        allow = ca.reshape(ps[_N_SMALL + nx:_N_SMALL + nx + n_d * m], n_d, m)
        bd0, bd1 = (ca.DM(b_) for b_ in self._sample_basis(m))
        bk1, bk2 = (ca.DM(b_) for b_ in self._kappa_np)
        tied_d = ca.vertcat(ca.mtimes(bd0, ctrl).T, ca.mtimes(bd1, ctrl).T / l0)
        tied_k = ca.vertcat(ca.mtimes(bk1, ctrl).T / l0, ca.mtimes(bk2, ctrl).T / l0)
        # Lifting (IPOPT): zd[:, k] = (x, y, x'/L0, y'/L0) at disc sample k and zk[:, k] = (x'/L0, y'/L0,
        # x''/L0, y''/L0) at curvature sample k are variables tied to the control points by linear
        # equalities, so every nonlinear constraint depends on 4 variables and the Hessian of the
        # Lagrangian is sparse and cheap (instead of dense through the whole spline). Unlifted (SQP), the
        # samples are symbols ``z`` that the caller replaces by their expressions ``z_of_x`` after
        # differentiating (the chain rule through 4 values per sample keeps the generated code small).
        if lifted:
            zd = ca.SX.sym("zd", 4, m)
            if cfg.lift_curvature:
                zk = ca.SX.sym("zk", 4, mk + 1)
                eq = ca.vertcat(ca.vec(zd - tied_d), ca.vec(zk - tied_k))
            else:
                zk = ca.SX.sym("zk", 4, 0)
                eq = ca.vec(zd - tied_d)
            w = ca.vertcat(x, ca.vec(zd), ca.vec(zk))
            kz = zk if cfg.lift_curvature else tied_k
        else:
            zd, zk, eq, w = ca.SX.sym("zd", 4, m), ca.SX.sym("zk", 4, mk + 1), ca.SX(0, 1), x
            kz = zk
        xy, d1 = zd[0:2, :], zd[2:4, :]
        k1, k2 = kz[0:2, :], kz[2:4, :]
        speed2 = (d1[0, :] ** 2 + d1[1, :] ** 2).T
        kspeed2 = k1[0, :] ** 2 + k1[1, :] ** 2
        kappa = ((k1[0, :] * k2[1, :] - k1[1, :] * k2[0, :]) / kspeed2 ** 1.5 / l0).T

        speed = ca.sqrt(speed2.T)
        hx, hy = d1[0, :] / speed, d1[1, :] / speed
        # field node coordinates of every disc, sample-major: slot k = sample k // n_d, disc k % n_d
        px = ca.vertcat(*[xy[0, :] + cx * hx - cy * hy for cx, cy in self._disc_body])
        py = ca.vertcat(*[xy[1, :] + cx * hy + cy * hx for cx, cy in self._disc_body])
        cells = ca.vertcat(ca.vec(px).T / res - ox / res - 0.5, ca.vec(py).T / res - oy / res - 0.5)

        kap_all = ca.vertcat(ps[3], kappa)
        dk = (kap_all[1:] - kap_all[:-1]) / kmax
        j_smooth = (mk + 1) * ca.sumsqr(dk)
        j_curv = ca.sumsqr(kappa / kmax) / (mk + 1)
        pts = ca.horzcat(ps[0:2], xy)
        seg = pts[:, 1:] - pts[:, :-1]
        length = ca.sum2(ca.sqrt(seg[0, :] ** 2 + seg[1, :] ** 2 + 1e-8))
        j_seed = ca.sumsqr(x - seed_x) / nx
        jerk_q = ca.DM(self._jerk_q)
        j_jerk = sum(ca.dot(ctrl[:, i], ca.mtimes(jerk_q, ctrl[:, i])) for i in range(2)) / jerk0
        obj = (cfg.w_jerk * j_jerk + cfg.w_smooth * j_smooth + cfg.w_curvature * j_curv
               + cfg.w_length * length / l0 + cfg.w_seed * j_seed)

        k = m * n_d
        if lifted:
            fl = ca.SX.sym("fl", 2, k)
            c16 = ca.SX.sym("c16", 16, k)
            values = patch_values(cells, fl, c16, shape, res)
        else:
            # the field's first-order model at the current iterate, whose node coordinates are ``c0``: value
            # ``v0`` and gradient ``dv`` there (computed in numpy from the field, optimizer.field.patch_numpy),
            # so the value and the first derivatives at that iterate are the field's own
            fl = ca.SX.sym("c0", 2, k)
            c16 = ca.vertcat(ca.SX.sym("v0", 1, k), ca.SX.sym("dv", 2, k))
            values = (c16[0, :] + c16[1, :] * (cells[0, :] - fl[0, :]) + c16[2, :] * (cells[1, :] - fl[1, :])).T
        clearance = ca.reshape(values - (self.disc_radius + cfg.margin), n_d, m)
        clearance = clearance + allow
        if cfg.softmin_beta > 0:
            # one constraint per sample: a smooth minimum over its discs, never above the true minimum
            mean = ca.sum1(clearance) / n_d
            spread = clearance - ca.repmat(mean, n_d, 1)
            clearance = mean - ca.log(ca.sum1(ca.exp(-cfg.softmin_beta * spread))) / cfg.softmin_beta
        clearance = ca.vec(clearance)
        g = ca.vertcat(eq, clearance, kappa / kmax, speed2)
        lim = 1.0 - cfg.kappa_margin
        n_c = clearance.shape[0]
        lbg = np.concatenate([np.zeros(eq.shape[0]), np.zeros(n_c), np.full(mk + 1, -lim), np.full(m, cfg.min_speed ** 2)])
        ubg = np.concatenate([np.zeros(eq.shape[0]), np.full(n_c, np.inf), np.full(mk + 1, lim), np.full(m, np.inf)])
        return {"w": w, "obj": obj, "g": g, "cells": cells, "fl": fl, "c16": c16, "n_eq": eq.shape[0],
                "lbg": lbg, "ubg": ubg, "z": ca.vertcat(ca.vec(zd), ca.vec(zk)),
                "z_of_x": ca.vertcat(ca.vec(tied_d), ca.vec(tied_k))}

    def _sample_basis(self, m: int) -> list[np.ndarray]:
        """Basis matrices (value, first derivative) at ``m`` interior disc samples, uniform in t."""
        t = np.linspace(0.0, 1.0, m + 2)[1:-1]
        return [basis_at(self.knots, self.config.degree, t, 0), basis_at(self.knots, self.config.degree, t, 1)]

    def _mx_functions(self, functions: dict[str, ca.Function], n_w: int, n_params: int) -> dict[str, Any]:
        """MX wrappers ``(w, p)`` of the SX functions ``functions`` (``cells`` and the others taking
        ``(w, ps, fl, c16, ...)``): ``p = (ps, coefficients)``, the field gathered by :func:`gather`."""
        W = ca.MX.sym("w", n_w)
        PS = ca.MX.sym("ps", n_params)
        C = ca.MX.sym("coeffs", self.field_shape[0] * self.field_shape[1])
        fl_mx, c16_mx = gather(functions["cells"](W, PS), C, self.field_shape)
        return {"W": W, "P": ca.vertcat(PS, C), "mx_in": [W, PS, fl_mx, c16_mx]}

    def _build(self) -> None:
        cfg, veh = self.config, self.vehicle
        nx, m = self.n_variables, cfg.n_samples
        n_d = cfg.n_discs
        self.n_params = _N_SMALL + nx + n_d * m
        x = ca.SX.sym("x", nx)
        ps = ca.SX.sym("ps", self.n_params)
        mk = cfg.n_kappa_samples
        t = np.linspace(0.0, 1.0, m + 2)[1:-1]
        # half uniform, half cosine spacing: denser near the ends, where short end tangents make the
        # curvature change fastest
        uk = np.linspace(0.0, 1.0, mk + 2)[1:-1]
        tk = np.concatenate([0.5 * uk + 0.25 - 0.25 * np.cos(np.pi * uk), [1.0]])
        self.sample_t, self.kappa_t = t, tk
        self._kappa_np = [basis_at(self.knots, cfg.degree, tk, 1), basis_at(self.knots, cfg.degree, tk, 2)]
        self._lift_np = [*self._sample_basis(m), *self._kappa_np]
        t_dense = np.linspace(0.0, 1.0, cfg.verify_samples)
        self._dense_np = [basis_at(self.knots, cfg.degree, t_dense, k) for k in range(3)]
        self._dense_stack = np.vstack(self._dense_np)  # value, first, second derivative: one product
        t_fine = np.linspace(0.0, 1.0, 4 * cfg.verify_samples)
        self._fine_np = [basis_at(self.knots, cfg.degree, t_fine, k) for k in range(2)]
        centres, radius = veh.disc_cover(cfg.n_discs)
        self.disc_radius = float(radius)
        self._disc_body = np.array(centres)
        self._jerk_q = _derivative_gram(self.knots, cfg.degree, 3)
        gx_, gw_ = np.polynomial.legendre.leggauss(16)
        breaks = np.unique(self.knots)
        lo, hi = breaks[:-1, None], breaks[1:, None]
        self._gl_w = (0.5 * (hi - lo) * gw_).ravel()
        self._gl_b1 = basis_at(self.knots, cfg.degree, (0.5 * (hi - lo) * gx_ + 0.5 * (hi + lo)).ravel(), 1)
        self._clamped = clamped_knots(cfg.n_control, cfg.degree)
        # the SQP, then (after a failure or a failed verification) the same with denser disc samples
        # (the retry runs on few calls: compiled only with compile_fallback, like IPOPT's functions)
        self._sqps = []
        if cfg.solver == "sqp":
            for k, m in enumerate(cfg.sqp_sample_counts):
                self._sqps.append(self._build_sqp(x, m, cfg.compile and (k == 0 or cfg.compile_fallback)))
        self._build_ipopt(x, ps)

    def _build_ipopt(self, x: ca.SX, ps: ca.SX) -> None:
        """The lifted NLP, solved by IPOPT with its exact sparse Hessian (the fallback of the SQP)."""
        cfg, m = self.config, self.config.n_samples
        e = self._expressions(x, ps, m, lifted=True, shape=self.field_shape)
        w, obj, g_all = e["w"], e["obj"], e["g"]
        self._n_eq = e["n_eq"]
        self.n_w = w.shape[0]
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", g_all.shape[0])
        hess = ca.triu(ca.hessian(lam_f * obj + ca.dot(lam_g, g_all), w)[0])
        sx_in = [w, ps, e["fl"], e["c16"]]
        f_cells = ca.Function("cells", [w, ps], [e["cells"]])
        f_nlp = ca.Function("nlp_sx", sx_in, [obj, g_all])
        f_grad = ca.Function("grad_sx", sx_in, [obj, ca.gradient(obj, w)])
        f_jac = ca.Function("jac_sx", sx_in, [g_all, ca.jacobian(g_all, w)])
        f_hess = ca.Function("hess_sx", [*sx_in, lam_f, lam_g], [hess])
        if cfg.compile and cfg.compile_fallback:
            # the derivative functions run compiled; the oracle f_nlp stays symbolic, as CasADi
            # differentiates it for its own bookkeeping
            f_grad, f_jac, f_hess = _compiled_or_not([f_grad, f_jac, f_hess], "refiner")
        mx = self._mx_functions({"cells": f_cells}, self.n_w, self.n_params)
        W, P, mx_in = mx["W"], mx["P"], mx["mx_in"]
        LF = ca.MX.sym("lam_f")
        LG = ca.MX.sym("lam_g", g_all.shape[0])
        obj_mx, g = f_nlp(*mx_in)
        custom = {
            "grad_f": ca.Function("grad_f", [W, P], f_grad(*mx_in), ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("jac_g", [W, P], f_jac(*mx_in), ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("hess_lag", [W, P, LF, LG], [f_hess(*mx_in, LF, LG)],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        }
        self._lbg, self._ubg = e["lbg"], e["ubg"]
        self._custom = custom
        self._nlp = {"x": W, "p": P, "f": obj_mx, "g": g}
        # idle solver instances; a call checks one out (or builds one) and returns it
        self._solvers: list[_Solver] = []
        self._release(self._checkout())

    def _build_sqp(self, x: ca.SX, m: int, compile: bool) -> tuple[DenseSQP, np.ndarray]:
        """The unlifted NLP with ``m`` disc samples (``nx`` variables, dense) for :class:`optimizer.sqp.DenseSQP`
        and the samples' basis matrix (m, N): functions of the
        discs' node coordinates, of the objective, its gradient, the constraints and their dense Jacobian
        (given the field's values and gradients at those coordinates, so the map is not part of them and
        the generated code stays small), of the objective's Hessian, and of the objective and constraints
        alone (for the feasibility test and the line search)."""
        cfg = self.config
        ps = ca.SX.sym("ps", _N_SMALL + self.n_variables + cfg.n_discs * m)
        e = self._expressions(x, ps, m, lifted=False)
        z, z_of_x = e["z"], e["z_of_x"]
        zx = ca.jacobian(z_of_x, x)                      # sparse, linear but for P2's offset
        obj_z, g_z = e["obj"], e["g"]
        grad = ca.gradient(obj_z, x) + ca.mtimes(zx.T, ca.gradient(obj_z, z))
        jac = ca.jacobian(g_z, x) + ca.mtimes(ca.jacobian(g_z, z), zx)
        chain = ca.Function("chain", [x, z, ps, e["fl"], e["c16"]], [obj_z, grad, g_z, ca.densify(jac), e["cells"]])
        obj, grad, g_all, jac, cells = chain(x, z_of_x, ps, e["fl"], e["c16"])
        f_cells = ca.Function("sqp_cells", [x, ps], [cells])
        f_jac = ca.Function("sqp_jac", [x, ps, e["fl"], e["c16"]], [obj, grad, g_all, jac])
        f_val = ca.Function("sqp_val", [x, ps, e["fl"], e["c16"]], [obj, g_all])
        f_hess = ca.Function("sqp_hess", [x, ps], [ca.densify(ca.hessian(obj, x)[0])])
        if compile:
            f_cells, f_jac, f_hess, f_val = _compiled_or_not([f_cells, f_jac, f_hess, f_val], f"refiner_sqp{m}")
        sqp = DenseSQP(f_cells, f_jac, f_hess, f_val, e["lbg"], e["ubg"], cfg.sqp_qpsol, cfg.sqp_max_iter,
                       cfg.constr_viol_tol)
        return sqp, self._sample_basis(m)[0]

    def _checkout(self) -> "_Solver":
        """An IPOPT solver that this call alone uses until :meth:`_release`.

        A CasADi ``nlpsol`` with caller-owned buffers is not re-entrant (two threads in one instance
        crash the process), so concurrent calls each get their own instance: an idle one, or a new one
        (about 5 ms) built from the same derivative functions. Every instance serves every time limit
        (:class:`_Deadline`)."""
        with self._lock:
            if self._solvers:
                return self._solvers.pop()
            return self._new_solver()

    def _release(self, solver: "_Solver") -> None:
        """Return ``solver`` to the idle instances (at most 16 are kept)."""
        with self._lock:
            if len(self._solvers) < 16:
                self._solvers.append(solver)

    def _new_solver(self) -> "_Solver":
        """A fresh IPOPT instance with its own deadline callback (called under ``self._lock``: building
        CasADi functions is not thread-safe). IPOPT's own time limits stay at their defaults: the
        callback enforces each call's limit."""
        cfg = self.config
        clock = time.thread_time if cfg.time_limit_clock == "cpu" else time.perf_counter
        deadline = _Deadline(self.n_w, self._lbg.size, self.n_params + self.field_shape[0] * self.field_shape[1], clock)
        opts = {
            "print_time": False,
            "error_on_fail": False,
            # the parameters' multipliers are never read; computing them (through the field's 74k
            # coefficients) cost about 1.2 ms at the end of every solve
            "calc_lam_p": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": cfg.max_iter,
            "iteration_callback": deadline,
            "ipopt.tol": cfg.tol,
            "ipopt.constr_viol_tol": cfg.constr_viol_tol,
            "ipopt.acceptable_constr_viol_tol": cfg.constr_viol_tol,
            "ipopt.compl_inf_tol": cfg.compl_inf_tol,
            "ipopt.acceptable_iter": cfg.acceptable_iter,
            "ipopt.acceptable_tol": cfg.acceptable_tol,
            "ipopt.acceptable_dual_inf_tol": cfg.acceptable_dual_inf_tol,
            "ipopt.acceptable_compl_inf_tol": cfg.acceptable_compl_inf_tol,
            "ipopt.hessian_approximation": cfg.hessian,
            "ipopt.mu_strategy": cfg.mu_strategy,
            "ipopt.mu_init": cfg.mu_init,
            "ipopt.bound_push": cfg.bound_push,
            "ipopt.bound_frac": cfg.bound_push,
            "ipopt.nlp_scaling_method": cfg.scaling,
            "ipopt.constr_mult_init_max": 1000.0 if cfg.least_squares_multipliers else 0.0,
            "grad_f": self._custom["grad_f"],
            "jac_g": self._custom["jac_g"],
            **{f"ipopt.{k}": v for k, v in cfg.ipopt_options},
        }
        if cfg.hessian == "exact":
            opts["hess_lag"] = self._custom["hess_lag"]
        return _Solver(ca.nlpsol("refine", "ipopt", self._nlp, opts), self._lbg, self._ubg, self.n_w, deadline)

    def _ctrl_np(self, x: np.ndarray, ps: np.ndarray) -> np.ndarray:
        """Control points (N, 2) of spline variables ``x`` (numpy; :meth:`_control_points` in numbers)."""
        a, b, d = float(x[0]), float(x[1]), float(x[2])
        sx, sy, sth, sk, gx, gy, gth = (float(v) for v in ps[:7])
        ch, sh = math.cos(sth), math.sin(sth)
        c = start_offset_for_curvature(sk, a, self.knots, self.config.degree)
        out = np.empty((self.n_ctrl, 2))
        out[0] = sx, sy
        out[1] = sx + a * ch, sy + a * sh
        out[2] = sx + b * ch - c * sh, sy + b * sh + c * ch
        out[3:-2] = np.reshape(x[3:self.n_variables], (-1, 2))
        out[-2] = gx - d * math.cos(gth), gy - d * math.sin(gth)
        out[-1] = gx, gy
        return out

    def _lifted(self, x: np.ndarray, ps: np.ndarray) -> np.ndarray:
        """The lifted sample variables (vec(zd), vec(zk)) that belong to spline variables ``x``."""
        ctrl = self._ctrl_np(x, ps)
        l0 = ps[7]
        b0, b1, k1, k2 = self._lift_np
        zd = np.vstack([(b0 @ ctrl).T, (b1 @ ctrl).T / l0])
        if not self.config.lift_curvature:
            return zd.ravel(order="F")
        zk = np.vstack([(k1 @ ctrl).T / l0, (k2 @ ctrl).T / l0])
        return np.concatenate([zd.ravel(order="F"), zk.ravel(order="F")])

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
               region: tuple[float, float, float, float] | None = None) -> RefineResult:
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
        """
        t_start = time.perf_counter()
        t_clock = time.thread_time() if self.config.time_limit_clock == "cpu" else t_start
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
        clock = time.thread_time if cfg.time_limit_clock == "cpu" else time.perf_counter
        # the SQPs run in this thread: its CPU clock (the process's is slow to read), from the call's start
        deadline = t_clock + limit
        start_x, iterations, solve_ms = x0, 0, 0.0
        for sqp, basis in self._sqps:
            ps_sqp = np.concatenate([small, x0, self._allowance(basis @ ctrl0, start, goal, end_clear, growth).ravel()])
            ps_sqp[8:10] = near.origin
            t_solve = time.perf_counter()
            out = sqp.solve(start_x, lbx, ubx, ps_sqp, near.coeffs, deadline, clock)
            iterations += out.iterations
            solve_ms += (time.perf_counter() - t_solve) * 1e3
            first = _Solve(out.x, out.objective, f"sqp: {out.reason}", iterations, out.status, solve_ms)
            done = self._outcome(first, ps_sqp, grid, seed, t_start, near)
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
        buf = solver.inputs
        buf["x0"][:nx] = x0
        buf["x0"][nx:] = z0
        buf["lbx"][:nx], buf["lbx"][nx:] = lbx, z_lo
        buf["ubx"][:nx], buf["ubx"][nx:] = ubx, z_hi
        buf["p"][:ps.size] = ps
        buf["p"][ps.size:] = field.coeffs.ravel()
        buf["lam_x0"][:] = 0.0
        buf["lam_g0"][:] = 0.0
        t_solve = time.perf_counter()
        try:
            solver.evaluate()
            stats = solver.buffer.stats()
            w = solver.outputs["x"].copy()
            objective = float(solver.outputs["f"][0])
            ipopt_status = str(stats.get("return_status", "unknown"))
            iterations = int(stats.get("iter_count", 0))
            status = _IPOPT_STATUS.get(ipopt_status, "error")
        except RuntimeError as exc:
            w, objective, ipopt_status, iterations, status = buf["x0"].copy(), math.nan, f"exception: {exc}", 0, "error"
        finally:
            self._release(solver)
        solve_ms = (time.perf_counter() - t_solve) * 1e3
        if first is not None:
            iterations += first.iterations
            solve_ms += first.solve_ms
        done = self._outcome(_Solve(w, objective, ipopt_status, iterations, status, solve_ms), ps, grid, seed, t_start,
                             near)
        return dataclasses.replace(done, status="solved") if done.verified else done

    def _outcome(self, run: "_Solve", ps: np.ndarray, grid: OccupancyGrid, seed: BSplinePath,
                 t_start: float, cover: SplineField | None = None) -> RefineResult:
        """The result of solver output ``run``: its path verified exactly on ``grid`` (``solved`` only if it
        passes; ``cover`` only skips work, see :meth:`_verify`), or the seed when the solver gave no finite
        point."""
        path, status = seed, run.status
        clearance_violation = curvature_violation = math.inf
        first_collision = None
        if np.all(np.isfinite(run.w)):
            ctrl = self._ctrl_np(run.w[:self.n_variables], ps)
            clearance_violation, first_collision, curvature_violation = self._verify(ctrl, grid, cover)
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

    def verify_grow(self, spacing: float) -> float:
        """How much [m] the verification grows each footprint when poses are ``spacing`` [m] of arc apart.

        Between two poses the footprint sweeps area outside both rectangles only at the rear corner on
        the outside of the turn, which moves outward at ``kappa * rear`` per metre (the front corners move
        inward, and the front and rear edges sweep inside the next and the previous rectangle): so at
        ``|kappa| <= kappa_max`` the sweep lies within the two rectangles grown by
        ``kappa_max * rear * spacing``. Adding 2 mm covers the exact checker's own allowance on swept
        hulls (``eval.feasibility``) and :data:`~nnwarmstart.collision.CONTACT_TOLERANCE` (touching
        collides), so a verified path is one the checker accepts (docs/design.md §7, §11)."""
        return self.vehicle.kappa_max * self.vehicle.rear * spacing + 0.002 + CONTACT_TOLERANCE

    def _certified_clear(self, poses: np.ndarray, cover: SplineField, grow: float) -> np.ndarray:
        """Boolean (K,): poses whose footprint rectangle grown by ``grow`` [m] is certainly clear of every
        occupied cell and inside the map, by a signed distance array alone: ``cover.coeffs`` holds, at each
        node, a lower bound on the distance from that node's cell centre to the nearest occupied square or
        the outside of the map (the SQP's field: its coefficients are SDF values, of the grid or of a pooled
        region whose obstacles contain the grid's, and minus the distance outside it). The rectangle lies
        in ``_VERIFY_DISCS`` discs along the car, and a disc whose centre lies in a node's cell with value
        ``d`` keeps at least ``d - half diagonal - SQUARE_SLACK`` from every obstacle square (the SDF is
        1-Lipschitz; the slack because a node's value is the distance to the square of the occupied cell with
        the nearest *centre*, which can exceed the distance to the nearest square by up to (sqrt 2 - 1) / 2
        cells, as for offsets (0, 7) and (5, 5)), so a certified pose is one the exact test clears too: this
        only skips work."""
        veh, n = self.vehicle, _VERIFY_DISCS
        length = veh.front + veh.rear + 2.0 * grow
        half = length / (2 * n)
        body = np.column_stack([-veh.rear - grow + half * (2 * np.arange(n) + 1), np.zeros(n)])  # on the axis
        radius = math.hypot(half, veh.width / 2.0 + grow)
        r = cover.resolution
        ct, st = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        j = np.floor((poses[:, 0:1] + ct * body[:, 0] - cover.origin[0]) / r).astype(np.int64)     # (K, n)
        i = np.floor((poses[:, 1:2] + st * body[:, 0] - cover.origin[1]) / r).astype(np.int64)
        h, w = cover.coeffs.shape
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        d = cover.coeffs[np.clip(i, 0, h - 1), np.clip(j, 0, w - 1)]
        return np.all(inside & (d - r * (math.sqrt(0.5) + SQUARE_SLACK) > radius + 1e-9), axis=1)

    def _verify(self, ctrl: np.ndarray, grid: OccupancyGrid,
                cover: SplineField | None = None) -> tuple[float, float | None, float]:
        """Exact verification on ``grid``: (arc length [m] in collision, arc length of the first colliding
        pose or None, largest excess of ``|kappa|`` over ``kappa_max`` [1/m], infinite where the direction of
        travel flips between dense samples). Footprint rectangles at poses
        at most ``verify_spacing`` of arc length apart (start and goal included) against the grid's own
        cells (:func:`nnwarmstart.collision.polygons_overlap`, off-map counts as collision), curvature at
        the dense parameters. ``cover``: the SQP's field (:meth:`_near_field`); poses its distances clear
        (:meth:`_certified_clear`) skip the exact test, which gives the same verdicts in less time."""
        xy, d1, d2 = np.split(self._dense_stack @ ctrl, 3)
        kappa = curvature(d1, d2)
        curv = float(max(0.0, np.abs(kappa).max() - self.vehicle.kappa_max))
        disp = np.diff(xy, axis=0)
        # the direction of travel flips (a cusp: unbounded curvature), as the exact checker tests it
        dx, dy, ux, uy = disp[:, 0], disp[:, 1], d1[:, 0], d1[:, 1]
        if (np.any(dx * ux[:-1] + dy * uy[:-1] <= 0) or np.any(dx * ux[1:] + dy * uy[1:] <= 0)
                or np.any(ux[:-1] * ux[1:] + uy[:-1] * uy[1:] <= 0)):
            curv = math.inf
        chord = np.hypot(*disp.T)
        step = self.config.verify_spacing
        if chord.max() > 0.5 * step:
            xy, d1 = self._fine_np[0] @ ctrl, self._fine_np[1] @ ctrl
            chord = np.hypot(*np.diff(xy, axis=0).T)
            if chord.max() > 0.5 * step:
                smp = BSplinePath(ctrl, self.config.degree, self.knots).sample_dense(0.5 * step)
                xy, d1 = smp.xy, np.column_stack([np.cos(smp.heading), np.sin(smp.heading)])
                chord = np.hypot(*np.diff(xy, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(chord)])
        # targets h apart: the first sample at or after each target is at most h + max(chord) <= step
        # after the previous one (the indices come sorted: repeats are neighbours)
        h = step - chord.max()
        keep = np.concatenate([np.searchsorted(s, np.arange(0.0, s[-1], h)), [s.size - 1]])
        keep = keep[np.concatenate([[True], keep[1:] != keep[:-1]])]
        keep = keep[keep < s.size]
        poses = np.column_stack([xy[keep], np.arctan2(d1[keep, 1], d1[keep, 0])])
        grow = self.verify_grow(step)
        hit = np.zeros(poses.shape[0], dtype=bool)
        todo = np.arange(poses.shape[0]) if cover is None else np.flatnonzero(~self._certified_clear(poses, cover, grow))
        if todo.size:
            hit[todo] = polygons_overlap(grid, grown_corners(self.vehicle, poses[todo], grow), outside=True)
        if not hit.any():
            return 0.0, None, curv
        sk = s[keep]
        width = np.diff(np.concatenate([[sk[0]], 0.5 * (sk[1:] + sk[:-1]), [sk[-1]]]))
        return float(max(np.sum(width[hit]), 1e-9)), float(sk[np.argmax(hit)]), curv
