"""Adversarial cases for the exact checker: each one is accepted by a checker that only samples footprints.

They use only the public API (``check_feasible``, ``world_for``, ``OccupancyGrid.rectangle_collides``).
"""

from __future__ import annotations


import numpy as np
import pytest

from eval import check_feasible
from eval.collision import world_for
from nnwarmstart.bspline import BSplinePath
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid

V = Vehicle()
RES = 0.2


def arc_poses(radius: float, spacing: float, length: float) -> np.ndarray:
    """Poses (x, y, theta) every ``spacing`` metres of arc on a left turn of ``radius`` from the origin heading +x."""
    s = np.arange(0.0, length + 1e-9, spacing)
    a = s / radius
    return np.column_stack([radius * np.sin(a), radius * (1.0 - np.cos(a)), a])


def front_right(pose: np.ndarray) -> np.ndarray:
    return V.corners(pose)[1]


def grid_with_corner_cell(point: np.ndarray, shape: tuple[int, int] = (128, 128)) -> OccupancyGrid:
    """A grid with one occupied cell whose top-left corner is exactly ``point`` (the cell extends to +x, -y)."""
    i, j = 60, 60
    origin = (float(point[0]) - j * RES, float(point[1]) - (i + 1) * RES)
    occ = np.zeros(shape, dtype=bool)
    occ[i, j] = True
    return OccupancyGrid(occ, RES, origin)


def _ends(poses: np.ndarray) -> tuple[Pose, Pose]:
    return Pose(*poses[0, :3]), Pose(*poses[-1, :3])


# --------------------------------------------------------------------------- sparse pose arrays
def test_sparse_pose_array_with_an_obstacle_on_its_arc_is_rejected() -> None:
    # Two poses whose implied arc (kappa 0.197) dips about 4.2 m below the chord.
    poses = np.array([[0.0, 0.0, -1.4], [10.0, 0.0, 1.4]])
    grid = OccupancyGrid.empty().with_box(4.5, 5.5, -4.6, -3.8)
    f = check_feasible(poses, grid, V, Pose(0, 0, -1.4), Pose(10, 0, 1.4))
    assert not f.ok
    assert any(r.startswith("too sparse to judge") for r in f.reasons), f.reasons
    assert any(r.startswith("collision") for r in f.reasons), f.reasons  # judged on the arc, not on the chord


def test_pose_array_is_judged_on_the_arc_between_its_poses() -> None:
    # Poses 0.39 m apart (dense enough to judge) on a 5 m left turn; a cell reaches 2 mm into the area the
    # front-right corner sweeps halfway between two poses, where straight chords between the poses sag 4 mm.
    radius, spacing = 5.0, 0.39
    poses = arc_poses(radius, spacing, 8.0)
    k = 8
    mid = arc_poses(radius, 0.5 * spacing, 8.0)[2 * k + 1]
    corner = front_right(mid)
    centre = np.array([0.0, radius])
    inward = (centre - corner) / np.linalg.norm(centre - corner)
    grid = grid_with_corner_cell(corner + 0.002 * inward)
    world = world_for(grid)
    assert not world.collides(poses, V).any()  # no pose of the array touches the cell
    assert world.collides(mid[None], V)[0]  # the car does, between two of them
    f = check_feasible(poses, grid, V, *_ends(poses))
    assert not f.ok and any(r.startswith("collision") for r in f.reasons), f.reasons


# --------------------------------------------------------------------------- between footprints
def test_corner_sweeping_into_a_cell_between_two_footprints_is_a_collision() -> None:
    # Poses 0.099 m apart on a 5 m turn: the front-right corner's circle bulges 0.34 mm beyond the chord
    # between its two sampled positions; a cell 0.2 mm inside that circle touches neither footprint.
    radius, spacing = 5.0, 0.099
    poses = arc_poses(radius, spacing, 6.0)
    k = 20
    fine = arc_poses(radius, spacing / 200, 6.0)
    mid = fine[200 * k + 100]
    corner = front_right(mid)
    centre = np.array([0.0, radius])
    inward = (centre - corner) / np.linalg.norm(centre - corner)
    grid = grid_with_corner_cell(corner + 0.0002 * inward)
    world = world_for(grid)
    assert not world.collides(poses, V).any()
    assert world.collides(fine[200 * k: 200 * (k + 1)], V).any()  # the true motion touches the cell
    f = check_feasible(poses, grid, V, *_ends(poses))
    assert not f.ok and any("collision" in r for r in f.reasons), f.reasons


def test_spline_corner_sweep_between_footprints_is_a_collision() -> None:
    # The same sliver for a spline: a circle-like spline of radius ~6 m, cell 0.1 mm inside the corner's path.
    a = np.linspace(0.0, 1.2, 12)
    r = 6.0
    spline = BSplinePath(np.column_stack([r * np.sin(a), r * (1 - np.cos(a))]))
    smp = spline.sample(20001)
    from eval.feasibility import trace

    tr = trace(spline, 0.1, V.kappa_max)
    k = tr.foot.shape[0] // 2
    inside = (smp.s > tr.foot_s[k]) & (smp.s < tr.foot_s[k + 1])
    corners = V.corners(smp.poses[inside, :3])[:, 1]
    # the point of the corner's path farthest outside the chord between its two sampled positions
    c0, c1 = front_right(tr.foot[k]), front_right(tr.foot[k + 1])
    normal = np.array([(c1 - c0)[1], -(c1 - c0)[0]]) / np.linalg.norm(c1 - c0)  # outward (right of travel)
    out = (corners - c0) @ normal
    far = corners[np.argmax(out)]
    assert out.max() > 2e-4
    grid = grid_with_corner_cell(far - 1e-4 * normal)
    world = world_for(grid)
    if world.collides(tr.foot[k: k + 2], V).any():
        pytest.skip("the cell touches a sampled footprint: not a between-samples case")
    assert world.collides(smp.poses[inside, :3], V).any()
    start, end = spline.start_pose(), spline.end_pose()
    f = check_feasible(spline, grid, V, Pose(start.x, start.y, start.theta), Pose(end.x, end.y, end.theta))
    assert not f.ok and any("collision" in r for r in f.reasons), f.reasons


# --------------------------------------------------------------------------- curvature at the ends
END_SPIKE_CP = np.array([
    [0.0, 0.0], [0.019805291327066540, 0.00020623650791838782], [0.035198157455344839, 0.00024691780636388759],
    [0.039406401917861975, 0.00045758776130964637], [0.053226391998153794, -0.0023160996644163065],
    [0.058574514865838603, -0.00046754991521476551], [0.060242233039160403, 0.00074207867822367662],
    [0.075565554772053234, -0.0024465631851231856], [2.3411374751230039, 0.037335592447206127],
    [4.5864195295257311, 0.14329029260523510], [6.4309187162021679, 0.28171842654708934],
    [8.6868031831612722, 0.51403084139853694], [10.877775069220968, 0.80602657682819823],
    [12.803812718227451, 1.1167291163302386], [14.841850986298999, 1.5005322962165402]])
END_SPIKE_KNOTS = np.r_[np.zeros(8), 2.1614327919009259e-04 + 7.634173512344034e-05 * np.arange(7), np.ones(8)]


def test_curvature_peak_between_the_first_two_samples_is_caught() -> None:
    p = BSplinePath(END_SPIKE_CP, 7, END_SPIKE_KNOTS)
    smp = p.sample(1024)
    assert np.max(np.abs(smp.kappa)) < V.kappa_max and abs(smp.kappa[0]) > abs(smp.kappa[1])
    s, e = p.start_pose(), p.end_pose()
    f = check_feasible(p, OccupancyGrid.empty(), V, Pose(s.x, s.y, s.theta), Pose(e.x, e.y, e.theta))
    assert not f.ok and f.reasons[0].startswith("kappa") and f.max_abs_kappa > 1.0
    assert f.first_failure_s < smp.s[1]


# --------------------------------------------------------------------------- touching
WALL_ROW = 69  # y = -12.8 + 69 * 0.2 = 1.0 m


def _wall() -> OccupancyGrid:
    occ = np.zeros((128, 128), dtype=bool)
    occ[WALL_ROW:90, 10:100] = True
    return OccupancyGrid(occ, RES, (-1.4, -12.8))


def test_footprint_exactly_touching_a_wall_collides_at_the_endpoint_check_and_in_the_checker() -> None:
    grid = _wall()
    y = grid.origin[1] + WALL_ROW * RES - V.width / 2  # the left side of the car lies on the wall's edge
    start = Pose(2.0, y, 0.0)
    assert grid.rectangle_collides(V.corners(np.array([start.x, start.y, start.theta])))
    assert not grid.rectangle_collides(V.corners(np.array([start.x, start.y - 0.001, start.theta])))
    x = np.linspace(2.0, 12.0, 101)
    path = np.column_stack([x, np.full(x.size, y), np.zeros(x.size)])
    f = check_feasible(path, grid, V, start, Pose(12.0, y, 0.0))
    assert not f.ok and f.reasons[0].startswith("collision at s = 0.00 m")


def test_planner_refuses_a_start_touching_a_wall() -> None:
    from nnwarmstart import Planner
    from nnwarmstart.errors import PoseError

    grid = _wall()
    y = grid.origin[1] + WALL_ROW * RES - V.width / 2
    planner = Planner.default()
    with pytest.raises(PoseError, match="start footprint"):
        planner.plan(grid, Pose(2.0, y, 0.0), Pose(14.0, y - 2.0, 0.0), refine=False)
