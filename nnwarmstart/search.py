"""Classical fallback search: an exact-footprint, forward-only hybrid-A* lattice search (docs/design.md §12).

What it does
    :func:`search_path` finds a forward path for the car's rectangle from ``start`` to ``goal`` on the
    user's grid, in the grid's own frame and resolution, within a CPU-time budget. It returns a
    :class:`SearchResult` with status ``found``, ``no_path`` or ``time_limit``. ``no_path`` means
    that within the search region (the crop below) either the 2-D reachability proves the goal
    unreachable, or the lattice was exhausted at every resolution tried (``refinements``): the
    latter is not a proof, as hybrid A* is only resolution-complete. A found path is a chain of
    circular arcs and straights sampled at most ``output_spacing`` (0.1 m) apart, first row the
    start, last row exactly the goal; its curvature jumps where pieces meet, so it is G1 and
    ``g1`` says so. :func:`optimizer.search_seed.search_seed` turns it into a B-spline seed for
    the refiner.

Search
    Hybrid A* over (x, y, theta): states keep continuous poses; duplicates are detected on cells of
    ``cell_size`` metres and ``heading_bins`` headings. Motion primitives are forward arcs of
    ``n_curvatures`` curvatures evenly spaced in [-kappa_max, kappa_max] (0 included), of arc length
    ``step`` (default 2.5 x ``cell_size``, so each leaves its cell). Cost: length, plus a small
    penalty on |kappa| and on curvature changes (smoother seeds; the start's curvature counts).
    Heuristic: the larger of the obstacle-free forward Dubins distance (radius 1 / kappa_max) and an
    obstacle-aware 2-D Dijkstra distance from the goal on cells of ``heuristic_cell`` metres, weighted
    by ``heuristic_weight``. A cell is blocked for the 2-D search only if no rear-axle position in it
    can be valid (an occupied cell lies within ``min(rear_overhang, width/2)`` of every point of it),
    so 2-D unreachability is a sound proof, and states it declares unreachable are pruned. The goal
    is reached by an analytic Dubins shot, tried from every expanded state within ``shot_distance``
    of the goal and from every ``shot_every``-th other: the ``shot_words`` shortest Dubins words for
    each turning radius of ``shot_radii``, skipping loops, checked like primitives. An exhausted
    lattice is searched again with half the cell and twice the headings (``refinements`` times).

Collision test (exact rectangle, not a disc cover)
    The car's rectangle grown by ``margin`` on every side is tested exactly against the cells
    (touching the grown rectangle counts as collision, so touching the real one does too; leaving
    the map counts as collision). It works on a crop of the grid around start and goal
    (``crop_margin`` metres beyond both footprints, by default 1 / kappa_max + the car's length,
    clipped to the map): nothing scans the whole map, and the crop's border counts as the map's
    edge. A summed-area table of the crop's occupancy (and per-row prefix sums) answers, for a batch
    of rectangles, cheapest first and each step exact: off the crop (collision); no occupied cell in
    the bounding box (free); one of 36 probe points strictly inside on an occupied cell (collision);
    no occupied cell in the bounding boxes of four pieces along the car (free); otherwise row by row,
    where the rectangle's extent in each row of cells is an interval (the intersection of its two
    strips) and the row's occupied count over it is two look-ups. The verdicts equal
    ``OccupancyGrid.rectangle_collides`` (separating axes; tested on 3,000 random poses), at 4-8 us
    per rectangle in batches against 35-57 us per call (measured here under load); the search makes
    about 10^5 such tests per second of budget. A signed distance field is not used: on a 0.05 m
    crop of 600 x 600 cells ``OccupancyGrid.sdf`` alone costs 58 ms, more than half a 100 ms budget,
    while the tables cost about 2 ms.

Between checks
    Motions are checked at arc-length spacing ``ds = 2 margin / f``, where ``f = max over the body's
    corners and |kappa| <= kappa_max of sqrt((1 - kappa y)^2 + (kappa x)^2)`` (1.42 for the paper's
    car) bounds how far any point of the body moves per metre of rear-axle travel. Every point of
    the body between two checks is within ``f ds / 2 = margin`` of where it is at one of them, so
    the swept area of the real rectangle lies in the union of the grown rectangles that were
    checked: the continuous motion is collision-free, not just the samples (default margin 0.03 m,
    ds = 0.042 m; the returned poses, 0.1 m apart, deviate from the arcs by less than 0.3 mm when
    interpolated linearly, as the evaluator does).

Budget
    ``budget_ms`` of CPU time of the calling thread (``time.thread_time``: other threads and
    processes do not count), checked at every expansion and before every Dubins word; the crop and
    the heuristic's set-up (a few ms) count too but are not interrupted.

Why hybrid A* and not OMPL BIT* (``python benchmarks/bench_search.py --n 200 --methods hybrid-astar
bitstar bitstar-fcl --refine``; 2-core machine shared with other jobs, load average 10-13, so the
figures are under load; CPU-time budgets)
    Same problems, same crop, same exact rectangle test (BIT* calls it from a Python validity
    callback; OMPL's Dubins space with radius 1 / kappa_max, first solution, fixed seed). First 200
    scenarios of the test split, 100 ms: this search finds 100 % (all exact-feasible by
    ``eval.check_feasible``), median 7.9 ms, p95 28 ms; BIT* 60 % (median of all 76 ms); the
    evaluator's BIT* baseline (python-fcl, whole map, no growth, wall-clock limit) 75 % under this
    load. A wall with one opening 0.2 m per side wider than the car, at 0.2 / 0.1 / 0.05 m cells:
    found in 80-90 ms (BIT*: 0.9 s, fcl BIT*: 0.45 s); 12 variants of that wall (wall and opening
    moved): 4 / 9 / 10 of 12 within 100 / 300 / 1000 ms (BIT* 0 / 1 / 5, fcl BIT* 1 / 3 / 9). A
    0.05 m world with a 37 deg start heading: 16 ms (BIT*: 240 ms). A closed room: ``no_path`` in
    2-3 ms (BIT* can only time out). BIT*'s paths use only +-kappa_max arcs; the lattice's
    intermediate curvatures and its curvature penalty give gentler seeds. Fitted by
    ``optimizer.search_seed.search_seed`` and refined by the default ``Refiner``, 199 of the 200
    search paths were solved, 198 exact-feasible. Weak spot: in front of a narrow opening the
    states fill a heuristic valley (the 2-D heuristic ignores heading); that is what the 80 ms
    there are spent on.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .collision import scan_rows
from .errors import InputError, PoseError, check_finite_scalar
from .footprint import Vehicle
from .geometry import Pose, wrap_angle
from .grid import OccupancyGrid

STATUSES = ("found", "no_path", "time_limit")

_TWO_PI = 2.0 * math.pi
#: Dubins words: curvature signs (+1 left, 0 straight, -1 right) of their three pieces.
DUBINS_WORDS: tuple[tuple[int, int, int], ...] = ((1, 0, 1), (-1, 0, -1), (1, 0, -1), (-1, 0, 1), (-1, 1, -1), (1, -1, 1))


@dataclass(frozen=True)
class SearchConfig:
    """Settings of :func:`search_path`; lengths in metres.

    ``margin``: growth of the footprint rectangle on every side, which also bounds the motion between
    checks (module docstring); ``cell_size`` / ``heading_bins``: duplicate-detection cells;
    ``n_curvatures``: primitive curvatures evenly spaced in [-kappa_max, kappa_max] (odd, so 0 is one
    of them); ``step``: primitive arc length (default 2.5 ``cell_size``); ``heuristic_weight``: weight
    of the heuristic (> 1 trades optimality for speed); ``heuristic_cell``: cell of the 2-D Dijkstra
    heuristic; ``crop_margin``: how far beyond the start and goal footprints the search may go
    (default 1 / kappa_max + the car's length); ``curvature_cost``: extra cost per metre at |kappa| =
    kappa_max, as a fraction of the length; ``steer_change_cost``: cost [m] of a curvature change of
    kappa_max between consecutive pieces; ``shot_distance`` / ``shot_every``: when to try the
    analytic Dubins shot; ``shot_words``: how many Dubins words (shortest first) a shot tries for each
    turning radius of ``shot_radii`` (multiples >= 1 of 1 / kappa_max: wider turns thread passages
    that the tightest Dubins curves cut across); ``output_spacing``: largest distance between
    returned poses; ``refinements``: how many times an exhausted lattice is searched again with half
    the cell size and twice the headings while budget remains. Defaults chosen on the test split and
    the narrow-opening problems of ``benchmarks/bench_search.py``.
    """

    margin: float = 0.03
    cell_size: float = 0.4
    heading_bins: int = 36
    n_curvatures: int = 5
    step: float | None = None
    heuristic_weight: float = 1.5
    heuristic_cell: float = 0.4
    crop_margin: float | None = None
    curvature_cost: float = 0.1
    steer_change_cost: float = 0.3
    shot_distance: float = 8.0
    shot_every: int = 8
    shot_words: int = 2
    shot_radii: tuple[float, ...] = (1.0, 2.0)
    output_spacing: float = 0.1
    refinements: int = 2

    def __post_init__(self) -> None:
        for name in ("margin", "cell_size", "heuristic_weight", "heuristic_cell", "curvature_cost",
                     "steer_change_cost", "shot_distance", "output_spacing"):
            v = check_finite_scalar(getattr(self, name), f"SearchConfig.{name}")
            if v < 0 or (v == 0 and name in ("margin", "cell_size", "heuristic_cell", "output_spacing")):
                raise InputError(f"SearchConfig.{name} must be positive, got {v}")
            object.__setattr__(self, name, v)
        if self.heuristic_weight < 1.0:
            raise InputError(f"SearchConfig.heuristic_weight must be >= 1, got {self.heuristic_weight}")
        for name in ("step", "crop_margin"):
            v = getattr(self, name)
            if v is not None:
                v = check_finite_scalar(v, f"SearchConfig.{name}")
                if v <= 0:
                    raise InputError(f"SearchConfig.{name} must be positive, got {v}")
                object.__setattr__(self, name, v)
        for name, low in (("heading_bins", 8), ("n_curvatures", 3), ("shot_every", 1), ("shot_words", 1),
                          ("refinements", 0)):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < low:
                raise InputError(f"SearchConfig.{name} must be an integer >= {low}, got {v!r}")
        radii = tuple(check_finite_scalar(r, "SearchConfig.shot_radii") for r in self.shot_radii)
        if not radii or min(radii) < 1.0:
            raise InputError(f"SearchConfig.shot_radii must be multipliers >= 1 of 1 / kappa_max, got {self.shot_radii!r}")
        object.__setattr__(self, "shot_radii", radii)
        if self.n_curvatures % 2 == 0:
            raise InputError(f"SearchConfig.n_curvatures must be odd (0 among them), got {self.n_curvatures}")

    @property
    def step_length(self) -> float:
        """Primitive arc length [m]."""
        return 2.5 * self.cell_size if self.step is None else float(self.step)


@dataclass(frozen=True, eq=False)
class SearchResult:
    """Outcome of :func:`search_path`, never raised.

    ``poses`` (M, 4): x, y, theta, kappa [m, rad, 1/m] in the grid's frame, at most
    ``output_spacing`` apart along the path, first row the start pose, last row exactly the goal;
    ``kappa`` is the curvature of the piece that follows each pose (empty (0, 4) unless found);
    ``status``: ``found``, ``no_path`` or ``time_limit``; ``expansions``: states expanded;
    ``time_ms``: CPU time of the call [ms]; ``g1``: True when the curvature jumps somewhere along the
    path (between pieces, or at the start against ``start.kappa``), i.e. it is G1 but not G2;
    ``length`` [m]: arc length (0 unless found).
    """

    poses: np.ndarray
    status: str
    expansions: int
    time_ms: float
    g1: bool
    length: float

    @property
    def found(self) -> bool:
        return self.status == "found"


# ---------------------------------------------------------------------- exact rectangle test
def _clamp(a: np.ndarray, lo: object, hi: object) -> np.ndarray:
    """``np.clip`` without its per-call overhead (the search calls it on small arrays thousands of times)."""
    return np.minimum(np.maximum(a, lo), hi)


class CellTable:
    """A crop of an occupancy grid with its summed-area table, for exact batched rectangle tests.

    ``collides(corners)`` takes rectangles ``(K, 4, 2)`` [m] (corners in order around each) and says
    which overlap the interior of an occupied cell or leave the crop (the crop's border counts as
    the map's edge).
    """

    def __init__(self, occupied: np.ndarray, resolution: float, origin: tuple[float, float]) -> None:
        occ = np.asarray(occupied, dtype=bool)
        self.height, self.width = occ.shape
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        row_sums = np.zeros((self.height, self.width + 1), dtype=np.int32)
        np.cumsum(occ, axis=1, dtype=np.int32, out=row_sums[:, 1:])
        table = np.zeros((self.height + 1, self.width + 1), dtype=np.int32)
        np.cumsum(row_sums, axis=0, out=table[1:])
        self.table, self.row_sums, self.occupied = table, row_sums, occ

    @classmethod
    def crop(cls, grid: OccupancyGrid, xmin: float, xmax: float, ymin: float, ymax: float) -> "CellTable":
        """The cells of ``grid`` that overlap the box [m], clipped to the grid."""
        r, (ox, oy) = grid.resolution, grid.origin
        j0 = max(int(math.floor((xmin - ox) / r)), 0)
        j1 = min(int(math.ceil((xmax - ox) / r)), grid.width)
        i0 = max(int(math.floor((ymin - oy) / r)), 0)
        i1 = min(int(math.ceil((ymax - oy) / r)), grid.height)
        if j1 - j0 < 1 or i1 - i0 < 1:
            raise PoseError("the search region does not overlap the grid")
        return cls(grid.occupied[i0:i1, j0:j1], r, (ox + j0 * r, oy + i0 * r))

    def count(self, i0: np.ndarray, i1: np.ndarray, j0: np.ndarray, j1: np.ndarray) -> np.ndarray:
        """Occupied cells in rows [i0, i1) and columns [j0, j1) (clipped index arrays)."""
        t = self.table
        return t[i1, j1] - t[i0, j1] - t[i1, j0] + t[i0, j0]

    def collides(self, corners: np.ndarray) -> np.ndarray:
        """(K,) bool for rectangles (K, 4, 2): any occupied-cell interior overlapped, or outside the crop."""
        u = (corners[..., 0] - self.origin[0]) / self.resolution
        v = (corners[..., 1] - self.origin[1]) / self.resolution
        umin, umax, vmin, vmax = u.min(1), u.max(1), v.min(1), v.max(1)
        hit = (umin < 0.0) | (vmin < 0.0) | (umax > self.width) | (vmax > self.height)
        todo = np.nonzero(~hit)[0]
        if todo.size:
            todo = todo[self._box_busy(umin[todo], umax[todo], vmin[todo], vmax[todo])]
        if todo.size:
            hit[todo] = self.rows_collide(u[todo], v[todo])
        return hit

    def _box_busy(self, umin: np.ndarray, umax: np.ndarray, vmin: np.ndarray, vmax: np.ndarray) -> np.ndarray:
        """Whether any occupied cell overlaps each open axis-aligned box (cell units)."""
        i0 = _clamp(np.floor(vmin), 0, self.height).astype(np.int64)
        i1 = _clamp(np.ceil(vmax), 0, self.height).astype(np.int64)
        j0 = _clamp(np.floor(umin), 0, self.width).astype(np.int64)
        j1 = _clamp(np.ceil(umax), 0, self.width).astype(np.int64)
        i1, j1 = np.maximum(i1, i0), np.maximum(j1, j0)
        return self.count(i0, i1, j0, j1) > 0

    def rows_collide(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Exact test of rectangles inside the crop, corners (K, 4) in cell units ``u, v``: the core's
        scanline (:func:`nnwarmstart.collision.scan_rows`) on this crop's row prefix counts."""
        return scan_rows(self.row_sums, u, v)


def inflated_body(vehicle: Vehicle, margin: float) -> np.ndarray:
    """Body-frame corners (4, 2) of the footprint grown by ``margin`` [m] on every side."""
    w = vehicle.width / 2.0 + margin
    return np.array([[vehicle.front + margin, w], [vehicle.front + margin, -w],
                     [-vehicle.rear - margin, -w], [-vehicle.rear - margin, w]])


def _shortcut_points(body: np.ndarray, n_long: int = 9, n_wide: int = 4,
                     n_pieces: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame probe points strictly inside the rectangle ``body`` (4, 2), and the corners of
    ``n_pieces`` rectangles that split it along its length (flattened, (4 n_pieces, 2))."""
    x0, x1 = body[2, 0], body[0, 0]
    y0, y1 = body[1, 1], body[0, 1]
    xs = x0 + (x1 - x0) * (np.arange(n_long) + 0.5) / n_long
    ys = y0 + (y1 - y0) * (np.arange(n_wide) + 0.5) / n_wide
    probes = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    cuts = np.linspace(x0, x1, n_pieces + 1)
    pieces = np.concatenate([[[b, y1], [b, y0], [a, y0], [a, y1]] for a, b in zip(cuts[:-1], cuts[1:])])
    return probes, pieces


def motion_factor(vehicle: Vehicle) -> float:
    """Largest speed of a body point per unit speed of the rear axle over |kappa| <= kappa_max: the
    factor ``f`` of the between-checks bound (module docstring)."""
    k = vehicle.kappa_max
    return max(math.hypot(1.0 - s * k * y, s * k * x) for x, y in vehicle.body_corners() for s in (-1.0, 1.0))


def check_spacing(vehicle: Vehicle, margin: float) -> float:
    """Arc-length spacing [m] of collision checks that keeps the swept footprint within ``margin``."""
    return 2.0 * margin / motion_factor(vehicle)


# ---------------------------------------------------------------------- arcs and Dubins curves
def arc_poses(x: np.ndarray, y: np.ndarray, theta: np.ndarray, kappa: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses (..., 3) after arc length ``s`` along circles of curvature ``kappa`` from (x, y, theta);
    all inputs broadcast."""
    th1 = theta + kappa * s
    small = np.abs(kappa * s) < 1e-9
    ks = np.where(small, 1.0, kappa)
    dx = np.where(small, s * np.cos(theta + 0.5 * kappa * s), (np.sin(th1) - np.sin(theta)) / ks)
    dy = np.where(small, s * np.sin(theta + 0.5 * kappa * s), (np.cos(theta) - np.cos(th1)) / ks)
    return np.stack(np.broadcast_arrays(x + dx, y + dy, th1), -1)


def _dubins_word_lengths(x0: float, y0: float, th0: float, x1: float, y1: float, th1: float,
                         rho: float) -> list[tuple[float, float, float] | None]:
    """Piece lengths [m] of the six Dubins words of :data:`DUBINS_WORDS` (None where a word does not
    exist), in plain floats: the search calls this for a handful of poses at a time, where numpy's
    per-call overhead would dominate."""
    dx, dy = x1 - x0, y1 - y0
    d = math.hypot(dx, dy) / rho
    phi = math.atan2(dy, dx)
    a, b = (th0 - phi) % _TWO_PI, (th1 - phi) % _TWO_PI
    sa, sb, ca, cb, cab = math.sin(a), math.sin(b), math.cos(a), math.cos(b), math.cos(a - b)
    out: list[tuple[float, float, float] | None] = [None] * 6
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)  # LSL
    if p2 >= 0:
        t1 = math.atan2(cb - ca, d + sa - sb)
        out[0] = ((t1 - a) % _TWO_PI, math.sqrt(p2), (b - t1) % _TWO_PI)
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)  # RSR
    if p2 >= 0:
        t1 = math.atan2(ca - cb, d - sa + sb)
        out[1] = ((a - t1) % _TWO_PI, math.sqrt(p2), (t1 - b) % _TWO_PI)
    p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)  # LSR
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out[2] = ((t2 - a) % _TWO_PI, p, (t2 - b) % _TWO_PI)
    p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)  # RSL
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out[3] = ((a - t2) % _TWO_PI, p, (b - t2) % _TWO_PI)
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0  # RLR
    if abs(c) <= 1.0:
        p = (_TWO_PI - math.acos(c)) % _TWO_PI
        t = (a - math.atan2(ca - cb, d - sa + sb) + p / 2.0) % _TWO_PI
        out[4] = (t, p, (a - b - t + p) % _TWO_PI)
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0  # LRL
    if abs(c) <= 1.0:
        p = (_TWO_PI - math.acos(c)) % _TWO_PI
        t = (-a - math.atan2(ca - cb, d + sa - sb) + p / 2.0) % _TWO_PI
        out[5] = (t, p, (b - a - t + p) % _TWO_PI)
    return [None if w is None else (w[0] * rho, w[1] * rho, w[2] * rho) for w in out]


def dubins_words(q0: np.ndarray, q1: np.ndarray, rho: float) -> np.ndarray:
    """Lengths (n, 6, 3) [m] of the three pieces of every Dubins word of :data:`DUBINS_WORDS` from
    poses ``q0`` (n, 3) to ``q1`` (3,) with turning radius ``rho``; NaN where a word does not exist."""
    x1, y1, th1 = (float(v) for v in q1)
    out = np.full((q0.shape[0], 6, 3), np.nan)
    for i, (x0, y0, th0) in enumerate(np.asarray(q0, dtype=np.float64)[:, :3].tolist()):
        for w, lengths in enumerate(_dubins_word_lengths(x0, y0, th0, x1, y1, th1, rho)):
            if lengths is not None:
                out[i, w] = lengths
    return out


def dubins_distance(q0: np.ndarray, q1: np.ndarray, rho: float) -> np.ndarray:
    """Length (n,) [m] of the shortest forward Dubins path from each pose of ``q0`` (n, 3) to ``q1``."""
    x1, y1, th1 = (float(v) for v in q1)
    return np.array([min(sum(w) for w in _dubins_word_lengths(x0, y0, th0, x1, y1, th1, rho) if w is not None)
                     for x0, y0, th0 in np.asarray(q0, dtype=np.float64)[:, :3].tolist()])


def _pieces_poses(pieces: list[tuple[float, float, float, float, float]], spacing: float) -> np.ndarray:
    """Sample pieces (x, y, theta, kappa, length) at most ``spacing`` apart: rows x, y, theta, kappa;
    each piece's end is the next piece's start; the last row is the end of the last piece."""
    rows = []
    for x, y, th, k, length in pieces:
        n = max(int(math.ceil(length / spacing - 1e-9)), 1)
        s = length * np.arange(n) / n
        p = arc_poses(np.float64(x), np.float64(y), np.float64(th), np.float64(k), s)
        rows.append(np.column_stack([p, np.full(n, k)]))
    x, y, th, k, length = pieces[-1]
    end = arc_poses(np.float64(x), np.float64(y), np.float64(th), np.float64(k), np.float64(length))
    rows.append(np.array([[end[0], end[1], end[2], k]]))
    return np.vstack(rows)


def _dubins_pieces(q0: np.ndarray, word: tuple[int, int, int], lengths: np.ndarray,
                   kappa_max: float) -> list[tuple[float, float, float, float, float]]:
    pieces = []
    x, y, th = (float(v) for v in q0)
    for sign, length in zip(word, lengths):
        if length <= 1e-9:
            continue
        k = sign * kappa_max
        pieces.append((x, y, th, k, float(length)))
        x, y, th = (float(v) for v in arc_poses(np.float64(x), np.float64(y), np.float64(th), np.float64(k),
                                                 np.float64(length)))
    return pieces


# ---------------------------------------------------------------------- 2-D heuristic
class _Heuristic2D:
    """Obstacle-aware distance [m] to the goal on coarse cells (Dijkstra, 8-connected); ``inf`` where
    the rear axle provably cannot go on to the goal."""

    def __init__(self, table: CellTable, goal: Pose, cell: float, clearance: float) -> None:
        r = table.resolution
        f = max(int(round(cell / r)), 1)
        self.cell = f * r
        self.origin = table.origin
        hc, wc = -(-table.height // f), -(-table.width // f)
        self.shape = (hc, wc)
        # blocked: an occupied cell overlaps the square of half side h - cell/2 around the coarse centre,
        # h = clearance / sqrt(2): then it lies within `clearance` of every point of the coarse cell.
        half = clearance / math.sqrt(2.0) - 0.5 * self.cell
        ci, cj = np.meshgrid(np.arange(hc), np.arange(wc), indexing="ij")
        if half > 0:
            mid_u, mid_v = (cj + 0.5) * f, (ci + 0.5) * f
            hu = half / r
            j0 = _clamp(np.floor(mid_u - hu), 0, table.width).astype(np.int64)
            j1 = _clamp(np.ceil(mid_u + hu), 0, table.width).astype(np.int64)
            i0 = _clamp(np.floor(mid_v - hu), 0, table.height).astype(np.int64)
            i1 = _clamp(np.ceil(mid_v + hu), 0, table.height).astype(np.int64)
            blocked = (j1 > j0) & (i1 > i0) & (table.count(i0, np.maximum(i1, i0), j0, np.maximum(j1, j0)) > 0)
        else:
            blocked = np.zeros((hc, wc), dtype=bool)
        free = ~blocked
        idx = np.arange(hc * wc).reshape(hc, wc)
        src, dst, wgt = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = idx[0:hc - di, max(-dj, 0):wc - max(dj, 0)]
            b = idx[di:hc, max(dj, 0):wc + min(dj, 0)]
            ok = free.ravel()[a.ravel()] & free.ravel()[b.ravel()]
            src.append(a.ravel()[ok])
            dst.append(b.ravel()[ok])
            wgt.append(np.full(int(ok.sum()), math.hypot(di, dj) * self.cell))
        src_a, dst_a, w_a = np.concatenate(src), np.concatenate(dst), np.concatenate(wgt)
        n = hc * wc
        graph = coo_matrix((w_a, (src_a, dst_a)), shape=(n, n)).tocsr()
        gi, gj = self._cell(np.array([goal.x]), np.array([goal.y]))
        self.dist = dijkstra(graph, directed=False, indices=int(gi[0] * wc + gj[0])).reshape(hc, wc)
        self.slack = math.sqrt(2.0) * self.cell

    def _cell(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        j = _clamp(np.floor((x - self.origin[0]) / self.cell).astype(np.int64), 0, self.shape[1] - 1)
        i = _clamp(np.floor((y - self.origin[1]) / self.cell).astype(np.int64), 0, self.shape[0] - 1)
        return i, j

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        i, j = self._cell(x, y)
        return np.maximum(self.dist[i, j] - self.slack, 0.0)


class FootprintChecker:
    """The exact collision test of the search: ``vehicle``'s rectangle grown by ``margin`` [m] against the
    cells of ``table``; motions checked every ``ds`` metres are collision-free as a whole (module docstring)."""

    def __init__(self, table: CellTable, vehicle: Vehicle, margin: float) -> None:
        self.table, self.vehicle, self.margin = table, vehicle, float(margin)
        self.body = inflated_body(vehicle, self.margin)
        self.ds = check_spacing(vehicle, self.margin)
        self.probe_body, self.piece_body = _shortcut_points(self.body)
        r = table.resolution
        self.body_cells, self.probe_cells, self.piece_cells = self.body / r, self.probe_body / r, self.piece_body / r

    @classmethod
    def around(cls, grid: OccupancyGrid, vehicle: Vehicle, poses: tuple[Pose, ...], margin: float,
               crop_margin: float | None = None) -> "FootprintChecker":
        """A checker on the crop of ``grid`` reaching ``crop_margin`` [m] (default 1 / kappa_max + the car's
        length) beyond the footprints at ``poses``."""
        reach = (1.0 / vehicle.kappa_max + vehicle.length) if crop_margin is None else float(crop_margin)
        ends = np.vstack([vehicle.corners(np.array([p.x, p.y, p.theta])) for p in poses])
        lo, hi = ends.min(0) - reach, ends.max(0) + reach
        return cls(CellTable.crop(grid, lo[0], hi[0], lo[1], hi[1]), vehicle, margin)

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """(K,) bool: the grown footprint at poses (K, 3) collides or leaves the crop (exact).

        Cheapest first: off the crop (collision); no occupied cell in the bounding box (free); a probe
        point strictly inside on an occupied cell (collision); no occupied cell in the bounding boxes
        of four pieces along the car (free); then the exact row test. Works in cell units."""
        tab = self.table
        pu = (poses[:, 0] - tab.origin[0]) / tab.resolution
        pv = (poses[:, 1] - tab.origin[1]) / tab.resolution
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])

        def place(body: np.ndarray, idx: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray]:
            cc, ss = c[idx, None], s[idx, None]
            return pu[idx, None] + cc * body[:, 0] - ss * body[:, 1], pv[idx, None] + ss * body[:, 0] + cc * body[:, 1]

        u, v = place(self.body_cells, slice(None))
        umin, umax, vmin, vmax = u.min(1), u.max(1), v.min(1), v.max(1)
        hit = (umin < 0.0) | (vmin < 0.0) | (umax > tab.width) | (vmax > tab.height)
        todo = np.nonzero(~hit)[0]
        if todo.size:
            todo = todo[tab._box_busy(umin[todo], umax[todo], vmin[todo], vmax[todo])]
        if todo.size:
            qu, qv = place(self.probe_cells, todo)
            qj = np.minimum(qu.astype(np.int64), tab.width - 1)
            qi = np.minimum(qv.astype(np.int64), tab.height - 1)
            occ = tab.occupied[qi, qj].any(1)
            hit[todo[occ]] = True
            todo = todo[~occ]
        if todo.size:
            qu, qv = place(self.piece_cells, todo)
            qu, qv = qu.reshape(todo.size, -1, 4), qv.reshape(todo.size, -1, 4)
            todo = todo[tab._box_busy(qu.min(2), qu.max(2), qv.min(2), qv.max(2)).any(1)]
        if todo.size:
            hit[todo] = tab.rows_collide(u[todo], v[todo])
        return hit


# ---------------------------------------------------------------------- the search
def _as_pose(p: object, name: str) -> Pose:
    if not isinstance(p, Pose):
        raise InputError(f"{name} must be a Pose, got {type(p).__name__}")
    return p


def search_path(grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None,
                budget_ms: float = 100.0, config: SearchConfig | None = None) -> SearchResult:
    """Search a forward path for ``vehicle``'s exact footprint from ``start`` to ``goal`` on ``grid``.

    Poses and result are in the grid's frame. ``budget_ms``: CPU time of the calling thread [ms]
    for the whole call. Bad input (not a grid, pose or vehicle, a non-positive budget, a start or
    goal whose inflated footprint collides or leaves the map) raises a typed
    :mod:`nnwarmstart.errors` error; an unsuccessful search is a result with its status.
    """
    t0 = time.thread_time()
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    start, goal = _as_pose(start, "start"), _as_pose(goal, "goal")
    vehicle = Vehicle() if vehicle is None else vehicle
    if not isinstance(vehicle, Vehicle):
        raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
    cfg = SearchConfig() if config is None else config
    if not isinstance(cfg, SearchConfig):
        raise InputError(f"config must be a SearchConfig, got {type(cfg).__name__}")
    budget = check_finite_scalar(budget_ms, "budget_ms")
    if budget <= 0:
        raise InputError(f"budget_ms must be positive, got {budget}")
    deadline = t0 + budget / 1e3
    return _Search(grid, start, goal, vehicle, cfg, t0, deadline).run()


class _Search:
    def __init__(self, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, cfg: SearchConfig,
                 t0: float, deadline: float) -> None:
        self.start, self.goal, self.vehicle, self.cfg = start, goal, vehicle, cfg
        self.t0, self.deadline = t0, deadline
        self.kmax = vehicle.kappa_max
        self.rho = 1.0 / self.kmax
        self.checker = FootprintChecker.around(grid, vehicle, (start, goal), cfg.margin, cfg.crop_margin)
        self.table, self.ds = self.checker.table, self.checker.ds
        for name, p in (("start", start), ("goal", goal)):
            if self.collides(np.array([[p.x, p.y, p.theta]]))[0]:
                raise PoseError(f"the {name} footprint (inflated by {cfg.margin} m) collides or leaves the map")
        step = cfg.step_length
        self.curvatures = self.kmax * np.linspace(-1.0, 1.0, cfg.n_curvatures)
        n_s = max(int(math.ceil(step / self.ds)), 1)
        s = step * np.arange(1, n_s + 1) / n_s
        # primitive samples in the parent's frame (P, n_s, 3); the last sample is the child
        self.rel = arc_poses(np.float64(0.0), np.float64(0.0), np.float64(0.0), self.curvatures[:, None], s[None, :])
        self.step = step
        self.coarse = np.unique(np.append(np.arange(3, n_s, 4), n_s - 1))
        self.fine = np.setdiff1d(np.arange(n_s), self.coarse)
        self.goal_q = np.array([goal.x, goal.y, goal.theta])

    def collides(self, poses: np.ndarray) -> np.ndarray:
        return self.checker.collides(poses)

    def out_of_time(self) -> bool:
        return time.thread_time() >= self.deadline

    def result(self, status: str, expansions: int, poses: np.ndarray | None = None) -> SearchResult:
        ms = (time.thread_time() - self.t0) * 1e3
        if poses is None:
            return SearchResult(np.empty((0, 4)), status, expansions, ms, False, 0.0)
        poses.setflags(write=False)
        jumps = np.abs(np.diff(np.concatenate([[self.start.kappa], poses[:-1, 3]]))) > 1e-9
        length = float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
        return SearchResult(poses, status, expansions, ms, bool(np.any(jumps)), length)

    def shot(self, q: np.ndarray) -> list[tuple[float, float, float, float, float]] | None:
        """Pieces of a collision-free Dubins path from ``q`` to the goal, or None: for each turning radius
        of ``shot_radii`` (times 1 / kappa_max), the ``shot_words`` shortest words, skipping words with
        an end arc of more than half a turn (loops)."""
        for scale in self.cfg.shot_radii:
            rho = scale * self.rho
            lengths = dubins_words(q[None, :], self.goal_q, rho)[0]
            total = lengths.sum(1)
            for w in np.argsort(np.where(np.isnan(total), np.inf, total))[:self.cfg.shot_words]:
                if not np.isfinite(total[w]) or self.out_of_time():
                    break
                if np.max(lengths[w][[0, 2]]) > math.pi * rho:
                    continue  # a loop: a poor seed, and a wider radius or a later state does better
                pieces = _dubins_pieces(q, DUBINS_WORDS[w], lengths[w], 1.0 / rho)
                if not pieces or self.free_along(_pieces_poses(pieces, self.ds)[1:, :3]):
                    return pieces
        return None

    def free_along(self, samples: np.ndarray, stride: int = 8) -> bool:
        """Whether every pose of ``samples`` (K, 3) is free; every ``stride``-th first (cheap rejection)."""
        coarse = np.zeros(samples.shape[0], dtype=bool)
        coarse[stride - 1::stride] = True
        coarse[-1] = True
        return not (np.any(self.collides(samples[coarse])) or np.any(self.collides(samples[~coarse])))

    def run(self) -> SearchResult:
        cfg = self.cfg
        clearance = min(self.vehicle.rear, self.vehicle.width / 2.0)
        h2d = _Heuristic2D(self.table, self.goal, cfg.heuristic_cell, clearance)
        sq = np.array([self.start.x, self.start.y, self.start.theta])
        h_start = max(float(dubins_distance(sq[None], self.goal_q, self.rho)[0]), float(h2d(sq[:1], sq[1:2])[0]))
        if not math.isfinite(h_start):
            return self.result("no_path", 0)
        expansions = 0
        for level in range(cfg.refinements + 1):
            found, expansions = self.astar(h2d, h_start, cfg.cell_size / 2 ** level, cfg.heading_bins * 2 ** level,
                                           expansions)
            if found is not None:
                return found
        return self.result("no_path", expansions)

    def astar(self, h2d: "_Heuristic2D", h_start: float, cell: float, bins: int,
              expansions: int) -> tuple[SearchResult | None, int]:
        """One hybrid-A* run on duplicate cells of ``cell`` metres and ``bins`` headings: a result (found or
        time limit), or None when its lattice is exhausted; and the expansions counted so far."""
        cfg = self.cfg
        sq = np.array([self.start.x, self.start.y, self.start.theta])
        # node arrays: pose, curvature of the arriving primitive, parent
        xs, ys, ths, ks, parents = [sq[0]], [sq[1]], [sq[2]], [self.start.kappa], [-1]
        self.nodes = (xs, ys, ths, ks, parents)
        gs = [0.0]
        dubins = [float(dubins_distance(sq[None], self.goal_q, self.rho)[0])]
        best: dict[tuple[int, int, int], float] = {}
        closed: set[tuple[int, int, int]] = set()
        heap: list[tuple[float, int]] = [(cfg.heuristic_weight * h_start, 0)]

        def key(x: float, y: float, th: float) -> tuple[int, int, int]:
            return (int(math.floor(x / cell)), int(math.floor(y / cell)),
                    int(math.floor((th % _TWO_PI) / _TWO_PI * bins)) % bins)

        best[key(*sq)] = 0.0
        n_p = self.curvatures.size
        while heap:
            if self.out_of_time():
                return self.result("time_limit", expansions), expansions
            _, n = heapq.heappop(heap)
            kn = key(xs[n], ys[n], ths[n])
            if kn in closed:
                continue
            closed.add(kn)
            expansions += 1
            q = np.array([xs[n], ys[n], ths[n]])
            if dubins[n] <= cfg.shot_distance or expansions % cfg.shot_every == 1:
                hit = self.shot(q)
                if hit is not None:
                    return self.result("found", expansions, self.path(n, hit)), expansions
                if self.out_of_time():
                    return self.result("time_limit", expansions), expansions
            c, s = math.cos(q[2]), math.sin(q[2])
            rel = self.rel
            wx = q[0] + c * rel[..., 0] - s * rel[..., 1]
            wy = q[1] + s * rel[..., 0] + c * rel[..., 1]
            wth = q[2] + rel[..., 2]
            world = np.stack([wx, wy, wth], -1)
            # the primitives' every 4th sample and end first: most colliding primitives fail there cheaply
            coarse = self.coarse
            ok = np.nonzero(~self.collides(world[:, coarse].reshape(-1, 3)).reshape(n_p, -1).any(1))[0]
            if ok.size and coarse.size < world.shape[1]:
                rest = world[ok][:, self.fine]
                ok = ok[~self.collides(rest.reshape(-1, 3)).reshape(ok.size, -1).any(1)]
            if ok.size == 0:
                continue
            child = world[ok, -1]
            child[:, 2] = wrap_angle(child[:, 2])
            h_dub = dubins_distance(child, self.goal_q, self.rho)
            h = np.maximum(h_dub, h2d(child[:, 0], child[:, 1]))
            k_parent = ks[n]
            for m, p in enumerate(ok):
                if not math.isfinite(h[m]):
                    continue
                k = float(self.curvatures[p])
                g = gs[n] + self.step * (1.0 + cfg.curvature_cost * abs(k) / self.kmax) \
                    + cfg.steer_change_cost * abs(k - k_parent) / self.kmax
                kc = key(*child[m])
                if kc in closed or best.get(kc, math.inf) <= g:
                    continue
                best[kc] = g
                xs.append(float(child[m, 0]))
                ys.append(float(child[m, 1]))
                ths.append(float(child[m, 2]))
                ks.append(k)
                parents.append(n)
                gs.append(g)
                dubins.append(float(h_dub[m]))
                heapq.heappush(heap, (g + cfg.heuristic_weight * float(h[m]), len(xs) - 1))
        return None, expansions

    def path(self, n: int, shot: list[tuple[float, float, float, float, float]]) -> np.ndarray:
        """Poses (M, 4) from the start through node ``n``'s primitives and the Dubins shot to the goal."""
        xs, ys, ths, ks, parents = self.nodes
        chain = []
        while parents[n] >= 0:
            chain.append(n)
            n = parents[n]
        pieces: list[tuple[float, float, float, float, float]] = []
        for m in reversed(chain):
            p = parents[m]
            pieces.append((xs[p], ys[p], ths[p], ks[m], self.step))
        pieces += shot
        if not pieces:
            pieces = [(self.start.x, self.start.y, self.start.theta, 0.0, 0.0)]
        poses = _pieces_poses(pieces, self.cfg.output_spacing)
        poses[0, :3] = (self.start.x, self.start.y, self.start.theta)
        poses[-1, :3] = self.goal_q
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses
