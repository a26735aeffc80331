"""City street maps: seeded road networks drawn into occupancy grids at any resolution and rotation.

What a map holds
    A street network (a jittered, rotated grid of blocks or irregular blocks from a Delaunay graph), with
    intersections of 3-5 arms at various angles, straight and curved roads whose widths vary (one to two
    lanes each way, with or without a parking lane), rounded curb corners, curbs (a thin occupied line at
    the road's edge), sidewalks, buildings set back behind them, cars parked along the curbs, clutter
    (bollards, poles, bins, on the sidewalks and in free stretches of the parking lanes) and open parking
    lots off the roads with rows of parked cars.

How it is drawn
    :func:`city_layout` builds the scene as vector geometry in the map's frame (polylines, rectangles,
    discs); :func:`draw_city` evaluates it at the centres of cells of any size. The road surface is the
    smooth union (a polynomial smooth minimum, whose blend radius rounds the curb corners) of the roads'
    and lots' signed distances, computed only in each element's bounding box, so a 200 m map at 0.05 m
    draws in seconds. Nothing rasterised is rotated: a rotated city is rotated geometry.

What a user gets
    :func:`city_map` ``(seed, size_m, resolution) -> OccupancyGrid``; :func:`city` the same with the
    layout and the road-surface mask (:class:`CityMap`); :func:`sample_drivable_pose` and
    :func:`drivable_poses` poses on the road surface, heading along the road, whose footprint is clear
    of every obstacle by a margin (for closed-loop benchmarks and for training problems).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..collision import grown_corners
from ..errors import InputError
from ..footprint import Vehicle
from ..geometry import Pose
from ..grid import OccupancyGrid

#: Network styles :func:`city_layout` draws.
CITY_STYLES = ("grid", "irregular")
#: Width [m] of a parking lane along a curb.
PARKING_LANE = 2.1
_MIN_ANGLE = math.radians(38.0)  # smallest angle between two arms of an intersection
_FAR = 1.0e3  # [m] signed distance standing for "far from every road"


@dataclass(frozen=True, eq=False)
class Road:
    """One street between two intersections: ``points`` (K, 2) [m] its centreline in the map's frame,
    ``half_width`` [m] from the centreline to the curb, ``parking`` (right, left) whether cars park along
    that curb (right/left as seen walking along ``points``)."""

    points: np.ndarray
    half_width: float
    parking: tuple[bool, bool]

    @property
    def length(self) -> float:
        """Length of the centreline [m]."""
        return float(np.sum(np.hypot(*np.diff(self.points, axis=0).T)))

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Points (K, 2) [m] and headings (K,) [rad] of the centreline at arc lengths ``s`` [m]."""
        seg = np.hypot(*np.diff(self.points, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=np.float64)), 0.0, cum[-1])
        k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
        t = (s - cum[k]) / np.maximum(seg[k], 1e-12)
        d = self.points[k + 1] - self.points[k]
        return self.points[k] + t[:, None] * d, np.arctan2(d[:, 1], d[:, 0])


@dataclass(frozen=True)
class Lot:
    """An open parking lot: a drivable rectangle centred at ``(x, y)`` [m], ``heading`` [rad] of its long
    side, ``length`` x ``width`` [m]; it joins the road it is attached to."""

    x: float
    y: float
    heading: float
    length: float
    width: float


@dataclass(frozen=True, eq=False)
class CityLayout:
    """The vector scene of a city map, in the map's frame [m] (cells span ``[0, size_m]`` on both axes).

    ``roads``; ``lots``; ``boxes`` (B, 5): occupied rectangles ``cx, cy, heading, length, width``
    (parked cars and bins, drawn as they are); ``buildings`` (H, 5): the same for buildings, drawn only
    where they stay ``setback`` [m] beyond every curb; ``discs`` (D, 3): ``x, y, radius`` of poles and
    bollards; ``curb_width`` [m]; ``fillet`` [m]: the blend radius that rounds the curb corners;
    ``style``: ``grid`` or ``irregular``; ``seed``."""

    size_m: float
    roads: tuple[Road, ...]
    lots: tuple[Lot, ...]
    boxes: np.ndarray
    buildings: np.ndarray
    discs: np.ndarray
    curb_width: float
    fillet: float
    setback: float
    style: str
    seed: int


@dataclass(frozen=True, eq=False)
class CityMap:
    """A drawn city: ``grid`` (occupied: curbs, buildings, parked cars, clutter; the map's edge counts as
    occupied for a planner, as for any grid), ``drivable`` (rows, cols) bool: the road and lot surface
    before the parked cars and clutter were placed on it, and the ``layout`` it was drawn from."""

    grid: OccupancyGrid
    drivable: np.ndarray
    layout: CityLayout


# --------------------------------------------------------------------------------------------- layout
def _grid_nodes(rng: np.random.Generator, size: float) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """A jittered, rotated lattice of intersections covering the map and one block beyond it, with its
    4-neighbour streets, a few diagonals (5-arm intersections) and some streets removed (T-junctions)."""
    sx, sy = rng.uniform(38.0, 70.0, 2)
    alpha = rng.uniform(-math.pi, math.pi)
    c, s = math.cos(alpha), math.sin(alpha)
    half = size / 2.0 + 1.5 * max(sx, sy)
    nx, ny = int(math.ceil(2 * half / sx)) + 1, int(math.ceil(2 * half / sy)) + 1
    index = {}
    pts = []
    for a in range(nx):
        for b in range(ny):
            u = -half + a * sx + rng.uniform(-0.12, 0.12) * sx
            v = -half + b * sy + rng.uniform(-0.12, 0.12) * sy
            index[a, b] = len(pts)
            pts.append((size / 2 + c * u - s * v, size / 2 + s * u + c * v))
    edges = []
    for (a, b), k in index.items():
        if (a + 1, b) in index:
            edges.append((k, index[a + 1, b]))
        if (a, b + 1) in index:
            edges.append((k, index[a, b + 1]))
        if (a + 1, b + 1) in index and rng.random() < 0.08:
            edges.append((k, index[a + 1, b + 1]))
    nodes = np.array(pts)
    order = rng.permutation(len(edges))
    degree = np.bincount(np.array(edges).ravel(), minlength=len(nodes))
    kept = []
    for k in order:
        i, j = edges[k]
        if rng.random() < 0.14 and degree[i] >= 4 and degree[j] >= 4:
            degree[i] -= 1
            degree[j] -= 1
            continue
        kept.append(edges[k])
    return nodes, kept


def _irregular_nodes(rng: np.random.Generator, size: float) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Intersections spread by dart throwing (at least ``spacing`` apart) over the map and a margin, joined
    by the edges of their Delaunay triangulation that are not too long."""
    from scipy.spatial import Delaunay

    spacing = rng.uniform(34.0, 48.0)
    lo, hi = -1.3 * spacing, size + 1.3 * spacing
    pts: list[np.ndarray] = []
    for _ in range(int(40 * ((hi - lo) / spacing) ** 2)):
        p = rng.uniform(lo, hi, 2)
        if all(np.hypot(*(p - q)) >= spacing for q in pts):
            pts.append(p)
    nodes = np.array(pts)
    tri = Delaunay(nodes)
    edges = set()
    for simplex in tri.simplices:
        for a in range(3):
            i, j = sorted((int(simplex[a]), int(simplex[(a + 1) % 3])))
            if np.hypot(*(nodes[i] - nodes[j])) <= 2.1 * spacing:
                edges.add((i, j))
    return nodes, sorted(edges)


def _arm_heading(points: np.ndarray, at_start: bool) -> float:
    """Heading [rad] of a road's arm leaving its start (or end) node, over its first 8 m."""
    p = points if at_start else points[::-1]
    d = np.cumsum(np.hypot(*np.diff(p, axis=0).T))
    k = min(int(np.searchsorted(d, 8.0)) + 1, len(p) - 1)
    v = p[k] - p[0]
    return math.atan2(v[1], v[0])


def _centreline(rng: np.random.Generator, a: np.ndarray, b: np.ndarray, curved: bool) -> np.ndarray:
    """A straight centreline, or a quadratic Bezier bowed sideways by up to a fifth of its length."""
    if not curved:
        return np.stack([a, b])
    length = float(np.hypot(*(b - a)))
    n = np.array([a[1] - b[1], b[0] - a[0]]) / max(length, 1e-9)
    ctrl = (a + b) / 2 + n * rng.choice([-1.0, 1.0]) * rng.uniform(0.12, 0.22) * length * 2
    t = np.linspace(0.0, 1.0, max(8, int(length / 2.0)))[:, None]
    return (1 - t) ** 2 * a + 2 * (1 - t) * t * ctrl + t ** 2 * b


def _prune_angles(roads: list[tuple[int, int, np.ndarray]], n_nodes: int) -> list[tuple[int, int, np.ndarray]]:
    """Drop roads until no two arms of an intersection are closer than ``_MIN_ANGLE`` and none has more
    than 5 arms: of the closest pair of arms, the longer road goes."""
    roads = list(roads)
    while True:
        arms: dict[int, list[tuple[float, int]]] = {k: [] for k in range(n_nodes)}
        for r, (i, j, pts) in enumerate(roads):
            arms[i].append((_arm_heading(pts, True), r))
            arms[j].append((_arm_heading(pts, False), r))
        worst = None
        for node, items in arms.items():
            if len(items) < 2:
                continue
            items.sort()
            for k in range(len(items)):
                h1, r1 = items[k]
                h2, r2 = items[(k + 1) % len(items)]
                gap = (h2 - h1) % (2 * math.pi) if len(items) > 1 else 2 * math.pi
                if gap < _MIN_ANGLE or len(items) > 5:
                    longer = max((r1, r2), key=lambda r: float(np.hypot(*(roads[r][2][-1] - roads[r][2][0]))))
                    worst = longer
                    break
            if worst is not None:
                break
        if worst is None:
            return roads
        roads.pop(worst)


def city_layout(seed: int, size_m: float = 160.0, style: str | None = None) -> CityLayout:
    """The vector scene of a ``size_m`` x ``size_m`` city map drawn from ``seed`` (``style``: one of
    :data:`CITY_STYLES`, or None to let the seed choose)."""
    if not (isinstance(size_m, (int, float)) and 30.0 <= float(size_m) <= 2000.0):
        raise InputError(f"size_m must be a number in [30, 2000] m, got {size_m!r}")
    rng = np.random.default_rng([int(seed), 8117])
    if style is None:
        style = CITY_STYLES[int(rng.integers(len(CITY_STYLES)))]
    if style not in CITY_STYLES:
        raise InputError(f"style must be one of {', '.join(CITY_STYLES)} or None, got {style!r}")
    size = float(size_m)
    nodes, edges = (_grid_nodes if style == "grid" else _irregular_nodes)(rng, size)
    curved_share = 0.2 if style == "grid" else 0.4
    raw = [(i, j, _centreline(rng, nodes[i], nodes[j], rng.random() < curved_share)) for i, j in edges]
    raw = _prune_angles(raw, len(nodes))
    # keep the roads that reach into the map
    inside = [(i, j, p) for i, j, p in raw
              if np.any((p[:, 0] > -10) & (p[:, 0] < size + 10) & (p[:, 1] > -10) & (p[:, 1] < size + 10))
              or _segment_meets_square(p, size)]
    roads = []
    for _, _, pts in inside:
        lanes = rng.choice([1, 1, 2])  # lanes each way
        hw = lanes * rng.uniform(3.0, 3.6)
        parking = (bool(rng.random() < 0.55), bool(rng.random() < 0.45))
        hw += PARKING_LANE * max(parking)  # a parking lane on a side widens the road by one lane width
        roads.append(Road(pts, float(hw), parking))
    fillet = float(rng.uniform(3.0, 7.0))
    curb = float(rng.uniform(0.15, 0.3))
    setback = float(rng.uniform(2.0, 5.0))
    node_reach = _node_reach(nodes, inside, roads, fillet)
    boxes: list[tuple[float, ...]] = []
    buildings: list[tuple[float, ...]] = []
    discs: list[tuple[float, float, float]] = []
    lots: list[Lot] = []
    for (i, j, _), road in zip(inside, roads):
        length = road.length
        s0, s1 = node_reach[i], length - node_reach[j]
        for side, sign in ((0, -1.0), (1, 1.0)):  # right of the centreline is -normal
            _furnish_side(rng, road, side, sign, s0, s1, setback, curb, boxes, buildings, discs)
        if s1 - s0 > 30.0 and rng.random() < 0.3:
            lots.append(_lot(rng, road, s0, s1, curb, boxes, discs))
    return CityLayout(size, tuple(roads), tuple(lots), np.array(boxes, dtype=float).reshape(-1, 5),
                      np.array(buildings, dtype=float).reshape(-1, 5), np.array(discs, dtype=float).reshape(-1, 3),
                      curb, fillet, setback, style, int(seed))


def _segment_meets_square(points: np.ndarray, size: float) -> bool:
    """Whether a centreline passes over the map square (sampled every metre)."""
    seg = np.diff(points, axis=0)
    for p, d in zip(points[:-1], seg):
        t = np.linspace(0.0, 1.0, max(2, int(np.hypot(*d))))[:, None]
        q = p + t * d
        if np.any((q[:, 0] > 0) & (q[:, 0] < size) & (q[:, 1] > 0) & (q[:, 1] < size)):
            return True
    return False


def _node_reach(nodes: np.ndarray, ends: list[tuple[int, int, np.ndarray]], roads: list[Road], fillet: float) -> dict[int, float]:
    """Arc length [m] from each intersection within which nothing is parked or built along a road."""
    widest: dict[int, float] = {}
    for (i, j, _), road in zip(ends, roads):
        for k in (i, j):
            widest[k] = max(widest.get(k, 0.0), road.half_width)
    return {k: w + fillet + 3.0 for k, w in widest.items()}


def _furnish_side(rng: np.random.Generator, road: Road, side: int, sign: float, s0: float, s1: float,
                  setback: float, curb: float, boxes: list, buildings: list, discs: list) -> None:
    """Parked cars or clutter in the parking lane, clutter on the sidewalk and buildings behind it, along
    one side of ``road`` between arc lengths ``s0`` and ``s1``."""
    w = road.half_width
    s = s0 + rng.uniform(0.0, 3.0)
    while s < s1 - 5.0:  # the parking lane
        length = rng.uniform(4.2, 4.9)
        if road.parking[side] and rng.random() < 0.75:
            (p,), (h,) = road.at(s + length / 2)
            width = rng.uniform(1.7, 1.95)
            off = w - 0.25 - width / 2 - rng.uniform(0.0, 0.15)
            n = np.array([-math.sin(h), math.cos(h)]) * sign
            c = p + n * off
            boxes.append((c[0], c[1], h + rng.normal(0, 0.02), length, width))
        elif rng.random() < 0.12:  # a bin or cone at the curb where no car stands
            (p,), (h,) = road.at(s + length / 2)
            n = np.array([-math.sin(h), math.cos(h)]) * sign
            c = p + n * (w - rng.uniform(0.35, 0.8))
            boxes.append((c[0], c[1], h, rng.uniform(0.4, 0.7), rng.uniform(0.4, 0.7)))
        s += length + rng.uniform(0.4, 2.5)
    s = s0 + rng.uniform(0.0, 4.0)
    while s < s1:  # clutter on the sidewalk
        (p,), (h,) = road.at(s)
        n = np.array([-math.sin(h), math.cos(h)]) * sign
        c = p + n * (w + curb + rng.uniform(0.3, 0.9))
        if rng.random() < 0.5:
            discs.append((c[0], c[1], rng.uniform(0.06, 0.15)))
        else:
            boxes.append((c[0], c[1], h, rng.uniform(0.5, 0.8), rng.uniform(0.5, 0.8)))
        s += rng.uniform(4.0, 14.0)
    s = s0 - 4.0 + rng.uniform(0.0, 4.0)
    while s < s1 + 4.0:  # buildings behind the sidewalk
        front = rng.uniform(8.0, 26.0)
        depth = rng.uniform(8.0, 20.0)
        (p,), (h,) = road.at(min(max(s + front / 2, 0.0), road.length))
        n = np.array([-math.sin(h), math.cos(h)]) * sign
        c = p + n * (w + curb + setback + depth / 2)
        if rng.random() < 0.85:
            buildings.append((c[0], c[1], h, front, depth))
        s += front + rng.uniform(0.0, 6.0)


def _lot(rng: np.random.Generator, road: Road, s0: float, s1: float, curb: float, boxes: list, discs: list) -> Lot:
    """An open lot off one side of ``road`` with a row of parked cars (perpendicular bays) along its far
    side and a few bollards along its edges."""
    length = rng.uniform(20.0, min(40.0, s1 - s0 - 4.0))
    width = rng.uniform(18.0, 30.0)
    s = rng.uniform(s0 + length / 2, s1 - length / 2)
    (p,), (h,) = road.at(s)
    sign = rng.choice([-1.0, 1.0])
    n = np.array([-math.sin(h), math.cos(h)]) * sign
    c = p + n * (road.half_width + width / 2 - 1.0)
    along = np.array([math.cos(h), math.sin(h)])
    bay = rng.uniform(2.5, 2.9)
    for k in range(int((length - 2.0) // bay)):
        if rng.random() < 0.65:
            x = -length / 2 + 1.0 + (k + 0.5) * bay
            q = c + along * x + n * (width / 2 - 2.6)
            boxes.append((q[0], q[1], h + math.pi / 2, rng.uniform(4.2, 4.8), rng.uniform(1.7, 1.9)))
    for _ in range(int(rng.integers(0, 4))):
        q = c + along * rng.uniform(-length / 2 + 1, length / 2 - 1) + n * (width / 2 - 0.5)
        discs.append((q[0], q[1], rng.uniform(0.08, 0.15)))
    return Lot(float(c[0]), float(c[1]), float(h), float(length), float(width))


# --------------------------------------------------------------------------------------------- drawing
def _smooth_min(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum with blend radius ``k`` (rounds the concave corners of a union)."""
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


def _cell_window(bounds: tuple[float, float, float, float], shape: tuple[int, int], res: float
                 ) -> tuple[slice, slice, np.ndarray, np.ndarray] | None:
    """Rows/columns of the cells whose centres lie in ``bounds`` and those centres' x (cols,) and y (rows,)."""
    x0, x1, y0, y1 = bounds
    j0, j1 = max(int(math.floor(x0 / res)), 0), min(int(math.ceil(x1 / res)), shape[1])
    i0, i1 = max(int(math.floor(y0 / res)), 0), min(int(math.ceil(y1 / res)), shape[0])
    if j1 <= j0 or i1 <= i0:
        return None
    return slice(i0, i1), slice(j0, j1), (np.arange(j0, j1) + 0.5) * res, (np.arange(i0, i1) + 0.5) * res


def _road_distance(road: Road, shape: tuple[int, int], res: float, reach: float
                   ) -> tuple[slice, slice, np.ndarray] | None:
    """Signed distance [m] to the road's curb (negative on the road) in the road's bounding box grown by
    ``reach``: the distance to its centreline minus its half width, segment by segment."""
    p = road.points
    lo, hi = p.min(axis=0) - road.half_width - reach, p.max(axis=0) + road.half_width + reach
    box = _cell_window((lo[0], hi[0], lo[1], hi[1]), shape, res)
    if box is None:
        return None
    rows, cols, xc, yc = box
    d = np.full((len(yc), len(xc)), _FAR, dtype=np.float32)
    for a, b in zip(p[:-1], p[1:]):
        slo = np.minimum(a, b) - road.half_width - reach
        shi = np.maximum(a, b) + road.half_width + reach
        sub = _cell_window((slo[0], shi[0], slo[1], shi[1]), shape, res)
        if sub is None:
            continue
        r2, c2, x2, y2 = sub
        ab = b - a
        t = ((x2[None, :] - a[0]) * ab[0] + (y2[:, None] - a[1]) * ab[1]) / max(float(ab @ ab), 1e-12)
        np.clip(t, 0.0, 1.0, out=t)
        dist = np.hypot(x2[None, :] - a[0] - t * ab[0], y2[:, None] - a[1] - t * ab[1]).astype(np.float32)
        view = d[r2.start - rows.start:r2.stop - rows.start, c2.start - cols.start:c2.stop - cols.start]
        np.minimum(view, dist - road.half_width, out=view)
    return rows, cols, d


def _rect_mask(xc: np.ndarray, yc: np.ndarray, cx: float, cy: float, h: float, length: float, width: float,
               grow: float = 0.0) -> np.ndarray:
    """Cells (centres ``xc`` x ``yc``) inside the rectangle, grown by ``grow`` [m] on every side."""
    c, s = math.cos(h), math.sin(h)
    dx, dy = xc[None, :] - cx, yc[:, None] - cy
    u, v = dx * c + dy * s, -dx * s + dy * c
    return (np.abs(u) <= length / 2 + grow) & (np.abs(v) <= width / 2 + grow)


def _rect_distance(xc: np.ndarray, yc: np.ndarray, lot: Lot) -> np.ndarray:
    """Signed distance [m] to the edge of a lot's rectangle (negative inside)."""
    c, s = math.cos(lot.heading), math.sin(lot.heading)
    dx, dy = xc[None, :] - lot.x, yc[:, None] - lot.y
    qu = np.abs(dx * c + dy * s) - lot.length / 2
    qv = np.abs(-dx * s + dy * c) - lot.width / 2
    outside = np.hypot(np.maximum(qu, 0.0), np.maximum(qv, 0.0))
    return (outside + np.minimum(np.maximum(qu, qv), 0.0)).astype(np.float32)


def draw_city(layout: CityLayout, resolution: float) -> tuple[OccupancyGrid, np.ndarray]:
    """``layout`` drawn at cells of ``resolution`` [m] (origin (0, 0), ``size_m`` square): the occupancy grid
    and the road-surface mask (see :class:`CityMap`)."""
    if not (isinstance(resolution, (int, float)) and 0.02 <= float(resolution) <= 1.0):
        raise InputError(f"resolution must be a number in [0.02, 1] m, got {resolution!r}")
    res = float(resolution)
    n = int(round(layout.size_m / res))
    shape = (n, n)
    field = np.full(shape, _FAR, dtype=np.float32)
    reach = layout.fillet + layout.curb_width + layout.setback + 1.0
    k = layout.fillet
    for road in layout.roads:
        part = _road_distance(road, shape, res, reach)
        if part is not None:
            rows, cols, d = part
            field[rows, cols] = _smooth_min(field[rows, cols], d, k)
    for lot in layout.lots:
        half = math.hypot(lot.length, lot.width) / 2 + reach
        box = _cell_window((lot.x - half, lot.x + half, lot.y - half, lot.y + half), shape, res)
        if box is not None:
            rows, cols, xc, yc = box
            field[rows, cols] = _smooth_min(field[rows, cols], _rect_distance(xc, yc, lot), k)
    drivable = field < 0.0
    occupied = (field >= 0.0) & (field < layout.curb_width)
    for cx, cy, h, length, width in layout.buildings:
        half = math.hypot(length, width) / 2
        box = _cell_window((cx - half, cx + half, cy - half, cy + half), shape, res)
        if box is not None:
            rows, cols, xc, yc = box
            occupied[rows, cols] |= _rect_mask(xc, yc, cx, cy, h, length, width) & (field[rows, cols] >= layout.setback)
    for cx, cy, h, length, width in layout.boxes:
        half = math.hypot(length, width) / 2 + res
        box = _cell_window((cx - half, cx + half, cy - half, cy + half), shape, res)
        if box is not None:
            rows, cols, xc, yc = box
            occupied[rows, cols] |= _rect_mask(xc, yc, cx, cy, h, length, width)
    for cx, cy, r in layout.discs:
        box = _cell_window((cx - r - res, cx + r + res, cy - r - res, cy + r + res), shape, res)
        if box is not None:
            rows, cols, xc, yc = box
            occupied[rows, cols] |= np.hypot(xc[None, :] - cx, yc[:, None] - cy) <= r
    # an object smaller than a cell still occupies the cell it stands in
    centres = np.concatenate([layout.boxes[:, :2], layout.discs[:, :2]])
    j, i = np.floor(centres[:, 0] / res).astype(int), np.floor(centres[:, 1] / res).astype(int)
    on = (i >= 0) & (i < n) & (j >= 0) & (j < n)
    occupied[i[on], j[on]] = True
    return OccupancyGrid(occupied, res, (0.0, 0.0)), drivable


def city(seed: int, size_m: float = 160.0, resolution: float = 0.2, style: str | None = None) -> CityMap:
    """The city map of ``seed``: layout (:func:`city_layout`) drawn at ``resolution`` (:func:`draw_city`)."""
    layout = city_layout(seed, size_m, style)
    grid, drivable = draw_city(layout, resolution)
    return CityMap(grid, drivable, layout)


def city_map(seed: int, size_m: float = 160.0, resolution: float = 0.2, style: str | None = None) -> OccupancyGrid:
    """The occupancy grid of the city map of ``seed``: ``size_m`` square at cells of ``resolution`` [m],
    origin (0, 0)."""
    return city(seed, size_m, resolution, style).grid


# --------------------------------------------------------------------------------------------- poses
def sample_drivable_pose(cmap: CityMap, rng: np.random.Generator, vehicle: Vehicle | None = None,
                         clearance: float = 0.3, edge_margin: float = 8.0, tries: int = 500) -> Pose:
    """A pose on the road surface of ``cmap``: on a road, heading along it (either way, within 0.15 rad),
    its footprint grown by ``clearance`` [m] clear of every occupied cell, at least ``edge_margin`` [m]
    from the map's edge. Raises :class:`InputError` when ``tries`` draws find none."""
    vehicle = Vehicle() if vehicle is None else vehicle
    roads = cmap.layout.roads
    lengths = np.array([r.length for r in roads])
    size = cmap.layout.size_m
    grid = cmap.grid
    for _ in range(tries):
        road = roads[int(rng.choice(len(roads), p=lengths / lengths.sum()))]
        (p,), (h,) = road.at(rng.uniform(0.0, road.length))
        free = road.half_width - PARKING_LANE * max(road.parking) - vehicle.width / 2 - 0.3
        off = rng.uniform(-max(free, 0.0), max(free, 0.0))
        x, y = p[0] - math.sin(h) * off, p[1] + math.cos(h) * off
        if not (edge_margin <= x <= size - edge_margin and edge_margin <= y <= size - edge_margin):
            continue
        theta = h + (math.pi if rng.random() < 0.5 else 0.0) + rng.uniform(-0.15, 0.15)
        theta = math.atan2(math.sin(theta), math.cos(theta))
        corners = grown_corners(vehicle, np.array([[x, y, theta]]), clearance)[0]
        if not grid.rectangle_collides(corners):
            return Pose(float(x), float(y), float(theta))
    raise InputError(f"no drivable pose found in {tries} draws")


def drivable_poses(cmap: CityMap, n: int, seed: int, vehicle: Vehicle | None = None, clearance: float = 0.3
                   ) -> list[Pose]:
    """``n`` poses of :func:`sample_drivable_pose`, drawn with ``seed``."""
    rng = np.random.default_rng([int(seed), 4243])
    return [sample_drivable_pose(cmap, rng, vehicle, clearance) for _ in range(int(n))]
