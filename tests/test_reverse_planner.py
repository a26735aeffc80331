"""The planner's reversing stage: PlannerOptions.reverse, the PlanResult fields, outputs with directions."""

import csv
import json

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart import Planner
from nnwarmstart.errors import InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.planning import PlannerOptions
from nnwarmstart.scenarios.parking import draw

V = Vehicle()


@pytest.fixture(scope="module")
def planners():
    return {m: Planner(options=PlannerOptions(reverse=m)) for m in ("auto", "never", "prefer")}


@pytest.fixture(scope="module")
def parallel():
    return draw(np.random.default_rng([1, 2, 0]), "parallel_right", V)


def test_auto_reverses_into_a_parallel_gap_and_the_plan_passes_the_checker(planners, parallel):
    grid, start, goal = parallel
    r = planners["auto"].plan(grid, start, goal, check=True)
    # the search's maneuver, or its multi-segment refinement when that verified within the budget
    # the search's maneuver, or the maneuver network's when it passed the exact verification
    assert r.status in ("search_only", "refined") and r.seed_source in ("reverse_search", "network_reverse")
    assert r.ok and r.feasible
    assert r.g1 == (r.status == "search_only")
    assert r.cusps >= 1 and len(r.directions) == r.cusps + 1 and -1 in r.directions
    assert r.maneuver is not None and r.plan is r.maneuver and len(r.segments) == len(r.directions)
    assert r.poses.shape[1] == 4 and r.pose_directions.shape == (r.poses.shape[0],)
    assert set(np.unique(r.pose_directions)) == {-1.0, 1.0}
    assert "reverse" in r.stage_ms and r.stage_ms["total"] <= PlannerOptions().reverse_budget_ms + 15.0
    assert check_feasible(r.plan, grid, V, start, goal).ok
    msg = r.to_ros_path("map")
    assert len(msg.directions) == len(msg.poses) == r.poses.shape[0] and -1 in msg.directions


def test_never_fails_and_prefer_reverses_alone(planners, parallel):
    grid, start, goal = parallel
    never = planners["never"].plan(grid, start, goal)
    assert never.status == "failed" and never.cusps == 0 and "reverse" not in never.stage_ms
    prefer = planners["prefer"].plan(grid, start, goal, check=True)
    assert prefer.status in ("search_only", "refined") and prefer.feasible and prefer.cusps >= 1
    assert prefer.attempts == ()  # no forward refinement ran


def test_forward_plans_do_not_change_under_auto(planners):
    grid = OccupancyGrid(np.zeros((128, 128), dtype=bool), 0.2, (-1.4, -12.8))
    start, goal = Pose(0.0, 0.0, 0.0), Pose(14.0, 3.0, 0.3)
    a = planners["auto"].plan(grid, start, goal)
    b = planners["never"].plan(grid, start, goal)
    assert a.status == b.status == "refined" and "reverse" not in a.stage_ms
    np.testing.assert_allclose(a.poses, b.poses)
    assert a.cusps == 0 and a.directions == (1,) and np.all(a.pose_directions == 1.0)
    assert a.maneuver is None and a.plan is a.path
    assert a.to_ros_path("map").directions == ()


def test_reverse_per_call_overrides_the_option(planners, parallel):
    grid, start, goal = parallel
    assert planners["never"].plan(grid, start, goal, reverse="auto").cusps >= 1
    assert planners["auto"].plan(grid, start, goal, reverse="never").status == "failed"
    with pytest.raises(InputError):
        planners["auto"].plan(grid, start, goal, reverse="backwards")


def test_a_walled_off_goal_fails_within_the_reversing_budget(planners):
    import time

    occ = np.zeros((256, 256), dtype=bool)
    grid = OccupancyGrid(occ, 0.1, (-12.8, -12.8)).with_box(5.0, 12.0, -3.0, -2.8).with_box(5.0, 12.0, 2.8, 3.0) \
        .with_box(5.0, 5.2, -3.0, 3.0).with_box(11.8, 12.0, -3.0, 3.0)  # a closed room around the goal
    t = time.thread_time()
    r = planners["auto"].plan(grid, Pose(0.0, 0.0, 0.0), Pose(7.5, 0.0, 0.0))
    ms = (time.thread_time() - t) * 1e3
    assert r.status == "failed" and r.feasible is False and r.cusps == 0 and r.maneuver is None
    assert r.reasons[-1].startswith("reverse: ") and "reverse" in r.stage_ms
    assert ms <= PlannerOptions().reverse_budget_ms + 15.0 and r.stage_ms["total"] <= ms + 1.0


def test_auto_searches_reversing_first_where_the_goal_needs_it():
    from nnwarmstart.scenarios.parking import parking_scenario

    sc = parking_scenario(8008, 1)  # backing into a bay: the shortest forward path is twice the reversing one
    assert sc.category == "bay_backward"
    first = Planner(options=PlannerOptions()).plan(sc.grid, sc.start, sc.goal, check=True)
    assert first.status in ("refined", "search_only") and first.seed_source in ("reverse_search", "network_reverse")
    assert first.feasible and first.attempts == () and first.cusps >= 1
    assert "reverse" in first.stage_ms and "refine_network" not in first.stage_ms
    late = Planner(options=PlannerOptions(reverse_first_ratio=None)).plan(sc.grid, sc.start, sc.goal)
    assert late.attempts and late.stage_ms["refine_network"] > 0  # forward first, as for every forward problem


def test_a_goal_no_forward_arc_enters_is_searched_reversing_first():
    from nnwarmstart.planning.pipeline import goal_entry_blocked, needs_reversing
    from nnwarmstart.planning.problem import prepare
    from nnwarmstart.scenarios.parking import parking_scenario
    from nnwarmstart.scenarios.sources import GeneratedScenario
    from nnwarmstart.scenarios import SPLITS

    gaps = [parking_scenario(8008, i) for i in range(200) if i % 9 in (0, 4)][:12]  # parallel gaps, both sides
    assert {g.category for g in gaps} == {"parallel_right", "parallel_left"}
    for sc in gaps:
        assert goal_entry_blocked(sc.grid, sc.goal, V, 3.0), sc.category
    assert not goal_entry_blocked(gaps[0].grid, gaps[0].goal, V, 0.25)  # too short a stretch to meet the cars
    seed, _ = SPLITS["test"]
    for i in range(20):
        sc = GeneratedScenario(seed, i, "window").load()
        assert not goal_entry_blocked(sc.grid, sc.goal, V, 3.0), i
    planner = Planner(options=PlannerOptions())

    def ratio_alone(sc):
        return needs_reversing(prepare(sc.grid, sc.start, sc.goal, V, planner.options), V, 1.5, None)

    left = next(g for g in gaps if not ratio_alone(g))  # a gap ahead: the shortest paths say nothing
    first = planner.plan(left.grid, left.start, left.goal, check=True)
    assert first.feasible and first.attempts == () and "refine_network" not in first.stage_ms
    late = Planner(options=PlannerOptions(reverse_first_entry_m=None)).plan(left.grid, left.start, left.goal)
    assert late.attempts and late.stage_ms["refine_network"] > 0
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(InputError):
            PlannerOptions(reverse_first_entry_m=bad)


def test_bad_reverse_option_raises():
    with pytest.raises(InputError):
        PlannerOptions(reverse="sideways")
    with pytest.raises(InputError):
        PlannerOptions(reverse_first_ratio=0.5)
    with pytest.raises(InputError):
        PlannerOptions(reverse_budget_ms=0.0)


def test_plan_files_carry_the_direction(planners, parallel, tmp_path):
    from nnwarmstart.commands.plan import write_plan

    grid, start, goal = parallel
    r = planners["auto"].plan(grid, start, goal, check=True)
    write_plan(r, grid, V, start, goal, tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "path.csv")))
    assert len(rows) == r.poses.shape[0] and {row["direction"] for row in rows} == {"1", "-1"}
    doc = json.loads((tmp_path / "path.json").read_text())
    assert doc["cusps"] == r.cusps and doc["poses"]["columns"][-1] == "direction"
    assert [row[-1] for row in doc["poses"]["rows"]] == [int(d) for d in r.pose_directions]


def test_the_reverse_seed_study_pairs_its_refinements():
    # study (9) on two parking problems: every row judges each problem once, the paired median reads the
    # problems both refinements solve, and a refinement that ends at its start point has 0 iterations
    from eval.ablate import reverse_seed_study
    from nnwarmstart.scenarios.parking import PARKING_SEED, parking_scenario

    scenarios = [parking_scenario(PARKING_SEED, i) for i in (1, 5)]
    rows = {r["setting"]: r for r in reverse_seed_study(Planner(), scenarios, V)}
    assert set(rows) == {"network seed alone", "refined from the network seed", "refined from the search seed",
                         "planner (network seed first)", "planner (search only)"}
    assert all(r["n"] == 2 for r in rows.values())
    assert rows["planner (network seed first)"]["success"] == 1.0
    net, search = rows["refined from the network seed"], rows["refined from the search seed"]
    assert net["n_paired"] == search["n_paired"] >= 1
    assert net["cpu_ms_median_paired"] > 0 and search["cpu_ms_median_paired"] > 0
    assert 0.0 <= net["share_ended_at_start"] <= 1.0 and np.isnan(rows["network seed alone"]["share_ended_at_start"])
