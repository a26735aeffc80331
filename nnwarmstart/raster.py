"""Exact area-overlap tests between convex shapes and the cells of an occupancy grid.

Two jobs, both exact (up to float rounding), both cropping the grid first so that no call scans a
whole map:

* :func:`polygons_overlap` decides for many convex polygons (footprint rectangles) whether their
  interior overlaps the interior of an occupied cell or leaves the map. Scanline: for every grid row a
  polygon spans, the x-range of the polygon within that row's strip gives a column range, and a row-wise
  prefix count of occupied cells answers "any occupied cell there" in O(1).
* :func:`window_occupancy` resamples a map into a rotated window conservatively: a window cell is
  occupied exactly when its open square overlaps an occupied source cell (or, optionally, leaves the
  map). A window cell overlaps the union U of occupied cells iff its centre lies in a closed occupied
  cell, or it crosses the boundary of U and so overlaps a *boundary* cell (an occupied cell with a free
  4-neighbour). So: a point test at the window centres, plus a separating-axis test of every boundary
  cell of the crop against the few window cells its bounding box meets. Boundary cells are a small
  fraction of the crop, which keeps this fast at 0.05 m.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ShapeError, as_float_array
from .geometry import Pose

_BLOCK = 0.25  # [m] block size of the first pass of polygons_overlap on fine grids
_ROUNDING = 1e-9  # [window cells] overlap depth below which two squares count as touching, not overlapping


def _crop(grid, u0: float, u1: float, v0: float, v1: float, margin: int = 1) -> tuple[int, int, int, int]:
    """Row/column ranges ``(i0, i1, j0, j1)`` (half-open, clipped to the grid) of cells whose squares may
    meet the box ``[u0, u1] x [v0, v1]`` given in cell units."""
    h, w = grid.shape
    j0 = min(max(int(math.floor(u0)) - margin, 0), w)
    j1 = min(max(int(math.ceil(u1)) + margin, 0), w)
    i0 = min(max(int(math.floor(v0)) - margin, 0), h)
    i1 = min(max(int(math.ceil(v1)) + margin, 0), h)
    return i0, i1, j0, j1


def polygons_overlap(grid, polygons, outside: bool = True) -> np.ndarray:
    """Boolean (K,): whether each convex polygon ``polygons`` (K, V, 2) [m, vertices in order] overlaps
    the interior of an occupied cell of ``grid`` with positive area, or (``outside``) leaves the map.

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
    i0, i1, j0, j1 = _crop(grid, u.min(), u.max(), v.min(), v.max(), margin=0)
    if i1 <= i0 or j1 <= j0:
        return out
    crop = grid.occupied[i0:i1, j0:j1]
    if not crop.any():
        return out
    u, v = u - j0, v - i0
    block = int(round(_BLOCK / r))
    todo = np.arange(k)
    if block > 1 and k > 8:
        rows, cols = -(-crop.shape[0] // block), -(-crop.shape[1] // block)
        coarse = np.zeros((rows * block, cols * block), dtype=bool)
        coarse[:crop.shape[0], :crop.shape[1]] = crop
        coarse = coarse.reshape(rows, block, cols, block).any(axis=(1, 3))
        todo = np.flatnonzero(_scan(coarse, u / block, v / block))
        if todo.size == 0:
            return out
    out[todo] |= _scan(crop, u[todo], v[todo])
    return out


def _scan(occ: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Scanline core of :func:`polygons_overlap`: polygons with vertices ``(u, v)`` (K, V) in cell units of
    ``occ`` (H, W); True where one overlaps an occupied cell of ``occ`` with positive area."""
    h, w = occ.shape
    prefix = np.zeros((h, w + 1), dtype=np.int32)
    np.cumsum(occ, axis=1, out=prefix[:, 1:])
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


def window_occupancy(grid, start: Pose, size: int, resolution: float, origin: tuple[float, float],
                     outside_occupied: bool = True) -> np.ndarray:
    """(size, size) booleans: window cell ``(a, b)`` of a window in ``start``'s frame (cells of
    ``resolution`` [m], lower-left corner ``origin`` in that frame) is True exactly when its open square
    overlaps an occupied cell of ``grid`` (or leaves ``grid`` when ``outside_occupied``)."""
    c, s = math.cos(start.theta), math.sin(start.theta)
    r = grid.resolution
    gox, goy = grid.origin
    wx0, wy0 = origin
    span = size * resolution
    # window corners in the grid's cell units -> crop
    lx = np.array([wx0, wx0 + span, wx0 + span, wx0])
    ly = np.array([wy0, wy0, wy0 + span, wy0 + span])
    cu = (start.x + c * lx - s * ly - gox) / r
    cv = (start.y + s * lx + c * ly - goy) / r
    h, w = grid.shape
    # centres: point test
    mx = wx0 + (np.arange(size) + 0.5) * resolution
    my = mx - wx0 + wy0
    gu = np.floor(((start.x - gox + c * mx) / r)[None, :] - (s * my / r)[:, None]).astype(np.int64)
    gv = np.floor(((start.y - goy + s * mx) / r)[None, :] + (c * my / r)[:, None]).astype(np.int64)
    inside = (gu >= 0) & (gu < w) & (gv >= 0) & (gv < h)
    occ = np.full((size, size), bool(outside_occupied))
    occ[inside] = grid.occupied[gv[inside], gu[inside]]
    # boundary cells of the crop against the window cells their bounding boxes meet
    i0, i1, j0, j1 = _crop(grid, cu.min(), cu.max(), cv.min(), cv.max())
    if i1 > i0 and j1 > j0:
        crop = np.ascontiguousarray(grid.occupied[i0:i1, j0:j1])
        edge = crop.copy()
        if crop.shape[0] > 2 and crop.shape[1] > 2:
            full = crop[:-2, 1:-1] & crop[2:, 1:-1]
            full &= crop[1:-1, :-2]
            full &= crop[1:-1, 2:]
            np.greater(crop[1:-1, 1:-1], full, out=edge[1:-1, 1:-1])
        flat = np.flatnonzero(edge)
        if flat.size:
            ii, jj = np.divmod(flat, crop.shape[1])
            # source cell centres in the window's cell units; source axes are rotated by -theta there
            dx = gox + (jj + j0 + 0.5) * r - start.x
            dy = goy + (ii + i0 + 0.5) * r - start.y
            fu = (c * dx + s * dy - wx0) / resolution
            fv = (-s * dx + c * dy - wy0) / resolution
            hs = 0.5 * r / resolution
            ac, as_ = abs(c), abs(s)
            ext = hs * (ac + as_)
            n = int(math.ceil(2 * ext)) + 1
            off = np.arange(n)
            bu = np.floor(fu - ext).astype(np.int64)[:, None, None] + off[None, None, :]   # (P, 1, n) columns
            bv = np.floor(fv - ext).astype(np.int64)[:, None, None] + off[None, :, None]   # (P, n, 1) rows
            du = fu[:, None, None] - (bu + 0.5)
            dv = fv[:, None, None] - (bv + 0.5)
            # overlaps must exceed _ROUNDING window cells, so squares that only share an edge (aligned maps)
            # do not overlap by float rounding
            reach = hs + 0.5 * (ac + as_) - _ROUNDING
            side = 0.5 + ext - _ROUNDING
            # the window's axes (x, y), then the source cell's axes (cos, -sin) and (sin, cos) in window units
            hit = ((np.abs(du) < side) & (np.abs(dv) < side)
                   & (np.abs(du * c - dv * s) < reach) & (np.abs(du * s + dv * c) < reach)
                   & (bu >= 0) & (bu < size) & (bv >= 0) & (bv < size))
            p_idx, rest = np.divmod(np.flatnonzero(hit), n * n)
            a_idx, b_idx = np.divmod(rest, n)
            occ[bv[p_idx, a_idx, 0], bu[p_idx, 0, b_idx]] = True
    if outside_occupied and (cu.min() < 0 or cu.max() > w or cv.min() < 0 or cv.max() > h):
        lat = wx0 + np.arange(size + 1) * resolution, wy0 + np.arange(size + 1) * resolution
        px, py = np.meshgrid(lat[0], lat[1], indexing="xy")
        pu = (start.x + c * px - s * py - gox) / r
        pv = (start.y + s * px + c * py - goy) / r
        tol = _ROUNDING * resolution / r  # corners on the map's edge up to float rounding stay on the map
        off_map = (pu < -tol) | (pu > w + tol) | (pv < -tol) | (pv > h + tol)
        occ |= off_map[:-1, :-1] | off_map[1:, :-1] | off_map[:-1, 1:] | off_map[1:, 1:]
    return occ


def window_bounds(start: Pose, size: int, resolution: float, origin: tuple[float, float]) -> tuple[float, float, float, float]:
    """``(xmin, xmax, ymin, ymax)`` [m], in the map's frame, of the bounding box of the window of ``size``
    cells of ``resolution`` whose lower-left corner is ``origin`` in ``start``'s frame."""
    c, s = math.cos(start.theta), math.sin(start.theta)
    span = size * resolution
    lx = np.array([origin[0], origin[0] + span, origin[0] + span, origin[0]])
    ly = np.array([origin[1], origin[1], origin[1] + span, origin[1] + span])
    x = start.x + c * lx - s * ly
    y = start.y + s * lx + c * ly
    return float(x.min()), float(x.max()), float(y.min()), float(y.max())


def crop_grid(grid, bounds: tuple[float, float, float, float]):
    """The cells of ``grid`` that meet ``bounds`` ``(xmin, xmax, ymin, ymax)`` [m], as an OccupancyGrid in
    the same frame with the same cells (no resampling); ``grid`` itself when the bounds cover it. A footprint
    inside the crop overlaps an occupied cell of the crop exactly when it overlaps one of ``grid``, so
    checks on the crop are checks on ``grid`` (leaving the crop counts as leaving the map: stricter)."""
    r, eps = grid.resolution, 1e-9  # [cells] so that bounds on cell edges do not take a neighbour by rounding
    i0, i1, j0, j1 = _crop(grid, (bounds[0] - grid.origin[0]) / r + eps, (bounds[1] - grid.origin[0]) / r - eps,
                           (bounds[2] - grid.origin[1]) / r + eps, (bounds[3] - grid.origin[1]) / r - eps, margin=0)
    h, w = grid.shape
    if (i0, i1, j0, j1) == (0, h, 0, w):
        return grid
    i1, j1 = min(max(i1, i0 + 2), h), min(max(j1, j0 + 2), w)
    i0, j0 = max(min(i0, i1 - 2), 0), max(min(j0, j1 - 2), 0)
    return type(grid)(grid.occupied[i0:i1, j0:j1], r, (grid.origin[0] + j0 * r, grid.origin[1] + i0 * r))
