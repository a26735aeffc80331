"""Per-plan quality metrics and method-level aggregation (the columns of the paper's Table I and more).

Every per-plan function takes a :class:`~nnwarmstart.bspline.BSplinePath` or a pose array
``(M, 3|4)`` (x, y, theta[, kappa]), the same inputs the feasibility checker judges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from nnwarmstart.bspline import DEFAULT_SAMPLES, BSplinePath, curvature
from nnwarmstart.errors import InputError, ShapeError, as_float_array
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import wrap_angle
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.maneuver import Maneuver, pose_metrics

from .collision import world_for
from .feasibility import refine_kappa_maxima, trace

_GAUSS_POINTS = 16  # Gauss-Legendre nodes per sub-interval
_SUBINTERVALS = 8  # sub-intervals per knot span for the integral of kappa^2
_KAPPA_JUMP = 0.05  # [1/m] a larger curvature change between neighbouring poses counts as a jump


def _poses(path: Any) -> np.ndarray:
    poses = as_float_array(path, "path", shape=None)
    if poses.ndim != 2 or poses.shape[1] not in (3, 4) or poses.shape[0] < 2:
        raise ShapeError(f"a pose-array path must have shape (M >= 2, 3 or 4), got {poses.shape}")
    return poses


def _check_path(path: Any) -> BSplinePath | np.ndarray:
    return path if isinstance(path, BSplinePath) else _poses(path)


def reversing_metrics(path: Any) -> tuple[int, float]:
    """Cusps and reverse length [m] of a plan: a Maneuver, poses (M, 5) with a direction column, or a forward
    plan (0 cusps, 0 m)."""
    if isinstance(path, Maneuver):
        return path.cusps, path.reverse_length
    if isinstance(path, BSplinePath):
        return 0, 0.0
    return pose_metrics(as_float_array(path, "path", shape=None))


def _segments(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading change and arc length of each segment of a pose array, each segment taken as a circular arc."""
    chord = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    dth = wrap_angle(np.diff(poses[:, 2]))
    half = 0.5 * np.abs(dth)
    with np.errstate(divide="ignore", invalid="ignore"):
        arc = np.where(half > 1e-9, chord * half / np.sin(np.minimum(half, math.pi / 2)), chord)
    return dth, arc


def _gauss(path: BSplinePath) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre parameters and weights over every knot span, split into sub-intervals."""
    x, w = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
    breaks = np.unique(path.knots)
    fine = np.concatenate([np.linspace(a, b, _SUBINTERVALS + 1)[:-1] for a, b in zip(breaks[:-1], breaks[1:])]
                          + [breaks[-1:]])
    a, b = fine[:-1, None], fine[1:, None]
    return (0.5 * (b - a) * x + 0.5 * (a + b)).ravel(), (0.5 * (b - a) * w).ravel()


def path_length(path: Any) -> float:
    """Arc length [m]: Gauss-Legendre quadrature for a spline; sum of (circular-arc) segment lengths for poses."""
    path = _check_path(path)
    if isinstance(path, BSplinePath):
        return path.length
    return float(np.sum(_segments(path)[1]))


def max_abs_kappa(path: Any) -> float:
    """Largest |curvature| [1/m]: for a spline at the 1024 samples and refined between them; for poses the
    kappa column when present, else the heading change over the arc length of each segment."""
    path = _check_path(path)
    if isinstance(path, BSplinePath):
        smp = path.sample(DEFAULT_SAMPLES)
        _, ref_k = refine_kappa_maxima(path, smp.t, smp.kappa, 0.5 * float(np.max(np.abs(smp.kappa))))
        return float(np.max(np.abs(np.concatenate([smp.kappa, ref_k]))))
    if path.shape[1] == 4:
        return float(np.max(np.abs(path[:, 3])))
    dth, arc = _segments(path)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(arc > 0, np.abs(dth) / arc, 0.0)
    return float(np.max(k))


def kappa_squared_integral(path: Any) -> float:
    """Integral of kappa^2 over arc length [1/m]: quadrature for a spline; for poses the sum of
    dtheta^2 / arc over segments (exact for paths made of circular arcs and lines, such as Dubins paths)."""
    path = _check_path(path)
    if isinstance(path, BSplinePath):
        t, w = _gauss(path)
        d1, d2 = path.evaluate(t, 1), path.evaluate(t, 2)
        return float(np.sum(w * curvature(d1, d2) ** 2 * np.hypot(d1[:, 0], d1[:, 1])))
    dth, arc = _segments(path)
    moving = arc > 0
    return float(np.sum(dth[moving] ** 2 / arc[moving]))


def angle_over_length(path: Any, max_spacing: float = 0.1) -> float:
    """Bench-MR's AOL [rad/m]: the sum of absolute turning angles between successive segments of the
    path's polyline (duplicates skipped; a cusp turns by pi) divided by the polyline length.

    A spline is sampled at most ``max_spacing`` metres apart; a pose array is used as given.
    """
    path = _check_path(path)
    xy = trace(path, max_spacing).foot[:, :2] if isinstance(path, BSplinePath) else path[:, :2]
    d = np.diff(xy, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    d = d[seg > 0]
    length = float(np.sum(seg))
    if length == 0.0:
        return 0.0
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return float(np.sum(np.abs(wrap_angle(np.diff(yaw)))) / length)


def min_clearance(path: Any, grid: OccupancyGrid, vehicle: Vehicle, max_spacing: float = 0.1) -> float:
    """Smallest exact distance [m] from the footprint rectangle to an occupied cell along the path
    (footprints at most ``max_spacing`` apart, python-fcl distances; 0 when touching or overlapping,
    ``inf`` on an obstacle-free map). The map border is not an obstacle here."""
    path = _check_path(path)
    if not isinstance(vehicle, Vehicle):
        raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
    tr = trace(path, max_spacing, vehicle.kappa_max)
    return world_for(grid).min_clearance(tr.foot, vehicle)[0]


def continuity(path: Any, kappa_jump: float = _KAPPA_JUMP) -> str:
    """Geometric continuity order as a string ``"G<k>"``.

    A B-spline of degree n whose largest interior knot multiplicity is m is C^(n-m), hence G^(n-m) with
    a regular parametrization ("Ginf" without interior knots: one polynomial). A pose array shows at most
    G2: "G2" when its curvature (kappa column, else heading change over arc length) changes by at most
    ``kappa_jump`` [1/m] between neighbouring poses, "G1" otherwise (a Dubins path), "G0" if the heading
    itself jumps (a turn in place).
    """
    path = _check_path(path)
    if isinstance(path, BSplinePath):
        inner = path.knots[path.degree + 1: path.knots.size - path.degree - 1]
        if inner.size == 0:
            return "Ginf"
        _, counts = np.unique(inner, return_counts=True)
        return f"G{path.degree - int(counts.max())}"
    dth, arc = _segments(path)
    if np.any((arc <= 0) & (np.abs(dth) > 1e-9)):
        return "G0"
    if path.shape[1] == 4:
        k = path[:, 3]
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(arc > 0, dth / arc, 0.0)
    return "G2" if k.size < 2 or float(np.max(np.abs(np.diff(k)))) <= kappa_jump else "G1"


@dataclass(frozen=True)
class PathMetrics:
    """Quality of one plan: ``length`` [m], ``max_abs_kappa`` [1/m], ``kappa_sq_integral`` (integral of
    kappa^2 ds) [1/m], ``aol`` (Bench-MR angle over length) [rad/m], ``min_clearance`` [m] (None without
    a grid), ``continuity`` ("G6", "G1", ...), ``cusps`` and ``reverse_length`` [m] (0 for forward plans;
    the other figures of a maneuver are those of its poses in driving order)."""

    length: float
    max_abs_kappa: float
    kappa_sq_integral: float
    aol: float
    min_clearance: float | None
    continuity: str
    cusps: int = 0
    reverse_length: float = 0.0

    def as_dict(self) -> dict[str, float | str | None]:
        return {"length": self.length, "max_abs_kappa": self.max_abs_kappa,
                "kappa_sq_integral": self.kappa_sq_integral, "aol": self.aol,
                "min_clearance": self.min_clearance, "continuity": self.continuity,
                "cusps": self.cusps, "reverse_length": self.reverse_length}


def path_metrics(path: Any, grid: OccupancyGrid | None = None, vehicle: Vehicle | None = None) -> PathMetrics:
    """All per-plan metrics of ``path``; the clearance needs ``grid`` (vehicle defaults to the paper's car)."""
    cusps, reverse = reversing_metrics(path)
    if isinstance(path, Maneuver):
        path = path.poses
    if not isinstance(path, BSplinePath):
        arr = as_float_array(path, "path", shape=None)
        path = arr[:, :4] if arr.ndim == 2 and arr.shape[1] == 5 else arr
    path = _check_path(path)
    clearance = None
    if grid is not None:
        clearance = min_clearance(path, grid, Vehicle() if vehicle is None else vehicle)
    return PathMetrics(path_length(path), max_abs_kappa(path), kappa_squared_integral(path),
                       angle_over_length(path), clearance, continuity(path), cusps, reverse)


# ---------------------------------------------------------------------- aggregation over a method
def _finite(values: Iterable[Any]) -> np.ndarray:
    arr = np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    return arr[np.isfinite(arr)]


def accuracy(feasible: Sequence[bool]) -> float:
    """Fraction of problems with a feasible plan (docs/design.md §7); NaN for no problems."""
    flags = [bool(f) for f in feasible]
    return float(np.mean(flags)) if flags else math.nan


def time_stats(times_ms: Iterable[float]) -> dict[str, float]:
    """``{"mean", "std", "median", "p95"}`` of wall times [ms] (population std; NaN when empty)."""
    t = _finite(times_ms)
    if t.size == 0:
        return {"mean": math.nan, "std": math.nan, "median": math.nan, "p95": math.nan}
    return {"mean": float(t.mean()), "std": float(t.std()), "median": float(np.median(t)),
            "p95": float(np.percentile(t, 95))}


def mean_of(values: Iterable[Any]) -> float:
    """Mean of the finite values, skipping None and NaN (NaN when none is left)."""
    v = _finite(values)
    return float(v.mean()) if v.size else math.nan


def summarize(feasible: Sequence[bool], times_ms: Sequence[float], max_kappa: Sequence[float | None],
              categories: Sequence[str] | None = None, **extra: Sequence[Any]) -> dict[str, Any]:
    """Method-level summary shaped as ``summary.json`` wants: ``n``, ``accuracy``, ``time_ms`` (over all
    problems, solved or not), ``mean_max_kappa`` (over feasible plans, as the paper's table), the mean
    of every ``extra`` per-plan column over feasible plans (e.g. ``length=...``), and ``by_category``."""
    n = len(feasible)
    columns = {"times_ms": times_ms, "max_kappa": max_kappa, **extra}
    for name, col in columns.items():
        if len(col) != n:
            raise ShapeError(f"{name} has {len(col)} entries for {n} problems")
    if categories is not None and len(categories) != n:
        raise ShapeError(f"categories has {len(categories)} entries for {n} problems")
    ok = np.array([bool(f) for f in feasible], dtype=bool)

    def block(mask: np.ndarray) -> dict[str, Any]:
        sel = np.flatnonzero(mask)
        good = sel[ok[sel]]
        out: dict[str, Any] = {"n": int(sel.size), "accuracy": accuracy(ok[sel]),
                               "time_ms": time_stats(times_ms[i] for i in sel),
                               "mean_max_kappa": mean_of(max_kappa[i] for i in good)}
        for name, col in extra.items():
            out[f"mean_{name}"] = mean_of(col[i] for i in good)
        return out

    summary = block(np.ones(n, dtype=bool))
    if categories is not None:
        cats = np.asarray(list(categories), dtype=object)
        summary["by_category"] = {str(c): block(cats == c) for c in sorted(set(categories))}
    return summary
