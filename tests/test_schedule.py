"""The budget's schedule and clock, the search's sessions, tight ends and proofs, and the bad-seed sources."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart import InputError, OccupancyGrid, Planner, Pose
from nnwarmstart.bspline import n_outputs, tree_path
from nnwarmstart.errors import PoseError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.planner import PlannerOptions
from nnwarmstart.planning.schedule import WorkClock
from nnwarmstart.planning.seeds import NaiveSeeds, ShuffledSeeds, seed_network
from nnwarmstart.scenarios import SPLITS, generate, split_categories
from nnwarmstart.search import MIN_END_MARGIN, SearchConfig, SearchSession, search_path
from search_problems import narrow_opening, walled_off

VEHICLE = Vehicle()


@pytest.fixture(scope="module")
def planner():
    return Planner()


def wall_ahead_of_goal(clearance: float):
    """A 0.05 m map with a wall ``clearance`` metres ahead of the goal's front bumper (on a cell boundary)."""
    grid = OccupancyGrid(np.zeros((240, 480), dtype=bool), 0.05, (0.0, 0.0)).with_box(19.42, 20.0, 0.0, 12.0)  # cells from x = 19.40
    goal = Pose(19.4 - clearance - VEHICLE.front, 6.0, 0.0)
    return grid, Pose(2.0, 6.0, 0.0), goal


def test_a_goal_closer_than_the_margin_is_searched_with_the_exact_footprint():
    grid, start, goal = wall_ahead_of_goal(0.02)  # the 0.03 m grown rectangle touches the wall, the car does not
    r = search_path(grid, start, goal, VEHICLE, 2000.0)
    assert r.found and r.end_margin < SearchConfig().margin
    assert check_feasible(r.poses, grid, VEHICLE, start, goal).ok
    with pytest.raises(PoseError, match="mm of an occupied cell"):
        search_path(grid, start, Pose(19.4 - 0.5 * MIN_END_MARGIN - VEHICLE.front, 6.0, 0.0), VEHICLE, 100.0)
    with pytest.raises(PoseError, match="collides"):
        search_path(grid, start, Pose(19.45 - VEHICLE.front, 6.0, 0.0), VEHICLE, 100.0)


def test_no_path_only_when_proven_else_exhausted():
    grid, start, goal = walled_off(0.0)  # a closed room: not even the inscribed disc gets in
    assert search_path(grid, Pose(6.0, 12.0, 0.0), goal, VEHICLE, 500.0).status == "no_path"
    # a corridor 1.5 m wide: the car (1.72 m) cannot pass, the disc it contains (1.34 m) can
    occ = np.zeros((120, 240), dtype=bool)
    corridor = OccupancyGrid(occ, 0.1, (0.0, 0.0)).with_box(8.0, 12.0, 0.0, 5.25).with_box(8.0, 12.0, 6.75, 12.0)
    cfg = SearchConfig(crop_margin=0.5, refinements=1, heading_bins=12, cell_size=0.5)
    r = search_path(corridor, Pose(2.0, 6.0, 0.0), Pose(18.0, 6.0, 0.0), VEHICLE, 20000.0, cfg)
    assert r.status == "exhausted" and r.levels == 2 and not r.found


def test_no_path_never_on_problems_with_a_reference_path():
    # every generated problem has a feasible reference path (benchmarks/bench_no_path.py: all of them)
    for split, n in (("hard", 6), ("test", 6)):
        seed, _ = SPLITS[split]
        for sc in generate(n, seed, split_categories(split)):
            assert search_path(sc.grid, sc.start, sc.goal, VEHICLE, 30.0).status != "no_path"


def test_a_session_in_slices_finds_what_one_call_finds():
    grid, start, goal = narrow_opening(0.2, 0.2)
    one = SearchSession(grid, start, goal, VEHICLE, clock=WorkClock(1.0)).advance(1e6)
    session = SearchSession(grid, start, goal, VEHICLE, clock=WorkClock(1.0))
    slices = 0
    while (r := session.advance(3.0)) is None:
        slices += 1
    assert one.found and r.found and slices > 3
    assert r.expansions == one.expansions and np.array_equal(r.poses, one.poses)
    stopped = SearchSession(grid, start, goal, VEHICLE, clock=WorkClock(1.0))
    assert stopped.advance(2.0) is None and stopped.stop().status == "time_limit"


def test_the_work_clock_makes_plans_repeat(planner):
    options = dataclasses.replace(planner.options, budget_clock="work")
    work = Planner(planner.vehicle, planner.network, planner.refiner, options)
    scenarios = generate(3, SPLITS["hard"][0], split_categories("hard"))
    grid, _, goal = walled_off(1.2)
    problems = [(s.grid, s.start, s.goal) for s in scenarios] + [(grid, Pose(6.0, 12.0, 0.0), goal)]
    first = [work.plan(*p) for p in problems]
    again = [work.plan(*p) for p in problems]
    for a, b in zip(first, again):
        assert (a.status, a.seed_source, a.search_status) == (b.status, b.seed_source, b.search_status)
        assert [(x.source, x.iterations, x.status) for x in a.attempts] == [(x.source, x.iterations, x.status)
                                                                             for x in b.attempts]
        assert a.path is None or np.array_equal(a.path.control_points, b.path.control_points)
    assert first[-1].status == "failed" and first[-1].search_status == "time_limit"


def test_schedule_options_are_checked():
    for bad in ({"schedule": "fifo"}, {"budget_clock": "wall"}, {"slice_ms": 0.0}, {"promising_m": -1.0},
                {"slice_share": 0.0}, {"slice_share": 1.5}):
        with pytest.raises(InputError):
            PlannerOptions(**bad)


def test_a_short_budget_gives_the_hypotheses_shorter_slices(planner):
    # a slice is at most slice_share of the budget (but not under min_refine_ms): 25 ms at 100 ms, 15 ms at
    # 50 ms, 10.5 ms at 35 ms (each also within what the budget leaves after the network and the stop margin)
    sc = generate(1, SPLITS["hard"][0], split_categories("hard"))[0]
    base = planner.network
    try:
        planner.network = seed_network(base, "naive")
        for budget, slice_ms in ((100.0, 25.0), (50.0, 15.0), (35.0, 10.5)):
            r = planner.plan(sc.grid, sc.start, sc.goal, budget_ms=budget)
            assert r.attempts and r.attempts[0].source == "network[0]"
            room = budget - r.stage_ms["network"] - 12.0  # what the budget leaves after the network and the margin
            assert r.attempts[0].limit_ms == pytest.approx(min(slice_ms, room), abs=3.0)
    finally:
        planner.network = base


def test_bad_seed_sources(planner):
    sc = generate(1, SPLITS["test"][0])[0]
    base = planner.network
    try:
        planner.network = seed_network(base, "naive")
        assert isinstance(planner.network, NaiveSeeds) and planner.network.depth == base.depth
        r = planner.plan(sc.grid, sc.start, sc.goal)
        naive = tree_path(sc.start, sc.goal, np.zeros(n_outputs(base.depth)), base.depth)
        assert len(r.hypotheses) == 1 and np.allclose(r.hypotheses[0].control_points, naive.control_points)
        planner.network = seed_network(base, "shuffled", seed=3)
        assert isinstance(planner.network, ShuffledSeeds)
        shuffled = planner.plan(sc.grid, sc.start, sc.goal, refine=False)
        assert [h.control_points.tobytes() for h in shuffled.hypotheses] == \
            [h.control_points.tobytes() for h in planner.plan(sc.grid, sc.start, sc.goal, refine=False).hypotheses]
        planner.network = base
        plain = planner.plan(sc.grid, sc.start, sc.goal, refine=False)
        assert sorted(h.control_points.tobytes() for h in shuffled.hypotheses) == \
            sorted(h.control_points.tobytes() for h in plain.hypotheses)
    finally:
        planner.network = base
    with pytest.raises(InputError):
        seed_network(base, "random")
