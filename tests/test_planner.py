"""The planning facade: input checks, maps of any size, batches, the `nnws plan` command."""

import json
import math

import numpy as np
import pytest
import torch

from nnwarmstart import BSplinePath, GoalError, InputError, NonFiniteError, OccupancyGrid, Planner, Pose, PoseError
from nnwarmstart.geometry import to_world
from nnwarmstart.planner import PlannerOptions
from nnwarmstart.network import PlannerNet


@pytest.fixture(scope="module")
def planner():
    from optimizer import Refiner, RefinerConfig

    torch.manual_seed(0)
    # a generous budget: solves end on convergence or the iteration cap, so results are repeatable
    return Planner(network=PlannerNet(), refiner=Refiner(config=RefinerConfig(time_limit=5.0)),
                   options=PlannerOptions(budget_ms=20000.0, refine_ms=5000.0))


@pytest.fixture(scope="module")
def world():
    rng = np.random.default_rng(7)
    occ = np.zeros((500, 500), bool)
    for _ in range(60):
        i, j = rng.integers(0, 495, 2)
        occ[i:i + rng.integers(2, 6), j:j + rng.integers(2, 6)] = True
    occ[235:260, 300:330] = False  # clear area around the start used below
    occ[225:270, 300:420] = False
    return OccupancyGrid(occ, 0.2, (-20.0, -50.0))


def test_input_errors(planner, world):
    start, goal = Pose(42.0, -3.0, 0.0), Pose(55.0, -1.0, 0.2)
    with pytest.raises(InputError):
        planner.plan(world.occupied, start, goal)
    with pytest.raises(InputError):
        planner.plan(world, "0,0,0", goal)
    with pytest.raises(NonFiniteError):
        planner.plan(world, (42.0, float("nan"), 0.0), goal)
    with pytest.raises(PoseError, match="off the map"):
        planner.plan(world, Pose(500.0, 0.0, 0.0), goal)
    with pytest.raises(PoseError, match="off the map"):
        planner.plan(world, start, Pose(42.0, 300.0, 0.0))
    with pytest.raises(GoalError, match="behind"):
        planner.plan(world, start, Pose(35.0, -3.0, 0.0))
    with pytest.raises(GoalError, match="at least"):
        planner.plan(world, start, Pose(43.0, -3.0, 0.0))
    with pytest.raises(GoalError, match="local window"):
        planner.plan(world, start, Pose(42.5, 10.0, 1.5))
    blocked = world.with_box(41.0, 43.0, -4.0, -2.0)
    with pytest.raises(PoseError, match="collision"):
        planner.plan(blocked, start, goal)
    with pytest.raises(PoseError, match="collision"):
        planner.plan(world.with_box(54.0, 56.0, -2.0, 0.0), start, goal)
    with pytest.raises(PoseError, match="leaves the map"):
        planner.plan(world, Pose(-19.5, 0.0, 0.0), Pose(-5.0, 0.0, 0.0))


def test_large_map_with_off_centre_start_equals_cropped_window(planner, world):
    start, goal = Pose(42.0, -3.0, 0.0, 0.05), Pose(58.0, 1.0, 0.3)
    big = planner.plan(world, start, goal)
    window = world.local(start)
    i0, j0 = int(round((start.y - 12.8 - world.origin[1]) / 0.2)), int(round((start.x - 1.4 - world.origin[0]) / 0.2))
    assert np.array_equal(window.occupied, world.occupied[i0:i0 + 128, j0:j0 + 128])
    small = planner.plan(window, Pose(0.0, 0.0, 0.0, 0.05), goal.relative_to(start))
    assert big.status == small.status
    np.testing.assert_allclose(big.path.control_points, to_world(small.path.control_points, start), atol=1e-6)
    np.testing.assert_allclose(big.network_path.control_points, to_world(small.network_path.control_points, start),
                               atol=1e-6)
    assert big.network_ms > 0 and big.total_ms >= big.network_ms


def test_result_is_in_the_callers_frame(planner, world):
    start, goal = Pose(40.0, 0.0, 0.6), Pose(50.0, 9.0, 0.9)
    r = planner.plan(world, start, goal, refine=False, check=True)
    assert r.status == "network" and r.refine_status is None and r.refine_ms == 0.0
    assert r.poses[0, :2] == pytest.approx([start.x, start.y], abs=1e-9)
    assert r.poses[-1, :2] == pytest.approx([goal.x, goal.y], abs=1e-9)
    assert math.cos(r.poses[-1, 2] - goal.theta) == pytest.approx(1.0, abs=1e-9)
    assert r.poses[0, 3] == pytest.approx(0.0, abs=1e-9)
    assert isinstance(r.feasible, bool) and (r.feasible or r.reasons)


def test_a_wall_across_the_window_fails_with_the_best_attempt_and_reasons(planner):
    grid = OccupancyGrid.empty().with_box(6.0, 7.0, -12.8, 12.8)  # a wall across the whole window
    r = planner.plan(grid, Pose(0, 0, 0), Pose(12.0, 0.0, 0.0), check=True, budget_ms=300.0)
    assert r.status == "failed" and r.refine_status != "solved" and r.search_status == "no_path"
    assert isinstance(r.path, BSplinePath) and r.refined_path is r.path
    assert r.feasible is False and not r.ok and r.reasons
    assert any("network[0]" in line for line in r.reasons) and any(line.startswith("search") for line in r.reasons)
    unchecked = planner.plan(grid, Pose(0, 0, 0), Pose(12.0, 0.0, 0.0), budget_ms=300.0)
    assert unchecked.feasible is False and unchecked.reasons and not unchecked.ok


def test_batch_equals_single_calls(planner, world):
    problems = [(world, Pose(42.0, -3.0, 0.0), Pose(58.0, 1.0, 0.3)),
                (world, Pose(41.0, -2.0, 0.1, -0.05), Pose(55.0, -6.0, -0.4)),
                (OccupancyGrid.empty().with_box(8, 9, -3, -1), Pose(0, 0, 0), Pose(15.0, 2.0, 0.2))]
    batch = planner.plan_batch(problems, workers=2)
    for (g, s, goal), b in zip(problems, batch):
        single = planner.plan(g, s, goal)
        assert b.status == single.status and b.refine_status == single.refine_status
        np.testing.assert_allclose(b.network_path.control_points, single.network_path.control_points, atol=1e-4)
        assert b.seed_source == single.seed_source and (b.path is None) == (single.path is None)
        np.testing.assert_allclose(b.poses, single.poses, atol=1e-3)
    assert planner.plan_batch([]) == []
    with pytest.raises(InputError):
        planner.plan_batch([(world, Pose(0, 0, 0))])


def test_nnws_plan_writes_its_files(tmp_path, world):
    from nnwarmstart.checkpoint import save_checkpoint
    from nnwarmstart.cli import main

    torch.manual_seed(0)
    weights = save_checkpoint(tmp_path / "net.pt", PlannerNet())
    world.to_ros_yaml(tmp_path / "map.yaml")
    out = tmp_path / "out"
    code = main(["plan", "--map", str(tmp_path / "map.yaml"), "--start", "42,-3,0", "--goal", "58,1,0.3",
                 "--out", str(out), "--weights", str(weights)])
    assert code in (0, 1)
    doc = json.loads((out / "path.json").read_text())
    assert doc["status"] in ("refined", "search_only", "failed")
    assert doc["timings_ms"]["total"] > 0 and doc["budget_ms"] == 100.0 and len(doc["hypotheses"]) >= 1
    rows = (out / "path.csv").read_text().splitlines()
    assert rows[0].startswith("s_m,x_m") and len(rows) == len(doc["poses"]["rows"]) + 1
    if doc["status"] != "search_only" and doc["seed_source"] not in ("reverse_search", "network_reverse"):
        # a maneuver has no one path
        assert len(doc["path"]["control_points"]) >= 12 and len(rows) == 257
    assert (out / "plan.png").stat().st_size > 10_000
    assert main(["plan", "--map", str(tmp_path / "map.yaml"), "--start", "42,-3", "--goal", "58,1,0.3",
                 "--out", str(out), "--weights", str(weights)]) == 2
    assert main(["plan", "--map", str(tmp_path / "nope.yaml"), "--start", "42,-3,0", "--goal", "58,1,0.3",
                 "--out", str(out), "--weights", str(weights)]) == 2
