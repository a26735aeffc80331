"""Goals anywhere in reach (a goal footprint beyond the network's window is planned on the user's cells) and
the closed loop of nnwarmstart.drive: route, bicycle, speed profile, a short drive on a city map, ``nnws drive``."""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from nnwarmstart import GoalError, GoalOutOfReachError, OccupancyGrid, Planner, Pose, Vehicle
from nnwarmstart.drive import CarLimits, CarState, DriveConfig, drive, plan_route, speed_profile, step
from nnwarmstart.grid import LOCAL_EXTENT
from nnwarmstart.planning import prepare
from nnwarmstart.scenarios.city import city, drivable_poses


@pytest.fixture(scope="module")
def planner():
    return Planner.default()


def _side_street(resolution: float) -> OccupancyGrid:
    """A main street along x (y in [5, 15] m) and a side street going up at x in [18, 27] m."""
    n = int(round(60.0 / resolution))
    c = (np.arange(n) + 0.5) * resolution
    xx, yy = np.meshgrid(c, c)
    free = ((yy > 5) & (yy < 15)) | ((xx > 18) & (xx < 27) & (yy > 5))
    return OccupancyGrid(~free, resolution, (0.0, 0.0))


@pytest.mark.parametrize("resolution", [0.1, 0.05])
def test_goal_whose_footprint_leaves_the_window_is_planned_and_passes_the_checker(planner, resolution):
    from eval.feasibility import check_feasible

    grid = _side_street(resolution)
    start, goal = Pose(8.0, 8.0, 0.0), Pose(23.0, 19.5, math.pi / 2)
    g = goal.relative_to(start)
    x0, x1, y0, y1 = LOCAL_EXTENT
    corners = planner.vehicle.corners(np.array([g.x, g.y, g.theta]))
    assert x0 <= g.x <= x1 and y0 <= g.y <= y1 and corners[:, 1].max() > y1  # pose in, front out
    problem = prepare(grid, start, goal, planner.vehicle, planner.options)
    xmin, xmax, ymin, ymax = problem.crop.extent
    world = planner.vehicle.corners(goal.as_array())
    assert world[:, 1].max() <= ymax and world[:, 0].min() >= xmin  # the crop covers the goal's footprint
    result = planner.plan(grid, start, goal, check=True)
    assert result.ok and result.feasible
    assert check_feasible(result.plan, grid, planner.vehicle, start, goal).ok


def test_goal_outside_the_window_gets_a_typed_error(planner):
    grid = _side_street(0.1)
    with pytest.raises(GoalOutOfReachError, match="outside the network's local window"):
        planner.plan(grid, Pose(8.0, 8.0, 0.0), Pose(22.0, 21.5, math.pi / 2))  # 13.5 m to the side
    assert issubclass(GoalOutOfReachError, GoalError)


def test_bicycle_turns_on_its_arc_and_obeys_the_steering_rate():
    vehicle, limits = Vehicle(), CarLimits(steer_rate=0.5, accel=10.0)
    s = CarState(0.0, 0.0, 0.0, 2.0, 0.3)
    for _ in range(100):
        s = step(s, 2.0, 0.3, 0.05, vehicle, limits)
    radius = vehicle.wheelbase / math.tan(0.3)
    assert math.hypot(s.x, s.y - radius) == pytest.approx(radius, abs=1e-9)
    s2 = step(CarState(0, 0, 0, 1.0, 0.0), 1.0, 0.5, 0.1, vehicle, limits)
    assert s2.steer == pytest.approx(0.05)
    s3 = step(CarState(0, 0, 0, 1.0, 0.0), 1.0, 2.0, 100.0, vehicle, limits)
    assert s3.steer == pytest.approx(limits.steer_limit(vehicle))


def test_speed_profile_respects_lateral_acceleration_and_stops_at_the_end():
    vehicle, limits = Vehicle(), CarLimits()
    s = np.linspace(0.0, 40.0, 401)
    kappa = np.where((s > 15) & (s < 25), 0.2, 0.0)
    v = speed_profile(s, kappa, 3.0, vehicle, limits)
    assert v[0] <= 3.0 and v[-1] == 0.0 and v.max() <= limits.v_max
    assert np.all(v[kappa > 0] <= math.sqrt(limits.a_lat / 0.2) + 1e-9)
    dv2 = np.diff(v ** 2) / np.diff(s)
    assert dv2.min() >= -2 * limits.decel - 1e-6 and dv2.max() <= 2 * limits.accel + 1e-6


@pytest.fixture(scope="module")
def short_drive():
    """A start on a city street and a goal 32 m ahead along the route (deterministic)."""
    cm = city(4, 100.0, 0.2, "grid")
    poses = drivable_poses(cm, 30, 1)
    vehicle = Vehicle()
    for a in poses:
        for b in poses:
            try:
                route = plan_route(cm.grid, a, b, vehicle)
            except Exception:  # noqa: BLE001 - not every pair is connected
                continue
            if route.length < 60:
                continue
            goal = route.pose_at(32.0)
            if not cm.grid.rectangle_collides(vehicle.corners(goal.as_array())):
                return cm, a, goal
    raise AssertionError("no test drive found")


def test_short_drive_reaches_the_goal_without_collisions(planner, short_drive):
    cm, start, goal = short_drive
    result = drive(planner, cm.grid, start, goal, DriveConfig())
    summary = result.summary(cm.grid, planner.vehicle)
    assert result.reached and summary["collisions"] == 0 and summary["min_clearance_m"] > 0
    end = result.trajectory[-1]
    assert math.hypot(end[1] - goal.x, end[2] - goal.y) <= 1.0 and abs(math.remainder(end[3] - goal.theta, 2 * math.pi)) <= 0.3
    t, xy = result.trajectory[:, 0], result.trajectory[:, 1:3]
    assert np.diff(t).max() <= 0.1 + 1e-9 and np.hypot(*np.diff(xy, axis=0).T).max() <= 0.3
    assert summary["replans"] >= 2 and summary["plans_accepted"] >= 2 and summary["lateral_error_max_m"] < 0.3
    assert np.abs(result.trajectory[:, 5]).max() <= CarLimits().steer_limit(planner.vehicle) + 1e-12


def test_cli_drive_writes_its_outputs(tmp_path, short_drive):
    cm, start, goal = short_drive
    cm.grid.to_npy(tmp_path / "map.npy")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "nnwarmstart", "drive", "--map", str(tmp_path / "map.npy"), "--resolution", "0.2",
           "--origin", "0,0", "--start", f"{start.x},{start.y},{start.theta}", "--goal", f"{goal.x},{goal.y},{goal.theta}",
           "--out", str(out), "--frames", "4"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reached"] and summary["collisions"] == 0
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "x", "y", "theta", "v", "steer"] and len(rows) > 50
    assert (out / "drive.gif").stat().st_size > 1000 and (out / "route.png").stat().st_size > 1000


def test_an_obstacle_that_appears_on_the_plan_stops_the_car_before_it(planner, short_drive):
    cm, start, goal = short_drive
    route = plan_route(cm.grid, start, goal, planner.vehicle)
    p = route.pose_at(24.0)
    box = (p.x - 4.0, p.x + 4.0, p.y - 4.0, p.y + 4.0)  # closes the street at 24 m of route
    cfg = DriveConfig(appear=((2.0, box),), blocked_timeout=1.0, budget_ms=40.0)
    result = drive(planner, cm.grid, start, goal, cfg)
    summary = result.summary(cm.grid, planner.vehicle)
    assert not result.reached and result.reason == "blocked"
    assert summary["collisions"] == 0 and summary["min_clearance_m"] > 0
    from eval.collision import CollisionWorld

    only_box = OccupancyGrid(np.zeros(cm.grid.shape, bool), cm.grid.resolution, cm.grid.origin).with_box(*box)
    gap, _ = CollisionWorld(only_box).min_clearance(result.trajectory[:, 1:4], planner.vehicle)
    # it drove up to the box (local goals keep their footprint cfg.goal_clearance from obstacles) and stopped
    assert cfg.goal_clearance - 0.1 < gap < 4.0
    assert result.trajectory[-1, 4] < 0.05 and summary["driven_m"] > 5.0
    late = [e for e in result.events if e.t >= 2.0]
    # it replanned up to the box and then kept trying: no local goal beyond the box was planned to
    assert any(not e.accepted for e in late)
    assert all(route.project(e.goal.x, e.goal.y) < 24.0 for e in late if e.accepted)
