"""A maneuver with reversing: segments driven forward or in reverse, joined at cusps (docs/design.md §15).

A :class:`Segment` is one stretch driven in one direction: a :class:`~nnwarmstart.bspline.BSplinePath`
or a pose array ``(K, 3|4)`` (x, y, theta[, kappa]) in driving order, with ``direction`` +1 (forward) or
-1 (reverse). A reverse segment's headings are the car's headings (the car points away from its
motion), so driven backwards in time it is an ordinary forward path: that is how the checker judges it.
A :class:`Maneuver` is the segments in driving order; consecutive segments meet at cusps, where position
and heading are continuous and the speed is zero (the curvature may jump). ``Maneuver.poses`` is the
whole maneuver dense (<= ``spacing`` apart) in driving order with a direction column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union

import numpy as np

from .bspline import BSplinePath
from .errors import InputError, ShapeError, as_float_array

Geometry = Union[BSplinePath, np.ndarray]


#: The sample counts of a segment's poses are multiples of this, so that few basis matrices are cached.
SAMPLE_STEP = 32


def _spline_poses(path: BSplinePath, spacing: float) -> np.ndarray:
    """Poses (x, y, theta, kappa) of a spline at uniform parameters, neighbours at most ``spacing`` [m] apart.
    The count starts from the length of :data:`SAMPLE_STEP` samples, as ``BSplinePath.sample_dense`` starts
    from the length, and is a multiple of :data:`SAMPLE_STEP`, so the samples come from the cached basis
    matrices (``BSplinePath.sample``) rather than an evaluation of the basis at new parameters (about 10
    times slower)."""
    coarse = path.sample(SAMPLE_STEP)
    m = SAMPLE_STEP * max(1, math.ceil((1.5 * float(coarse.s[-1]) / spacing + 2.0) / SAMPLE_STEP))
    while True:
        smp = path.sample(m)
        if np.all(np.diff(smp.s) <= spacing):
            return np.column_stack([smp.poses[:, :3], smp.kappa])
        m *= 2


def _spline_end(path: BSplinePath, at_start: bool) -> np.ndarray:
    """The pose (x, y, theta) at the start or the end of a clamped spline, from its end control points (its
    ends interpolate them, tangent to the first and last legs); sampled where a leg has no length."""
    cp = path.control_points
    p, q = (cp[0], cp[1]) if at_start else (cp[-2], cp[-1])
    if np.hypot(*(q - p)) <= 1e-12:
        return path.sample_at([path.knots[0] if at_start else path.knots[-1]]).poses[0, :3]
    return np.array([*(p if at_start else q), math.atan2(q[1] - p[1], q[0] - p[0])])


@dataclass(frozen=True, eq=False)
class Segment:
    """One stretch of a maneuver driven in one ``direction`` (+1 forward, -1 reverse).

    ``path``: a BSplinePath whose parameter runs in driving order, or poses ``(K >= 2, 3|4)`` (x, y, theta
    [m, rad], optional kappa [1/m], the steering curvature) in driving order. For a reverse segment a
    BSplinePath is stored time-reversed (from the segment's end to its start, a forward curve), since a
    spline's own heading is its tangent: ``forward_path`` gives what the checker judges either way."""

    path: Geometry
    direction: int

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise InputError(f"Segment.direction must be +1 or -1, got {self.direction!r}")
        if not isinstance(self.path, BSplinePath):
            arr = as_float_array(self.path, "Segment.path", shape=None)
            if arr.ndim != 2 or arr.shape[1] not in (3, 4) or arr.shape[0] < 2:
                raise ShapeError(f"a segment's poses must have shape (K >= 2, 3 or 4), got {arr.shape}")
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, "path", arr)

    def poses(self, spacing: float = 0.1) -> np.ndarray:
        """Poses (K, 4) x, y, theta, kappa in driving order, at most ``spacing`` apart for splines."""
        if isinstance(self.path, BSplinePath):
            p = _spline_poses(self.path, spacing)
            return p[::-1].copy() if self.direction < 0 else p
        p = self.path
        return p if p.shape[1] == 4 else np.column_stack([p, np.zeros(p.shape[0])])

    def forward_path(self) -> Geometry:
        """The geometry as a forward path: reverse pose arrays backwards in time (x, y, theta only)."""
        if isinstance(self.path, BSplinePath):
            return self.path
        return self.path[::-1, :3].copy() if self.direction < 0 else self.path

    @property
    def first(self) -> np.ndarray:
        """The first pose (x, y, theta) in driving order."""
        if isinstance(self.path, BSplinePath):
            return _spline_end(self.path, self.direction > 0)
        return self.poses()[0, :3]

    @property
    def last(self) -> np.ndarray:
        """The last pose (x, y, theta) in driving order."""
        if isinstance(self.path, BSplinePath):
            return _spline_end(self.path, self.direction < 0)
        return self.poses()[-1, :3]

    @property
    def length(self) -> float:
        p = self.poses()
        return float(np.sum(np.hypot(*np.diff(p[:, :2], axis=0).T)))


@dataclass(frozen=True, eq=False)
class Maneuver:
    """Segments in driving order; ``cusps`` = len(segments) - 1. ``poses`` (M, 5): x, y, theta, kappa,
    direction, in driving order, at most ``spacing`` [m] apart; a cusp pose appears once, with the
    direction of the segment that leaves it."""

    segments: tuple[Segment, ...]
    spacing: float = 0.1
    _poses: np.ndarray | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        if not segs or not all(isinstance(s, Segment) for s in segs):
            raise InputError("a Maneuver needs at least one Segment")
        object.__setattr__(self, "segments", segs)

    def _dense(self) -> np.ndarray:
        """The dense poses, built on first use (sampling spline segments densely costs milliseconds, which a
        maneuver that is only refined or checked segment by segment never needs)."""
        segs = self.segments
        rows = []
        for i, s in enumerate(segs):
            p = s.poses(self.spacing)
            if i < len(segs) - 1:
                p = p[:-1]
            rows.append(np.column_stack([p, np.full(p.shape[0], float(s.direction))]))
        poses = np.vstack(rows)
        poses.setflags(write=False)
        object.__setattr__(self, "_poses", poses)  # the same values whichever thread builds them first
        return poses

    @classmethod
    def from_poses(cls, poses: object, spacing: float = 0.1) -> "Maneuver":
        """Split poses (M, 5) x, y, theta, kappa, direction (driving order) into pose-array segments at the
        rows where the direction changes (the row before the change ends a segment and starts the next)."""
        arr = as_float_array(poses, "poses", shape=None)
        if arr.ndim != 2 or arr.shape[1] != 5 or arr.shape[0] < 2:
            raise ShapeError(f"maneuver poses must have shape (M >= 2, 5), got {arr.shape}")
        d = np.where(arr[:, 4] >= 0, 1, -1)
        # the direction of row i is that of the motion from row i to i + 1; the last row has none of its own
        d[-1] = d[-2]
        change = np.flatnonzero(d[1:-1] != d[:-2]) + 1
        bounds = [0, *change.tolist(), arr.shape[0] - 1]
        segs = [Segment(arr[a:b + 1, :4], int(d[a])) for a, b in zip(bounds[:-1], bounds[1:])]
        return cls(tuple(segs), spacing)

    @property
    def poses(self) -> np.ndarray:
        return self._dense() if self._poses is None else self._poses

    @property
    def directions(self) -> tuple[int, ...]:
        return tuple(s.direction for s in self.segments)

    @property
    def cusps(self) -> int:
        return len(self.segments) - 1

    @property
    def length(self) -> float:
        return float(sum(s.length for s in self.segments))

    @property
    def reverse_length(self) -> float:
        return float(sum(s.length for s in self.segments if s.direction < 0))


def pose_metrics(poses: np.ndarray) -> tuple[int, float]:
    """Cusps and reverse length [m] of poses (M, >= 3) in driving order, with a direction column (the
    fifth) when there is one; plans without it are forward (0 cusps, 0 m)."""
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 5 or p.shape[0] < 2:
        return 0, 0.0
    d = np.where(p[:-1, 4] >= 0, 1, -1)
    step = np.hypot(*np.diff(p[:, :2], axis=0).T)
    return int(np.sum(d[1:] != d[:-1])), float(math.fsum(step[d < 0]))
