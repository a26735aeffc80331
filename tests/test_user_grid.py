"""Planning on the user's own grid: a truly conservative window for the network, refinement and
verification on the user's cells.

The geometry tests compare against exact polygon overlap (shapely). The planning tests build 0.05 m maps
as ROS costmaps are, with the obstacles drawn at the map's own cells."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from eval.feasibility import check_feasible
from nnwarmstart import OccupancyGrid, Planner, Pose
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import to_world
from nnwarmstart.collision import polygons_overlap
from nnwarmstart.raster import crop_grid, window_bounds

EPS = 1e-9


def _cells(grid: OccupancyGrid):
    r, (ox, oy) = grid.resolution, grid.origin
    return unary_union([box(ox + j * r, oy + i * r, ox + (j + 1) * r, oy + (i + 1) * r)
                        for i, j in zip(*np.nonzero(grid.occupied))])


@st.composite
def maps(draw):
    res = draw(st.sampled_from([0.03, 0.05, 0.1, 0.2, 0.37, 0.6]))
    h, w = draw(st.integers(4, 30)), draw(st.integers(4, 30))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < draw(st.floats(0.02, 0.4))
    origin = (draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0)))
    return OccupancyGrid(occ, res, origin)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid=maps(), fx=st.floats(0.0, 1.0), fy=st.floats(0.0, 1.0), theta=st.floats(-math.pi, math.pi),
       resolution=st.sampled_from([0.1, 0.2, 0.33]), rear=st.floats(0.0, 1.0),
       outside=st.booleans())
def test_window_cell_occupied_exactly_when_its_square_overlaps_an_occupied_cell(grid, fx, fy, theta, resolution,
                                                                                rear, outside):
    x0, x1, y0, y1 = grid.extent
    start = Pose(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0), theta)
    size = 8
    win = grid.local(start, size=size, resolution=resolution, rear=rear, outside_occupied=outside)
    occupied, on_map = _cells(grid), box(x0, y0, x1, y1)
    ox, oy = win.origin
    for a in range(size):
        for b in range(size):
            sq = box(ox + b * resolution, oy + a * resolution, ox + (b + 1) * resolution, oy + (a + 1) * resolution)
            sq = affinity.translate(affinity.rotate(sq, theta, origin=(0, 0), use_radians=True), start.x, start.y)
            area = sq.intersection(occupied).area + (sq.difference(on_map).area if outside else 0.0)
            if area > EPS:
                assert win.occupied[a, b], f"cell {a, b} overlaps {area:.3g} m^2 of obstacle but is free"
            if win.occupied[a, b]:
                touches = sq.distance(occupied) < EPS or (outside and not on_map.contains(sq))
                assert touches, f"cell {a, b} is marked but is {sq.distance(occupied):.3g} m from any obstacle"


@st.composite
def fine_maps(draw):
    # source cells at most half a window cell: the window's 2 x 2 paths (one row or column of window cells
    # without the separating-axis test, the separating-axis test only around window-cell corners)
    res = draw(st.sampled_from([0.02, 0.05, 0.07, 0.1]))
    n = draw(st.integers(10, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    occ = rng.random((n, n)) < draw(st.floats(0.01, 0.3))
    return OccupancyGrid(occ, res, (draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0))))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid=fine_maps(), fx=st.floats(0.2, 0.8), fy=st.floats(0.2, 0.8), theta=st.floats(-math.pi, math.pi))
def test_window_on_fine_cells_equals_exact_overlap(grid, fx, fy, theta):
    x0, x1, y0, y1 = grid.extent
    start = Pose(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0), theta)
    size, resolution = 12, 0.2
    win = grid.local(start, size=size, resolution=resolution, rear=1.0, outside_occupied=False)
    occupied = _cells(grid)
    ox, oy = win.origin
    for a in range(size):
        for b in range(size):
            sq = box(ox + b * resolution, oy + a * resolution, ox + (b + 1) * resolution, oy + (a + 1) * resolution)
            sq = affinity.translate(affinity.rotate(sq, theta, origin=(0, 0), use_radians=True), start.x, start.y)
            area = sq.intersection(occupied).area
            assert bool(win.occupied[a, b]) == (area > EPS) or (area <= EPS and sq.distance(occupied) < EPS), \
                f"cell {a, b}: marked {win.occupied[a, b]}, overlap {area:.3g} m^2"


@settings(max_examples=40, deadline=None)
@given(grid=maps(), data=st.data())
def test_polygons_overlap_equals_exact_polygon_overlap(grid, data):
    x0, x1, y0, y1 = grid.extent
    polys = []
    for _ in range(12):
        cx, cy = data.draw(st.floats(x0 - 0.5, x1 + 0.5)), data.draw(st.floats(y0 - 0.5, y1 + 0.5))
        th = data.draw(st.floats(-math.pi, math.pi))
        length, width = data.draw(st.floats(0.02, 2.0)), data.draw(st.floats(0.02, 2.0))
        body = np.array([[length, width], [length, -width], [-length, -width], [-length, width]]) / 2
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        polys.append(body @ rot.T + [cx, cy])
    got = polygons_overlap(grid, np.array(polys), outside=True)
    occupied, on_map = _cells(grid), box(x0, y0, x1, y1)
    for k, pts in enumerate(polys):
        poly = Polygon(pts)
        area = poly.intersection(occupied).area + poly.difference(on_map).area
        if area > EPS:
            assert got[k]
        if got[k]:
            assert poly.distance(occupied) < EPS or not on_map.contains(poly)


def test_crop_keeps_the_user_cells():
    rng = np.random.default_rng(3)
    grid = OccupancyGrid(rng.random((400, 300)) > 0.8, 0.05, (-3.0, 2.0))
    start = Pose(4.0, 9.0, 0.7)
    crop = crop_grid(grid, window_bounds(start, 128, 0.2, (-1.4, -12.8)))
    assert crop.resolution == grid.resolution
    j0 = round((crop.origin[0] - grid.origin[0]) / 0.05)
    i0 = round((crop.origin[1] - grid.origin[1]) / 0.05)
    assert np.array_equal(crop.occupied, grid.occupied[i0:i0 + crop.height, j0:j0 + crop.width])


# ---------------------------------------------------------------------------------------------- planning
@pytest.fixture(scope="module")
def planner():
    return Planner.default()


def _corners_inside(poses: np.ndarray, vehicle: Vehicle, xmin: float, xmax: float, ymin: float, ymax: float) -> bool:
    c = vehicle.corners(poses[:, :3])
    inside = (c[..., 0] > xmin) & (c[..., 0] < xmax) & (c[..., 1] > ymin) & (c[..., 1] < ymax)
    return bool(inside.any())


@pytest.mark.parametrize("theta", [0.0, math.radians(37)])
def test_one_cell_wall_is_in_the_window_and_no_plan_passes_it(planner, theta):
    # a 0.05 m map; a wall one cell thick across the whole road, 10 m ahead of the start
    res = 0.05
    occ = np.zeros((800, 800), dtype=bool)
    start = Pose(10.0, 10.0, theta)
    ii, jj = np.mgrid[0:800, 0:800]
    cx, cy = (jj + 0.5) * res - start.x, (ii + 0.5) * res - start.y
    along = cx * math.cos(theta) + cy * math.sin(theta)
    wall = np.abs(along - 10.025) < 0.5 * res * (abs(math.cos(theta)) + abs(math.sin(theta)))  # the line's cells
    if theta == 0.0:
        wall = jj == int((start.x + 10.0) / res)
    occ[wall] = True
    grid = OccupancyGrid(occ, res, (0.0, 0.0))
    window = grid.local(start)
    xs = window.origin[0] + (np.arange(128) + 0.5) * 0.2
    ys = window.origin[1] + (np.arange(128) + 0.5) * 0.2
    near_wall = np.abs(xs - 10.0) < 0.5
    # every row of the window that lies on the map has the wall
    on_map = grid.contains(to_world(np.stack([np.full(128, 10.0), ys], -1), start))
    assert np.all(window.occupied[on_map][:, near_wall].any(axis=1))
    goal = Pose(*to_world(np.array([[16.0, 0.5, 0.0]]), start)[0])
    for refine in (False, True):
        result = planner.plan(grid, start, goal, refine=refine, check=True)
        assert not result.ok
        assert result.status != "refined"
        assert result.feasible is False  # the network's path runs into the wall; the judge sees it


def _wall_alongside(clearance_shift: float) -> tuple[OccupancyGrid, Pose]:
    """A 0.05 m map with a long straight wall to the left of a car at 37 deg, drawn at the map's own cells:
    a cell is occupied when its square reaches beyond the line 0.86 + ``clearance_shift`` m left of the axis."""
    res, th = 0.05, math.radians(37)
    start = Pose(20.013, 20.027, th)
    n = 1200
    ii, jj = np.mgrid[0:n, 0:n]
    nx, ny, tx, ty = -math.sin(th), math.cos(th), math.cos(th), math.sin(th)
    lat = np.full((n, n), -np.inf)
    lon_lo, lon_hi = np.full((n, n), np.inf), np.full((n, n), -np.inf)
    for di in (0, 1):
        for dj in (0, 1):
            x, y = (jj + dj) * res - start.x, (ii + di) * res - start.y
            lat = np.maximum(lat, x * nx + y * ny)
            lon = x * tx + y * ty
            lon_lo, lon_hi = np.minimum(lon_lo, lon), np.maximum(lon_hi, lon)
    occ = (lat > 0.86 + clearance_shift) & (lon_hi > -6.0) & (lon_lo < 30.0)
    return OccupancyGrid(occ, res, (0.0, 0.0)), start


def test_tight_start_refines_on_the_user_grid_though_the_window_closes_the_gap(planner):
    grid, start = _wall_alongside(0.19)
    vehicle = planner.vehicle
    foot = Polygon(vehicle.corners(np.array([start.x, start.y, start.theta])))
    near = crop_grid(grid, (start.x - 6, start.x + 6, start.y - 6, start.y + 6))
    clearance = foot.distance(_cells(near))
    assert 0.11 <= clearance <= 0.13
    # the conservative window inflates the wall into the car: the window alone would refuse the start
    window = grid.local(start)
    assert window.rectangle_collides(vehicle.corners(np.array([0.0, 0.0, 0.0])))
    goal = Pose(*to_world(np.array([[15.0, -6.0, -0.6]]), start)[0])
    result = planner.plan(grid, start, goal, time_limit_ms=3000.0, budget_ms=6000.0, check=True)
    assert result.status == "refined", result.refine_status
    assert result.ok and result.feasible
    assert check_feasible(result.path, grid, vehicle, start, goal).ok
    quick = planner.plan(grid, start, goal, check=True)  # the default budget: refined, or the search's path
    assert quick.ok and quick.feasible and check_feasible(quick.plan, grid, vehicle, start, goal).ok


def test_goal_before_a_wall_beside_a_parked_car_never_succeeds_with_a_corner_in_the_car(planner):
    res = 0.05
    grid = OccupancyGrid(np.zeros((500, 700), dtype=bool), res, (-5.0, -12.5))
    start = Pose(0.0, 0.0, 0.0)
    goal = Pose(15.0, 1.5, 0.0)
    vehicle = planner.vehicle
    wall_x = goal.x + vehicle.front + 0.2
    car = (goal.x - 2.0, wall_x, goal.y - 0.86 - 0.25 - 1.8, goal.y - 0.86 - 0.25)   # parked car, right side
    grid = grid.with_box(wall_x, wall_x + 1.0, -12.5, 12.5).with_box(*car)
    results = [planner.plan(grid, start, goal, check=True)]
    results.append(planner.plan(grid, start, goal, time_limit_ms=2000.0, check=True))
    from nnwarmstart.bspline import tree_path

    naive = tree_path(start, goal, np.zeros(14), depth=3)
    refined = planner.refiner.refine(grid, start, goal, naive, time_limit_ms=2000.0)
    for r in results:
        if r.ok:
            assert r.feasible
            dense = r.path.sample_dense(0.02).poses if r.path is not None else r.poses
            assert not _corners_inside(dense, vehicle, *car)
    if refined.solved:
        assert check_feasible(refined.path, grid, vehicle, start, goal).ok
        assert not _corners_inside(refined.path.sample_dense(0.02).poses, vehicle, *car)
    assert any(r.ok for r in results) or refined.solved  # the problem is feasible: something must solve it


def test_end_pose_checks_certified_by_the_window_agree_with_the_exact_test(planner):
    # prepare() clears an end footprint by the conservative window where it can and tests the user's cells
    # only for the rest: the verdict (PoseError or not) is the exact test's on every pose, near boxes too
    from nnwarmstart.errors import GoalError, PoseError
    from nnwarmstart.planning import prepare
    from nnwarmstart.raster import window_crop

    rng = np.random.default_rng(4)
    grid = OccupancyGrid.empty((800, 800), 0.05, (0.0, 0.0))
    for _ in range(40):
        x, y = rng.uniform(2.0, 38.0, 2)
        grid = grid.with_box(x, x + rng.uniform(0.05, 2.0), y, y + rng.uniform(0.05, 2.0))
    start = Pose(20.0, 20.0, float(rng.uniform(-math.pi, math.pi)))
    while grid.rectangle_collides(planner.vehicle.corners(start.as_array())):
        start = Pose(float(rng.uniform(12.0, 28.0)), float(rng.uniform(12.0, 28.0)), start.theta)
    crop = window_crop(grid, start)
    verdicts = set()
    for _ in range(150):
        d, a, th = rng.uniform(4.0, 20.0), rng.uniform(-0.8, 0.8), rng.uniform(-1.0, 1.0)
        goal = Pose(start.x + d * math.cos(start.theta + a), start.y + d * math.sin(start.theta + a), start.theta + th)
        exact = crop.rectangle_collides(planner.vehicle.corners(goal.as_array()))
        try:
            prepare(grid, start, goal, planner.vehicle, planner.options)
            raised = False
        except GoalError:
            continue
        except PoseError:
            raised = True
        assert raised == exact
        verdicts.add(exact)
    assert verdicts == {True, False}
