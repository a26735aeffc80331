"""Planning problems on city street maps: the fixed ``city`` split and the ``train-city`` windows.

A problem is drawn the way a user meets one: a city map (:mod:`.city`) of :data:`MAP_SIZE` metres at a
cell size drawn from :data:`RESOLUTIONS` (world frame, cells aligned with the map, the streets at any
rotation), the car on a drivable pose heading along the street (either way), the goal a drivable pose
6-20 m ahead whose footprint lies in the network's window, and on :data:`NOISY_SHARE` of the maps
sensor-like noise: speckle (single occupied 0.2 m squares anywhere off the start and goal footprints)
and unknown patches (cells no sensor saw; occupied, the map policy of :mod:`nnwarmstart.grid`) over the
off-road space and, more rarely, over stretches of road.

Every problem is kept only if the project's search (:func:`nnwarmstart.search.search_path`, forward
only, exact footprint, a generous budget that counts work, :data:`SEARCH_BUDGET_MS` of a
:class:`~nnwarmstart.workclock.WorkClock`, so that the split is the same on every machine) finds a path; its path, resampled to
:data:`~.scenario.REFERENCE_POSES` poses, is the problem's reference. A draw whose goal cannot be
reached is dropped and the next draw of the same index is tried (:class:`CityProblem` says how many
were dropped), so the split is fixed by its seed and the index alone.

Training windows (:func:`city_window`) pass the same problems through the conservative window
(:meth:`OccupancyGrid.local`) exactly as a user's map goes into the network, with the reference taken
into the start's frame; the map's rotation, resolution, density and noise are the domain randomization.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import zoom

from ..errors import InputError, NNWarmstartError
from ..footprint import Vehicle
from ..geometry import Pose, to_local
from ..grid import OccupancyGrid, footprint_in_window
from .city import CityMap, city, sample_drivable_pose
from .scenario import CITY_CATEGORIES, REFERENCE_POSES, Scenario

#: Side [m] of each problem's city map.
MAP_SIZE = 64.0
#: Cell sizes [m] the maps are drawn at (one per problem, uniformly).
RESOLUTIONS = (0.05, 0.075, 0.1, 0.15, 0.2)
#: Straight-line distance [m] from start to goal.
GOAL_DISTANCE = (6.0, 20.0)
#: Largest heading change [rad] from start to goal.
MAX_TURN = math.radians(110.0)
#: Share of the maps with sensor-like noise.
NOISY_SHARE = 0.4
#: Budget of the search that decides whether a drawn problem is kept, in work [ms] of a
#: :class:`~nnwarmstart.workclock.WorkClock` at :data:`SEARCH_WORK_UNIT_MS` per clock reading (one per
#: expansion and per shot): 2,000 readings, about 1 s of CPU time on a loaded 2-core machine.
SEARCH_BUDGET_MS = 1000.0
SEARCH_WORK_UNIT_MS = 0.5
#: Draws tried per index before giving up (never reached in the fixed split).
MAX_DRAWS = 40
_START_MARGIN = 14.0  # [m] from the map's edge to the start
_GOAL_MARGIN = 3.0  # [m] from the map's edge to the goal
_GOAL_TRIES = 400
_NOISE_CELL = 0.2  # [m] speckle comes in squares of this side at every resolution


@dataclass(frozen=True, eq=False)
class CityProblem:
    """A drawn city problem: the ``scenario`` (world frame), the ``city`` map it lies on, the ``draw``
    that was kept, ``dropped`` draws whose goal the search could not reach and ``unplaced`` draws on
    which no start or goal could be placed."""

    scenario: Scenario
    city: CityMap
    draw: int
    dropped: int
    unplaced: int


def _goal(cmap: CityMap, start: Pose, rng: np.random.Generator, vehicle: Vehicle) -> Pose | None:
    """A drivable pose :data:`GOAL_DISTANCE` ahead of ``start`` within :data:`MAX_TURN`, its footprint in
    the start's window and at least :data:`_GOAL_MARGIN` from the map's edge, or None."""
    size = cmap.layout.size_m
    for _ in range(_GOAL_TRIES):
        try:
            g = sample_drivable_pose(cmap, rng, vehicle, clearance=0.2, edge_margin=_GOAL_MARGIN, tries=20)
        except InputError:
            continue
        rel = g.relative_to(start)
        d = math.hypot(rel.x, rel.y)
        if not (GOAL_DISTANCE[0] <= d <= GOAL_DISTANCE[1]) or rel.x <= 2.0:
            continue
        if abs(math.atan2(math.sin(rel.theta), math.cos(rel.theta))) > MAX_TURN:
            continue
        if not footprint_in_window(vehicle.corners(np.array([rel.x, rel.y, rel.theta]))):
            continue
        if _GOAL_MARGIN <= g.x <= size - _GOAL_MARGIN and _GOAL_MARGIN <= g.y <= size - _GOAL_MARGIN:
            return g
    return None


def _footprint_zone(grid: OccupancyGrid, poses: list[Pose], vehicle: Vehicle, grow: float) -> np.ndarray:
    """Cells whose centres lie within ``grow`` [m] of the footprint at any of ``poses``."""
    rows, cols = grid.occupied.shape
    res = grid.resolution
    ox, oy = grid.origin
    xc = ox + (np.arange(cols) + 0.5) * res
    yc = oy + (np.arange(rows) + 0.5) * res
    zone = np.zeros((rows, cols), dtype=bool)
    half_l, half_w = vehicle.length / 2 + grow, vehicle.width / 2 + grow
    off = (vehicle.front - vehicle.rear) / 2
    for p in poses:
        c, s = math.cos(p.theta), math.sin(p.theta)
        cx, cy = p.x + c * off, p.y + s * off
        r = math.hypot(half_l, half_w)
        j0, j1 = max(int((cx - r - ox) / res), 0), min(int((cx + r - ox) / res) + 2, cols)
        i0, i1 = max(int((cy - r - oy) / res), 0), min(int((cy + r - oy) / res) + 2, rows)
        dx = xc[None, j0:j1] - cx
        dy = yc[i0:i1, None] - cy
        zone[i0:i1, j0:j1] |= (np.abs(c * dx + s * dy) <= half_l) & (np.abs(c * dy - s * dx) <= half_w)
    return zone


def _coarse_field(rng: np.random.Generator, shape: tuple[int, int], res: float, cell_m: float) -> np.ndarray:
    """A random field in [0, 1] at ``shape`` cells: uniform samples every ``cell_m`` metres, upsampled
    (nearest for the speckle squares, bilinear for smooth patches when ``cell_m`` is large)."""
    k = max(int(math.ceil(shape[0] * res / cell_m)) + 1, 2)
    coarse = rng.random((k, k))
    factor = cell_m / res
    order = 0 if cell_m <= _NOISE_CELL + 1e-9 else 1
    field = zoom(coarse, factor, order=order, grid_mode=order == 0, mode="nearest")
    out = np.ones(shape)
    r, c = min(shape[0], field.shape[0]), min(shape[1], field.shape[1])
    out[:r, :c] = field[:r, :c]
    return out


def add_sensor_noise(grid: OccupancyGrid, drivable: np.ndarray, keep_free: np.ndarray,
                     rng: np.random.Generator) -> OccupancyGrid:
    """``grid`` with speckle (occupied 0.2 m squares at a random density) and unknown patches (occupied:
    most over off-road space, some over the road), never on ``keep_free`` cells."""
    occ = grid.occupied.copy()
    res = grid.resolution
    speckle = _coarse_field(rng, occ.shape, res, _NOISE_CELL) < rng.uniform(0.0005, 0.004)
    unknown = np.zeros_like(occ)
    if rng.random() < 0.8:
        unknown |= ~drivable & (_coarse_field(rng, occ.shape, res, 6.0) > rng.uniform(0.55, 0.8))
    if rng.random() < 0.35:
        unknown |= drivable & (_coarse_field(rng, occ.shape, res, 4.0) > rng.uniform(0.85, 0.95))
    values = np.where(occ | speckle, 1, 0).astype(np.int8)
    values[unknown] = -1
    values[keep_free] = 0
    return OccupancyGrid.from_array(values, res, grid.origin, unknown_occupied=True)


def add_window_noise(scenario: Scenario, rng: np.random.Generator, vehicle: Vehicle | None = None) -> Scenario:
    """A stored window ``scenario`` (local frame, with a reference) with the sensor-like noise of
    :func:`add_sensor_noise` drawn straight into the window, for training: speckle at the same density
    per 0.2 m square, each speck two by two cells and some a cell or two more, as a world speck at any
    rotation comes out of the conservative window (measured on the stored noisy windows: 4-6 cells);
    on half of the windows unknown patches. Nothing is added within a random 0.15-0.45 m of the
    reference path's footprint, so the reference stays feasible; a ``city`` window becomes
    ``city_noisy``, other categories keep their names. A noisy copy costs milliseconds, where drawing a
    noisy city problem costs its admitting search."""
    if scenario.reference is None:
        raise InputError("window noise keeps the reference path free: the scenario needs a reference")
    vehicle = vehicle or Vehicle()
    grid = scenario.grid
    res, shape = grid.resolution, grid.occupied.shape
    path = [Pose(float(x), float(y), float(t)) for x, y, t in resample_path(scenario.reference, 160)[:, :3]]
    zone = _footprint_zone(grid, path, vehicle, float(rng.uniform(0.15, 0.45)))
    specks = _coarse_field(rng, shape, res, _NOISE_CELL) < 0.75 * rng.uniform(0.0005, 0.004)
    noise = specks.copy()
    for di, dj, share in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, 1.0), (2, 0, 0.2), (0, 2, 0.2), (1, 2, 0.2)):
        grow = specks & (rng.random(shape) < share) if share < 1.0 else specks
        noise[di:, dj:] |= grow[:shape[0] - di, :shape[1] - dj]
    if rng.random() < 0.5:
        noise |= _coarse_field(rng, shape, res, 4.0) > rng.uniform(0.85, 0.95)
    occupied = grid.occupied | (noise & ~zone)
    category = CITY_CATEGORIES[1] if scenario.category == CITY_CATEGORIES[0] else scenario.category
    return Scenario(OccupancyGrid(occupied, res, grid.origin), scenario.start, scenario.goal, scenario.reference,
                    category)


def resample_path(poses: np.ndarray, n: int = REFERENCE_POSES) -> np.ndarray:
    """``n`` poses (x, y, theta, kappa) evenly spaced in arc length along ``poses`` (M, 4): positions
    and curvatures linearly interpolated, headings along the unwrapped angle; first and last kept."""
    p = np.asarray(poses, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p[:, :2], axis=0).T))])
    t = np.linspace(0.0, s[-1], n)
    th = np.unwrap(p[:, 2])
    out = np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1]), np.interp(t, s, th),
                    np.interp(t, s, p[:, 3])], axis=1)
    out[0], out[-1] = p[0], p[-1]
    out[:, 2] = np.arctan2(np.sin(out[:, 2]), np.cos(out[:, 2]))
    return out


def city_problem(seed: int, index: int, vehicle: Vehicle | None = None, resolution: float | None = None,
                 budget_ms: float = SEARCH_BUDGET_MS) -> CityProblem:
    """Problem ``index`` of ``seed`` (deterministic): the first of its draws whose goal the search
    reaches. ``resolution`` [m] overrides the drawn cell size (the layout, poses and noise stay those
    of the seed). Raises :class:`NNWarmstartError` if :data:`MAX_DRAWS` draws give none."""
    from ..search import search_path
    from ..workclock import WorkClock

    vehicle = vehicle or Vehicle()
    dropped = unplaced = 0
    for draw in range(MAX_DRAWS):
        rng = np.random.default_rng([int(seed), int(index), draw, 23])
        res = float(rng.choice(RESOLUTIONS)) if resolution is None else float(resolution)
        noisy = bool(rng.random() < NOISY_SHARE)
        cmap = city(int(rng.integers(2**31)), MAP_SIZE, res)
        try:
            start = sample_drivable_pose(cmap, rng, vehicle, clearance=0.3, edge_margin=_START_MARGIN, tries=300)
        except InputError:
            unplaced += 1
            continue
        goal = _goal(cmap, start, rng, vehicle)
        if goal is None:
            unplaced += 1
            continue
        grid = cmap.grid
        if noisy:
            keep = _footprint_zone(grid, [start, goal], vehicle, 0.3)
            grid = add_sensor_noise(grid, cmap.drivable, keep, rng)
        found = search_path(grid, start, goal, vehicle, budget_ms=budget_ms, clock=WorkClock(SEARCH_WORK_UNIT_MS))
        if not found.found:
            dropped += 1
            continue
        reference = resample_path(found.poses)
        reference[0, 3] = 0.0
        category = CITY_CATEGORIES[int(noisy)]
        scenario = Scenario(grid, start, Pose(goal.x, goal.y, goal.theta, float(reference[-1, 3])), reference, category)
        return CityProblem(scenario, CityMap(grid, cmap.drivable, cmap.layout), draw, dropped, unplaced)
    raise NNWarmstartError(f"no city problem found in {MAX_DRAWS} draws (seed {seed}, index {index})")


def add_road_clutter(grid: OccupancyGrid, drivable: np.ndarray, keep_free: np.ndarray, rng: np.random.Generator,
                     count: int) -> OccupancyGrid:
    """``grid`` with ``count`` small obstacles (cones, bins, debris: squares and discs of 0.3-0.9 m) at
    random places on the road surface, none on ``keep_free`` cells (the obstacle-density randomization
    of the training windows)."""
    occ = grid.occupied.copy()
    res = grid.resolution
    cand = np.flatnonzero(drivable & ~keep_free)
    if cand.size == 0 or count <= 0:
        return grid
    for flat in rng.choice(cand, size=min(int(count), cand.size), replace=False):
        i, j = divmod(int(flat), occ.shape[1])
        half = max(int(round(rng.uniform(0.15, 0.45) / res)), 0)
        yy, xx = np.ogrid[-half:half + 1, -half:half + 1]
        blob = (xx * xx + yy * yy <= half * half) if rng.random() < 0.5 else np.ones((2 * half + 1,) * 2, bool)
        i0, j0 = max(i - half, 0), max(j - half, 0)
        i1, j1 = min(i + half + 1, occ.shape[0]), min(j + half + 1, occ.shape[1])
        occ[i0:i1, j0:j1] |= blob[i0 - (i - half):i1 - (i - half), j0 - (j - half):j1 - (j - half)]
    occ &= ~keep_free
    return OccupancyGrid(occ, res, grid.origin)


def city_window(seed: int, index: int, vehicle: Vehicle | None = None) -> Scenario:
    """City problem ``index`` of ``seed`` as the network sees it, for training: on half of the problems
    the road first gets up to 40 small obstacles (:func:`add_road_clutter`) off the reference path's
    footprint (grown by 0.15-0.5 m), then the map goes through the conservative window at the start
    (:meth:`OccupancyGrid.local`); start at the origin, goal and reference in the start's frame. The
    window inflates obstacles, so the judge never uses it."""
    vehicle = vehicle or Vehicle()
    problem = city_problem(seed, index, vehicle)
    sc = problem.scenario
    grid = sc.grid
    rng = np.random.default_rng([int(seed), int(index), 77])
    if rng.random() < 0.5:
        path = [Pose(float(x), float(y), float(t)) for x, y, t in resample_path(sc.reference, 160)[:, :3]]
        keep = _footprint_zone(grid, path, vehicle, float(rng.uniform(0.15, 0.5)))
        grid = add_road_clutter(grid, problem.city.drivable, keep, rng, int(rng.integers(1, 41)))
    window = grid.local(sc.start)
    ref = np.array(sc.reference, copy=True)
    ref[:, :3] = to_local(ref[:, :3], sc.start)
    ref[0] = (0.0, 0.0, 0.0, 0.0)
    ref = np.asarray(ref, dtype=np.float32).astype(np.float64)
    return Scenario(window, Pose(0.0, 0.0, 0.0, 0.0), Pose.from_array(ref[-1]), ref, sc.category)
