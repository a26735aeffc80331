"""Building the refinement NLP once per :class:`~optimizer.RefinerConfig`: the symbolic control points and
constraints, the compiled derivative functions, the SQP stages and the pool of IPOPT instances with their
deadline callbacks (see :mod:`optimizer.refine` for the program and the time limit)."""

from __future__ import annotations

import math
import time
import warnings
from typing import Any, Callable

import casadi as ca
import numpy as np

from nnwarmstart.bspline import basis_at, clamped_knots, start_offset_for_curvature
from nnwarmstart.errors import CompileError

from .compiled import compile_functions
from .config import RefinerConfig
from .field import gather, patch_values
from .sqp import DenseSQP

_N_SMALL = 12  # start (4), goal (3), seed length, field origin (2), resolution, seed jerk; then the seed's
#                 spline variables (nx) and the discs' clearance allowances (n_discs * n_samples)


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


class _Deadline(ca.Callback):
    """IPOPT's iteration callback: asks IPOPT to stop once ``clock()`` has passed ``deadline`` [s].

    One per IPOPT instance (set ``deadline`` before each solve, while the instance is checked out).
    IPOPT calls it after every iteration, restoration iterations included, in the calling thread, so
    ``time.thread_time`` measures the calling thread's CPU time; ``time.perf_counter`` is the wall
    clock. Why a callback, its cost and its precision: the module docstring ("Time limit").

    ``at_start``: None, or a function of the start point ``(x, g)`` (numpy views of IPOPT's buffers, valid
    during the call only) that IPOPT calls once, at its iteration 0, before any step; when it returns True
    IPOPT stops there (``User_Requested_Stop``). IPOPT itself never stops at its start point, however
    feasible: set it (and reset it to None) while the instance is checked out.
    """

    def __init__(self, n_w: int, n_g: int, n_p: int, clock: Any) -> None:
        ca.Callback.__init__(self)
        self._dims = {"x": n_w, "lam_x": n_w, "f": 1, "g": n_g, "lam_g": n_g, "lam_p": n_p}
        self.clock = clock
        self.deadline = math.inf
        self.at_start: Callable[[np.ndarray, np.ndarray], bool] | None = None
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
        check, self.at_start = self.at_start, None
        if check is not None and check(np.frombuffer(arg[0], dtype=float), np.frombuffer(arg[2], dtype=float)):
            res[0].cast("d")[0] = 1.0
            return 0
        res[0].cast("d")[0] = 1.0 if self.clock() >= self.deadline else 0.0
        return 0


#: IPOPT's return statuses as a refinement's status (any other: ``error``).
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

    def run(self) -> tuple[np.ndarray, float, str, int, str]:
        """Solve from the inputs as set (the multipliers' start reset to 0): the point, the objective,
        IPOPT's return status, its iterations and the refinement's status (:data:`_IPOPT_STATUS`); when
        IPOPT raises, the start point with status ``error``."""
        self.inputs["lam_x0"][:] = 0.0
        self.inputs["lam_g0"][:] = 0.0
        try:
            self.evaluate()
        except RuntimeError as exc:
            return self.inputs["x0"].copy(), math.nan, f"exception: {exc}", 0, "error"
        stats = self.buffer.stats()
        ipopt_status = str(stats.get("return_status", "unknown"))
        return (self.outputs["x"].copy(), float(self.outputs["f"][0]), ipopt_status, int(stats.get("iter_count", 0)),
                _IPOPT_STATUS.get(ipopt_status, "error"))


class _Build:
    """The construction half of :class:`~optimizer.Refiner`: compiles the NLP and owns the solver pool."""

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
        self._nlp, self._custom = lifted_nlp([w, ps, e["fl"], e["c16"]], obj, g_all, e["cells"], self.field_shape,
                                             cfg.compile and cfg.compile_fallback, "refiner")
        self._lbg, self._ubg = e["lbg"], e["ubg"]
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
        solver = ca.nlpsol("refine", "ipopt", self._nlp, ipopt_options(cfg, deadline, self._custom))
        return _Solver(solver, self._lbg, self._ubg, self.n_w, deadline)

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


def lifted_nlp(sx_in: list[ca.SX], obj: ca.SX, g: ca.SX, cells: ca.SX, field_shape: tuple[int, int], compile: bool,
               name: str) -> tuple[dict[str, ca.MX], dict[str, ca.Function]]:
    """The lifted NLP for IPOPT and its hand-built derivative functions (gradient, Jacobian, upper triangle of
    the Hessian of the Lagrangian): ``sx_in`` = ``(w, ps, fl, c16)`` (variables, small parameters, the
    field's floors and stencils at the discs' node coordinates ``cells``), objective ``obj``, constraints
    ``g``. The NLP's parameter vector is ``(ps, coefficients)``, the field's coefficients on ``field_shape``
    gathered by :func:`~optimizer.field.gather`. ``compile``: the derivative functions run gcc-compiled
    (``name`` their library); the oracle stays symbolic, as CasADi differentiates it for its own bookkeeping."""
    w, ps = sx_in[0], sx_in[1]
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", g.shape[0])
    hess = ca.triu(ca.hessian(lam_f * obj + ca.dot(lam_g, g), w)[0])
    f_cells = ca.Function("cells", [w, ps], [cells])
    f_nlp = ca.Function("nlp_sx", sx_in, [obj, g])
    f_grad = ca.Function("grad_sx", sx_in, [obj, ca.gradient(obj, w)])
    f_jac = ca.Function("jac_sx", sx_in, [g, ca.jacobian(g, w)])
    f_hess = ca.Function("hess_sx", [*sx_in, lam_f, lam_g], [hess])
    if compile:
        f_grad, f_jac, f_hess = _compiled_or_not([f_grad, f_jac, f_hess], name)
    W = ca.MX.sym("w", w.shape[0])
    PS = ca.MX.sym("ps", ps.shape[0])
    C = ca.MX.sym("coeffs", field_shape[0] * field_shape[1])
    fl_mx, c16_mx = gather(f_cells(W, PS), C, field_shape)
    mx_in = [W, PS, fl_mx, c16_mx]
    P = ca.vertcat(PS, C)
    LF = ca.MX.sym("lam_f")
    LG = ca.MX.sym("lam_g", g.shape[0])
    obj_mx, g_mx = f_nlp(*mx_in)
    custom = {
        "grad_f": ca.Function("grad_f", [W, P], f_grad(*mx_in), ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("jac_g", [W, P], f_jac(*mx_in), ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [W, P, LF, LG], [f_hess(*mx_in, LF, LG)],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
    return {"x": W, "p": P, "f": obj_mx, "g": g_mx}, custom


def ipopt_options(cfg: RefinerConfig, deadline: "_Deadline", custom: dict[str, ca.Function]) -> dict[str, Any]:
    """``nlpsol`` options of an IPOPT instance for ``cfg`` with its deadline callback and the derivative
    functions ``custom`` of :func:`lifted_nlp`. IPOPT's own time limits stay at their defaults: the callback
    enforces each call's limit."""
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
        "grad_f": custom["grad_f"],
        "jac_g": custom["jac_g"],
        **{f"ipopt.{k}": v for k, v in cfg.ipopt_options},
    }
    if cfg.hessian == "exact":
        opts["hess_lag"] = custom["hess_lag"]
    return opts
