"""The search's exact collision test: the car's rectangle grown by a margin against a crop of the cells
(summed-area tables, cheapest test first), and the check spacing that makes whole motions collision-free
(see :mod:`nnwarmstart.search`, "Collision test" and "Between checks")."""

from __future__ import annotations

import math

import numpy as np

from ..collision import scan_rectangles
from ..errors import PoseError
from ..footprint import Vehicle
from ..geometry import Pose
from ..grid import OccupancyGrid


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
        """Exact test of rectangles inside the crop, corners (K, 4) in order in cell units ``u, v``: the
        core's scanline for rectangles (:func:`nnwarmstart.collision.scan_rectangles`) on this crop's row
        prefix counts."""
        return scan_rectangles(self.row_sums, u, v)


def inflated_body(vehicle: Vehicle, margin: float) -> np.ndarray:
    """Body-frame corners (4, 2) of the footprint grown by ``margin`` [m] on every side."""
    w = vehicle.width / 2.0 + margin
    return np.array([[vehicle.front + margin, w], [vehicle.front + margin, -w],
                     [-vehicle.rear - margin, -w], [-vehicle.rear - margin, w]])


def motion_factor(vehicle: Vehicle) -> float:
    """Largest speed of a body point per unit speed of the rear axle over |kappa| <= kappa_max: the
    factor ``f`` of the between-checks bound (module docstring)."""
    k = vehicle.kappa_max
    return max(math.hypot(1.0 - s * k * y, s * k * x) for x, y in vehicle.body_corners() for s in (-1.0, 1.0))


def check_spacing(vehicle: Vehicle, margin: float) -> float:
    """Arc-length spacing [m] of collision checks that keeps the swept footprint within ``margin``."""
    return 2.0 * margin / motion_factor(vehicle)


class FootprintChecker:
    """The exact collision test of the search: ``vehicle``'s rectangle grown by ``margin`` [m] against the
    cells of ``table``; motions checked every ``ds`` metres are collision-free as a whole (module docstring)."""

    def __init__(self, table: CellTable, vehicle: Vehicle, margin: float) -> None:
        self.table, self.vehicle, self.margin = table, vehicle, float(margin)
        self.body = inflated_body(vehicle, self.margin)
        self.ds = check_spacing(vehicle, self.margin)
        self.body_cells = self.body / table.resolution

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

        Cheapest first: off the crop (collision); no occupied cell in the bounding box (free); then the
        exact row test for rectangles (:func:`nnwarmstart.collision.scan_rectangles`). Works in cell units."""
        tab = self.table
        pu = (poses[:, 0] - tab.origin[0]) / tab.resolution
        pv = (poses[:, 1] - tab.origin[1]) / tab.resolution
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        bx, by = self.body_cells[:, 0], self.body_cells[:, 1]
        u, v = pu[:, None] + c * bx - s * by, pv[:, None] + s * bx + c * by
        umin, umax, vmin, vmax = u.min(1), u.max(1), v.min(1), v.max(1)
        hit = (umin < 0.0) | (vmin < 0.0) | (umax > tab.width) | (vmax > tab.height)
        todo = np.nonzero(~hit)[0]
        if todo.size:
            todo = todo[tab._box_busy(umin[todo], umax[todo], vmin[todo], vmax[todo])]
        if todo.size:
            hit[todo] = tab.rows_collide(u[todo], v[todo])
        return hit
