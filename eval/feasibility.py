"""The exact feasibility judge of docs/design.md §7, independent of the losses and of the optimizer.

A plan is feasible when, sampled densely along its length (footprints at most ``max_spacing``
apart, curvature at the 1024 curvature samples and between them), neither the footprint rectangles
nor the area swept between consecutive footprints collide with an occupied cell (touching counts:
the one contact rule of :mod:`nnwarmstart.collision`) or leave the map, ``|kappa| <= kappa_max +
kappa_tol``, it starts at the start pose and ends at the goal pose, and it never reverses.

Between two footprints the car sweeps more than the two footprints: the checker tests the convex hull
of both, each grown by :func:`nnwarmstart.collision.sweep_allowance` (the most a body point can leave
its chord for the curvature, and for splines the curvature rate, between them: under 1 mm at 0.1 m
spacing for the paper's car), which contains the true swept area.

A maneuver with reversing (a :class:`~nnwarmstart.maneuver.Maneuver`, or poses ``(M, 5)`` whose fifth column
is the direction, +1 forward and -1 reverse) is judged segment by segment, each in its own direction: a reverse
segment driven backwards in time is a forward path with the same headings, so it gets every check above
(swept collision, curvature, no reversal inside it, headings that fit the motion); consecutive segments must
meet at their cusp in position and heading (``pos_tol``, ``heading_tol``), the first start at the start and
the last end at the goal. Forward plans are judged as before.

A plan is either a :class:`~nnwarmstart.bspline.BSplinePath` or a pose array ``(M, 3|4)`` of
``x, y, theta[, kappa]`` rows (as the scenario generator's reference paths and the OMPL baselines
give). Between two poses of an array the car is taken to drive the circular arc through both
positions that turns by the heading change (the motion the poses imply); its curvature there is the
heading change over the arc length. The headings at both ends of every segment must agree with the
arc's tangents within ``motion_tol`` (a car does not slide sideways). Consecutive poses more than
:data:`MAX_POSE_GAP` apart are too sparse to judge: between them any curvature-bounded motion may stray
``kappa_max * gap**2 / 4`` from the arc (9 mm at 0.4 m for the paper's car), so such plans are refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from nnwarmstart.bspline import DEFAULT_SAMPLES, BSplinePath, curvature
from nnwarmstart.collision import footprints_collide, polygons_collide, polygons_inside, sweep_allowance, sweep_polygons
from nnwarmstart.errors import InputError, ShapeError, as_float_array
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose, arc_curvature, wrap_angle
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.maneuver import Maneuver

from .collision import world_for

_ZERO_CHORD = 1e-12  # [m] segments shorter than this are duplicate poses
_REFINE_ROUNDS = 2  # zoom rounds when refining a local curvature maximum of a spline
_REFINE_POINTS = 65  # parameter values per round
_SPLINE_DKAPPA_SAFETY = 2.0  # factor on a spline's sampled curvature rate in the sweep allowance
_SUBSTEPS = 16  # a step whose grown hull collides is re-tested as this many shorter steps

#: Largest distance [m] between consecutive poses of a pose-array plan that the checker judges.
MAX_POSE_GAP = 0.4


@dataclass(frozen=True)
class Feasibility:
    """The verdict on one plan.

    ``ok``: all checks passed; ``reasons``: one line per failed check, saying what and where
    (arc length ``s`` from the start, metres). ``first_failure_s`` [m]: the smallest ``s`` of any
    failure (``None`` when feasible or when only an end pose fails). ``length`` [m]: arc length;
    ``max_abs_kappa`` [1/m]: largest curvature found (refined between samples for splines);
    ``n_footprints``: footprints checked; ``start_error``/``end_error``: (position [m], heading [rad])
    distance of the first/last pose from the start/goal; ``min_clearance`` [m]: smallest exact distance
    from a footprint to an occupied cell (0 when touching, ``inf`` without obstacles), computed only when
    asked for (``check_feasible(..., clearance=True)``), else None.
    """

    ok: bool
    reasons: tuple[str, ...]
    first_failure_s: float | None
    length: float
    max_abs_kappa: float
    n_footprints: int
    start_error: tuple[float, float]
    end_error: tuple[float, float]
    min_clearance: float | None = None

    def __bool__(self) -> bool:
        return self.ok


class Trace(NamedTuple):
    """A plan sampled for judging: footprint poses (K, 3) at arc lengths ``foot_s`` (K,); curvature values
    ``kappa`` at arc lengths ``kappa_s``; arc lengths ``reversal_s`` where the direction of travel flips;
    ``sideways``: (s, angle) pairs where the heading disagrees with the direction of travel;
    first and last pose (x, y, theta); total ``length`` [m]; between consecutive footprints, bounds on
    ``|kappa|`` (``step_kappa``, K-1) [1/m] and ``|dkappa/ds|`` (``step_dkappa``, K-1) [1/m^2] for the
    sweep allowance; ``sparse``: (s, gap [m]) of pose-array segments longer than :data:`MAX_POSE_GAP`;
    ``foot_t``: spline parameters of the footprints (None for pose arrays)."""

    foot: np.ndarray
    foot_s: np.ndarray
    kappa: np.ndarray
    kappa_s: np.ndarray
    reversal_s: np.ndarray
    sideways: tuple[np.ndarray, np.ndarray]
    first: np.ndarray
    last: np.ndarray
    length: float
    step_kappa: np.ndarray
    step_dkappa: np.ndarray
    sparse: tuple[np.ndarray, np.ndarray]
    foot_t: np.ndarray | None = None


def _thin(s: np.ndarray, max_spacing: float) -> np.ndarray:
    """Indices of a subset of samples at increasing arc lengths ``s`` (neighbours at most ``max_spacing``
    apart) whose neighbours are still at most ``max_spacing`` apart: greedily the farthest reachable."""
    keep = [0]
    last = s.size - 1
    while keep[-1] < last:
        nxt = int(np.searchsorted(s, s[keep[-1]] + max_spacing, side="right")) - 1
        keep.append(max(nxt, keep[-1] + 1))
    return np.asarray(keep)


def refine_kappa_maxima(path: BSplinePath, t: np.ndarray, kappa: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Parameters and curvatures of the local |kappa| maxima above ``threshold``, refined between samples.

    The two end samples count as local maxima when they are not below their neighbour (the curvature
    may peak between the end and the next sample)."""
    a = np.abs(kappa)
    if a.size < 2:
        return np.empty(0), np.empty(0)
    up = np.concatenate([[True], a[1:] >= a[:-1]])  # not below the left neighbour (the first: no left one)
    down = np.concatenate([a[:-1] >= a[1:], [True]])
    inner = np.flatnonzero(up & down & (a > threshold))
    if inner.size == 0:
        return np.empty(0), np.empty(0)
    lo, hi = t[np.maximum(inner - 1, 0)], t[np.minimum(inner + 1, a.size - 1)]
    frac = np.linspace(0.0, 1.0, _REFINE_POINTS)
    best_t, best_k = t[inner], kappa[inner]
    for _ in range(_REFINE_ROUNDS):
        tt = lo[:, None] + (hi - lo)[:, None] * frac
        flat = tt.ravel()
        k = curvature(path.evaluate(flat, 1), path.evaluate(flat, 2)).reshape(tt.shape)
        arg = np.argmax(np.abs(k), axis=1)
        rows = np.arange(tt.shape[0])
        better = np.abs(k[rows, arg]) > np.abs(best_k)
        best_t = np.where(better, tt[rows, arg], best_t)
        best_k = np.where(better, k[rows, arg], best_k)
        width = (hi - lo) / (_REFINE_POINTS - 1)
        lo = np.maximum(tt[rows, arg] - width, lo)
        hi = np.minimum(tt[rows, arg] + width, hi)
    return best_t, best_k


def trace_spline(path: BSplinePath, max_spacing: float, kappa_max: float) -> Trace:
    """Sample a B-spline for judging: at least the 1024 curvature samples, denser where needed."""
    basis = path.basis(DEFAULT_SAMPLES)
    smp = path.sample(DEFAULT_SAMPLES)
    d1 = basis.b1 @ path.control_points
    if smp.s.size > 1 and np.max(np.diff(smp.s)) > max_spacing:
        smp = path.sample_dense(max_spacing)
        d1 = path.evaluate(smp.t, 1)
    disp = np.diff(smp.xy, axis=0)
    rev = (np.einsum("ij,ij->i", disp, d1[:-1]) <= 0) | (np.einsum("ij,ij->i", disp, d1[1:]) <= 0) \
        | (np.einsum("ij,ij->i", d1[:-1], d1[1:]) <= 0)
    seg_k, arc = arc_curvature(wrap_angle(np.diff(smp.heading)), np.hypot(*disp.T), _ZERO_CHORD)
    ref_t, ref_k = refine_kappa_maxima(path, smp.t, smp.kappa, 0.25 * kappa_max)
    ref_s = np.interp(ref_t, smp.t, smp.s)
    seg_s = 0.5 * (smp.s[:-1] + smp.s[1:])
    keep = _thin(smp.s, max_spacing)
    poses = smp.poses
    # curvature and curvature-rate bounds between kept footprints, from every sample between them
    abs_k = np.abs(smp.kappa)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.abs(np.diff(smp.kappa)) / np.diff(smp.s)
    rate = np.nan_to_num(rate, nan=np.inf, posinf=np.inf)
    step_k = np.maximum(np.maximum.reduceat(abs_k, keep[:-1]), abs_k[keep[1:]]) if keep.size > 1 else np.empty(0)
    step_dk = _SPLINE_DKAPPA_SAFETY * np.maximum.reduceat(rate, keep[:-1]) if keep.size > 1 else np.empty(0)
    empty = np.empty(0)
    return Trace(poses[keep, :3], smp.s[keep], np.concatenate([smp.kappa, ref_k, seg_k]),
                 np.concatenate([smp.s, ref_s, seg_s]), smp.s[:-1][rev], (empty, empty),
                 poses[0, :3].copy(), poses[-1, :3].copy(), float(np.sum(arc)), step_k, step_dk, (empty, empty),
                 smp.t[keep])


def trace_poses(poses: np.ndarray, max_spacing: float, motion_tol: float) -> Trace:
    """Sample a pose array for judging: footprints along the circular arc the car drives between poses.

    Segment ``i`` leaves pose ``i`` at angle ``a = theta_i - phi`` off its chord direction ``phi`` and reaches
    pose ``i+1`` at angle ``b``; the car drives the arc through both positions that turns by ``a + b`` (its
    tangents leave the chord at ``(a + b) / 2`` at both ends), with the heading interpolated linearly, so
    the headings at both ends differ from the arc's tangents by ``|a - b| / 2`` (checked against
    ``motion_tol``).
    """
    xy, th = poses[:, :2], poses[:, 2]
    disp = np.diff(xy, axis=0)
    chord = np.hypot(*disp.T)
    moving = chord > _ZERO_CHORD
    phi = np.arctan2(disp[:, 1], disp[:, 0])
    depart = wrap_angle(phi - th[:-1])
    arrive = wrap_angle(th[1:] - phi)
    c0, s0 = np.cos(th[:-1]), np.sin(th[:-1])
    c1, s1 = np.cos(th[1:]), np.sin(th[1:])
    rev = moving & ((disp[:, 0] * c0 + disp[:, 1] * s0 <= 0) | (disp[:, 0] * c1 + disp[:, 1] * s1 <= 0))
    turn = np.where(moving & ~rev, depart + arrive, wrap_angle(np.diff(th)))
    slip = 0.5 * np.abs(depart - arrive)
    side = moving & ~rev & (slip > motion_tol)
    seg_k, arc = arc_curvature(turn, chord, _ZERO_CHORD)
    arc = np.where(moving & ~rev, arc, chord)
    s_nodes = np.concatenate([[0.0], np.cumsum(arc)])
    n_sub = np.maximum(np.ceil(arc / max_spacing).astype(np.int64), 1)
    seg = np.repeat(np.arange(chord.size), n_sub)
    start = np.concatenate([[0], np.cumsum(n_sub)[:-1]])
    f = (np.arange(seg.size) - np.repeat(start, n_sub)) / np.repeat(n_sub, n_sub)
    half = 0.5 * turn[seg]
    curved = (moving & ~rev)[seg] & (np.abs(half) > 1e-9)
    with np.errstate(divide="ignore", invalid="ignore"):
        along = np.where(curved, np.sin(f * half) / np.sin(half), f)  # chord to the point / whole chord
    direction = phi[seg] - np.where(curved, half * (1.0 - f), 0.0)
    pos = xy[seg] + (along * chord[seg])[:, None] * np.column_stack([np.cos(direction), np.sin(direction)])
    foot = np.vstack([np.column_stack([pos, th[seg] + f * turn[seg]]), poses[-1:, :3]])
    foot_s = np.concatenate([s_nodes[seg] + f * arc[seg], s_nodes[-1:]])
    kappa, kappa_s = seg_k, 0.5 * (s_nodes[:-1] + s_nodes[1:])
    if poses.shape[1] >= 4:
        kappa, kappa_s = np.concatenate([kappa, poses[:, 3]]), np.concatenate([kappa_s, s_nodes])
    sparse = chord > MAX_POSE_GAP
    return Trace(foot, foot_s, kappa, kappa_s, s_nodes[:-1][rev], (s_nodes[:-1][side], slip[side]),
                 poses[0, :3].copy(), poses[-1, :3].copy(), float(np.sum(arc)),
                 np.where(np.isfinite(seg_k), seg_k, 0.0)[seg], np.zeros(seg.size),
                 (s_nodes[:-1][sparse], chord[sparse]))


def substeps(path: Any, tr: Trace, k: int, vehicle: Vehicle, motion_tol: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """The step between footprints ``k`` and ``k+1`` of ``tr`` as :data:`_SUBSTEPS` shorter steps: poses
    (n+1, 3) on the plan's motion and the sweep allowance [m] of each short step (n,).

    The hull of two footprints that turn by ``dtheta`` relative to each other also covers a notch the car
    never sweeps (about ``length * |dtheta| / 4`` deep: 1 cm on a tight turn at 0.1 m); shorter steps make it
    16 times shallower while their grown hulls still contain the true sweep, so the test stays conservative.
    """
    n = _SUBSTEPS
    if tr.foot_t is not None:
        t = np.linspace(tr.foot_t[k], tr.foot_t[k + 1], n + 1)
        d1 = path.evaluate(t, 1)
        sub = np.column_stack([path.evaluate(t, 0), np.arctan2(d1[:, 1], d1[:, 0])])
    else:
        ds = tr.foot_s[k + 1] - tr.foot_s[k]
        sub = trace_poses(tr.foot[k: k + 2], max(ds / n, 1e-9), motion_tol).foot
    steps = 1.01 * np.hypot(*np.diff(sub[:, :2], axis=0).T)  # arc lengths: chords plus a margin (arc/chord - 1 < 1e-5)
    return sub, sweep_allowance(vehicle, steps, tr.step_kappa[k], tr.step_dkappa[k])


def _step_collides(path: Any, tr: Trace, k: int, grid: OccupancyGrid, vehicle: Vehicle, motion_tol: float) -> bool:
    """Whether the step between footprints ``k`` and ``k+1`` collides, judged as its :func:`substeps`."""
    sub, grow = substeps(path, tr, k, vehicle, motion_tol)
    return bool(np.any(polygons_collide(grid, sweep_polygons(vehicle, sub, grow))))


def _pose_error(a: np.ndarray, b: Pose) -> tuple[float, float]:
    return math.hypot(a[0] - b.x, a[1] - b.y), abs(float(wrap_angle(float(a[2]) - b.theta)))


def _check_inputs(grid: Any, vehicle: Any, start: Any, goal: Any, tolerances: dict[str, float]) -> None:
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    if not isinstance(vehicle, Vehicle):
        raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
    for name, p in (("start", start), ("goal", goal)):
        if not isinstance(p, Pose):
            raise InputError(f"{name} must be a Pose, got {type(p).__name__}")
    for name, v in tolerances.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0) or (name == "max_spacing" and v <= 0):
            raise InputError(f"{name} must be a finite {'positive' if name == 'max_spacing' else 'non-negative'} number, got {v!r}")


def trace(path: Any, max_spacing: float = 0.1, kappa_max: float = 0.227, motion_tol: float = 0.05) -> Trace:
    """Sample a plan (a BSplinePath or a pose array (M, 3|4)) for judging."""
    if isinstance(path, BSplinePath):
        return trace_spline(path, max_spacing, kappa_max)
    poses = as_float_array(path, "path", shape=None)
    if poses.ndim != 2 or poses.shape[1] not in (3, 4) or poses.shape[0] < 2:
        raise ShapeError(f"a pose-array path must have shape (M >= 2, 3 or 4), got {poses.shape}")
    return trace_poses(poses, max_spacing, motion_tol)


def check_feasible(path: Any, grid: OccupancyGrid, vehicle: Vehicle, start: Pose, goal: Pose, *,
                   max_spacing: float = 0.1, kappa_tol: float = 1e-3, pos_tol: float = 1e-3,
                   heading_tol: float = 1e-3, motion_tol: float = 0.05, clearance: bool = False) -> Feasibility:
    """Judge ``path`` (a BSplinePath or poses (M, 3|4) in the grid's frame) exactly, as docs/design.md §7 says.

    Footprints [at most ``max_spacing`` m apart] and the area swept between consecutive footprints (grown
    convex hulls) against the occupied cells and the map bounds, with the exact polygon test of
    :mod:`nnwarmstart.collision` (touching counts as a collision; python-fcl, tested to agree, gives the
    clearance). ``|kappa| <= vehicle.kappa_max +
    kappa_tol`` [1/m] at every curvature sample and between samples; first pose within ``pos_tol`` [m] /
    ``heading_tol`` [rad] of ``start``, last pose of ``goal``; no reversal. Pose arrays are judged on the
    circular arcs between their poses (see the module docstring): the headings at both ends of every
    segment must fit the arc within ``motion_tol`` [rad] (a car does not slide sideways), and poses more
    than :data:`MAX_POSE_GAP` apart are refused as too sparse to judge. ``clearance=True`` also reports the
    footprints' minimum clearance (exact fcl distances, a few ms more).
    """
    _check_inputs(grid, vehicle, start, goal, {"max_spacing": max_spacing, "kappa_tol": kappa_tol,
                                               "pos_tol": pos_tol, "heading_tol": heading_tol,
                                               "motion_tol": motion_tol})
    tols = dict(max_spacing=max_spacing, kappa_tol=kappa_tol, pos_tol=pos_tol, heading_tol=heading_tol,
                motion_tol=motion_tol, clearance=clearance)
    if isinstance(path, Maneuver):
        return check_maneuver(path, grid, vehicle, start, goal, **tols)
    if not isinstance(path, BSplinePath):
        arr = np.asarray(path)
        if arr.ndim == 2 and arr.shape[1] == 5 and arr.shape[0] >= 2:
            return check_maneuver(Maneuver.from_poses(as_float_array(arr, "path", shape=None), max_spacing),
                                  grid, vehicle, start, goal, **tols)
    tr = trace(path, max_spacing, vehicle.kappa_max, motion_tol)
    reasons: list[str] = []
    fail_s: list[float] = []

    def fail(mask: np.ndarray, s: np.ndarray, what: str) -> None:
        if np.any(mask):
            k = int(np.argmax(mask))
            unit = "footprints" if mask.size == tr.foot.shape[0] else "swept areas"
            reasons.append(f"{what} at s = {s[k]:.2f} m ({int(np.sum(mask))} of {mask.size} {unit})")
            fail_s.append(float(s[k]))

    sparse_s, sparse_gap = tr.sparse
    if sparse_s.size:
        reasons.append(f"too sparse to judge: poses {sparse_gap[0]:.2f} m apart at s = {sparse_s[0]:.2f} m "
                       f"({sparse_s.size} gaps over {MAX_POSE_GAP} m; give poses at most {MAX_POSE_GAP} m apart)")
        fail_s.append(float(sparse_s[0]))
    off = ~polygons_inside(grid, vehicle.corners(tr.foot))
    hit = footprints_collide(grid, vehicle, tr.foot)
    fail(off, tr.foot_s, "off the map")
    fail(hit, tr.foot_s, "collision")
    if tr.foot.shape[0] > 1:
        # the area swept between consecutive footprints (their grown hull), where neither footprint fails
        grow = sweep_allowance(vehicle, np.diff(tr.foot_s), tr.step_kappa, tr.step_dkappa)
        hulls = sweep_polygons(vehicle, tr.foot, grow)
        seg_s = tr.foot_s[:-1]
        fail(~polygons_inside(grid, hulls) & ~off[:-1] & ~off[1:], seg_s, "swept area leaves the map between footprints")
        between = polygons_collide(grid, hulls) & ~hit[:-1] & ~hit[1:]
        for k in np.flatnonzero(between):
            between[k] = _step_collides(path, tr, k, grid, vehicle, motion_tol)
        fail(between, seg_s, "collision between footprints")
    abs_k = np.abs(tr.kappa)
    max_k = float(np.max(abs_k)) if abs_k.size else 0.0
    bad = abs_k > vehicle.kappa_max + kappa_tol
    if np.any(bad):
        worst = int(np.argmax(abs_k))
        first = float(np.min(tr.kappa_s[bad]))
        reasons.append(f"kappa {max_k:.3f} > {vehicle.kappa_max:.3f} at s = {tr.kappa_s[worst]:.2f} m"
                       f" (first violation at s = {first:.2f} m)")
        fail_s.append(first)
    if tr.reversal_s.size:
        reasons.append(f"reverses direction at s = {tr.reversal_s[0]:.2f} m ({tr.reversal_s.size} places)")
        fail_s.append(float(tr.reversal_s[0]))
    side_s, side_dev = tr.sideways
    if side_s.size:
        reasons.append(f"heading differs from the direction of travel by {side_dev[0]:.3f} rad"
                       f" > {motion_tol:.3f} at s = {side_s[0]:.2f} m ({side_s.size} places; the headings at both"
                       f" ends of a segment must fit one circular arc)")
        fail_s.append(float(side_s[0]))
    start_err = _pose_error(tr.first, start)
    if start_err[0] > pos_tol or start_err[1] > heading_tol:
        reasons.append(f"start pose misses the start by {start_err[0]:.3f} m / {start_err[1]:.3f} rad")
        fail_s.append(0.0)
    end_err = _pose_error(tr.last, goal)
    if end_err[0] > pos_tol or end_err[1] > heading_tol:
        reasons.append(f"end pose misses the goal by {end_err[0]:.3f} m / {end_err[1]:.3f} rad")
    min_clear = world_for(grid).min_clearance(tr.foot, vehicle)[0] if clearance else None
    return Feasibility(not reasons, tuple(reasons), min(fail_s) if fail_s else None, tr.length, max_k,
                       int(tr.foot.shape[0]), start_err, end_err, min_clear)


def check_maneuver(maneuver: Maneuver, grid: OccupancyGrid, vehicle: Vehicle, start: Pose, goal: Pose, *,
                   max_spacing: float = 0.1, kappa_tol: float = 1e-3, pos_tol: float = 1e-3,
                   heading_tol: float = 1e-3, motion_tol: float = 0.05, clearance: bool = False) -> Feasibility:
    """Judge a maneuver segment by segment, each in its own direction (module docstring); the verdict's
    figures cover the whole maneuver (``first_failure_s`` along it, in driving order)."""
    _check_inputs(grid, vehicle, start, goal, {"max_spacing": max_spacing, "kappa_tol": kappa_tol,
                                               "pos_tol": pos_tol, "heading_tol": heading_tol,
                                               "motion_tol": motion_tol})
    if not isinstance(maneuver, Maneuver):
        raise InputError(f"maneuver must be a Maneuver, got {type(maneuver).__name__}")
    reasons: list[str] = []
    fail_s: list[float] = []
    offset, max_k, n_foot, clear = 0.0, 0.0, 0, math.inf
    segs = maneuver.segments
    for i, seg in enumerate(segs):
        first, last = Pose(*(float(v) for v in seg.first)), Pose(*(float(v) for v in seg.last))
        a, b = (first, last) if seg.direction > 0 else (last, first)
        f = check_feasible(seg.forward_path(), grid, vehicle, a, b, max_spacing=max_spacing, kappa_tol=kappa_tol,
                           pos_tol=pos_tol, heading_tol=heading_tol, motion_tol=motion_tol, clearance=clearance)
        name = f"segment {i} ({'forward' if seg.direction > 0 else 'reverse'})"
        reasons.extend(f"{name}: {r}" for r in f.reasons)
        if f.first_failure_s is not None:
            fail_s.append(offset + (f.first_failure_s if seg.direction > 0 else f.length - f.first_failure_s))
        elif not f.ok:
            fail_s.append(offset)
        if i + 1 < len(segs):
            nxt = segs[i + 1].first
            gap = (math.hypot(seg.last[0] - nxt[0], seg.last[1] - nxt[1]), abs(float(wrap_angle(float(seg.last[2] - nxt[2])))))
            if gap[0] > pos_tol or gap[1] > heading_tol:
                reasons.append(f"cusp {i}: segments {i} and {i + 1} do not meet ({gap[0]:.3f} m / {gap[1]:.3f} rad apart)")
                fail_s.append(offset + f.length)
        offset += f.length
        max_k = max(max_k, f.max_abs_kappa)
        n_foot += f.n_footprints
        if f.min_clearance is not None:
            clear = min(clear, f.min_clearance)
    start_err = _pose_error(segs[0].first, start)
    if start_err[0] > pos_tol or start_err[1] > heading_tol:
        reasons.append(f"start pose misses the start by {start_err[0]:.3f} m / {start_err[1]:.3f} rad")
        fail_s.append(0.0)
    end_err = _pose_error(segs[-1].last, goal)
    if end_err[0] > pos_tol or end_err[1] > heading_tol:
        reasons.append(f"end pose misses the goal by {end_err[0]:.3f} m / {end_err[1]:.3f} rad")
    return Feasibility(not reasons, tuple(reasons), min(fail_s) if fail_s else None, offset, max_k, n_foot,
                       start_err, end_err, clear if clearance else None)
