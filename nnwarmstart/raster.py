"""The network's window and crops of the user's grid: exact, and never scanning a whole map.

* :func:`window_occupancy` resamples a map into a rotated window conservatively: a window cell is
  occupied exactly when its open square overlaps an occupied source cell (or, optionally, leaves the
  map). A window cell overlaps the union U of occupied cells iff its centre lies in a closed occupied
  cell, or it crosses the boundary of U and so overlaps a *boundary* cell (an occupied cell with a free
  4-neighbour). So: a point test at the window centres, plus a separating-axis test of every boundary
  cell of the crop against the few window cells its bounding box meets. Boundary cells are a small
  fraction of the crop, which keeps this fast at 0.05 m. Source cells of at most half a window cell
  (user maps at 0.05 and 0.1 m) meet at most 2 x 2 window cells: one cell, or two in a row or column,
  are set without a separating-axis test (such a square overlaps each with positive area), and the test
  runs only for squares around a window-cell corner, on flat arrays (about 1.2 ms for a 0.05 m map's
  window at a slant, where the general (P, n, n) test took 3.5). The one conservative resampler: the network's
  window (``OccupancyGrid.local``) and rotated ROS maps into axis-aligned cells (``from_rotated``).
* :func:`window_bounds`, :func:`crop_grid` and :func:`window_crop`: the user's own cells under the window (same frame and
  cells), on which refinement and verification work (docs/design.md §11).
"""

from __future__ import annotations

import math

import numpy as np

from .collision import crop_ranges
from .geometry import Pose
from .local_window import LOCAL_ORIGIN, LOCAL_RESOLUTION, LOCAL_SIZE

_ROUNDING = 1e-9  # [window cells] overlap depth below which two squares count as touching, not overlapping
_CHUNK = 1 << 16  # boundary cells tested at once


def window_occupancy(grid, start: Pose, size: int | tuple[int, int], resolution: float, origin: tuple[float, float],
                     outside_occupied: bool = True) -> np.ndarray:
    """(rows, cols) booleans, ``size`` an int for a square window or ``(rows, cols)``: window cell ``(a, b)``
    (row ``a`` along the window's y, column ``b`` along its x) of a window in ``start``'s frame (cells of
    ``resolution`` [m], lower-left corner ``origin`` in that frame) is True exactly when its open square
    overlaps an occupied cell of ``grid`` (or leaves ``grid`` when ``outside_occupied``)."""
    ny, nx = (int(size), int(size)) if np.ndim(size) == 0 else (int(size[0]), int(size[1]))
    c, s = math.cos(start.theta), math.sin(start.theta)
    r = grid.resolution
    gox, goy = grid.origin
    wx0, wy0 = origin
    span_x, span_y = nx * resolution, ny * resolution
    # window corners in the grid's cell units -> crop
    lx = np.array([wx0, wx0 + span_x, wx0 + span_x, wx0])
    ly = np.array([wy0, wy0, wy0 + span_y, wy0 + span_y])
    cu = (start.x + c * lx - s * ly - gox) / r
    cv = (start.y + s * lx + c * ly - goy) / r
    h, w = grid.shape
    # centres: point test
    mx = wx0 + (np.arange(nx) + 0.5) * resolution
    my = mx - wx0 + wy0 if ny == nx else wy0 + (np.arange(ny) + 0.5) * resolution
    col = np.floor(((start.x - gox + c * mx) / r)[None, :] - (s * my / r)[:, None])  # the centres' cells
    row = np.floor(((start.y - goy + s * mx) / r)[None, :] + (c * my / r)[:, None])
    if cu.min() >= 0 and cu.max() <= w and cv.min() >= 0 and cv.max() <= h and grid.occupied.flags.c_contiguous:
        # the window on the map: every centre (half a window cell inside it) in a cell; one flat gather
        row *= w
        row += col
        occ = grid.occupied.ravel().take(row.astype(np.int64))
    else:
        gu, gv = col.astype(np.int64), row.astype(np.int64)
        inside = (gu >= 0) & (gu < w) & (gv >= 0) & (gv < h)
        occ = np.full((ny, nx), bool(outside_occupied))
        occ[inside] = grid.occupied[gv[inside], gu[inside]]
    # boundary cells of the crop against the window cells their bounding boxes meet
    i0, i1, j0, j1 = crop_ranges(grid, cu.min(), cu.max(), cv.min(), cv.max())
    if i1 > i0 and j1 > j0:
        crop = grid.occupied[i0:i1, j0:j1]
        edge = np.array(crop)
        if crop.shape[0] > 2 and crop.shape[1] > 2:
            full = crop[:-2, 1:-1] & crop[2:, 1:-1]
            full &= crop[1:-1, :-2]
            full &= crop[1:-1, 2:]
            np.greater(crop[1:-1, 1:-1], full, out=edge[1:-1, 1:-1])
        flat = np.flatnonzero(edge)
        # the offsets of the crop's columns and rows from the start, turned into the window's axes once
        # (the same products as per cell: the same floats)
        dx_col = gox + (np.arange(j0, j1) + 0.5) * r - start.x
        dy_row = goy + (np.arange(i0, i1) + 0.5) * r - start.y
        cdx, msdx, sdy, cdy = c * dx_col, -s * dx_col, s * dy_row, c * dy_row
        hs = 0.5 * r / resolution
        ac, as_ = abs(c), abs(s)
        ext = hs * (ac + as_)
        n = int(math.ceil(2 * ext)) + 1
        off = np.arange(n)
        # overlaps must exceed _ROUNDING window cells, so squares that only share an edge (aligned maps)
        # do not overlap by float rounding
        reach = hs + 0.5 * (ac + as_) - _ROUNDING
        side = 0.5 + ext - _ROUNDING
        framed = np.zeros((ny + 4, nx + 4), dtype=bool)  # occ with a frame of 2 cells, for the 2 x 2 paths
        flat_framed = framed.ravel()
        for k in range(0, flat.size, _CHUNK):  # one pass for a window; whole maps in chunks, within memory
            ii, jj = np.divmod(flat[k:k + _CHUNK], crop.shape[1])
            # source cell centres in the window's cell units (source axes are rotated by -theta there)
            fu = (cdx[jj] + sdy[ii] - wx0) / resolution
            fv = (msdx[jj] + cdy[ii] - wy0) / resolution
            # the crop is the window's bounding box: at a slant about half its cells lie beyond the window,
            # where every candidate fails the bounds test below; drop them first
            near = (fu > -ext - 1) & (fu < nx + ext + 1) & (fv > -ext - 1) & (fv < ny + ext + 1)
            fu, fv = fu[near], fv[near]
            if 2 * ext < 1 - 2 * _ROUNDING:
                # the source square's bounding box, beyond the rounding band, meets window columns lu..hu and
                # rows lv..hv (hu <= lu + 1, hv <= lv + 1: exactly the candidates that pass the window-axes test
                # below). Within one row (or column) it overlaps every cell it meets with positive area: the
                # square's extreme vertices along u lie in the first and the last, and a neighbourhood of a
                # vertex inside the square has area; so those are set without the separating-axis test
                lu, lv = np.floor(fu - ext + _ROUNDING), np.floor(fv - ext + _ROUNDING)
                hu, hv = np.floor(fu + ext - _ROUNDING), np.floor(fv + ext - _ROUNDING)
                corner = (hu > lu) & (hv > lv)
                line = ~corner
                # (near keeps lu, lv >= -2 and hu, hv <= n + 1: the 2-cell frame of ``framed`` takes what falls
                # beyond the window, so no bounds tests; flat indices, converted once)
                stride = nx + 4
                for bu, bv in ((lu[line], lv[line]), (hu[line], hv[line])):
                    bv += 2
                    bv *= stride
                    bv += bu
                    bv += 2
                    flat_framed[bv.astype(np.int64)] = True
                # a box around a window-cell corner may miss one of its four cells: the source-axes test
                # decides there (the (P, n, n) broadcast below dominated the window at 0.05 m)
                _sat_two_by_two(flat_framed, stride, fu[corner], fv[corner], lu[corner], lv[corner], reach, c, s)
                continue
            bu = np.floor(fu - ext).astype(np.int64)[:, None, None] + off[None, None, :]   # (P, 1, n) columns
            bv = np.floor(fv - ext).astype(np.int64)[:, None, None] + off[None, :, None]   # (P, n, 1) rows
            du = fu[:, None, None] - (bu + 0.5)
            dv = fv[:, None, None] - (bv + 0.5)
            # the window's axes (x, y), then the source cell's axes (cos, -sin) and (sin, cos) in window units
            hit = ((np.abs(du) < side) & (np.abs(dv) < side)
                   & (np.abs(du * c - dv * s) < reach) & (np.abs(du * s + dv * c) < reach)
                   & (bu >= 0) & (bu < nx) & (bv >= 0) & (bv < ny))
            p_idx, rest = np.divmod(np.flatnonzero(hit), n * n)
            a_idx, b_idx = np.divmod(rest, n)
            occ[bv[p_idx, a_idx, 0], bu[p_idx, 0, b_idx]] = True
        occ |= framed[2:-2, 2:-2]
    if outside_occupied and (cu.min() < 0 or cu.max() > w or cv.min() < 0 or cv.max() > h):
        lat = wx0 + np.arange(nx + 1) * resolution, wy0 + np.arange(ny + 1) * resolution
        px, py = np.meshgrid(lat[0], lat[1], indexing="xy")
        pu = (start.x + c * px - s * py - gox) / r
        pv = (start.y + s * px + c * py - goy) / r
        tol = _ROUNDING * resolution / r  # corners on the map's edge up to float rounding stay on the map
        off_map = (pu < -tol) | (pu > w + tol) | (pv < -tol) | (pv > h + tol)
        occ |= off_map[:-1, :-1] | off_map[1:, :-1] | off_map[:-1, 1:] | off_map[1:, 1:]
    return occ


def _sat_two_by_two(flat_framed: np.ndarray, stride: int, fu: np.ndarray, fv: np.ndarray, lu: np.ndarray,
                    lv: np.ndarray, reach: float, c: float, s: float) -> None:
    """Mark the window cells that the source squares centred at ``(fu, fv)`` [window cells] overlap, for
    squares whose bounding box meets window columns ``lu``, ``lu + 1`` and rows ``lv``, ``lv + 1`` (all
    within 2 cells of the window): the source-axes half of the separating-axis test of
    :func:`window_occupancy` (within ``reach``; the window-axes half holds for these four), candidate by
    candidate. ``flat_framed``: the flattened window with a frame of 2 cells, ``stride`` = its row length."""
    for da in (0, 1):
        dv = fv - (lv + (da + 0.5))
        dvs, dvc = dv * s, dv * c
        for db in (0, 1):
            du = fu - (lu + (db + 0.5))
            hit = np.abs(du * c - dvs) < reach
            hit &= np.abs(du * s + dvc) < reach
            flat_framed[((lv[hit] + (da + 2)) * stride + (lu[hit] + (db + 2))).astype(np.int64)] = True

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
    i0, i1, j0, j1 = crop_ranges(grid, (bounds[0] - grid.origin[0]) / r + eps, (bounds[1] - grid.origin[0]) / r - eps,
                           (bounds[2] - grid.origin[1]) / r + eps, (bounds[3] - grid.origin[1]) / r - eps, margin=0)
    h, w = grid.shape
    if (i0, i1, j0, j1) == (0, h, 0, w):
        return grid
    i1, j1 = min(max(i1, i0 + 2), h), min(max(j1, j0 + 2), w)
    i0, j0 = max(min(i0, i1 - 2), 0), max(min(j0, j1 - 2), 0)
    return grid.cells(i0, i1, j0, j1)


def window_crop(grid, start: Pose, reach: np.ndarray | None = None, margin: float = 0.0):
    """The cells of ``grid`` under ``start``'s local window (``nnwarmstart.grid.LOCAL_*``): the bounding box
    of the window in the grid's axes, same frame and cells (:func:`crop_grid`). Refinement, verification,
    the checker's view of a plan and the baselines all work on it (docs/design.md §11).

    ``reach`` (K, 2): points [m, the grid's frame] the crop must also cover with ``margin`` [m] around their
    bounding box, such as the corners of a goal footprint that sticks out of the window: the user's cells
    are not limited to the network's window, so the crop grows past it (clipped to the map)."""
    xmin, xmax, ymin, ymax = window_bounds(start, LOCAL_SIZE, LOCAL_RESOLUTION, LOCAL_ORIGIN)
    if reach is not None:
        pts = np.asarray(reach, dtype=np.float64).reshape(-1, 2)
        xmin, xmax = min(xmin, float(pts[:, 0].min()) - margin), max(xmax, float(pts[:, 0].max()) + margin)
        ymin, ymax = min(ymin, float(pts[:, 1].min()) - margin), max(ymax, float(pts[:, 1].max()) + margin)
    return crop_grid(grid, (xmin, xmax, ymin, ymax))
