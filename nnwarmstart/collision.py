"""The one contact rule between the car and an occupancy grid, and its exact numpy implementation.

Rule (docs/design.md §7): a convex shape (a footprint rectangle, or the area a footprint sweeps
between two poses) *collides* with the grid when its closed set overlaps, touches, or comes within
:data:`CONTACT_TOLERANCE` of the closed square of an occupied cell. Touching is a collision. The
tolerance is a rounding band only: it makes "exactly touching", computed in floating point, a
collision on every code path (implementations may disagree only for distances inside
``[CONTACT_TOLERANCE, 2 * CONTACT_TOLERANCE]``). A shape is *inside the map* when every vertex lies in
the closed rectangle the grid covers (reaching the map's edge is allowed; the map edge is not an
occupied cell).

The planner's start/goal checks (``OccupancyGrid.rectangle_collides``), the scenario generator's checks
and the evaluator's checker (``eval.feasibility``) all apply this rule with this module. The evaluator's
python-fcl world (``eval.collision``: exact clearance distances, the OMPL baselines' validity checks)
applies the same rule to footprint rectangles (its boxes grown by the tolerance), a second implementation
that the tests hold to agree with this one. fcl stays in ``eval`` because it is an evaluation dependency
the core must not need, and the checker's verdicts come from here because one vectorised test of all
footprints and swept hulls is faster than fcl's per-pose calls from Python.

Implementation: the occupied cells are merged into axis-aligned boxes (:func:`merged_boxes`, exactly
their union); a convex polygon given by its vertices collides with a box unless some axis separates
their projections by more than the tolerance. The axes tried are x, y and the normals of every pair of
vertices: a superset of the polygon's hull edges, so the test is exact without building the hull.

A second, crop-first implementation serves the hot path, where every plan brings a fresh crop of the
user's grid and building the merged boxes (a Python pass over every row) would cost more than the test:
:func:`polygons_overlap` is a scanline test of polygons *given in order* against the cells under their
bounding box (for every grid row a polygon spans, its x-range within the row's strip gives a column
range; a row-wise prefix count answers "any occupied cell there"). It counts positive-area overlap, so
callers apply the rule above by growing their polygons by at least the tolerance (the refiner's
verification grows footprints by more: ``optimizer.refine``). ``tests/test_user_grid.py`` holds it to
shapely's exact overlap.
"""

from __future__ import annotations

import math
import threading
import weakref
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError, ShapeError, as_float_array

if TYPE_CHECKING:
    from .footprint import Vehicle
    from .grid import OccupancyGrid

_OUTWARD = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])  # Vehicle.body_corners order

#: Distance [m] at or below which a shape counts as touching an occupied cell (a rounding band).
CONTACT_TOLERANCE = 1e-6


def merged_boxes(occupied: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Rectangles ``(i0, i1, j0, j1)`` (half-open cell ranges) whose union is exactly the occupied cells.

    Runs of occupied cells along each row are stacked with identical runs of the following rows.
    """
    occ = np.asarray(occupied, dtype=bool)
    boxes: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}
    for i in range(occ.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if i < occ.shape[0]:
            row = np.concatenate([[False], occ[i], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(row))
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])}
        for run in list(open_runs):
            if run not in runs:
                boxes.append((open_runs.pop(run), i, run[0], run[1]))
        for run in runs:
            open_runs.setdefault(run, i)
    return boxes


class CellBoxes:
    """The occupied cells of one grid as merged axis-aligned boxes in world coordinates (immutable).

    ``lo``, ``hi`` (B, 2) [m]: lower-left and upper-right corners; ``extent``: the grid's
    ``(xmin, xmax, ymin, ymax)`` [m]. A summed-area table of the occupancy skips, exactly, every shape
    whose bounding box holds no occupied cell. Get it with :func:`cell_boxes` (cached per grid).
    """

    def __init__(self, grid: "OccupancyGrid") -> None:
        r, (ox, oy) = grid.resolution, grid.origin
        boxes = np.array(merged_boxes(grid.occupied), dtype=np.float64).reshape(-1, 4)
        self.lo = np.column_stack([ox + boxes[:, 2] * r, oy + boxes[:, 0] * r])
        self.hi = np.column_stack([ox + boxes[:, 3] * r, oy + boxes[:, 1] * r])
        self.centre, self.half = 0.5 * (self.lo + self.hi), 0.5 * (self.hi - self.lo)
        self.extent = grid.extent
        self.resolution, self.origin = r, (ox, oy)
        self.height, self.width = grid.shape
        sat = np.zeros((grid.height + 1, grid.width + 1), dtype=np.int64)
        sat[1:, 1:] = np.cumsum(np.cumsum(grid.occupied, axis=0), axis=1)
        self.sat = sat

    def near(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Boolean (P,): the boxes ``[lo, hi]`` (P, 2), grown by the tolerance, reach an occupied cell.

        Exact as a filter: a shape inside a box for which this is False cannot touch an occupied cell.
        """
        pad = CONTACT_TOLERANCE + 1e-9
        r, (ox, oy), h, w = self.resolution, self.origin, self.height, self.width
        j0 = np.clip(np.floor((lo[:, 0] - pad - ox) / r), 0, w).astype(np.int64)
        j1 = np.clip(np.floor((hi[:, 0] + pad - ox) / r) + 1, 0, w).astype(np.int64)
        i0 = np.clip(np.floor((lo[:, 1] - pad - oy) / r), 0, h).astype(np.int64)
        i1 = np.clip(np.floor((hi[:, 1] + pad - oy) / r) + 1, 0, h).astype(np.int64)
        s = self.sat
        return (s[i1, j1] - s[i0, j1] - s[i1, j0] + s[i0, j0]) > 0


def is_grid(grid: Any) -> bool:
    """Whether ``grid`` is an :class:`~nnwarmstart.grid.OccupancyGrid`, told by its fields (a 2-D boolean
    ``occupied`` array, ``resolution``, ``origin``): this module lies below the grid and imports none of it."""
    occupied = getattr(grid, "occupied", None)
    return (isinstance(occupied, np.ndarray) and occupied.ndim == 2 and occupied.dtype == np.bool_
            and hasattr(grid, "resolution") and hasattr(grid, "origin"))


class PerGridCache:
    """One object derived from each grid by ``build(grid)``, built on first use and dropped with the grid
    (grids are immutable, so it never goes stale). Thread-safe: the lock is not held while building, and
    the first object stored wins."""

    def __init__(self, build: Any) -> None:
        self._build = build
        self._items: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()

    def get(self, grid: "OccupancyGrid") -> Any:
        """The object of ``grid``; a typed error for anything but an :class:`~nnwarmstart.grid.OccupancyGrid`."""
        if not is_grid(grid):
            raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        with self._lock:
            item = self._items.get(grid)
        if item is None:
            item = self._build(grid)
            with self._lock:
                item = self._items.setdefault(grid, item)
        return item


_BOXES = PerGridCache(CellBoxes)


def cell_boxes(grid: "OccupancyGrid") -> CellBoxes:
    """The cached :class:`CellBoxes` of ``grid`` (built on first use, dropped with the grid; thread-safe)."""
    return _BOXES.get(grid)


def _polygons(polygons: Any) -> np.ndarray:
    p = as_float_array(polygons, "polygons", shape=None)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[-1] != 2 or p.shape[1] < 1:
        raise ShapeError(f"polygons must have shape (P, V, 2), got {p.shape}")
    return p


def _axes(poly: np.ndarray) -> np.ndarray:
    """Unit axes (P, A, 2): x, y and the normal of every pair of vertices (a superset of the hull's edge normals)."""
    v = poly.shape[1]
    a, b = np.triu_indices(v, 1)
    edge = poly[:, b] - poly[:, a]
    norm = np.hypot(edge[..., 0], edge[..., 1])
    normal = np.stack([-edge[..., 1], edge[..., 0]], -1) / np.where(norm > 1e-12, norm, 1.0)[..., None]
    normal[norm <= 1e-12] = (1.0, 0.0)  # coincident vertices: any axis is a valid (redundant) candidate
    unit = np.broadcast_to(np.array([[1.0, 0.0], [0.0, 1.0]]), (poly.shape[0], 2, 2))
    return np.concatenate([unit, normal], axis=1)


def polygons_collide(grid: "OccupancyGrid", polygons: Any, tolerance: float = CONTACT_TOLERANCE) -> np.ndarray:
    """Boolean (P,): the convex hull of each polygon's vertices (P, V, 2) [m] collides with an occupied cell.

    Exact separating-axis test against the merged cell boxes; touching, or coming within ``tolerance``
    [m], counts as a collision. Map bounds are not included (see :func:`polygons_inside`).
    """
    poly = _polygons(polygons)
    out = np.zeros(poly.shape[0], dtype=bool)
    boxes = cell_boxes(grid)
    if boxes.lo.shape[0] == 0 or poly.shape[0] == 0:
        return out
    plo, phi = poly.min(axis=1), poly.max(axis=1)
    cand = np.flatnonzero(boxes.near(plo, phi))
    if cand.size == 0:
        return out
    pad = tolerance + 1e-12
    hit = ((boxes.lo[None, :, 0] <= phi[cand, None, 0] + pad) & (boxes.hi[None, :, 0] >= plo[cand, None, 0] - pad)
           & (boxes.lo[None, :, 1] <= phi[cand, None, 1] + pad) & (boxes.hi[None, :, 1] >= plo[cand, None, 1] - pad))
    pi, bi = np.nonzero(hit)
    if pi.size == 0:
        return out
    sub = poly[cand]
    # Stage 1: the normals of the first two edges (for footprints and hulls: the first car's own axes) and
    # x, y separate most pairs; stage 2 tries every vertex pair's normal on the pairs left.
    quick = _unit_rows(np.stack([sub[:, 1] - sub[:, 0], sub[:, 2] - sub[:, 1]], axis=1))
    quick = np.stack([-quick[..., 1], quick[..., 0]], -1)
    keep = _overlapping(sub, quick, pi, bi, boxes, tolerance)
    pi, bi = pi[keep], bi[keep]
    if pi.size:
        touching = _overlapping(sub, _axes(sub), pi, bi, boxes, tolerance)
        np.logical_or.at(out, cand[pi], touching)
    return out


def _unit_rows(v: np.ndarray) -> np.ndarray:
    norm = np.hypot(v[..., 0], v[..., 1])
    u = v / np.where(norm > 1e-12, norm, 1.0)[..., None]
    u[norm <= 1e-12] = (0.0, 1.0)
    return u


def _overlapping(poly: np.ndarray, axes: np.ndarray, pi: np.ndarray, bi: np.ndarray, boxes: CellBoxes,
                 tolerance: float) -> np.ndarray:
    """Boolean (Q,): no axis of ``axes`` (C, A, 2) separates polygon ``pi`` from box ``bi`` by more than ``tolerance``."""
    proj = np.einsum("cvk,cak->cav", poly, axes)  # (C, A, V)
    pmin, pmax = proj.min(-1), proj.max(-1)
    ax = axes[pi]  # (Q, A, 2)
    centre, half = boxes.centre[bi], boxes.half[bi]
    c = np.einsum("qak,qk->qa", ax, centre)
    reach = np.abs(ax[..., 0]) * half[:, None, 0] + np.abs(ax[..., 1]) * half[:, None, 1]
    gap = np.maximum(c - reach - pmax[pi], pmin[pi] - c - reach)
    return ~np.any(gap > tolerance, axis=1)


def polygons_inside(grid: "OccupancyGrid", polygons: Any) -> np.ndarray:
    """Boolean (P,): every vertex of each polygon (P, V, 2) lies in the closed rectangle the grid covers."""
    poly = _polygons(polygons)
    xmin, xmax, ymin, ymax = grid.extent
    x, y = poly[..., 0], poly[..., 1]
    return np.all((x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax), axis=-1)


def grown_corners(vehicle: "Vehicle", poses: Any, grow: Any = 0.0) -> np.ndarray:
    """Corners (..., 4, 2) of the footprint rectangle grown by ``grow`` [m] on every side (scalar or (...,))."""
    p = as_float_array(poses, "poses", shape=None)
    g = np.asarray(grow, dtype=np.float64)[..., None, None]
    body = vehicle.body_corners()
    return p[..., None, :2] + _rotate(body + _OUTWARD * g, p[..., 2])


def _rotate(body: np.ndarray, theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    return np.stack([c * body[..., 0] - s * body[..., 1], s * body[..., 0] + c * body[..., 1]], -1)


def corner_radius(vehicle: "Vehicle") -> float:
    """Largest distance [m] of a footprint point from the reference point (the rear-axle centre)."""
    return math.hypot(max(vehicle.front, vehicle.rear), 0.5 * vehicle.width)


def sweep_allowance(vehicle: "Vehicle", ds: Any, kappa: Any, dkappa: Any = 0.0) -> np.ndarray:
    """How far [m] the footprint can leave the convex hull of its two end footprints while the reference
    point moves ``ds`` [m] with ``|kappa| <= kappa`` [1/m] and ``|dkappa/ds| <= dkappa`` [1/m^2].

    Every body point ``b`` moves on ``w(s) = r(s) + R(theta(s)) b`` with
    ``|w''| <= |kappa| (1 + |kappa| |b|) + |dkappa/ds| |b|``, so it stays within ``ds^2 / 8 * max |w''|``
    of the chord between its end positions, and that chord lies in the hull. On a circular arc
    (``dkappa = 0``) this bounds the sagitta of the outer corner. Growing both footprints by this much
    makes their hull contain the true swept area.
    """
    rho = corner_radius(vehicle)
    k = np.abs(np.asarray(kappa, dtype=np.float64))
    dk = np.abs(np.asarray(dkappa, dtype=np.float64))
    return np.asarray(ds, dtype=np.float64) ** 2 / 8.0 * (k * (1.0 + k * rho) + dk * rho)


def sweep_polygons(vehicle: "Vehicle", poses: Any, grow: Any = 0.0) -> np.ndarray:
    """Vertices (K-1, 8, 2): the footprints at consecutive poses (K, >=3), both grown by ``grow`` (scalar or
    (K-1,)) [m]; their convex hull contains the area swept between the two poses when ``grow`` is at least
    :func:`sweep_allowance`."""
    p = as_float_array(poses, "poses", shape=None)
    if p.ndim != 2 or p.shape[1] < 3 or p.shape[0] < 2:
        raise ShapeError(f"poses must have shape (K >= 2, >=3), got {p.shape}")
    g = np.broadcast_to(np.asarray(grow, dtype=np.float64), (p.shape[0] - 1,))
    return np.concatenate([grown_corners(vehicle, p[:-1], g), grown_corners(vehicle, p[1:], g)], axis=1)


def footprints_collide(grid: "OccupancyGrid", vehicle: "Vehicle", poses: Any) -> np.ndarray:
    """Boolean (M,): the footprint rectangle at each pose (M, >=3) collides with an occupied cell (the rule above)."""
    p = as_float_array(poses, "poses", shape=None)
    if p.ndim == 1:
        p = p[None]
    return polygons_collide(grid, vehicle.corners(p))


def rectangle_collides(grid: "OccupancyGrid", corners: Any, tolerance: float = CONTACT_TOLERANCE) -> bool:
    """Whether the rectangle ``corners`` (4, 2) [m], in order around it, collides with an occupied cell or
    leaves the map: the rule above, for one footprint on a grid that is often seen only once (the planner's
    start and goal checks on a fresh crop of the user's map). So it uses the crop-first scanline test
    (:func:`polygons_overlap`) on the rectangle grown by ``tolerance`` rather than building the grid's
    merged boxes: a rectangle within ``tolerance`` of a cell overlaps it once grown."""
    c = as_float_array(corners, "corners", shape=(4, 2))
    xs, ys = c[:, 0].tolist(), c[:, 1].tolist()
    lo_x, hi_x, lo_y, hi_y = min(xs), max(xs), min(ys), max(ys)
    xmin, xmax, ymin, ymax = grid.extent
    if lo_x < xmin or hi_x > xmax or lo_y < ymin or hi_y > ymax:
        return True
    # no occupied cell under the box grown by twice the tolerance (the grown rectangle's corners move by
    # tolerance * sqrt(2)) and one more cell: the scanline test below, which looks only at cells under the
    # grown rectangle, finds none either (most start and goal footprints are far from obstacles)
    r, (ox, oy) = grid.resolution, grid.origin
    pad = 2.0 * tolerance
    i0, i1, j0, j1 = crop_ranges(grid, (lo_x - pad - ox) / r, (hi_x + pad - ox) / r, (lo_y - pad - oy) / r,
                                 (hi_y + pad - oy) / r, margin=1)
    if not grid.occupied[i0:i1, j0:j1].any():
        return False
    u, v = c[1] - c[0], c[3] - c[0]
    u = u / max(math.hypot(u[0], u[1]), 1e-12) * tolerance
    v = v / max(math.hypot(v[0], v[1]), 1e-12) * tolerance
    grown = c + np.array([-u - v, u - v, u + v, -u + v])
    return bool(polygons_overlap(grid, grown[None], outside=False)[0])


# ---------------------------------------------------------------- crop-first scanline test
_BLOCK = 0.25  # [m] block size of the first pass of polygons_overlap on fine grids
_ONE_ROWS = 24  # rows up to which one polygon is scanned on Python floats (beyond, the array pass is faster)


def crop_ranges(grid, u0: float, u1: float, v0: float, v1: float, margin: int = 1) -> tuple[int, int, int, int]:
    """Row/column ranges ``(i0, i1, j0, j1)`` (half-open, clipped to the grid) of cells whose squares may
    meet the box ``[u0, u1] x [v0, v1]`` given in cell units."""
    h, w = grid.shape
    j0 = min(max(int(math.floor(u0)) - margin, 0), w)
    j1 = min(max(int(math.ceil(u1)) + margin, 0), w)
    i0 = min(max(int(math.floor(v0)) - margin, 0), h)
    i1 = min(max(int(math.ceil(v1)) + margin, 0), h)
    return i0, i1, j0, j1


def block_any(occ: np.ndarray, k: int, fill: bool = False) -> np.ndarray:
    """Boolean (ceil(H / k), ceil(W / k)): block ``(a, b)`` is True when any of the cells
    ``occ[a k:(a + 1) k, b k:(b + 1) k]`` of ``occ`` (H, W) is; cells beyond ``occ`` in the last blocks count
    as ``fill``. The OR of the k x k strided views: what ``reshape(rows, k, cols, k).any(axis=(1, 3))``
    gives, in about a tenth of its time (numpy's reduction over two inner axes is slow)."""
    h, w = occ.shape
    rows, cols = -(-h // k), -(-w // k)
    if rows * k != h or cols * k != w:
        padded = np.full((rows * k, cols * k), bool(fill))
        padded[:h, :w] = occ
        occ = padded
    band = occ[0::k].copy()
    for a in range(1, k):
        band |= occ[a::k]
    out = band[:, 0::k].copy()
    for b in range(1, k):
        out |= band[:, b::k]
    return out


def polygons_overlap(grid, polygons, outside: bool = True, rectangles: bool = False) -> np.ndarray:
    """Boolean (K,): whether each convex polygon ``polygons`` (K, V, 2) [m, vertices in order] overlaps
    the interior of an occupied cell of ``grid`` with positive area, or (``outside``) leaves the map.
    ``rectangles``: the polygons are rectangles (as :func:`grown_corners` gives), which
    :func:`scan_rectangles` scans at about a third of the cost, with the same verdicts.

    Touching a cell along an edge or at a corner is not an overlap. Exact scanline test on the crop of
    the grid under the polygons' bounding box; on fine grids, a first pass over blocks of cells (a block
    is occupied when any of its cells is, so a polygon that misses every occupied block misses every
    occupied cell) leaves only the polygons near obstacles to the cell-by-cell pass."""
    p = as_float_array(polygons, "polygons")
    if p.ndim != 3 or p.shape[-1] != 2 or p.shape[1] < 3:
        raise ShapeError(f"polygons must have shape (K, V>=3, 2), got {p.shape}")
    k = p.shape[0]
    out = np.zeros(k, dtype=bool)
    if k == 0:
        return out
    h, w = grid.shape
    r = grid.resolution
    u = (p[..., 0] - grid.origin[0]) / r
    v = (p[..., 1] - grid.origin[1]) / r
    if outside:
        out |= np.any((u < 0) | (u > w) | (v < 0) | (v > h), axis=1)
    i0, i1, j0, j1 = crop_ranges(grid, u.min(), u.max(), v.min(), v.max(), margin=0)
    if i1 <= i0 or j1 <= j0:
        return out
    crop = grid.occupied[i0:i1, j0:j1]
    if not crop.any():
        return out
    u, v = u - j0, v - i0
    scan = _scan_rectangles if rectangles and p.shape[1] == 4 else _scan
    block = int(round(_BLOCK / r))
    todo = np.arange(k)
    if block > 1 and (k > 8 or v.max() - v.min() > _ONE_ROWS):
        # (also one large footprint on a fine grid, as a planner's end pose on a 0.05 m map: the cells only
        # where a block is occupied)
        todo = np.flatnonzero(scan(block_any(crop, block), u / block, v / block))
        if todo.size == 0:
            return out
    if k == 1 and v[0].max() - v[0].min() <= _ONE_ROWS:
        out[0] |= _scan_one(crop, u[0].tolist(), v[0].tolist())
        return out
    out[todo] |= scan(crop, u[todo], v[todo])
    return out


def _scan_one(occ: np.ndarray, u: list[float], v: list[float]) -> bool:
    """:func:`scan_rows` for one polygon (vertices ``u``, ``v`` in order, cell units of ``occ``), with the
    same float operations in the same order on Python floats, so the same verdict without the array
    overhead (a planner's start and goal checks test one footprint each)."""
    h, w = occ.shape
    vmin, vmax = min(v), max(v)
    first = math.floor(vmin)
    n_rows = max(math.ceil(vmax) - first, 1)
    nv = len(u)
    edges = [(u[e], v[e], u[(e + 1) % nv], v[(e + 1) % nv]) for e in range(nv)]
    rows, c0s, c1s = [], [], []
    for row in range(first, first + n_rows):
        lo, hi = max(row, vmin), min(row + 1, vmax)
        if not (lo < hi and 0 <= row < h):
            continue
        xmin, xmax = math.inf, -math.inf
        for pu, pv, qu, qv in edges:
            a, b = max(lo, min(pv, qv)), min(hi, max(pv, qv))
            if a <= b:
                dv = qv - pv
                if dv == 0:
                    xa, xb = pu, qu
                else:
                    slope = (qu - pu) / dv
                    xa, xb = pu + (a - pv) * slope, pu + (b - pv) * slope
                xmin, xmax = min(xmin, xa, xb), max(xmax, xa, xb)
        if xmin < xmax:
            rows.append(row)
            c0s.append(min(max(math.floor(xmin), 0), w))
            c1s.append(min(max(math.ceil(xmax), 0), w))
    if not rows:
        return False
    prefix = row_prefix(occ[rows[0]:rows[-1] + 1])
    r = np.asarray(rows) - rows[0]
    return bool(np.any(prefix[r, c1s] - prefix[r, c0s] > 0))


def row_prefix(occ: np.ndarray) -> np.ndarray:
    """Row-wise prefix counts (H, W + 1) of occupied cells ``occ`` (H, W), as :func:`scan_rows` reads them."""
    h, w = occ.shape
    prefix = np.zeros((h, w + 1), dtype=np.int32)
    np.cumsum(occ, axis=1, dtype=np.int32, out=prefix[:, 1:])
    return prefix


def _scan(occ: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:func:`scan_rows` on ``occ`` (H, W) itself."""
    return scan_rows(row_prefix(occ), u, v)


def _scan_rectangles(occ: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:func:`scan_rectangles` on ``occ`` (H, W) itself."""
    return scan_rectangles(row_prefix(occ), u, v)


def scan_rectangles(prefix: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:func:`scan_rows` for rectangles (vertices (K, 4) in order, cell units of the grid whose row prefix
    counts are ``prefix``), at about a third of its cost: each row's extent comes from the rectangle's
    leftmost and rightmost corners instead of from every edge. The boundary left of a convex polygon is a
    convex function of the height, and a rectangle's leftmost corner joins its two left edges (the upper
    one to the top corner, the lower one to the bottom corner), so over a row the boundary is least at
    the leftmost corner's height clamped to the row, on the edge on that side; the right side likewise.
    True where a rectangle overlaps an occupied cell with positive area (the search's footprint test)."""
    h, w = prefix.shape[0], prefix.shape[1] - 1
    k = np.arange(u.shape[0])
    i = np.stack([u.argmin(1), u.argmax(1)])                                       # (2, K): left, right
    a, b = (i + 1) % 4, (i + 3) % 4
    ui, vi, ua, va, ub, vb = u[k, i], v[k, i], u[k, a], v[k, a], u[k, b], v[k, b]
    up = va >= vb
    du_up, dv_up = np.where(up, ua, ub) - ui, np.where(up, va, vb) - vi
    du_lo, dv_lo = np.where(up, ub, ua) - ui, np.where(up, vb, va) - vi
    s_up = np.where(dv_up != 0, du_up / np.where(dv_up != 0, dv_up, 1.0), 0.0)[..., None]
    s_lo = np.where(dv_lo != 0, du_lo / np.where(dv_lo != 0, dv_lo, 1.0), 0.0)[..., None]
    vmin, vmax = v.min(1)[:, None], v.max(1)[:, None]
    first = np.floor(vmin).astype(np.int64)
    n_rows = int(np.max(np.ceil(vmax).astype(np.int64) - first))
    rows = first + np.arange(max(n_rows, 1))[None, :]                               # (K, R)
    lo, hi = np.maximum(rows, vmin), np.minimum(rows + 1, vmax)
    valid = (lo < hi) & (rows >= 0) & (rows < h)
    ui, vi = ui[..., None], vi[..., None]
    dy = np.minimum(np.maximum(vi, lo), hi) - vi                                    # (2, K, R)
    xmin, xmax = ui + dy * np.where(dy > 0, s_up, s_lo)
    valid &= xmin < xmax
    c0 = np.minimum(np.maximum(np.floor(np.where(valid, xmin, 0.0)), 0), w).astype(np.int64)
    c1 = np.minimum(np.maximum(np.ceil(np.where(valid, xmax, 0.0)), 0), w).astype(np.int64)
    rr = np.minimum(np.maximum(rows, 0), h - 1)
    return np.any(valid & (prefix[rr, c1] - prefix[rr, c0] > 0), axis=1)


def scan_rows(prefix: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Scanline core of :func:`polygons_overlap` (and of the fallback search's batched footprint test, which
    keeps ``prefix`` of its crop): convex polygons with vertices ``(u, v)`` (K, V), in order, in cell units
    of a grid whose row prefix counts are ``prefix`` (:func:`row_prefix`); True where one overlaps an
    occupied cell with positive area."""
    h, w = prefix.shape[0], prefix.shape[1] - 1
    vmin, vmax = v.min(1), v.max(1)
    first = np.floor(vmin).astype(np.int64)
    n_rows = int(np.max(np.ceil(vmax).astype(np.int64) - first))
    rows = first[:, None] + np.arange(max(n_rows, 1))[None, :]                      # (K, R)
    lo = np.maximum(rows, vmin[:, None])
    hi = np.minimum(rows + 1, vmax[:, None])
    valid = (lo < hi) & (rows >= 0) & (rows < h)
    pu, pv = u, v
    qu, qv = np.roll(u, -1, axis=1), np.roll(v, -1, axis=1)                        # edges p -> q, (K, V)
    e_lo, e_hi = np.minimum(pv, qv)[:, None, :], np.maximum(pv, qv)[:, None, :]    # (K, 1, V)
    a = np.maximum(lo[..., None], e_lo)
    b = np.minimum(hi[..., None], e_hi)
    meets = a <= b
    dv = (qv - pv)[:, None, :]
    flat = dv == 0
    slope = np.where(flat, 0.0, (qu - pu)[:, None, :] / np.where(flat, 1.0, dv))
    xa = np.where(flat, pu[:, None, :], pu[:, None, :] + (a - pv[:, None, :]) * slope)
    xb = np.where(flat, qu[:, None, :], pu[:, None, :] + (b - pv[:, None, :]) * slope)
    xmin = np.where(meets, np.minimum(xa, xb), np.inf).min(-1)
    xmax = np.where(meets, np.maximum(xa, xb), -np.inf).max(-1)
    valid &= xmin < xmax
    c0 = np.clip(np.floor(np.where(valid, xmin, 0.0)), 0, w).astype(np.int64)
    c1 = np.clip(np.ceil(np.where(valid, xmax, 0.0)), 0, w).astype(np.int64)
    rr = np.clip(rows, 0, h - 1)
    count = prefix[rr, c1] - prefix[rr, c0]
    return np.any(valid & (count > 0), axis=1)
