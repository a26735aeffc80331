"""Exact footprint-versus-grid geometry with python-fcl: collision, map containment and clearance.

The occupied cells of a grid are merged into a few axis-aligned rectangles (runs along each row,
stacked over consecutive rows with the same run), whose union is exactly the occupied area, and
registered as ``fcl.Box`` objects in a ``DynamicAABBTreeCollisionManager``. The world is built once
per grid and cached (grids are immutable). A summed-area table of the occupancy skips, exactly, every
footprint whose bounding box holds no occupied cell, so fcl is only asked about footprints near
obstacles. This module is independent of the SDF used by the losses and the optimizer.

Contact follows the project's one rule (:mod:`nnwarmstart.collision`, docs/design.md §7): touching, or
coming within ``CONTACT_TOLERANCE``, is a collision; the footprint boxes handed to fcl's collision
queries are grown by that tolerance on every side (distances use the true box).

Thread safety: the cached world is shared by every thread that checks the same grid, so it holds no
mutable fcl query object: each query builds its own ``fcl.CollisionObject`` (about 2 us) around a
shared, immutable box geometry. The manager's tree is only read after construction.
"""

from __future__ import annotations

import math
from typing import Any

import fcl
import numpy as np

from nnwarmstart.collision import CONTACT_TOLERANCE, PerGridCache, merged_boxes
from nnwarmstart.errors import InputError, ShapeError, as_float_array
from nnwarmstart.footprint import Vehicle
from nnwarmstart.grid import OccupancyGrid

__all__ = ["CollisionWorld", "merged_boxes", "world_for"]

_BOX_HEIGHT = 1.0  # z extent [m] of every fcl box; all boxes sit at z = 0, so the problem stays planar.
_AABB_PAD = CONTACT_TOLERANCE + 1e-9  # [m] widens footprint bounding boxes in the exact pre-filter.


def _quaternion(theta: float) -> np.ndarray:
    return np.array([math.cos(0.5 * theta), 0.0, 0.0, math.sin(0.5 * theta)])


class CollisionWorld:
    """The occupied cells of one grid as fcl boxes; answers footprint queries exactly.

    Use :func:`world_for` to get the cached world of a grid rather than constructing one per query.
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        # No reference to the grid itself: the cache below is keyed weakly on it.
        self.occupied = grid.occupied
        self.resolution = grid.resolution
        self.origin = grid.origin
        self.height, self.width = grid.shape
        self.extent = grid.extent
        r = grid.resolution
        ox, oy = grid.origin
        self.boxes = merged_boxes(grid.occupied)
        self._objects = []
        for i0, i1, j0, j1 in self.boxes:
            box = fcl.Box((j1 - j0) * r, (i1 - i0) * r, _BOX_HEIGHT)
            centre = np.array([ox + 0.5 * (j0 + j1) * r, oy + 0.5 * (i0 + i1) * r, 0.0])
            self._objects.append(fcl.CollisionObject(box, fcl.Transform(centre)))
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        if self._objects:
            self.manager.registerObjects(self._objects)
        self.manager.setup()
        sat = np.zeros((grid.height + 1, grid.width + 1), dtype=np.int64)
        sat[1:, 1:] = np.cumsum(np.cumsum(grid.occupied, axis=0), axis=1)
        self._sat = sat
        self._edt: np.ndarray | None = None
        self._footprints: dict[tuple[Vehicle, bool], tuple[fcl.Box, float]] = {}

    @property
    def n_boxes(self) -> int:
        """Number of merged obstacle rectangles."""
        return len(self.boxes)

    # ------------------------------------------------------------------ helpers
    def _footprint(self, vehicle: Vehicle, grown: bool) -> tuple[fcl.Box, float]:
        """The vehicle's fcl box geometry (centred on the body; ``grown`` by the contact tolerance on every
        side for collision queries) and the offset [m] of its centre ahead of the rear axle. Immutable."""
        key = (vehicle, grown)
        got = self._footprints.get(key)
        if got is None:
            g = 2.0 * CONTACT_TOLERANCE if grown else 0.0
            got = (fcl.Box(vehicle.length + g, vehicle.width + g, _BOX_HEIGHT), 0.5 * (vehicle.front - vehicle.rear))
            self._footprints[key] = got
        return got

    def _place(self, vehicle: Vehicle, x: float, y: float, theta: float, grown: bool = True) -> fcl.CollisionObject:
        """A new fcl query object for the footprint at one pose (never shared between calls or threads)."""
        box, off = self._footprint(vehicle, grown)
        c, s = math.cos(theta), math.sin(theta)
        return fcl.CollisionObject(box, fcl.Transform(_quaternion(theta), np.array([x + off * c, y + off * s, 0.0])))

    @staticmethod
    def _poses(poses: Any) -> np.ndarray:
        p = as_float_array(poses, "poses", shape=None)
        if p.ndim == 1:
            p = p[None]
        if p.ndim != 2 or p.shape[1] < 3:
            raise ShapeError(f"poses must have shape (M, >=3), got {p.shape}")
        return p

    def inside_map(self, poses: Any, vehicle: Vehicle) -> np.ndarray:
        """Boolean (M,): the whole footprint rectangle lies inside the map (a convex set, so: all 4 corners do)."""
        corners = vehicle.corners(self._poses(poses))
        xmin, xmax, ymin, ymax = self.extent
        x, y = corners[..., 0], corners[..., 1]
        return np.all((x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax), axis=-1)

    def near_obstacles(self, poses: Any, vehicle: Vehicle) -> np.ndarray:
        """Boolean (M,): the footprint's axis-aligned bounding box overlaps at least one occupied cell.

        Exact as a filter: a footprint for which this is False cannot touch an occupied cell.
        """
        corners = vehicle.corners(self._poses(poses))
        r, (ox, oy), h, w = self.resolution, self.origin, self.height, self.width
        j0 = np.clip(np.floor((corners[..., 0].min(-1) - _AABB_PAD - ox) / r), 0, w).astype(np.int64)
        j1 = np.clip(np.floor((corners[..., 0].max(-1) + _AABB_PAD - ox) / r) + 1, 0, w).astype(np.int64)
        i0 = np.clip(np.floor((corners[..., 1].min(-1) - _AABB_PAD - oy) / r), 0, h).astype(np.int64)
        i1 = np.clip(np.floor((corners[..., 1].max(-1) + _AABB_PAD - oy) / r) + 1, 0, h).astype(np.int64)
        s = self._sat
        count = s[i1, j1] - s[i0, j1] - s[i1, j0] + s[i0, j0]
        return count > 0

    # ------------------------------------------------------------------ queries
    def pose_collides(self, vehicle: Vehicle, x: float, y: float, theta: float) -> bool:
        """Whether the footprint at one pose overlaps or touches an occupied cell (the contact rule); no map-bounds test."""
        if not self._objects:
            return False
        data = fcl.CollisionData()
        self.manager.collide(self._place(vehicle, x, y, theta), data, fcl.defaultCollisionCallback)
        return bool(data.result.is_collision)

    def collides(self, poses: Any, vehicle: Vehicle) -> np.ndarray:
        """Boolean (M,): the footprint at each pose overlaps an occupied cell (map bounds not included)."""
        p = self._poses(poses)
        out = np.zeros(p.shape[0], dtype=bool)
        if not self._objects:
            return out
        for k in np.flatnonzero(self.near_obstacles(p, vehicle)):
            out[k] = self.pose_collides(vehicle, p[k, 0], p[k, 1], p[k, 2])
        return out

    def pose_free(self, vehicle: Vehicle, x: float, y: float, theta: float) -> bool:
        """Whether the footprint at one pose lies inside the map and touches no occupied cell.

        Scalar fast path for sampling planners: plain floats, the summed-area pre-filter, fcl only near obstacles.
        """
        c, s = math.cos(theta), math.sin(theta)
        f, r, w = vehicle.front, vehicle.rear, 0.5 * vehicle.width
        xs = (x + c * f - s * w, x + c * f + s * w, x - c * r + s * w, x - c * r - s * w)
        ys = (y + s * f + c * w, y + s * f - c * w, y - s * r - c * w, y - s * r + c * w)
        x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
        xmin, xmax, ymin, ymax = self.extent
        if x0 < xmin or x1 > xmax or y0 < ymin or y1 > ymax:
            return False
        res, (ox, oy) = self.resolution, self.origin
        j0 = min(max(int(math.floor((x0 - _AABB_PAD - ox) / res)), 0), self.width)
        j1 = min(max(int(math.floor((x1 + _AABB_PAD - ox) / res)) + 1, 0), self.width)
        i0 = min(max(int(math.floor((y0 - _AABB_PAD - oy) / res)), 0), self.height)
        i1 = min(max(int(math.floor((y1 + _AABB_PAD - oy) / res)) + 1, 0), self.height)
        sat = self._sat
        if sat[i1, j1] - sat[i0, j1] - sat[i1, j0] + sat[i0, j0] == 0:
            return True
        return not self.pose_collides(vehicle, x, y, theta)

    def pose_clearance(self, vehicle: Vehicle, x: float, y: float, theta: float) -> float:
        """Exact distance [m] from the footprint rectangle to the nearest occupied cell (0 when touching or
        overlapping; ``inf`` on an obstacle-free grid). Map bounds are not included."""
        if not self._objects:
            return math.inf
        data = fcl.DistanceData()
        self.manager.distance(self._place(vehicle, x, y, theta, grown=False), data, fcl.defaultDistanceCallback)
        return max(float(data.result.min_distance), 0.0)

    def min_clearance(self, poses: Any, vehicle: Vehicle) -> tuple[float, int]:
        """Smallest footprint clearance [m] over poses and the index where it occurs (branch and bound).

        Poses are visited in order of a lower bound (distance from the footprint's centre to the
        nearest occupied cell minus the footprint's circumradius); the search stops as soon as the
        bound exceeds the best exact distance found, so the result is exact.
        """
        p = self._poses(poses)
        if not self._objects or p.shape[0] == 0:
            return math.inf, -1
        bound = self._clearance_lower_bound(p, vehicle)
        best, best_k = math.inf, -1
        for k in np.argsort(bound, kind="stable"):
            if bound[k] >= best:
                break
            d = self.pose_clearance(vehicle, p[k, 0], p[k, 1], p[k, 2])
            if d < best:
                best, best_k = d, int(k)
                if best == 0.0:
                    break
        return best, best_k

    def _clearance_lower_bound(self, p: np.ndarray, vehicle: Vehicle) -> np.ndarray:
        """Lower bound (M,) [m] on the footprint clearance: centre-to-nearest-cell distance minus circumradius."""
        if self._edt is None:
            from scipy.ndimage import distance_transform_edt

            self._edt = distance_transform_edt(~self.occupied) * self.resolution
        off = 0.5 * (vehicle.front - vehicle.rear)
        centre = p[:, :2] + off * np.column_stack([np.cos(p[:, 2]), np.sin(p[:, 2])])
        r, (ox, oy) = self.resolution, self.origin
        j = np.clip(np.floor((centre[:, 0] - ox) / r), 0, self.width - 1)
        i = np.clip(np.floor((centre[:, 1] - oy) / r), 0, self.height - 1)
        cell = np.column_stack([ox + (j + 0.5) * r, oy + (i + 0.5) * r])
        # The EDT is the distance from the centre c of the cell nearest the footprint centre q to the nearest
        # occupied cell centre; every point of that occupied cell lies within r/sqrt(2) of its centre, so the
        # distance from q to any occupied cell is at least EDT(c) - |q - c| - r/sqrt(2).
        to_cell = np.hypot(*(centre - cell).T)
        radius = math.hypot(0.5 * vehicle.length, 0.5 * vehicle.width)
        return self._edt[i.astype(np.int64), j.astype(np.int64)] - to_cell - r / math.sqrt(2.0) - radius


_WORLDS = PerGridCache(CollisionWorld)


def world_for(grid: OccupancyGrid) -> CollisionWorld:
    """The cached :class:`CollisionWorld` of ``grid`` (built on first use; dropped with the grid; thread-safe)."""
    return _WORLDS.get(grid)
