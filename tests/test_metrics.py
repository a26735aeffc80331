"""Per-plan metrics on shapes with known values, and method-level aggregation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eval.metrics import (accuracy, angle_over_length, continuity, kappa_squared_integral, max_abs_kappa, mean_of,
                          min_clearance, path_length, path_metrics, summarize, time_stats)
from nnwarmstart.bspline import BSplinePath, tree_path
from nnwarmstart.errors import ShapeError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid

V = Vehicle()


def arc_poses(kappa: float, length: float, n: int = 200, with_kappa: bool = True) -> np.ndarray:
    s = np.linspace(0.0, length, n)
    th = kappa * s
    x, y = np.sin(th) / kappa, (1 - np.cos(th)) / kappa
    cols = [x, y, th] + ([np.full(n, kappa)] if with_kappa else [])
    return np.column_stack(cols)


def test_straight_line_spline_and_poses() -> None:
    p = BSplinePath(np.column_stack([np.linspace(0, 12.5, 12), np.zeros(12)]))
    poses = np.column_stack([np.linspace(0, 12.5, 26), np.zeros((26, 3))])
    for path in (p, poses):
        assert path_length(path) == pytest.approx(12.5, abs=1e-9)
        assert max_abs_kappa(path) == pytest.approx(0.0, abs=1e-9)
        assert kappa_squared_integral(path) == pytest.approx(0.0, abs=1e-12)
        assert angle_over_length(path) == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.02, 0.227), st.floats(2.0, 20.0), st.booleans())
def test_circle_arc_pose_array(kappa: float, length: float, with_kappa: bool) -> None:
    poses = arc_poses(kappa, length, with_kappa=with_kappa)
    assert path_length(poses) == pytest.approx(length, rel=1e-9)
    assert kappa_squared_integral(poses) == pytest.approx(kappa ** 2 * length, rel=1e-9)
    assert max_abs_kappa(poses) == pytest.approx(kappa, rel=1e-9)
    # The polyline's turning angles sum to the heading change minus the first and last half steps.
    assert angle_over_length(poses) == pytest.approx(kappa, rel=0.02)


def test_spline_kappa_integral_matches_fine_sampling() -> None:
    p = tree_path(Pose(0, 0, 0), Pose(14, 5, 0.8), np.full(14, 0.3))
    smp = p.sample_at(np.linspace(0, 1, 20001))
    ds = np.diff(smp.s)
    k2 = smp.kappa ** 2
    reference = float(np.sum(0.5 * (k2[1:] + k2[:-1]) * ds))
    assert kappa_squared_integral(p) == pytest.approx(reference, rel=1e-5)
    assert max_abs_kappa(p) == pytest.approx(np.max(np.abs(smp.kappa)), rel=1e-6)
    assert path_length(p) == pytest.approx(smp.s[-1], rel=1e-7)
    aol_ref = float(np.sum(np.abs(np.diff(np.unwrap(smp.heading))))) / smp.s[-1]
    assert angle_over_length(p) == pytest.approx(aol_ref, rel=0.02)


def test_aol_counts_a_cusp_as_pi() -> None:
    poses = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 0, 0], [0, 0, 0]], float)
    assert angle_over_length(poses) == pytest.approx(math.pi / 4)


def test_continuity_orders() -> None:
    assert continuity(tree_path(Pose(0, 0, 0), Pose(10, 2, 0), np.zeros(14))) == "G6"
    assert continuity(BSplinePath(np.random.default_rng(0).random((8, 2)))) == "Ginf"
    knots = np.r_[np.zeros(8), 0.3, 0.5, 0.5, 0.8, np.ones(8)]
    assert continuity(BSplinePath(np.random.default_rng(0).random((12, 2)), 7, knots)) == "G5"
    dubins = np.vstack([np.column_stack([np.linspace(0, 5, 51), np.zeros((51, 3))]),
                        arc_poses(0.227, 5.0, 51)[1:] + [5.0, 0, 0, 0]])
    assert continuity(dubins) == "G1"
    assert continuity(arc_poses(0.1, 5.0)) == "G2"
    assert continuity(np.array([[0, 0, 0], [0, 0, 1.0], [1, 0, 1.0]])) == "G0"


def test_min_clearance_is_exact() -> None:
    occ = np.zeros((128, 128), dtype=bool)
    occ[69:80, 10:100] = True  # y from 1.0 m up
    grid = OccupancyGrid(occ, 0.2, (-1.4, -12.8))
    y = 1.0 - V.width / 2 - 0.3
    poses = np.column_stack([np.linspace(0, 15, 31), np.full(31, y), np.zeros((31, 2))])
    assert min_clearance(poses, grid, V) == pytest.approx(0.3, abs=1e-9)
    spline = BSplinePath(np.column_stack([np.linspace(0, 15, 12), np.full(12, y)]))
    assert min_clearance(spline, grid, V) == pytest.approx(0.3, abs=1e-9)
    assert min_clearance(poses, OccupancyGrid.empty(), V) == math.inf
    # Diagonal clearance to a single cell's corner, against a brute-force corner-to-rectangle distance.
    occ = np.zeros((128, 128), dtype=bool)
    occ[70, 50] = True  # cell x in [8.6, 8.8), y in [1.2, 1.4)
    grid = OccupancyGrid(occ, 0.2, (-1.4, -12.8))
    pose = np.array([[4.0, -0.5, 0.3, 0.0], [4.05, -0.5, 0.3, 0.0]])
    corners = V.corners(pose[0])
    cell = np.array([[8.6, 1.2], [8.8, 1.2], [8.8, 1.4], [8.6, 1.4]])

    def seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        return float(np.linalg.norm(p - (a + t * (b - a))))

    brute = min(min(seg_dist(c, cell[k], cell[(k + 1) % 4]) for c in corners for k in range(4)),
                min(seg_dist(c, corners[k], corners[(k + 1) % 4]) for c in cell for k in range(4)))
    from eval.collision import world_for

    assert world_for(grid).pose_clearance(V, *pose[0, :3]) == pytest.approx(brute, abs=1e-7)


def test_path_metrics_bundle() -> None:
    p = tree_path(Pose(0, 0, 0), Pose(14, 5, 0.8), np.zeros(14))
    m = path_metrics(p, OccupancyGrid.empty())
    assert m.continuity == "G6" and m.min_clearance == math.inf and m.length == pytest.approx(p.length)
    assert path_metrics(p).min_clearance is None
    assert set(m.as_dict()) == {"length", "max_abs_kappa", "kappa_sq_integral", "aol", "min_clearance", "continuity",
                                "cusps", "reverse_length"}
    assert m.cusps == 0 and m.reverse_length == 0.0
    with pytest.raises(ShapeError):
        path_metrics(np.zeros((4, 2)))


def test_path_metrics_of_a_maneuver_count_cusps_and_reverse_length() -> None:
    # 2 m forward along x, then 1.5 m straight back: one cusp, 1.5 m in reverse
    x = np.concatenate([np.linspace(0, 2, 21), np.linspace(2, 0.5, 16)[1:]])
    d = np.concatenate([np.ones(20), -np.ones(16)])
    poses = np.column_stack([x, np.zeros_like(x), np.zeros_like(x), np.zeros_like(x), d])
    m = path_metrics(poses, OccupancyGrid.empty())
    assert m.cusps == 1 and m.reverse_length == pytest.approx(1.5)
    assert m.length == pytest.approx(3.5)


def test_aggregation() -> None:
    assert accuracy([True, False, True, True]) == 0.75
    assert math.isnan(accuracy([]))
    t = time_stats([1.0, 2.0, 3.0, 4.0, None])
    assert t["mean"] == 2.5 and t["median"] == 2.5 and t["std"] == pytest.approx(math.sqrt(1.25))
    assert t["p95"] == pytest.approx(3.85)
    assert mean_of([None, 1.0, float("nan"), 3.0]) == 2.0
    s = summarize([True, False, True], [10.0, 20.0, 30.0], [0.1, 0.5, 0.2], ["a", "b", "a"], length=[5.0, 1.0, 7.0])
    assert s["n"] == 3 and s["accuracy"] == pytest.approx(2 / 3)
    assert s["mean_max_kappa"] == pytest.approx(0.15) and s["mean_length"] == pytest.approx(6.0)
    assert s["time_ms"]["mean"] == pytest.approx(20.0)
    assert s["by_category"]["a"]["accuracy"] == 1.0 and s["by_category"]["b"]["n"] == 1
    assert math.isnan(s["by_category"]["b"]["mean_max_kappa"])
    with pytest.raises(ShapeError):
        summarize([True], [1.0, 2.0], [0.1])
