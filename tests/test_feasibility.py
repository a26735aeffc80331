"""The exact feasibility checker (docs/design.md §7): collisions, map bounds, curvature, end poses, reversal."""

from __future__ import annotations

import gc
import math
import weakref

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eval import Feasibility, check_feasible
from eval.collision import merged_boxes, world_for
from nnwarmstart.bspline import BSplinePath, tree_path
from nnwarmstart.errors import InputError, ShapeError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid

V = Vehicle()
RES = 0.2
ORIGIN = (-1.4, -12.8)


def grid_with_cells(i0: int, i1: int, j0: int, j1: int) -> OccupancyGrid:
    """Local window with cells rows i0:i1, columns j0:j1 occupied (exact cell indices, no rounding)."""
    occ = np.zeros((128, 128), dtype=bool)
    occ[i0:i1, j0:j1] = True
    return OccupancyGrid(occ, RES, ORIGIN)


def straight(y: float, x0: float = 0.0, x1: float = 15.0, n: int = 61, kappa: bool = True) -> np.ndarray:
    x = np.linspace(x0, x1, n)
    cols = [x, np.full(n, y), np.zeros(n)] + ([np.zeros(n)] if kappa else [])
    return np.column_stack(cols)


def straight_spline(y: float, x1: float = 15.0) -> BSplinePath:
    return BSplinePath(np.column_stack([np.linspace(0.0, x1, 12), np.full(12, y)]))


# Row 69 starts at y = -12.8 + 69 * 0.2 = 1.0 m (computed exactly by the cell index, not by rounding).
WALL_Y = ORIGIN[1] + 69 * RES
WALL = grid_with_cells(69, 90, 10, 100)  # x from 0.6 m to 18.6 m, y from 1.0 m up


def test_wall_across_the_path_is_a_collision() -> None:
    grid = grid_with_cells(40, 90, 40, 45)  # x in [6.6, 7.6), y in [-4.8, 5.2)
    for path in (straight(0.0), straight_spline(0.0)):
        f = check_feasible(path, grid, V, Pose(0, 0, 0), Pose(15, 0, 0))
        assert not f.ok and not f
        assert len(f.reasons) == 1 and f.reasons[0].startswith("collision at s = ")
        # The front bumper (3.375 m ahead of the rear axle) reaches the wall at x = 6.6 m.
        assert f.first_failure_s == pytest.approx(6.6 - V.front, abs=0.11)


@pytest.mark.parametrize("gap", [0.05, 0.001])
def test_path_close_to_a_wall_is_feasible(gap: float) -> None:
    y = WALL_Y - V.width / 2 - gap
    for path in (straight(y), straight_spline(y)):
        f = check_feasible(path, WALL, V, Pose(0, y, 0), Pose(15, y, 0), clearance=True)
        assert f.ok, f.reasons
        assert f.reasons == () and f.first_failure_s is None
        assert f.min_clearance == pytest.approx(gap, abs=1e-9)


def test_one_millimetre_into_a_wall_is_a_collision() -> None:
    y = WALL_Y - V.width / 2 + 0.001
    f = check_feasible(straight(y), WALL, V, Pose(0, y, 0), Pose(15, y, 0))
    assert not f.ok and f.reasons[0].startswith("collision")


def test_a_corner_cutting_into_a_single_cell_is_a_collision() -> None:
    # A footprint rotated by 10 degrees whose front-left corner dips into one cell: an exact test sees it.
    grid = grid_with_cells(69, 70, 40, 41)  # cell x in [6.6, 6.8), y in [1.0, 1.2)
    th = math.radians(10.0)
    corner = V.corners(np.array([0.0, 0.0, th]))[0]
    dx, dy = 6.7 - corner[0], 1.0 + 0.01 - corner[1]
    world = world_for(grid)
    assert world.collides(np.array([[dx, dy, th]]), V)[0]
    assert not world.collides(np.array([[dx, dy - 0.02, th]]), V)[0]


def test_off_the_map_is_detected() -> None:
    y = 12.8 - V.width / 2 + 0.01
    f = check_feasible(straight(y), OccupancyGrid.empty(), V, Pose(0, y, 0), Pose(15, y, 0))
    assert not f.ok and f.reasons[0].startswith("off the map at s = 0.00 m")
    f = check_feasible(straight(0.0, x1=24.2 - V.front + 0.01), OccupancyGrid.empty(), V,
                       Pose(0, 0, 0), Pose(24.2 - V.front + 0.01, 0, 0))
    assert not f.ok and "off the map" in f.reasons[0]


def test_end_pose_mismatch_is_detected() -> None:
    path = straight(0.0)
    f = check_feasible(path, OccupancyGrid.empty(), V, Pose(0, 0, 0), Pose(15.1, 0, 0))
    assert not f.ok and f.reasons == ("end pose misses the goal by 0.100 m / 0.000 rad",)
    f = check_feasible(path, OccupancyGrid.empty(), V, Pose(0, 0, 0), Pose(15, 0, 0.01))
    assert not f.ok and "misses the goal" in f.reasons[0] and f.end_error[1] == pytest.approx(0.01)
    f = check_feasible(path, OccupancyGrid.empty(), V, Pose(0, 0.01, 0), Pose(15, 0, 0))
    assert not f.ok and "start pose misses the start" in f.reasons[0]


def test_reversal_is_detected() -> None:
    fwd = straight(0.0, 0.0, 8.0, 33)
    back = straight(0.0, 8.0, 4.0, 17)[1:]
    f = check_feasible(np.vstack([fwd, back]), OccupancyGrid.empty(), V, Pose(0, 0, 0), Pose(4, 0, 0))
    assert not f.ok and any(r.startswith("reverses direction at s = 8.00 m") for r in f.reasons)


def test_reversing_spline_cusp_is_detected() -> None:
    cp = np.array([(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (4, 0.5), (3, 1), (2, 1.5), (1, 2),
                   (0, 2.5), (-1, 3)], float)
    p = BSplinePath(cp)
    s, e = p.start_pose(), p.end_pose()
    f = check_feasible(p, OccupancyGrid.empty(), V, Pose(s.x, s.y, s.theta), Pose(e.x, e.y, e.theta))
    assert not f.ok and any("kappa" in r or "reverses" in r for r in f.reasons)


def test_sideways_motion_is_detected() -> None:
    poses = straight(0.0)
    poses[:, 1] = np.linspace(0.0, 3.0, poses.shape[0])  # moves diagonally while the heading says +x
    f = check_feasible(poses, OccupancyGrid.empty(), V, Pose(0, 0, 0), Pose(15, 3, 0))
    assert not f.ok and "direction of travel" in f.reasons[0]


def test_curvature_spike_in_the_kappa_column_is_caught() -> None:
    poses = straight(0.0)
    poses[24, 3] = 0.3
    f = check_feasible(poses, OccupancyGrid.empty(), V, Pose(0, 0, 0), Pose(15, 0, 0))
    assert not f.ok and f.reasons == ("kappa 0.300 > 0.227 at s = 6.00 m (first violation at s = 6.00 m)",)


def test_heading_kink_between_poses_is_caught_without_a_kappa_column() -> None:
    poses = straight(0.0, kappa=False)
    # The heading turns 0.2 rad over one 0.25 m chord: a circular arc of curvature 2 sin(0.1) / 0.25 = 0.799.
    poses[30:, 2] = 0.2
    poses[30, :2] = poses[29, :2] + 0.25 * np.array([math.cos(0.1), math.sin(0.1)])
    poses[31:, :2] = poses[30, :2] + np.outer(np.arange(1, 31) * 0.25, [math.cos(0.2), math.sin(0.2)])
    end = poses[-1]
    f = check_feasible(poses, OccupancyGrid.empty(), V, Pose(0, 0, 0), Pose(*end[:3]))
    assert not f.ok and f.reasons[0].startswith("kappa 0.799 > 0.227 at s = 7.3")


def test_curvature_violation_between_the_1024_samples_is_caught() -> None:
    # Seven interior knots within 6e-5 of each other make a 20-degree turn inside one gap between samples.
    u = 0.50037
    knots = np.r_[np.zeros(8), u + 1e-5 * np.arange(-3, 4), np.ones(8)]
    a = math.radians(20.0)
    cp = np.array([(k, 0.0) for k in range(8)] + [(7 + k * math.cos(a), k * math.sin(a)) for k in range(1, 8)])
    p = BSplinePath(cp, 7, knots)
    assert np.max(np.abs(p.sample(1024).kappa)) < V.kappa_max  # invisible at the curvature samples
    s, e = p.start_pose(), p.end_pose()
    f = check_feasible(p, OccupancyGrid.empty(), V, Pose(s.x, s.y, s.theta), Pose(e.x, e.y, e.theta))
    assert not f.ok and f.reasons[0].startswith("kappa") and f.max_abs_kappa > 1.0
    assert f.first_failure_s == pytest.approx(7.0, abs=0.05)


def test_feasible_tree_spline_and_its_kappa_are_reported() -> None:
    start, goal = Pose(0, 0, 0), Pose(15, 3, 0.3)
    p = tree_path(start, goal, np.zeros(14))
    f = check_feasible(p, OccupancyGrid.empty(), V, start, goal)
    assert isinstance(f, Feasibility) and f.ok
    assert f.max_abs_kappa == pytest.approx(np.max(np.abs(p.sample(4096).kappa)), rel=1e-4)
    assert f.length == pytest.approx(p.length, rel=1e-5)
    assert f.n_footprints >= p.length / 0.1


def test_tight_curvature_limit_fails_the_same_spline() -> None:
    start, goal = Pose(0, 0, 0), Pose(15, 3, 0.3)
    p = tree_path(start, goal, np.zeros(14))
    tight = Vehicle(kappa_max=0.05)
    f = check_feasible(p, OccupancyGrid.empty(), tight, start, goal)
    assert not f.ok and f.reasons[0].startswith("kappa")


def test_bad_inputs_raise_typed_errors() -> None:
    g = OccupancyGrid.empty()
    with pytest.raises(ShapeError):
        check_feasible(np.zeros((5, 2)), g, V, Pose(0, 0, 0), Pose(1, 0, 0))
    with pytest.raises(ShapeError):
        check_feasible(np.zeros((1, 3)), g, V, Pose(0, 0, 0), Pose(1, 0, 0))
    with pytest.raises(InputError):
        check_feasible(straight(0.0), g.occupied, V, Pose(0, 0, 0), Pose(15, 0, 0))
    with pytest.raises(InputError):
        check_feasible(straight(0.0), g, V, (0, 0, 0), Pose(15, 0, 0))
    with pytest.raises(InputError):
        check_feasible(straight(0.0), g, V, Pose(0, 0, 0), Pose(15, 0, 0), max_spacing=0.0)
    bad = straight(0.0)
    bad[3, 0] = np.nan
    with pytest.raises(InputError):
        check_feasible(bad, g, V, Pose(0, 0, 0), Pose(15, 0, 0))


def test_collision_world_is_cached_per_grid_and_released_with_it() -> None:
    g = grid_with_cells(10, 20, 10, 20)
    w = world_for(g)
    assert world_for(g) is w and w.n_boxes == 1
    ref = weakref.ref(w)
    del g, w
    gc.collect()
    assert ref() is None


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_merged_boxes_cover_exactly_the_occupied_cells(seed: int) -> None:
    occ = np.random.default_rng(seed).random((17, 23)) < 0.4
    cover = np.zeros_like(occ, dtype=np.int64)
    for i0, i1, j0, j1 in merged_boxes(occ):
        cover[i0:i1, j0:j1] += 1
    assert np.array_equal(cover, occ.astype(np.int64))


def _rect_overlaps_cells(corners: np.ndarray, occ: np.ndarray) -> bool:
    """Reference separating-axis test of a rectangle against every occupied cell (strict overlap)."""
    axes = [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
    e = corners[1] - corners[0]
    axes += [e / np.linalg.norm(e), np.array([-e[1], e[0]]) / np.linalg.norm(e)]
    for i, j in zip(*np.nonzero(occ)):
        x0, y0 = ORIGIN[0] + j * RES, ORIGIN[1] + i * RES
        cell = np.array([[x0, y0], [x0 + RES, y0], [x0 + RES, y0 + RES], [x0, y0 + RES]])
        if all(max(corners @ a) > min(cell @ a) and max(cell @ a) > min(corners @ a) for a in axes):
            return True
    return False


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 20.0), st.floats(-10.0, 10.0), st.floats(-math.pi, math.pi), st.integers(0, 2**31 - 1))
def test_fcl_collision_agrees_with_a_separating_axis_reference(x: float, y: float, th: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = np.zeros((128, 128), dtype=bool)
    for _ in range(6):
        i, j = rng.integers(0, 124, 2)
        occ[i:i + rng.integers(1, 4), j:j + rng.integers(1, 4)] = True
    j, i = int((x - ORIGIN[0]) / RES), int((y - ORIGIN[1]) / RES)
    occ[max(i - 8, 0):i + 8:7, max(j - 8, 0):j + 8:5] = True  # some cells near the pose
    pose = np.array([x, y, th])
    corners = V.corners(pose)
    # Skip configurations within 3e-6 m of touching, inside the contact rule's rounding band (CONTACT_TOLERANCE).
    inward = corners.mean(0) - corners
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    shrunk, grown = corners + 3e-6 * inward, corners - 3e-6 * inward
    truth_in, truth_out = _rect_overlaps_cells(shrunk, occ), _rect_overlaps_cells(grown, occ)
    if truth_in != truth_out:
        return
    grid = OccupancyGrid(occ, RES, ORIGIN)
    assert world_for(grid).collides(pose[None], V)[0] == truth_in


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.03, 0.5))
def test_footprints_are_at_most_max_spacing_apart(seed: int, spacing: float) -> None:
    from eval.feasibility import trace

    rng = np.random.default_rng(seed)
    goal = Pose(float(rng.uniform(6, 20)), float(rng.uniform(-6, 6)), float(rng.uniform(-1, 1)))
    spline = tree_path(Pose(0, 0, 0), goal, rng.uniform(-0.5, 0.5, 14))
    steps = rng.uniform(0.01, 1.5, 20)
    heading = np.cumsum(rng.uniform(-0.1, 0.1, 21))
    xy = np.vstack([[0.0, 0.0], np.cumsum(steps[:, None] * np.column_stack([np.cos(heading[:-1]), np.sin(heading[:-1])]), 0)])
    poses = np.column_stack([xy, heading])
    for path in (spline, poses):
        tr = trace(path, spacing)
        gaps = np.hypot(*np.diff(tr.foot[:, :2], axis=0).T)
        assert np.all(gaps <= spacing + 1e-12)
        assert np.all(np.diff(tr.foot_s) > 0)
        assert tr.foot[0, :2] == pytest.approx(np.asarray(path.start_pose().xy if path is spline else poses[0, :2]))
