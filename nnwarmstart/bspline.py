"""Clamped B-spline paths: knots, cached basis matrices, boundary points and the paper's tree.

All the spline arithmetic of the project lives here (training, optimizer and evaluator use it):
basis matrices ``B, B', B''`` (M x N) at M uniform parameters are computed once per
(degree, knots, M) and cached, so positions and derivatives are matrix products with the
control points, in numpy or (batched, differentiable) torch alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from ._array import array_module, is_torch
from .errors import GoalError, InputError, ShapeError, as_float_array
from .geometry import Pose, to_world

DEFAULT_DEGREE = 7
DEFAULT_SAMPLES = 1024


def n_control_points(depth: int) -> int:
    """Control points of a tree of depth ``D``: ``2**D + 4`` (3 start points, 2 goal points, 2**D - 1 inner)."""
    return 2 ** int(depth) + 4


def n_outputs(depth: int) -> int:
    """Network outputs a tree of depth ``D`` consumes: two per inner point."""
    return 2 * (2 ** int(depth) - 1)


def tree_degree(depth: int, degree: int = DEFAULT_DEGREE) -> int:
    """Spline degree used for a tree of ``depth``: ``degree``, lowered to ``N - 1`` when the tree has
    too few control points for it (depth 1 gives 6 points, so degree 5)."""
    return min(int(degree), n_control_points(depth) - 1)


def clamped_knots(n_ctrl: int, degree: int = DEFAULT_DEGREE) -> np.ndarray:
    """Clamped uniform knot vector on [0, 1]: ``degree+1`` zeros, evenly spaced interior knots, ``degree+1`` ones."""
    return _clamped(n_ctrl, degree).copy()


@lru_cache(maxsize=64)
def _clamped(n_ctrl: int, degree: int) -> np.ndarray:
    """:func:`clamped_knots`, built once per ``(n_ctrl, degree)`` and shared read-only: a path with these
    knots holds this very array, so its basis lookup needs no knot check and no key from the values."""
    if degree < 1 or n_ctrl < degree + 1:
        raise InputError(f"a degree-{degree} B-spline needs at least {degree + 1} control points, got {n_ctrl}")
    interior = np.linspace(0.0, 1.0, n_ctrl - degree + 1)[1:-1]
    k = np.concatenate([np.zeros(degree + 1), interior, np.ones(degree + 1)])
    k.setflags(write=False)
    return k


@lru_cache(maxsize=64)
def _clamped_key(n_ctrl: int, degree: int) -> tuple[float, ...]:
    """The basis cache's key of :func:`_clamped` ``(n_ctrl, degree)``."""
    return tuple(float(v) for v in _clamped(n_ctrl, degree))


def _path_knots(knots: Any, n_ctrl: int, degree: int) -> np.ndarray:
    """The read-only knot vector a path of ``n_ctrl`` points of ``degree`` keeps: the shared clamped uniform
    one when ``knots`` is None or equals it (no check needed), else a checked read-only copy of ``knots``."""
    default = _clamped(n_ctrl, degree)
    if knots is None or knots is default:
        return default
    if isinstance(knots, np.ndarray) and knots.shape == default.shape and np.array_equal(knots, default):
        return default
    k = np.array(_check_knots(knots, n_ctrl, degree), copy=True)
    k.setflags(write=False)
    return k


def _check_knots(knots: Any, n_ctrl: int, degree: int) -> np.ndarray:
    k = as_float_array(knots, "knots", shape=(None,))
    if k.size != n_ctrl + degree + 1:
        raise ShapeError(f"{n_ctrl} control points of degree {degree} need {n_ctrl + degree + 1} knots, got {k.size}")
    if np.any(np.diff(k) < 0):
        raise InputError("knots must be non-decreasing")
    if not (np.all(k[: degree + 1] == k[0]) and np.all(k[-degree - 1:] == k[-1]) and k[-1] > k[0]):
        raise InputError("knots must be clamped (first and last knot repeated degree+1 times) on a non-empty interval")
    return k


def _safe_div(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    out = np.zeros(np.broadcast(num, den).shape)
    nz = np.broadcast_to(den != 0, out.shape)
    np.divide(num, den, out=out, where=nz)
    return out


def basis_at(knots: Any, degree: int, t: Any, deriv: int = 0) -> np.ndarray:
    """Basis functions (or their ``deriv``-th derivative) at parameters ``t``, shape (len(t), N).

    Cox-de Boor recursion; the last non-empty knot span is closed on the right, so the values at
    ``t = knots[-1]`` are exact (the last basis function equals 1 there)."""
    u = np.asarray(knots, dtype=np.float64)
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    if np.any((t < u[0] - 1e-12) | (t > u[-1] + 1e-12)):
        raise InputError(f"parameters must lie in [{u[0]}, {u[-1]}]")
    t = np.clip(t, u[0], u[-1])
    tt = t[:, None]
    level = ((u[:-1] <= tt) & (tt < u[1:])).astype(np.float64)
    last = int(np.nonzero(u[:-1] < u[1:])[0][-1])
    level[t >= u[-1], :] = 0.0
    level[t >= u[-1], last] = 1.0
    levels = [level]
    for p in range(1, degree + 1):
        prev = levels[-1]
        n = len(u) - p - 1
        left = _safe_div(tt - u[:n], u[p:p + n] - u[:n]) * prev[:, :n]
        right = _safe_div(u[p + 1:p + 1 + n] - tt, u[p + 1:p + 1 + n] - u[1:n + 1]) * prev[:, 1:n + 1]
        levels.append(left + right)

    def derivative(p: int, k: int) -> np.ndarray:
        if k == 0:
            return levels[p]
        if k > p:
            return np.zeros((len(t), len(u) - p - 1))
        low = derivative(p - 1, k - 1)
        n = len(u) - p - 1
        return p * (_safe_div(low[:, :n], u[p:p + n] - u[:n]) - _safe_div(low[:, 1:n + 1], u[p + 1:p + 1 + n] - u[1:n + 1]))

    return derivative(degree, int(deriv))


class Basis(NamedTuple):
    """Parameters ``t`` (M,) and basis matrices of value, first and second derivative, each (M, N)."""

    t: Any
    b0: Any
    b1: Any
    b2: Any


@lru_cache(maxsize=64)
def _basis_cached(degree: int, knots: tuple[float, ...], m: int) -> Basis:
    t = np.linspace(knots[0], knots[-1], m)
    mats = [basis_at(knots, degree, t, k) for k in range(3)]
    for a in [t, *mats]:
        a.setflags(write=False)
    return Basis(t, *mats)


@lru_cache(maxsize=64)
def _basis_cached_torch(degree: int, knots: tuple[float, ...], m: int, dtype: Any, device: Any) -> Basis:
    import torch

    base = _basis_cached(degree, knots, m)
    return Basis(*(torch.tensor(np.array(a), dtype=dtype, device=device) for a in base))


def basis_matrices(degree: int = DEFAULT_DEGREE, n_ctrl: int = 12, m: int = DEFAULT_SAMPLES,
                   knots: Any = None, like: Any = None) -> Basis:
    """Cached basis matrices at ``m`` uniform parameters (numpy, or torch matching tensor ``like``)."""
    if m < 2:
        raise InputError(f"need at least 2 samples, got {m}")
    n_ctrl, degree = int(n_ctrl), int(degree)
    if knots is None or knots is _clamped(n_ctrl, degree):
        key = _clamped_key(n_ctrl, degree)
    else:
        key = tuple(float(v) for v in _check_knots(knots, n_ctrl, degree))
    if like is not None and is_torch(like):
        return _basis_cached_torch(int(degree), key, int(m), like.dtype, like.device)
    return _basis_cached(int(degree), key, int(m))


def curvature(d1: Any, d2: Any, eps: float = 1e-9) -> Any:
    """Signed curvature ``(x'y'' - y'x'') / |r'|^3`` from first and second derivatives (..., 2)."""
    xp = array_module(d1, d2)
    cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    speed = xp.sqrt(d1[..., 0] ** 2 + d1[..., 1] ** 2 + eps * eps)
    return cross / speed ** 3


def evaluate(control_points: Any, basis: Basis) -> tuple[Any, Any, Any]:
    """Positions, first and second derivatives ``(..., M, 2)`` of control points ``(..., N, 2)``."""
    return basis.b0 @ control_points, basis.b1 @ control_points, basis.b2 @ control_points


class PathSamples(NamedTuple):
    """Samples along a path: parameter ``t``, positions ``xy`` (M, 2) [m], ``heading`` [rad],
    signed ``kappa`` [1/m] and cumulative chord length ``s`` [m] (s[0] = 0)."""

    t: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray
    s: np.ndarray

    @property
    def poses(self) -> np.ndarray:
        """``(M, 4)`` rows ``x, y, theta, kappa``."""
        return np.column_stack([self.xy, self.heading, self.kappa])


def _samples(t: np.ndarray, xy: np.ndarray, d1: np.ndarray, d2: np.ndarray) -> PathSamples:
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return PathSamples(t, xy, np.arctan2(d1[:, 1], d1[:, 0]), curvature(d1, d2), s)


@dataclass(frozen=True, eq=False)
class BSplinePath:
    """A planar clamped B-spline: ``control_points`` (N, 2) [m], ``degree``, ``knots`` (N + degree + 1,)
    on [0, 1] (clamped uniform when omitted). Arrays are copied and read-only."""

    control_points: np.ndarray
    degree: int = DEFAULT_DEGREE
    knots: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.degree, (int, np.integer)) or self.degree < 1:
            raise InputError(f"degree must be a positive integer, got {self.degree!r}")
        cp = self.control_points.detach().cpu().numpy() if is_torch(self.control_points) else self.control_points
        cp = np.array(as_float_array(cp, "control_points", shape=(None, 2)), copy=True)
        if cp.shape[0] < self.degree + 1:
            raise ShapeError(f"a degree-{self.degree} B-spline needs at least {self.degree + 1} control points, got {cp.shape[0]}")
        k = _path_knots(self.knots, cp.shape[0], int(self.degree))
        cp.setflags(write=False)
        object.__setattr__(self, "control_points", cp)
        object.__setattr__(self, "degree", int(self.degree))
        object.__setattr__(self, "knots", k)

    @property
    def n_control(self) -> int:
        return self.control_points.shape[0]

    def basis(self, m: int = DEFAULT_SAMPLES) -> Basis:
        """The cached basis matrices of this spline's knots at ``m`` uniform parameters."""
        return basis_matrices(self.degree, self.n_control, m, self.knots)

    def evaluate(self, t: Any, deriv: int = 0) -> np.ndarray:
        """Position (``deriv=0``) or derivative with respect to ``t`` at parameters ``t``, (len(t), 2)."""
        return basis_at(self.knots, self.degree, t, deriv) @ self.control_points

    def sample(self, m: int = DEFAULT_SAMPLES) -> PathSamples:
        """``m`` samples at uniform parameters (not uniform arc length), from the cached basis."""
        b = self.basis(m)
        xy, d1, d2 = evaluate(self.control_points, b)
        return _samples(np.asarray(b.t), xy, d1, d2)

    def sample_at(self, t: Any) -> PathSamples:
        """Samples at arbitrary parameters ``t`` (increasing)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return _samples(t, *(self.evaluate(t, k) for k in range(3)))

    def sample_dense(self, max_spacing: float = 0.1, m_min: int = DEFAULT_SAMPLES) -> PathSamples:
        """Samples at least ``m_min`` and dense enough that neighbours are at most ``max_spacing`` metres apart."""
        if not max_spacing > 0:
            raise InputError(f"max_spacing must be positive, got {max_spacing}")
        m = max(int(m_min), int(math.ceil(self.length / max_spacing * 1.5)) + 2)
        while True:
            smp = self.sample_at(np.linspace(self.knots[0], self.knots[-1], m))
            if np.all(np.diff(smp.s) <= max_spacing):
                return smp
            m *= 2

    @property
    def length(self) -> float:
        """Arc length [m], by 16-point Gauss-Legendre quadrature on every knot span."""
        return float(self._arc_length())

    def _arc_length(self) -> float:
        x, w = np.polynomial.legendre.leggauss(16)
        breaks = np.unique(self.knots)
        a, b = breaks[:-1, None], breaks[1:, None]
        t = (0.5 * (b - a) * x + 0.5 * (a + b)).ravel()
        ww = (0.5 * (b - a) * w).ravel()
        d1 = self.evaluate(t, 1)
        return float(np.sum(ww * np.hypot(d1[:, 0], d1[:, 1])))

    def start_pose(self) -> Pose:
        """Pose (with curvature) at ``t = 0``."""
        return Pose(*self.sample_at([self.knots[0]]).poses[0])

    def end_pose(self) -> Pose:
        """Pose (with curvature) at ``t = 1``."""
        return Pose(*self.sample_at([self.knots[-1]]).poses[0])

    def transformed(self, frame: Pose) -> "BSplinePath":
        """This path, given in ``frame``'s local coordinates, in world coordinates (B-splines are affine invariant);
        the path itself (it is immutable) for the identity frame."""
        if frame.x == 0.0 and frame.y == 0.0 and frame.theta == 0.0:
            return self
        return BSplinePath(to_world(self.control_points, frame), self.degree, self.knots)

    def insert_knot(self, u: float) -> "BSplinePath":
        """Boehm's insertion of one knot ``u`` strictly inside the parameter range: one more control point, same curve."""
        p, uu, cp = self.degree, self.knots, self.control_points
        if not uu[0] < u < uu[-1]:
            raise InputError(f"knot must lie strictly inside ({uu[0]}, {uu[-1]}), got {u}")
        k = int(np.searchsorted(uu, u, side="right") - 1)
        new = np.empty((cp.shape[0] + 1, 2))
        new[: k - p + 1] = cp[: k - p + 1]
        for i in range(k - p + 1, k + 1):
            a = (u - uu[i]) / (uu[i + p] - uu[i])
            new[i] = (1.0 - a) * cp[i - 1] + a * cp[i]
        new[k + 1:] = cp[k:]
        return BSplinePath(new, p, np.insert(uu, k + 1, u))

    def insert_knots(self, k: int) -> "BSplinePath":
        """Insert ``k`` knots, each at the middle of the currently widest knot span; the curve is unchanged."""
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise InputError(f"number of knots to insert must be a non-negative integer, got {k!r}")
        path = self
        for _ in range(int(k)):
            breaks = np.unique(path.knots)
            i = int(np.argmax(np.diff(breaks)))
            path = path.insert_knot(0.5 * (breaks[i] + breaks[i + 1]))
        return path


# ---------------------------------------------------------------------- boundary points and tree
def default_tangent_length(chord: Any, n_ctrl: int) -> Any:
    """Default end-tangent lengths ``a = d`` [m]: the chord divided by the number of control-polygon legs."""
    return chord / (n_ctrl - 1)


def start_offset_for_curvature(kappa0: Any, a: Any, knots: np.ndarray, degree: int) -> Any:
    """Lateral offset ``c`` of ``P2`` that gives start curvature ``kappa0`` (docs/design.md §4):
    ``kappa(0) = (n-1) c u1 / (n a^2 u2)`` with ``u1, u2`` the first two non-zero knots."""
    u1 = knots[degree + 1] - knots[0]
    u2 = knots[degree + 2] - knots[0] if len(knots) > degree + 2 else u1
    return kappa0 * degree * a ** 2 * u2 / ((degree - 1) * u1)


def boundary_points(goal: Any, kappa0: Any, a: Any, d: Any, knots: np.ndarray, degree: int = DEFAULT_DEGREE) -> tuple[Any, ...]:
    """The five fixed control points in the start's frame (start at the origin, heading +x).

    ``goal`` (..., 3) is ``(x, y, theta)``; ``kappa0``, ``a``, ``d`` broadcast to its batch shape.
    Returns ``(P0, P1, P2, P_{N-2}, P_{N-1})``, each (..., 2), numpy or torch like the inputs.
    """
    xp = array_module(goal, kappa0, a, d)
    gx, gy, gth = goal[..., 0], goal[..., 1], goal[..., 2]
    zero = gx * 0.0
    c = start_offset_for_curvature(kappa0, a, knots, degree)
    p0 = xp.stack([zero, zero], -1)
    p1 = xp.stack([zero + a, zero], -1)
    p2 = xp.stack([zero + 2.0 * a, zero + c], -1)
    pn2 = xp.stack([gx - d * xp.cos(gth), gy - d * xp.sin(gth)], -1)
    pn1 = xp.stack([gx, gy], -1)
    return p0, p1, p2, pn2, pn1


def end_control_points(goal: Any, kappa0: Any, n_ctrl: int, degree: int, tangent_scale: float | None = None) -> Any:
    """The five fixed control points ``(P0, P1, P2, P_{N-2}, P_{N-1})`` of the tree construction of ``n_ctrl``
    points of ``degree`` (clamped uniform knots) for ``goal`` (..., 3) in the start's frame and ``kappa0``
    (...), numpy or torch: :func:`boundary_points` with tangent lengths ``a = d =`` ``tangent_scale * chord``
    (default :func:`default_tangent_length`)."""
    xp = array_module(goal, kappa0)
    chord = xp.sqrt(goal[..., 0] ** 2 + goal[..., 1] ** 2)
    a = default_tangent_length(chord, n_ctrl) if tangent_scale is None else tangent_scale * chord
    return boundary_points(goal, kappa0, a, a, _clamped(n_ctrl, degree), degree)


def tree_control_points(goal: Any, kappa0: Any, phi: Any, depth: int = 3, degree: int = DEFAULT_DEGREE,
                        tangent_scale: float | None = None) -> Any:
    """The paper's binary-tree construction (docs/design.md §4), batched, numpy or differentiable torch.

    ``goal`` (..., 3) in the start's frame, ``kappa0`` (...), ``phi`` (..., 2(2**D - 1)) in (-1, 1),
    consumed breadth-first. Returns control points (..., 2**D + 4, 2) in metric start-frame
    coordinates, for a spline of degree ``tree_degree(depth, degree)``. ``tangent_scale`` sets ``a = d = scale * chord`` (default ``1 / (N - 1)``).
    """
    xp = array_module(goal, kappa0, phi)
    depth = int(depth)
    if depth < 1:
        raise InputError(f"tree depth must be >= 1, got {depth}")
    n_ctrl = n_control_points(depth)
    degree = tree_degree(depth, degree)
    if phi.shape[-1] != n_outputs(depth):
        raise ShapeError(f"depth {depth} needs {n_outputs(depth)} outputs in phi, got {phi.shape[-1]}")
    p0, p1, p2, pn2, pn1 = end_control_points(goal, kappa0, n_ctrl, degree, tangent_scale)
    if xp is np:
        return _tree_levels_numpy(p0, p1, p2, pn2, pn1, np.asarray(phi), depth)
    nodes = [p2, pn2]
    k = 0
    for _ in range(depth):
        grown = [nodes[0]]
        for left, right in zip(nodes[:-1], nodes[1:]):
            diff = xp.abs(left - right)
            half = 0.5 * xp.maximum(diff[..., 0], diff[..., 1])
            grown.append(0.5 * (left + right) + half[..., None] * phi[..., 2 * k:2 * k + 2])
            grown.append(right)
            k += 1
        nodes = grown
    return xp.stack([p0, p1, *nodes, pn1], -2)


def _tree_levels_numpy(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, pn2: np.ndarray, pn1: np.ndarray,
                       phi: np.ndarray, depth: int) -> np.ndarray:
    """The tree levels of :func:`tree_control_points` on numpy arrays, one level at a time instead of one
    node at a time: the same float operations on the same values (so the same control points, bit for
    bit), a few array operations per level rather than a dozen per inner point. The nodes are written
    straight into the output, where the nodes of level ``l`` sit ``2**(depth - l)`` rows apart."""
    span = 2 ** depth  # rows 2 .. 2 + span hold P2, the inner points and P_{N-2}
    batch = np.broadcast_shapes(p0.shape[:-1], phi.shape[:-1])
    out = np.empty(batch + (span + 4, 2), dtype=np.result_type(p2, pn2, phi))
    out[..., 0, :], out[..., 1, :], out[..., 2, :] = p0, p1, p2
    out[..., 2 + span, :], out[..., 3 + span, :] = pn2, pn1
    k = 0
    for level in range(depth):
        gap = span >> level  # rows between the nodes already placed
        m = 1 << level  # new points on this level, one per neighbouring pair
        left, right = out[..., 2:2 + span:gap, :], out[..., 2 + gap:3 + span:gap, :]
        diff = np.abs(left - right)
        half = 0.5 * np.maximum(diff[..., 0], diff[..., 1])
        step = phi[..., 2 * k:2 * (k + m)].reshape(phi.shape[:-1] + (m, 2))
        out[..., 2 + gap // 2:2 + span:gap, :] = 0.5 * (left + right) + half[..., None] * step
        k += m
    return out


def local_goal(start: Pose, goal: Pose) -> Pose:
    """``goal`` in ``start``'s frame; raises :class:`GoalError` if it is not ahead of the start."""
    if not isinstance(start, Pose) or not isinstance(goal, Pose):
        raise InputError("start and goal must be Pose objects")
    g = goal.relative_to(start)
    if g.x <= 0.0:
        raise GoalError(f"goal lies behind the start (x = {g.x:.3f} m in the start's frame); only forward paths are planned")
    return g


def tree_path(start: Pose, goal: Pose, phi: Any, depth: int = 3, degree: int = DEFAULT_DEGREE,
              tangent_scale: float | None = None) -> BSplinePath:
    """The tree path from ``start`` to ``goal`` (same frame) for outputs ``phi`` (2(2**D - 1),) in (-1, 1).

    Built in the start's frame (where the network works) and returned in the caller's frame.
    """
    g = local_goal(start, goal)
    if is_torch(phi):
        phi = phi.detach().cpu().numpy()
    phi = as_float_array(phi, "phi", shape=(n_outputs(depth),))
    if np.any(np.abs(phi) > 1.0):
        raise InputError("phi must lie in [-1, 1] (tanh outputs)")
    cp = tree_control_points(np.array([g.x, g.y, g.theta]), np.float64(start.kappa), phi, depth, degree, tangent_scale)
    return BSplinePath(cp, tree_degree(depth, degree)).transformed(start)
