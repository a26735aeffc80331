"""The global route: a shortest path for the car's rear axle over the whole map, on its clearance field.

Why a 2-D search: the route only has to say which streets to take; the local planner makes every
maneuver along it feasible for the car. The map is pooled into cells of ``RouteConfig.cell`` metres
(a pooled cell is occupied when any of the map's cells in it is, so clearances are never overstated),
the Euclidean distance to the nearest occupied pooled cell is the clearance, and cells whose clearance
is below ``half width + margin`` are closed. Dijkstra on the 8-connected cells (``scipy.sparse.csgraph``)
weighs each step by its length times ``1 + weight * max(0, preferred - clearance)``, so the route keeps to
the middle of the free space where it can. The cell path is smoothed by repeated neighbour averaging
(ends fixed), undoing any smoothing step that would bring a point under the required clearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..collision import block_any
from ..errors import InputError
from ..footprint import Vehicle
from ..geometry import Pose, wrap_angle
from ..grid import OccupancyGrid


@dataclass(frozen=True)
class RouteConfig:
    """``cell`` [m]: size of the pooled cells; ``margin`` [m]: clearance beyond half the car's width that a
    route point needs; ``preferred`` [m] clearance below which a step costs more, by ``weight`` per metre
    missing; ``spacing`` [m] between the route's points; ``smoothing`` passes of neighbour averaging; ``stub`` [m]:
    the route leaves the start and reaches the goal along their headings over this length, and the cells
    within ``closed_radius`` [m] behind the start and beyond the goal, and inside the circles of the tightest
    turn beside them, are closed to it (the car drives forward only; :func:`plan_route` with
    ``forward_only=False`` uses neither)."""

    cell: float = 0.5
    margin: float = 0.45
    preferred: float = 3.0
    weight: float = 1.5
    spacing: float = 0.5
    smoothing: int = 60
    stub: float = 4.0
    closed_radius: float = 8.0


@dataclass(frozen=True, eq=False)
class Route:
    """A route: ``points`` (N, 2) [m] in the map's frame, ``s`` (N,) arc length [m], ``heading`` (N,) [rad]."""

    points: np.ndarray
    s: np.ndarray
    heading: np.ndarray

    @property
    def length(self) -> float:
        """Length of the route [m]."""
        return float(self.s[-1])

    def pose_at(self, s: float) -> Pose:
        """The point of the route at arc length ``s`` [m] (clipped to the route), heading along it."""
        s = min(max(float(s), 0.0), self.length)
        k = int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2))
        t = (s - self.s[k]) / max(self.s[k + 1] - self.s[k], 1e-12)
        p = self.points[k] + t * (self.points[k + 1] - self.points[k])
        h = self.heading[k] + t * wrap_angle(self.heading[k + 1] - self.heading[k])
        return Pose(float(p[0]), float(p[1]), float(wrap_angle(h)))

    def project(self, x: float, y: float, near: float | None = None, window: float = 15.0) -> float:
        """Arc length [m] of the route point nearest ``(x, y)``; with ``near``, among the points within
        ``window`` metres of arc of it (so a route that passes a place twice is followed in order)."""
        idx = np.arange(len(self.s))
        if near is not None:
            idx = idx[(self.s >= near - window) & (self.s <= near + window)]
            if idx.size == 0:
                idx = np.arange(len(self.s))
        a, b = self.points[idx[:-1]], self.points[idx[1:]] if idx.size > 1 else self.points[idx]
        if idx.size == 1:
            return float(self.s[idx[0]])
        d = b - a
        t = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / np.maximum((d * d).sum(1), 1e-12), 0.0, 1.0)
        q = a + t[:, None] * d
        k = int(np.argmin(np.hypot(q[:, 0] - x, q[:, 1] - y)))
        return float(self.s[idx[k]] + t[k] * (self.s[idx[k + 1]] - self.s[idx[k]]))


def clearance_field(grid: OccupancyGrid, cell: float) -> tuple[np.ndarray, float]:
    """Distance [m] from each pooled cell's centre to the nearest occupied pooled cell (the map's edge
    counts as occupied), and the pooled cell size actually used (a whole number of map cells)."""
    from scipy.ndimage import distance_transform_edt

    k = max(1, int(round(cell / grid.resolution)))
    occ = block_any(np.asarray(grid.occupied), k, fill=True)
    framed = np.ones((occ.shape[0] + 2, occ.shape[1] + 2), dtype=bool)
    framed[1:-1, 1:-1] = occ
    size = k * grid.resolution
    dist = distance_transform_edt(~framed)[1:-1, 1:-1] * size
    return dist, size


def plan_route(grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None,
               config: RouteConfig | None = None, forward_only: bool = True) -> Route:
    """The route from ``start`` to ``goal`` (map frame) over ``grid``; raises
    :class:`~nnwarmstart.errors.InputError` when the goal cannot be reached in the clearance field.
    ``forward_only``: the route leaves the start and reaches the goal along their headings (stubs and
    closed cells, see :class:`RouteConfig`); False: the plain shortest route between the two positions (a
    car that may reverse turns or parks with a maneuver the local planner finds)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    vehicle = Vehicle() if vehicle is None else vehicle
    cfg = RouteConfig() if config is None else config
    dist, size = clearance_field(grid, cfg.cell)
    need = vehicle.width / 2 + cfg.margin
    rows, cols = dist.shape
    ox, oy = grid.origin
    open_ = dist >= need

    def cell_of(p: Pose) -> int:
        i = int(np.clip((p.y - oy) // size, 0, rows - 1))
        j = int(np.clip((p.x - ox) // size, 0, cols - 1))
        if open_[i, j]:
            return i * cols + j
        # the nearest open cell within 3 m (a pose next to a parked car may sit in a closed cell)
        r = int(math.ceil(3.0 / size))
        ii, jj = np.mgrid[max(i - r, 0):min(i + r + 1, rows), max(j - r, 0):min(j + r + 1, cols)]
        ok = open_[ii, jj]
        if not ok.any():
            raise InputError(f"no open route cell within 3 m of ({p.x:.2f}, {p.y:.2f})")
        d = np.where(ok, (ii - i) ** 2 + (jj - j) ** 2, np.iinfo(np.int64).max)
        k = int(np.argmin(d))
        return int(ii.ravel()[k] * cols + jj.ravel()[k])

    # a forward-only car leaves the start along its heading and arrives along the goal's: the route starts
    # at a point ``stub`` ahead of the start and ends at one ``stub`` behind the goal, with the half discs
    # behind the start and beyond the goal closed, and the discs of the tightest turns beside them (so it
    # cannot turn on the spot: a U-turn swings out as wide as the car must)
    stub = cfg.stub if forward_only else 0.0
    ahead = Pose(start.x + stub * math.cos(start.theta), start.y + stub * math.sin(start.theta), start.theta)
    behind = Pose(goal.x - stub * math.cos(goal.theta), goal.y - stub * math.sin(goal.theta), goal.theta)
    ci, cj = np.mgrid[0:rows, 0:cols]
    cx, cy = ox + (cj + 0.5) * size, oy + (ci + 0.5) * size
    radius = 1.0 / vehicle.kappa_max
    for pose, sign in ((start, -1.0), (goal, 1.0)) if forward_only else ():
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        dx, dy = cx - pose.x, cy - pose.y
        along = dx * c + dy * s
        shut = (np.hypot(dx, dy) <= cfg.closed_radius) & (sign * along > 0.5 * size)
        for side in (-1.0, 1.0):  # the two circles of the tightest turn: a forward car cannot reach into them
            shut |= np.hypot(dx + side * radius * s, dy - side * radius * c) < radius - size
        open_ &= ~shut
    a, b = cell_of(ahead), cell_of(behind)
    cost = 1.0 + cfg.weight * np.maximum(cfg.preferred - dist, 0.0)
    src, dst, w = [], [], []
    flat = np.arange(rows * cols).reshape(rows, cols)
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        i0, i1 = max(0, -di), rows - max(0, di)
        j0, j1 = max(0, -dj), cols - max(0, dj)
        u = flat[i0:i1, j0:j1]
        v = flat[i0 + di:i1 + di, j0 + dj:j1 + dj]
        ok = open_[i0:i1, j0:j1] & open_[i0 + di:i1 + di, j0 + dj:j1 + dj]
        step = size * math.hypot(di, dj)
        c = 0.5 * (cost[i0:i1, j0:j1] + cost[i0 + di:i1 + di, j0 + dj:j1 + dj]) * step
        src.append(u[ok])
        dst.append(v[ok])
        w.append(c[ok])
    src, dst, w = np.concatenate(src), np.concatenate(dst), np.concatenate(w)
    graph = coo_matrix((np.concatenate([w, w]), (np.concatenate([src, dst]), np.concatenate([dst, src]))),
                       shape=(rows * cols, rows * cols)).tocsr()
    d, pred = dijkstra(graph, indices=a, return_predecessors=True)
    if not np.isfinite(d[b]):
        raise InputError(f"the goal ({goal.x:.2f}, {goal.y:.2f}) cannot be reached from the start "
                         f"({start.x:.2f}, {start.y:.2f}) with {need:.2f} m of clearance")
    chain = [b]
    while chain[-1] != a:
        chain.append(int(pred[chain[-1]]))
    cells = np.array(chain[::-1])
    pts = np.stack([ox + (cells % cols + 0.5) * size, oy + (cells // cols + 0.5) * size], axis=1)
    pts = np.concatenate([[start.xy], [ahead.xy], pts[1:-1] if len(pts) > 2 else np.zeros((0, 2)), [behind.xy],
                          [goal.xy]])
    pts = _resample(pts, cfg.spacing)
    pts = _smooth(pts, np.where(open_, dist, 0.0), size, (ox, oy), need, cfg.smoothing)
    pts = _resample(pts, cfg.spacing)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.diff(pts, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    heading = np.concatenate([h, h[-1:]])
    return Route(pts, s, heading)


def _resample(pts: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline ``pts`` resampled at (at most) ``spacing`` [m], ends kept."""
    seg = np.hypot(*np.diff(pts, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    pts = pts[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    if s[-1] <= 0:
        return np.stack([pts[0], pts[0] + 1e-3])
    n = max(2, int(math.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])], axis=1)


def _smooth(pts: np.ndarray, dist: np.ndarray, size: float, origin: tuple[float, float], need: float,
            passes: int) -> np.ndarray:
    """Neighbour averaging of the inner points, undone where a point would lose its clearance."""
    rows, cols = dist.shape

    def clear(p: np.ndarray) -> np.ndarray:
        j = np.clip(((p[:, 0] - origin[0]) // size).astype(int), 0, cols - 1)
        i = np.clip(((p[:, 1] - origin[1]) // size).astype(int), 0, rows - 1)
        return dist[i, j]

    p = pts.copy()
    base_ok = clear(p) >= need
    for _ in range(passes):
        q = p.copy()
        q[1:-1] = 0.25 * p[:-2] + 0.5 * p[1:-1] + 0.25 * p[2:]
        bad = (clear(q) < need) & base_ok
        q[bad] = p[bad]
        p = q
    return p
