"""OMPL Dubins baselines: they plan, the judge accepts their paths, and a seed makes them reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from eval import check_feasible
from eval.baselines import BASELINES, BaselineResult, plan_ompl
from eval.metrics import continuity
from nnwarmstart.errors import InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid

V = Vehicle()
START, GOAL = Pose(0.0, 0.0, 0.0), Pose(16.0, 3.0, 0.5)


def test_bitstar_plans_on_an_empty_map_and_the_judge_accepts() -> None:
    grid = OccupancyGrid.empty()
    r = plan_ompl("bitstar-dubins", grid, START, GOAL, V, seed=0)
    assert isinstance(r, BaselineResult) and r.exact and r.planner == "bitstar-dubins"
    assert r.time_ms > 0
    poses = r.poses
    assert poses.ndim == 2 and poses.shape[1] == 4
    assert np.max(np.hypot(*np.diff(poses[:, :2], axis=0).T)) <= 0.1
    assert set(np.round(np.abs(poses[:, 3]), 9)) <= {0.0, round(V.kappa_max, 9)}
    assert continuity(poses) == "G1"
    f = check_feasible(poses, grid, V, START, GOAL)
    assert f.ok, f.reasons


def test_bitstar_avoids_an_obstacle() -> None:
    grid = OccupancyGrid.empty().with_box(7.0, 9.0, -4.0, 2.0)
    r = plan_ompl("bitstar-dubins", grid, START, GOAL, V, seed=1)
    assert r.exact
    f = check_feasible(r.poses, grid, V, START, GOAL)
    assert f.ok, f.reasons


@pytest.mark.parametrize("name", ["bitstar-dubins", "rrtconnect-dubins"])
def test_same_seed_same_path(name: str) -> None:
    grid = OccupancyGrid.empty().with_box(7.0, 9.0, -4.0, 2.0)
    a = plan_ompl(name, grid, START, GOAL, V, time_limit_s=0.05, seed=7)
    plan_ompl(name, grid, START, GOAL, V, time_limit_s=0.05, seed=8)  # other sampling in between
    b = plan_ompl(name, grid, START, GOAL, V, time_limit_s=0.05, seed=7)
    if name == "bitstar-dubins":
        assert a.exact
    assert a.status == b.status
    assert a.poses is not None and b.poses is not None and np.array_equal(a.poses, b.poses)


def test_rrtstar_returns_a_result_with_a_status() -> None:
    r = plan_ompl("rrtstar-dubins", OccupancyGrid.empty(), START, GOAL, V, time_limit_s=0.05, seed=0)
    assert r.status in {"exact solution", "approximate solution", "timeout"}
    assert r.time_ms >= 50.0
    if r.poses is not None:
        assert r.poses[0, :3] == pytest.approx([0.0, 0.0, 0.0])


def test_invalid_start_is_a_status_not_an_exception() -> None:
    grid = OccupancyGrid.empty().with_box(-1.0, 1.0, -1.0, 1.0)
    r = plan_ompl("bitstar-dubins", grid, START, GOAL, V, time_limit_s=0.05)
    assert r.poses is None and not r.exact and "invalid start" in r.status


def test_bad_arguments() -> None:
    grid = OccupancyGrid.empty()
    with pytest.raises(InputError):
        plan_ompl("astar", grid, START, GOAL)
    with pytest.raises(InputError):
        plan_ompl("bitstar-dubins", grid, START, GOAL, time_limit_s=0.0)
    with pytest.raises(InputError):
        plan_ompl("bitstar-dubins", grid, START, GOAL, seed=-1)
    with pytest.raises(InputError):
        plan_ompl("bitstar-dubins", grid, (0, 0, 0), GOAL)
    assert set(BASELINES) == {"bitstar-dubins", "rrtstar-dubins", "rrtconnect-dubins", "bitstar-rs", "rrtstar-rs"}


def test_reeds_shepp_baselines_reverse_into_a_parallel_gap() -> None:
    import numpy as np

    from eval.baselines import plan_reeds_shepp
    from eval.feasibility import check_feasible
    from nnwarmstart.scenarios.parking import draw

    grid, start, goal = draw(np.random.default_rng([1, 2, 0]), "parallel_right", V)
    r = plan_ompl("bitstar-rs", grid, start, goal, V, time_limit_s=3.0, seed=1)
    assert r.poses is not None and r.poses.shape[1] == 5 and -1.0 in r.poses[:, 4]
    assert check_feasible(r.poses, grid, V, start, goal).ok
    blind = plan_reeds_shepp(grid, start, goal, V)
    assert blind.poses.shape[1] == 5
    np.testing.assert_allclose(blind.poses[-1, :3], [goal.x, goal.y, goal.theta], atol=1e-9)
    assert not check_feasible(blind.poses, grid, V, start, goal).ok  # it drives through the parked car


def test_invalid_goal_is_reported() -> None:
    r = plan_ompl("rrtconnect-dubins", OccupancyGrid.empty(), START, Pose(23.0, 0.0, 0.0), V)
    assert r.poses is None and r.status == "invalid goal"
