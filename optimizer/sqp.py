"""A small dense SQP for the refiner's unlifted NLP: feasibility first, the field gathered in numpy.

Why not IPOPT or CasADi's ``sqpmethod`` here: on this problem (17 spline variables, about a hundred
constraints) both spend most of a call on overhead, not on the problem. IPOPT sets up its vector spaces,
its MUMPS analysis and its barrier machinery per solve (about 4 ms here); any MX function that takes the
map's spline coefficients as a parameter copies that vector several times per evaluation (0.5 ms for
288 x 288 nodes). This solver instead evaluates the field in numpy at the discs (value and gradient of the
cubic spline, :func:`optimizer.field.patch_numpy`) and hands only those to one compiled SX function per
iterate, so neither the map's size nor its interpolation is part of the generated code, and solves a
dense QP of ``nx`` variables with a CasADi conic solver.

Each iteration linearises the constraints at ``x`` and solves ``min 1/2 d'Hd + grad f'd`` subject to
``lbg <= g + J d <= ubg`` and ``lbx <= x + d <= ubx``, with ``H`` the objective's Hessian (plus a small
multiple of the identity): the constraints' curvature is left out, which keeps the QP convex and is
enough for the stop this refiner wants, the first iterate that meets every constraint within ``tol``. A
step is halved until the constraint violation (1-norm) decreases. Where the linearised constraints admit
no step (a seed deep in an obstacle), an elastic QP minimises their largest violation instead. It reports
``solved``, ``max_iter``, ``time_limit`` or ``infeasible`` (no QP step, or no step decreased the
violation); the refiner falls back to IPOPT on all but ``solved`` and ``time_limit``.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .field import patch_numpy



@dataclass(frozen=True)
class SqpOutcome:
    """What :meth:`DenseSQP.solve` left: the last iterate ``x``, its objective, the status (``solved``,
    ``max_iter``, ``infeasible``), iterations (QP solves) and a short reason."""

    x: np.ndarray
    objective: float
    status: str
    iterations: int
    reason: str


class _Function:
    """A CasADi function with numpy buffers for its inputs and outputs (one per workspace: not re-entrant)."""

    def __init__(self, fn: ca.Function) -> None:
        self.buffer, self.evaluate = fn.buffer()
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.inputs):
            self.buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outputs):
            self.buffer.set_res(i, memoryview(a))


class _Workspace:
    def __init__(self, cells: ca.Function, jac: ca.Function, hess: ca.Function, val: ca.Function, qp: ca.Function,
                 elastic: ca.Function) -> None:
        self.cells, self.jac, self.hess, self.qp = _Function(cells), _Function(jac), _Function(hess), _Function(qp)
        self.val = _Function(val)
        self.elastic = _Function(elastic)
        self.qp_names = {name: i for i, name in enumerate(qp.name_in())}


class DenseSQP:
    """Feasibility-first SQP over compiled functions of ``(x, ps)`` (see the module docstring).

    ``cells(x, ps) -> (2, K)`` node coordinates of the discs; ``jac(x, ps, c0, v) -> (f, grad f, g, J)``
    with ``J`` dense (ng, nx) column-major, given the discs' node coordinates ``c0`` (2, K) and the field's
    values and gradients there, ``v`` (3, K) (:func:`optimizer.field.patch_numpy`; ``ps[10]`` is the
    field's node spacing);
    ``hess(x, ps) -> H`` dense (nx, nx) of the objective; ``val(x, ps, c0, v) -> (f, g)`` as ``jac`` without
    the derivatives; ``lbg``, ``ubg`` the constraint bounds. Safe to
    call from several threads: each call checks out its own workspace."""

    def __init__(self, cells: ca.Function, jac: ca.Function, hess: ca.Function, val: ca.Function, lbg: np.ndarray,
                 ubg: np.ndarray,
                 qpsol: str = "daqp", max_iter: int = 20, tol: float = 1e-4, regularization: float = 1e-6) -> None:
        self.nx = jac.nnz_in(0)
        self.ng = lbg.size
        self.lbg, self.ubg = np.asarray(lbg, dtype=float), np.asarray(ubg, dtype=float)
        self.max_iter, self.tol, self.reg = int(max_iter), float(tol), float(regularization)
        self._fns = (cells, jac, hess, val)
        opts: dict[str, Any] = {"error_on_fail": False}
        if qpsol == "qpoases":
            opts.update(printLevel="none", sparse=False)
        elif qpsol == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False)
        elif qpsol == "osqp":
            opts.update(osqp={"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8, "polish": True})
        self._qp = ca.conic("refine_qp", qpsol, {"h": ca.Sparsity.dense(self.nx, self.nx),
                                                 "a": ca.Sparsity.dense(self.ng, self.nx)}, opts)
        # elastic QP (the step and one slack t >= 0 shared by every constraint) for linearisations without a
        # feasible step: it minimises the largest linearised violation, weighted by ``penalty``; one row per
        # finite bound
        self._lower = np.flatnonzero(np.isfinite(self.lbg))
        self._upper = np.flatnonzero(np.isfinite(self.ubg))
        rows = self._lower.size + self._upper.size
        self._elastic = ca.conic("refine_qp_elastic", qpsol, {"h": ca.Sparsity.dense(self.nx + 1, self.nx + 1),
                                                            "a": ca.Sparsity.dense(rows, self.nx + 1)}, opts)
        self.penalty = 1e3
        self._idle: list[_Workspace] = []
        self._lock = threading.Lock()
        self._release(self._checkout())

    def _checkout(self) -> _Workspace:
        with self._lock:
            if self._idle:
                return self._idle.pop()
        return _Workspace(*self._fns, self._qp, self._elastic)

    def _release(self, ws: _Workspace) -> None:
        with self._lock:
            if len(self._idle) < 16:
                self._idle.append(ws)

    def _violation(self, g: np.ndarray, x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> tuple[float, float]:
        """(largest, summed) violation of the constraint and variable bounds."""
        v = np.maximum(self.lbg - g, 0.0) + np.maximum(g - self.ubg, 0.0)
        vb = np.maximum(lbx - x, 0.0) + np.maximum(x - ubx, 0.0)
        return max(float(v.max(initial=0.0)), float(vb.max(initial=0.0))), float(v.sum() + vb.sum())

    def _field_at(self, ws: _Workspace, x: np.ndarray, coeffs: np.ndarray, resolution: float,
                  fn: _Function, gradient: bool) -> None:
        """Inputs of ``fn`` (``jac`` or ``val``) at ``x``: the discs' node coordinates and the field's values
        (and gradients) there."""
        ws.cells.inputs[0][:] = x
        ws.cells.evaluate()
        cells = ws.cells.outputs[0].reshape(-1, 2).T
        val, grad = patch_numpy(coeffs, cells, resolution, gradient=gradient)
        ins = fn.inputs
        ins[0][:] = x
        ins[2][:] = ws.cells.outputs[0]
        ins[3][0::3] = val
        if grad is not None:
            ins[3][1::3] = grad[0]
            ins[3][2::3] = grad[1]

    def _values(self, ws: _Workspace, x: np.ndarray, coeffs: np.ndarray, resolution: float) -> tuple[float, np.ndarray]:
        """Objective and constraints at ``x``."""
        self._field_at(ws, x, coeffs, resolution, ws.val, gradient=False)
        ws.val.evaluate()
        return float(ws.val.outputs[0][0]), ws.val.outputs[1]

    def _derivatives(self, ws: _Workspace, x: np.ndarray, coeffs: np.ndarray, resolution: float) -> list[np.ndarray]:
        """Every output of ``jac`` at ``x`` (f, grad f, g, J)."""
        self._field_at(ws, x, coeffs, resolution, ws.jac, gradient=True)
        ws.jac.evaluate()
        return ws.jac.outputs

    def _step(self, qp: _Function, qi: dict[str, int], hess: np.ndarray, out: list[np.ndarray], x: np.ndarray,
              lbx: np.ndarray, ubx: np.ndarray) -> np.ndarray | None:
        """The QP step at ``x`` (None when the linearised constraints admit none or the QP solver fails)."""
        q = qp.inputs
        q[qi["h"]][:] = hess.ravel(order="F")
        q[qi["g"]][:] = out[1]
        q[qi["a"]][:] = out[3]
        q[qi["lba"]][:] = self.lbg - out[2]
        q[qi["uba"]][:] = self.ubg - out[2]
        q[qi["lbx"]][:] = lbx - x
        q[qi["ubx"]][:] = ubx - x
        for name in ("x0", "lam_x0", "lam_a0"):
            q[qi[name]][:] = 0.0
        return self._run(qp, self.nx)

    def _elastic_step(self, qp: _Function, qi: dict[str, int], hess: np.ndarray, out: list[np.ndarray],
                      x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> np.ndarray | None:
        """The step of the elastic QP: ``min 1/2 d'Hd + grad f'd + penalty t`` subject to
        ``g + J d + t >= lbg``, ``g + J d - t <= ubg`` (finite bounds), ``t >= 0`` and the variable bounds."""
        nx, lo, up = self.nx, self._lower, self._upper
        h = np.zeros((nx + 1, nx + 1))
        h[:nx, :nx] = hess
        h[nx, nx] = self.reg
        jac = out[3].reshape(self.ng, nx, order="F")
        a = np.zeros((lo.size + up.size, nx + 1))
        a[:lo.size, :nx], a[:lo.size, nx] = jac[lo], 1.0
        a[lo.size:, :nx], a[lo.size:, nx] = jac[up], -1.0
        q = qp.inputs
        q[qi["h"]][:] = h.ravel(order="F")
        q[qi["g"]][:] = np.concatenate([out[1], [self.penalty]])
        q[qi["a"]][:] = a.ravel(order="F")
        q[qi["lba"]][:] = np.concatenate([self.lbg[lo] - out[2][lo], np.full(up.size, -np.inf)])
        q[qi["uba"]][:] = np.concatenate([np.full(lo.size, np.inf), self.ubg[up] - out[2][up]])
        q[qi["lbx"]][:] = np.concatenate([lbx - x, [0.0]])
        q[qi["ubx"]][:] = np.concatenate([ubx - x, [np.inf]])
        for name in ("x0", "lam_x0", "lam_a0"):
            q[qi[name]][:] = 0.0
        step = self._run(qp, nx + 1)
        return None if step is None else step[:nx]

    @staticmethod
    def _run(qp: _Function, n: int) -> np.ndarray | None:
        try:
            qp.evaluate()
        except RuntimeError:
            return None
        step = qp.outputs[0][:n].copy()
        if not qp.buffer.stats().get("success", True) or not np.all(np.isfinite(step)):
            return None
        return step

    def solve(self, x0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, ps: np.ndarray, coeffs: np.ndarray,
              deadline: float = math.inf, clock: Any = time.perf_counter) -> SqpOutcome:
        """Iterate from ``x0`` (inside ``[lbx, ubx]``) with parameters ``ps`` on field coefficients ``coeffs``;
        ``time_limit`` when ``clock()`` [s] passes ``deadline`` before an iterate meets the constraints."""
        ws = self._checkout()
        try:
            return self._solve(ws, np.array(x0, dtype=float), lbx, ubx, ps, coeffs, deadline, clock)
        finally:
            self._release(ws)

    def _solve(self, ws: _Workspace, x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, ps: np.ndarray,
               coeffs: np.ndarray, deadline: float, clock: Any) -> SqpOutcome:
        res = float(ps[10])
        ws.cells.inputs[1][:] = ps
        ws.jac.inputs[1][:] = ps
        ws.val.inputs[1][:] = ps
        ws.hess.inputs[1][:] = ps
        f, g = self._values(ws, x, coeffs, res)
        worst, total = self._violation(g, x, lbx, ubx)
        qi = ws.qp_names
        eye = self.reg * np.eye(self.nx)
        for it in range(self.max_iter + 1):
            if not np.isfinite(total) or not np.isfinite(f):
                return SqpOutcome(x, math.nan, "infeasible", it, "non-finite evaluation")
            if worst <= self.tol:
                return SqpOutcome(x, f, "solved", it, "feasible")
            if it == self.max_iter:
                break
            if clock() > deadline:
                return SqpOutcome(x, f, "time_limit", it, "time limit")
            out = self._derivatives(ws, x, coeffs, res)
            ws.hess.inputs[0][:] = x
            ws.hess.evaluate()
            hess = ws.hess.outputs[0].reshape(self.nx, self.nx) + eye
            step = self._step(ws.qp, qi, hess, out, x, lbx, ubx)
            if step is None:
                step = self._elastic_step(ws.elastic, qi, hess, out, x, lbx, ubx)
            if step is None:
                return SqpOutcome(x, f, "infeasible", it, "no QP step")
            alpha = 1.0
            for _ in range(6):
                trial = np.clip(x + alpha * step, lbx, ubx)
                t_f, t_g = self._values(ws, trial, coeffs, res)
                t_worst, t_total = self._violation(t_g, trial, lbx, ubx)
                if np.isfinite(t_total) and (t_worst <= self.tol or t_total < (1.0 - 1e-4 * alpha) * total):
                    break
                alpha *= 0.5
            else:
                return SqpOutcome(x, f, "infeasible", it + 1, "no step decreased the violation")
            x, f, worst, total = trial, t_f, t_worst, t_total
        return SqpOutcome(x, f, "max_iter", self.max_iter, "iteration limit")
