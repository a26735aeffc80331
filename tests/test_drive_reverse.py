"""The closed loop with reversing (``DriveConfig(reverse="auto")``): the bicycle backwards, a reverse segment
tracked, maneuvers with cusps in the tracked path, a drive that needs cusps, ``reverse="never"`` refusing it."""

import math

import numpy as np
import pytest

from nnwarmstart import InputError, Planner, Vehicle
from nnwarmstart.drive import CarLimits, CarState, DriveConfig, TrackedPath, Tracker, drive, step
from nnwarmstart.drive.simulate import _profile_from
from nnwarmstart.scenarios.parking import draw


@pytest.fixture(scope="module")
def planner():
    return Planner.default()


def _reverse_arc(kappa: float, length: float) -> np.ndarray:
    """Poses (M, 5) of a reverse segment from the origin (heading 0) with steering curvature ``kappa``."""
    n = int(round(length / 0.05))
    rows = [(0.0, 0.0, 0.0)]
    for _ in range(n):
        x, y, th = rows[-1]
        th2 = th - kappa * 0.05  # backwards: theta' = v kappa with v < 0
        rows.append((x - 0.05 * math.cos(0.5 * (th + th2)), y - 0.05 * math.sin(0.5 * (th + th2)), th2))
    p = np.array(rows)
    return np.column_stack([p, np.full(len(p), kappa), -np.ones(len(p))])


def test_bicycle_reverses_on_its_arc_and_stops_before_changing_direction():
    vehicle, limits = Vehicle(), CarLimits(accel=10.0, decel=10.0)
    s = CarState(0.0, 0.0, 0.0, -1.0, 0.3)
    for _ in range(50):
        s = step(s, -1.0, 0.3, 0.05, vehicle, limits)
    radius = vehicle.wheelbase / math.tan(0.3)
    assert math.hypot(s.x, s.y - radius) == pytest.approx(radius, abs=1e-9)
    assert s.x < 0 and s.theta < 0  # backwards, turning the other way than forward on the same steering
    slow = CarLimits(decel=2.0)
    s = CarState(0.0, 0.0, 0.0, 1.0, 0.0)
    speeds = []
    for _ in range(40):
        s = step(s, -1.0, 0.0, 0.05, vehicle, slow)
        speeds.append(s.v)
    assert speeds[0] == pytest.approx(0.9)  # braking first
    zero = speeds.index(0.0)
    assert all(v >= 0 for v in speeds[:zero]) and all(v <= 0 for v in speeds[zero:]) and speeds[-1] == pytest.approx(-1.0)


@pytest.mark.parametrize("offset", [0.3, -0.3])
def test_a_reverse_segment_is_tracked_backwards_within_a_lateral_bound(offset):
    vehicle, limits, tracker = Vehicle(), CarLimits(), Tracker()
    path = TrackedPath.from_poses(_reverse_arc(0.12, 14.0))
    seg = path.segment(0.0)
    assert seg[2] == -1 and seg[1] == pytest.approx(path.length)
    state = CarState(0.0, offset, 0.1 * np.sign(offset), 0.0, 0.0)
    prof_s, prof_v = _profile_from(path, 0.0, 0.0, seg, vehicle, limits)
    s, lats, speeds = 0.0, [], []
    for _ in range(800):
        s, lat, heading = path.project(state.x, state.y, near=s, within=seg[:2])
        lats.append(abs(lat))
        v_cmd = -float(np.interp(min(s + abs(state.v) * 0.04, seg[1]), prof_s, prof_v))
        state = step(state, v_cmd, tracker.steer(state, path, s, lat, heading, vehicle, -1, seg[1]), 0.04, vehicle, limits)
        speeds.append(state.v)
    assert max(speeds) <= 0.0 and min(speeds) >= -limits.v_reverse - 1e-9  # backwards, at most v_reverse
    assert s == pytest.approx(path.length, abs=0.2) and abs(state.v) < 0.05  # at the end, stopped
    assert lats[0] == pytest.approx(0.3, abs=0.02) and max(lats[150:]) < 0.03  # converged
    assert max(lats) <= 0.35  # no overshoot beyond the initial error


def test_tracked_maneuver_keeps_its_cusps_and_a_join_adds_one():
    fwd = np.column_stack([np.linspace(0, 5, 51), np.zeros(51), np.zeros(51), np.zeros(51), np.ones(51)])
    back = np.column_stack([np.linspace(5, 2, 31), np.zeros(31), np.zeros(31), np.zeros(31), -np.ones(31)])
    path = TrackedPath.from_poses(np.vstack([fwd[:-1], back]))
    assert path.directions == (1, -1) and path.cusps == 1
    assert path.starts == pytest.approx([0.0, 5.0]) and path.length == pytest.approx(8.0)
    assert path.segment(4.0) == pytest.approx((0.0, 5.0, 1)) and path.segment(5.0) == pytest.approx((5.0, 8.0, -1))
    assert path.at(5.0)[:2] == pytest.approx([5.0, 0.0])
    # on the reverse segment the projection stays on it though the forward one runs beside it
    s, lat, _ = path.project(3.0, 0.01, near=6.0, within=(5.0, 8.0))
    assert s == pytest.approx(7.0) and abs(lat) == pytest.approx(0.01)
    head = TrackedPath.from_poses(fwd[:, :4])
    joined = head.joined(3.0, TrackedPath.from_poses(back - [2.0, 0, 0, 0, 0]))
    assert joined.directions == (1, -1) and joined.starts == pytest.approx([0.0, 3.0])
    assert joined.truncated(2.0).directions == (1,)


def test_drive_config_checks_reverse():
    with pytest.raises(InputError, match="reverse"):
        DriveConfig(reverse="prefer")


@pytest.mark.parametrize("family", ["three_point", "bay_backward"])
def test_a_drive_that_needs_cusps_reaches_its_goal_and_never_refuses_it(planner, family):
    grid, start, goal = draw(np.random.default_rng([7, 1]), family, planner.vehicle)
    result = drive(planner, grid, start, goal, DriveConfig(reverse="auto", budget_ms=100.0))
    summary = result.summary(grid, planner.vehicle)
    assert result.reached and summary["collisions"] == 0 and summary["min_clearance_m"] > 0.05
    assert summary["cusps"] >= 1 and summary["reverse_m"] > 1.0 and result.trajectory[:, 4].min() < -0.5
    assert summary["lateral_error_max_m"] < 0.2 and summary["goal_error_m"] < 0.3
    assert any(e.accepted and e.cusps >= 1 and e.reverse == "auto" for e in result.events)
    try:
        forward = drive(planner, grid, start, goal, DriveConfig(reverse="never", blocked_timeout=2.0, max_time=30.0))
    except InputError:  # no forward route: the forward loop refuses the goal, and no forward plan reaches it
        assert not planner.plan(grid, start, goal, reverse="never").ok
        return
    assert not forward.reached and forward.cusps == 0 and forward.trajectory[:, 4].min() >= 0.0
    assert all(e.reverse == "never" and e.cusps == 0 for e in forward.events)


def test_no_replanning_while_reversing_and_an_obstacle_on_the_maneuver_stops_the_car(planner):
    grid, start, goal = draw(np.random.default_rng([7, 1]), "three_point", planner.vehicle)
    cfg = DriveConfig(reverse="auto", budget_ms=100.0)
    clear = drive(planner, grid, start, goal, cfg)
    traj = clear.trajectory
    for e in clear.events:  # every planner call came while the car stood or drove forward
        assert traj[np.searchsorted(traj[:, 0], e.t), 4] > -0.05
    plan = clear.plans[0][1]
    assert plan.shape[1] == 5 and (plan[:, 4] < 0).any()
    x, y = plan[int(0.7 * len(plan)), :2]  # on the rest of the maneuver, after the car has set off
    box = (x - 0.3, x + 0.3, y - 0.3, y + 0.3)
    blocked = drive(planner, grid, start, goal, DriveConfig(reverse="auto", budget_ms=100.0, blocked_timeout=3.0,
                                                            appear=((2.0, box),)))
    summary = blocked.summary(grid, planner.vehicle)
    assert summary["collisions"] == 0
    late = [e for e in blocked.events if e.t > 2.0]
    assert late  # the maneuver's rest was found blocked and the car planned again
    tr = blocked.trajectory
    for e in late:  # standing, or on a forward segment with no cusp left ahead (the rest cut at the cusp)
        assert tr[np.searchsorted(tr[:, 0], e.t), 4] > -0.05
    assert blocked.reason in ("reached", "blocked") and tr[-1, 4] == pytest.approx(0.0, abs=0.05)


def test_cli_drive_reverse_auto_drives_the_cusps(tmp_path, planner):
    import json
    import subprocess
    import sys

    grid, start, goal = draw(np.random.default_rng([7, 1]), "three_point", planner.vehicle)
    grid.to_npy(tmp_path / "map.npy")
    x0, y0 = grid.origin
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "nnwarmstart", "drive", "--map", str(tmp_path / "map.npy"), "--resolution",
           str(grid.resolution), f"--origin={x0},{y0}", f"--start={start.x},{start.y},{start.theta}",
           f"--goal={goal.x},{goal.y},{goal.theta}", "--reverse", "auto", "--out", str(out), "--frames", "0"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reached"] and summary["collisions"] == 0 and summary["cusps"] >= 1 and summary["reverse_m"] > 1.0
    assert "cusps" in proc.stdout
