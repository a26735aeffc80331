"""The core contact rule (nnwarmstart.collision): exact polygon tests, touching, and the sweep bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from nnwarmstart.bspline import tree_path
from nnwarmstart.collision import (CONTACT_TOLERANCE, footprints_collide, polygons_collide, polygons_inside,
                                   rectangle_collides, sweep_allowance, sweep_polygons)
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid

V = Vehicle()


def random_grid(rng: np.random.Generator, res: float) -> OccupancyGrid:
    occ = rng.random((int(12 / res), int(12 / res))) < rng.uniform(0.0005, 0.01)
    return OccupancyGrid(occ, res, (float(rng.uniform(-6.5, -5.5)), float(rng.uniform(-6.5, -5.5))))


def cells_union(grid: OccupancyGrid):
    i, j = np.nonzero(grid.occupied)
    r, (ox, oy) = grid.resolution, grid.origin
    return shapely.union_all(shapely.box(ox + j * r, oy + i * r, ox + (j + 1) * r, oy + (i + 1) * r))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([0.05, 0.1, 0.2]))
def test_polygons_collide_is_the_exact_distance_rule(seed: int, res: float) -> None:
    rng = np.random.default_rng(seed)
    grid = random_grid(rng, res)
    cells = cells_union(grid)
    centres = rng.uniform(-3, 3, (60, 1, 2))
    polys = centres + rng.normal(0.0, rng.uniform(0.05, 1.5), (60, 8, 2))
    got = polygons_collide(grid, polys)
    d = shapely.distance(shapely.convex_hull(shapely.multipoints(polys)), cells) if not cells.is_empty \
        else np.full(60, np.inf)
    clear = (d < 0.5 * CONTACT_TOLERANCE) | (d > 3 * CONTACT_TOLERANCE)  # outside the rounding band
    assert np.array_equal(got[clear], d[clear] <= CONTACT_TOLERANCE)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_rectangle_fast_path_equals_the_polygon_test(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = random_grid(rng, 0.1)
    poses = np.column_stack([rng.uniform(-4, 4, 50), rng.uniform(-4, 4, 50), rng.uniform(-math.pi, math.pi, 50)])
    fast = [rectangle_collides(grid, c) for c in V.corners(poses)]
    slow = footprints_collide(grid, V, poses) | ~polygons_inside(grid, V.corners(poses))
    assert fast == list(slow)


def test_touching_counts_and_a_gap_does_not() -> None:
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, 10] = True  # cell [1.0, 1.1] x [1.0, 1.1]
    grid = OccupancyGrid(occ, 0.1, (0.0, 0.0))
    square = lambda x0, y0, s=0.3: np.array([[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]])  # noqa: E731
    assert rectangle_collides(grid, square(0.7, 1.0))  # edge on edge
    assert rectangle_collides(grid, square(0.7, 0.7))  # corner on corner
    assert rectangle_collides(grid, square(0.7 - 0.5 * CONTACT_TOLERANCE, 1.0))
    assert not rectangle_collides(grid, square(0.7 - 3 * CONTACT_TOLERANCE, 1.0))
    assert polygons_collide(grid, square(0.7, 0.7)[None])[0]


def _arc(pose: np.ndarray, kappa: float, s: np.ndarray) -> np.ndarray:
    """Poses at arc lengths ``s`` on the circle of curvature ``kappa`` from ``pose`` (chord form, stable as kappa -> 0)."""
    half = 0.5 * kappa * s
    chord = s * np.sinc(half / math.pi)  # 2 sin(kappa s / 2) / kappa
    return np.column_stack([pose[0] + chord * np.cos(pose[2] + half), pose[1] + chord * np.sin(pose[2] + half),
                            pose[2] + kappa * s])


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(0.01, 0.5), st.floats(-math.pi, math.pi))
def test_grown_hull_contains_the_true_sweep_on_an_arc(kappa_frac: float, ds: float, theta: float) -> None:
    kappa = kappa_frac * V.kappa_max
    start = np.array([0.3, -0.2, theta])
    fine = _arc(start, kappa, np.linspace(0.0, ds, 201))
    grow = sweep_allowance(V, ds, kappa)
    hull = shapely.convex_hull(shapely.multipoints(sweep_polygons(V, fine[[0, -1]], grow)))[0]
    shapely.prepare(hull)
    assert np.all(shapely.covers(hull.buffer(1e-9), shapely.polygons(V.corners(fine))))


def test_without_the_allowance_the_hull_misses_part_of_the_sweep() -> None:
    ds, kappa = 0.3, V.kappa_max
    fine = _arc(np.zeros(3), kappa, np.linspace(0.0, ds, 201))
    bare = shapely.convex_hull(shapely.MultiPoint(sweep_polygons(V, fine[[0, -1]], 0.0)[0]))
    assert not np.all(shapely.covers(bare, shapely.polygons(V.corners(fine))))
    assert sweep_allowance(V, 0.1, V.kappa_max) == pytest.approx(0.1**2 / 8 * V.kappa_max * (1 + V.kappa_max * 3.48), rel=1e-3)
    assert sweep_allowance(V, 0.1, V.kappa_max) < 6e-4  # under 0.6 mm at the checker's spacing


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_checker_hulls_contain_the_spline_sweep(seed: int) -> None:
    from eval.feasibility import trace

    rng = np.random.default_rng(seed)
    goal = Pose(float(rng.uniform(6, 15)), float(rng.uniform(-5, 5)), float(rng.uniform(-1, 1)))
    path = tree_path(Pose(0, 0, 0, float(rng.uniform(-0.1, 0.1))), goal, rng.uniform(-0.4, 0.4, 14))
    tr = trace(path, 0.1, V.kappa_max)
    grow = sweep_allowance(V, np.diff(tr.foot_s), tr.step_kappa, tr.step_dkappa)
    hulls = shapely.convex_hull(shapely.multipoints(sweep_polygons(V, tr.foot, grow))).tolist()
    smp = path.sample(6000)
    k = np.clip(np.searchsorted(tr.foot_s, smp.s, side="right") - 1, 0, len(hulls) - 1)
    fps = shapely.polygons(V.corners(smp.poses[:, :3]))
    assert all(hulls[a].buffer(1e-9).covers(fp) for a, fp in zip(k, fps))


def test_single_polygon_scan_matches_the_batched_scanline():
    # the one-footprint path of polygons_overlap (start and goal checks) gives scan_rows' verdicts, including
    # footprints on cell edges and corners (rounded coordinates) and axis-aligned ones
    from nnwarmstart.collision import _scan, _scan_one

    rng = np.random.default_rng(11)
    hits = 0
    for trial in range(3000):
        h, w = rng.integers(2, 30, 2)
        occ = rng.random((h, w)) < rng.uniform(0.01, 0.3)
        centre = rng.uniform(-3, max(h, w) + 3, 2)
        length, width = rng.uniform(0.1, 10, 2)
        theta = rng.choice([0.0, np.pi / 2, np.pi / 4, np.pi]) if trial % 5 == 0 else rng.uniform(-4, 4)
        body = np.array([[length, width], [length, -width], [-length, -width], [-length, width]]) / 2
        rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        pts = centre + body @ rot.T
        if trial % 3 == 0:
            pts = np.round(pts * 2) / 2
        batched = bool(_scan(occ, pts[None, :, 0], pts[None, :, 1])[0])
        assert _scan_one(occ, pts[:, 0].tolist(), pts[:, 1].tolist()) == batched
        hits += batched
    assert 300 < hits < 2700


@pytest.mark.parametrize("shape, k, fill", [((10, 10), 2, False), ((11, 7), 3, False), ((11, 7), 3, True),
                                            ((5, 9), 5, True), ((4, 4), 1, False), ((3, 2), 4, True)])
def test_block_any_is_the_any_of_each_block(shape, k, fill):
    from nnwarmstart.collision import block_any

    occ = np.random.default_rng(sum(shape) + k).random(shape) < 0.1
    rows, cols = -(-shape[0] // k), -(-shape[1] // k)
    big = np.full((rows * k, cols * k), fill)
    big[:shape[0], :shape[1]] = occ
    np.testing.assert_array_equal(block_any(occ, k, fill), big.reshape(rows, k, cols, k).any(axis=(1, 3)))


def test_rectangle_scan_matches_the_polygon_scanline():
    # the search's rectangle scanline gives scan_rows' verdicts, batched, including rectangles on cell edges
    # and corners (rounded coordinates), axis-aligned ones, either vertex order and ones off the grid
    from nnwarmstart.collision import row_prefix, scan_rectangles, scan_rows

    rng = np.random.default_rng(12)
    hits = 0
    for trial in range(300):
        h, w = rng.integers(2, 30, 2)
        prefix = row_prefix(rng.random((h, w)) < rng.uniform(0.01, 0.3))
        n = 10
        centre = rng.uniform(-3, max(h, w) + 3, (n, 1, 2))
        length, width = rng.uniform(0.1, 10, (2, n, 1))
        theta = rng.choice([0.0, np.pi / 2, np.pi / 4, np.pi], (n, 1)) if trial % 5 == 0 else rng.uniform(-4, 4, (n, 1))
        if trial % 3 == 0:  # axis-aligned, corners on cell edges and corners
            centre, length, width = np.round(centre * 2) / 2, np.round(length) + 1, np.round(width) + 1
            theta = rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2], (n, 1))
        bx = np.stack([length, length, -length, -length], -1)[:, 0] / 2
        by = np.stack([width, -width, -width, width], -1)[:, 0] / 2
        if trial % 2:
            bx, by = bx[:, ::-1], by[:, ::-1]
        u = centre[..., 0] + np.cos(theta) * bx - np.sin(theta) * by
        v = centre[..., 1] + np.sin(theta) * bx + np.cos(theta) * by
        if trial % 3 == 0:
            u, v = np.round(u * 2) / 2, np.round(v * 2) / 2
        expected = scan_rows(prefix, u, v)
        assert np.array_equal(scan_rectangles(prefix, u, v), expected)
        hits += int(expected.sum())
    assert 300 < hits < 2700


def test_polygons_overlap_on_rectangles_gives_the_polygon_verdicts():
    # the verification's rectangle scan (both passes: the blocks of a 0.05 m grid, then the cells) gives the
    # general scanline's verdicts on footprints at random poses, batched and one at a time, on and off the map
    from nnwarmstart.collision import grown_corners, polygons_overlap
    from nnwarmstart.grid import OccupancyGrid

    rng = np.random.default_rng(5)
    vehicle = Vehicle()
    hits = 0
    for trial in range(40):
        res = (0.05, 0.1, 0.2)[trial % 3]
        n = int(round(20.0 / res))
        occ = np.zeros((n, n), dtype=bool)
        for _ in range(int(rng.integers(1, 6))):
            i, j = rng.integers(0, n, 2)
            a, b = rng.integers(1, max(2, int(2.0 / res)), 2)
            occ[i:i + a, j:j + b] = True
        occ |= rng.random((n, n)) < 0.0005
        grid = OccupancyGrid(occ, res, (-10.0, -10.0))
        poses = np.column_stack([rng.uniform(-11, 11, 30), rng.uniform(-11, 11, 30), rng.uniform(-4, 4, 30)])
        corners = grown_corners(vehicle, poses, rng.uniform(0.0, 0.05))
        expected = polygons_overlap(grid, corners)
        assert np.array_equal(polygons_overlap(grid, corners, rectangles=True), expected)
        assert np.array_equal(polygons_overlap(grid, corners[:3], rectangles=True), expected[:3])
        hits += int(expected.sum())
    assert 100 < hits < 1100
