"""The fallback search: narrow openings, walled-off goals, budgets, exactness of the footprint test,
Dubins curves, determinism, typed errors and the refiner seed it gives."""

import math
import time

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from eval.feasibility import check_feasible
from nnwarmstart.errors import GoalError, InputError, PoseError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose, wrap_angle
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.search import (DUBINS_WORDS, CellTable, FootprintChecker, SearchConfig, SearchResult, arc_poses, check_spacing,
                                dubins_distance, dubins_words, inflated_body, motion_factor, search_path)
from nnwarmstart.search import _dubins_pieces, _pieces_poses
from optimizer.search_seed import search_seed
from search_problems import narrow_opening, rotated_world, walled_off

VEHICLE = Vehicle()


def independent_violations(poses: np.ndarray, grid: OccupancyGrid, vehicle: Vehicle) -> list[str]:
    """Shapely check of a pose path: every footprint (at the poses and halfway between them, as the judge
    interpolates) must stay inside the map and not even touch an occupied cell square; |kappa| <= kappa_max
    in the kappa column and as heading change over distance; every step goes forward."""
    problems = []
    xmin, xmax, ymin, ymax = grid.extent
    mid = np.column_stack([0.5 * (poses[:-1, :2] + poses[1:, :2]),
                           poses[:-1, 2] + 0.5 * wrap_angle(np.diff(poses[:, 2]))])
    feet = np.vstack([poses[:, :3], mid])
    corners = vehicle.corners(feet)
    lo, hi = corners.reshape(-1, 2).min(0), corners.reshape(-1, 2).max(0)
    ii, jj = np.nonzero(grid.occupied)
    r, (ox, oy) = grid.resolution, grid.origin
    near = ((ox + (jj + 1) * r >= lo[0]) & (ox + jj * r <= hi[0]) & (oy + (ii + 1) * r >= lo[1]) & (oy + ii * r <= hi[1]))
    cells = [box(ox + j * r, oy + i * r, ox + (j + 1) * r, oy + (i + 1) * r) for i, j in zip(ii[near], jj[near])]
    tree = shapely.STRtree(cells)
    world = box(xmin, ymin, xmax, ymax)
    for k, c in enumerate(corners):
        poly = Polygon(c)
        if not world.contains(poly):
            problems.append(f"footprint {k} leaves the map")
        if len(tree.query(poly, predicate="intersects")):
            problems.append(f"footprint {k} touches an occupied cell")
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    if np.any(step > 0.1 + 1e-9):
        problems.append(f"poses {step.max():.3f} m apart")
    if np.any(np.abs(poses[:, 3]) > vehicle.kappa_max + 1e-9):
        problems.append("kappa column exceeds kappa_max")
    turn = np.abs(wrap_angle(np.diff(poses[:, 2])))
    if np.any(turn > vehicle.kappa_max * step * (1 + 1e-4) + 1e-12):  # arc vs chord: (k s)^2 / 24 < 1e-4
        problems.append("heading changes faster than kappa_max allows")
    forward = (
        np.diff(poses[:, 0]) * np.cos(poses[:-1, 2]) + np.diff(poses[:, 1]) * np.sin(poses[:-1, 2]))
    if np.any(forward <= 0):
        problems.append("a step does not go forward")
    return problems


def assert_valid_path(res: SearchResult, grid: OccupancyGrid, start: Pose, goal: Pose) -> None:
    assert res.found, res.status
    p = res.poses
    assert p.ndim == 2 and p.shape[1] == 4
    assert np.allclose(p[0, :3], [start.x, start.y, start.theta], atol=1e-9)
    assert np.allclose(p[-1, :2], [goal.x, goal.y], atol=1e-9)
    assert abs(wrap_angle(p[-1, 2] - goal.theta)) < 1e-9
    assert independent_violations(p, grid, VEHICLE) == []
    verdict = check_feasible(p, grid, VEHICLE, start, goal)
    assert verdict.ok, verdict.reasons
    jumps = np.abs(np.diff(np.concatenate([[start.kappa], p[:-1, 3]]))) > 1e-9
    assert res.g1 == bool(np.any(jumps)) and res.length > 0


def test_narrow_opening_is_found():
    grid, start, goal = narrow_opening(gap_per_side=0.2, resolution=0.1)
    res = search_path(grid, start, goal, VEHICLE, budget_ms=2000.0)
    assert_valid_path(res, grid, start, goal)
    # the path goes through the opening: some footprint lies across the wall's line
    assert np.any((res.poses[:, 0] > 14.0) & (res.poses[:, 0] < 14.4))


def test_opening_narrower_than_the_car_is_not_passed():
    grid, start, goal = narrow_opening(gap_per_side=-0.1, resolution=0.1)
    res = search_path(grid, start, goal, VEHICLE, budget_ms=60.0)
    assert res.status in ("no_path", "time_limit")
    assert res.poses.shape == (0, 4) and not res.g1


@pytest.mark.parametrize("gap", [0.0, 1.2])
def test_walled_off_goal_fails_within_budget(gap):
    grid, start, goal = walled_off(gap)
    budget = 50.0
    t = time.thread_time()
    res = search_path(grid, start, goal, VEHICLE, budget_ms=budget)
    spent = (time.thread_time() - t) * 1e3
    assert res.status in ("no_path", "time_limit")
    assert spent <= budget + 10.0 and res.time_ms <= budget + 10.0
    if gap == 0.0:  # a closed room is proven unreachable by the 2-D reachability, without expanding
        assert res.status == "no_path" and res.expansions == 0


def test_open_door_is_found():
    grid, start, goal = walled_off(2.6)
    assert_valid_path(search_path(grid, start, goal, VEHICLE, budget_ms=1000.0), grid, start, goal)


def test_fine_grid_and_rotated_start():
    grid, start, goal = rotated_world(resolution=0.05, heading_deg=37.0)
    assert grid.resolution == 0.05 and grid.shape == (800, 800)
    res = search_path(grid, start, goal, VEHICLE, budget_ms=2000.0)
    assert_valid_path(res, grid, start, goal)


def test_deterministic():
    grid, start, goal = narrow_opening(gap_per_side=0.3, resolution=0.1)
    a = search_path(grid, start, goal, VEHICLE, budget_ms=5000.0)
    b = search_path(grid, start, goal, VEHICLE, budget_ms=5000.0)
    assert a.found and a.status == b.status and a.expansions == b.expansions
    assert np.array_equal(a.poses, b.poses)


def test_scenarios_from_the_test_split():
    from nnwarmstart.scenarios import SPLITS, generate

    seed, _ = SPLITS["test"]
    found = 0
    for s in generate(12, seed):
        res = search_path(s.grid, s.start, s.goal, VEHICLE, budget_ms=1000.0)
        if res.found:
            found += 1
            assert_valid_path(res, s.grid, s.start, s.goal)
    assert found >= 11


def test_cell_table_agrees_with_separating_axes():
    rng = np.random.default_rng(3)
    grid = OccupancyGrid(rng.random((120, 150)) < 0.001, 0.1, (-2.0, -3.0))
    table = CellTable(grid.occupied, grid.resolution, grid.origin)
    n = 3000
    th = rng.uniform(-4.0, 4.0, n)
    th[:600] = rng.integers(-4, 4, 600) * (math.pi / 2)  # axis-aligned rectangles: horizontal edges
    poses = np.column_stack([rng.uniform(-2.0, 13.5, n), rng.uniform(-3.5, 9.5, n), th])
    corners = VEHICLE.corners(poses)
    got = table.collides(corners)
    want = np.array([grid.rectangle_collides(c) for c in corners])
    assert 0.2 < got.mean() < 0.9
    assert np.array_equal(got, want)
    # the search's checker (bounding box, then the rectangle scanline) gives the same verdicts; its inflated
    # rectangle collides wherever the car does, and more often
    assert np.array_equal(FootprintChecker(table, VEHICLE, 1e-9).collides(poses), want)
    grown = FootprintChecker(table, VEHICLE, 0.05).collides(poses)
    assert np.all(grown[want]) and grown.sum() > want.sum()


def test_motion_bound_between_checks():
    """No body corner moves more than motion_factor * ds over ds of rear-axle travel on any admissible arc."""
    f = motion_factor(VEHICLE)
    ds = check_spacing(VEHICLE, 0.05)
    assert math.isclose(f * ds / 2.0, 0.05)
    rng = np.random.default_rng(0)
    for k in rng.uniform(-VEHICLE.kappa_max, VEHICLE.kappa_max, 50).tolist() + [VEHICLE.kappa_max, 0.0]:
        s = np.linspace(0.0, ds, 200)
        p = arc_poses(np.float64(0.0), np.float64(0.0), np.float64(0.3), np.float64(k), s)
        c = VEHICLE.corners(p)
        moved = np.hypot(*(c - c[0]).transpose(2, 0, 1)).max()
        assert moved <= f * ds + 1e-12
    body = inflated_body(VEHICLE, 0.05)
    assert np.allclose(np.abs(body).max(0) - np.abs(VEHICLE.body_corners()).max(0), 0.05)


def test_dubins_words_reach_the_goal_and_match_ompl():
    from ompl import base as ob

    rho = 1.0 / VEHICLE.kappa_max
    space = ob.DubinsStateSpace(rho)
    a, b = space.allocState(), space.allocState()
    rng = np.random.default_rng(1)
    for _ in range(100):
        q0, q1 = rng.uniform(-12.0, 12.0, 3), rng.uniform(-12.0, 12.0, 3)
        q0[2], q1[2] = wrap_angle(q0[2]), wrap_angle(q1[2])
        lengths = dubins_words(q0[None], q1, rho)[0]
        for w, word in enumerate(DUBINS_WORDS):
            if np.isnan(lengths[w]).any():
                continue
            pieces = _dubins_pieces(q0, word, lengths[w], 1.0 / rho)
            end = _pieces_poses(pieces, 0.1)[-1]
            assert np.hypot(end[0] - q1[0], end[1] - q1[1]) < 1e-9
            assert abs(wrap_angle(end[2] - q1[2])) < 1e-9
        a.setXY(*q0[:2]); a.setYaw(q0[2])
        b.setXY(*q1[:2]); b.setYaw(q1[2])
        assert math.isclose(float(dubins_distance(q0[None], q1, rho)[0]), space.distance(a, b), rel_tol=1e-6, abs_tol=1e-6)


def test_seed_for_the_refiner():
    grid, start, goal = narrow_opening(gap_per_side=0.3, resolution=0.1)
    res = search_path(grid, start, goal, VEHICLE, budget_ms=5000.0)
    seed = search_seed(res, start, goal, n_control=12)
    assert seed.n_control == 12 and seed.degree == 7
    smp = seed.sample(512)
    assert np.allclose(smp.xy[0], [start.x, start.y]) and np.allclose(smp.xy[-1], [goal.x, goal.y], atol=1e-9)
    assert abs(wrap_angle(smp.heading[0] - start.theta)) < 1e-6 and abs(wrap_angle(smp.heading[-1] - goal.theta)) < 1e-6
    # the fit follows the search path (12 control points smooth its S-bends; 20 follow them closely)
    d = np.hypot(*(smp.xy[:, None, :] - res.poses[None, :, :2]).transpose(2, 0, 1))
    assert d.min(0).max() < 1.5 and d.min(0).mean() < 0.4
    fine = search_seed(res, start, goal, n_control=20).sample(512)
    d = np.hypot(*(fine.xy[:, None, :] - res.poses[None, :, :2]).transpose(2, 0, 1))
    assert d.min(0).max() < 0.4 and d.min(1).max() < 0.4
    with pytest.raises(InputError):
        search_seed(search_path(*walled_off(0.0), VEHICLE, budget_ms=50.0), start, goal)
    with pytest.raises(GoalError):
        search_seed(res, start, Pose(start.x - 5.0, start.y, 0.0))


def test_typed_errors():
    grid, start, goal = narrow_opening()
    with pytest.raises(InputError):
        search_path(grid.occupied, start, goal)
    with pytest.raises(InputError):
        search_path(grid, (3.0, 6.0, 0.0), goal)
    with pytest.raises(InputError):
        search_path(grid, start, goal, budget_ms=0.0)
    with pytest.raises(InputError):
        search_path(grid, start, goal, budget_ms=float("nan"))
    with pytest.raises(InputError):
        search_path(grid, start, goal, vehicle="car")
    with pytest.raises(PoseError):
        search_path(grid, Pose(14.2, 3.0, 0.0), goal)  # start footprint in the wall
    with pytest.raises(PoseError):
        search_path(grid, start, Pose(31.5, 15.0, 0.0))  # goal footprint off the map
    with pytest.raises(InputError):
        SearchConfig(n_curvatures=4)
    with pytest.raises(InputError):
        SearchConfig(margin=0.0)
    with pytest.raises(InputError):
        SearchConfig(shot_radii=(0.5,))
    with pytest.raises(InputError):
        SearchConfig(heuristic_weight=0.9)


def test_tight_problems_with_deferred_fine_checks():
    # a primitive's samples between its coarse ones are tested only when its child is expanded (a node
    # whose primitive collides there is dropped): on these tight maneuvers of the hard split (0.1-0.3 m
    # of clearance) a search that skipped that test returns paths the independent checks reject
    from nnwarmstart.scenarios import CATEGORIES, SPLITS, GeneratedScenario, split_categories

    seed, _ = SPLITS["hard"]
    cats = split_categories("hard")
    for k in (35, 75, 126, 271, 289, 444):
        s = GeneratedScenario(seed, k, "window", None, None if cats == CATEGORIES else cats).load()
        assert s.category.endswith("_tight")
        assert_valid_path(search_path(s.grid, s.start, s.goal, VEHICLE, budget_ms=1000.0), s.grid, s.start, s.goal)
