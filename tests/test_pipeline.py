"""The planning pipeline behind ``Planner.plan``: every status, the CPU-time budget, hypotheses in the planner's
order (the best-scored hypothesis with clear footprints first),
``plan_batch`` = ``plan``, and no result but ``failed`` that the independent checker rejects (bundled network)."""

import dataclasses
import math
import time

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart import BSplinePath, InputError, OccupancyGrid, Planner, Pose
from nnwarmstart.bspline import clamped_knots
from nnwarmstart.footprint import Vehicle
from nnwarmstart.planner import PLAN_STATUSES, PlannerOptions
from nnwarmstart.planning import Pipeline, Seed, network_seeds, prepare, rank_seeds, search_path_reasons
from nnwarmstart.planning.seeds import seeds_clear
from nnwarmstart.scenarios import SPLITS, generate
from nnwarmstart.search import search_path
from search_problems import narrow_opening, walled_off

VEHICLE = Vehicle()
BUDGET_SLACK_MS = 10.0  # a plan ends within this of its budget (CPU time of the calling thread)


@pytest.fixture(scope="module")
def planner():
    # the forward stages under budget_ms; the reversing stage after them has its tests in test_reverse_planner.py
    with Planner.default(PlannerOptions(reverse="never")) as p:
        yield p


@pytest.fixture(scope="module")
def scenarios():
    return generate(20, SPLITS["test"][0])


def in_window_opening(resolution: float = 0.1):
    """A wall with one opening 0.2 m wider than the car on each side, start and goal within one window."""
    grid, _, _ = narrow_opening(gap_per_side=0.2, resolution=resolution)
    return grid, Pose(4.0, 8.0, 0.3), Pose(22.0, 12.0, 0.2)


def in_window_room(door: float = 0.0):
    """The goal in a closed room (``door = 0``) or behind a door narrower than the car, within one window."""
    grid, _, goal = walled_off(door)
    return grid, Pose(6.0, 12.0, 0.0), goal


def over_the_wall():
    """A box from the window's top edge down to 0.44 m beside a straight path, and a seed that goes over it:
    no refinement can pull that seed across the box, the straight line below it is free."""
    grid = OccupancyGrid.empty().with_box(7.0, 9.0, 1.3, 12.8)
    start, goal = Pose(0.0, 0.0, 0.0), Pose(16.0, 0.0, 0.0)
    ctrl = np.array([[0, 0], [1, 0], [2, 0.5], [3.5, 3], [5, 6], [7, 8], [9, 8], [11, 6], [12.5, 3], [14, 0.5],
                     [15, 0], [16, 0]], dtype=float)
    return grid, start, goal, BSplinePath(ctrl, 7, clamped_knots(12, 7))


class Hypotheses:
    """A network with scored hypotheses (the interface of docs/design.md §12) made of given local paths."""

    def __init__(self, paths_and_scores):
        self.pairs = paths_and_scores

    def plan_hypotheses(self, grid, goal, kappa0):
        return list(self.pairs)

    def eval(self):
        return self


def plan_cpu_ms(planner, *args, **kwargs):
    t = time.thread_time()
    r = planner.plan(*args, **kwargs)
    return r, (time.thread_time() - t) * 1e3


def assert_exact(r, grid, start, goal):
    """A result that is not failed must pass the independent exact checker on the caller's grid."""
    assert r.status in PLAN_STATUSES
    if r.status != "failed":
        verdict = check_feasible(r.plan, grid, VEHICLE, start, goal)
        assert verdict.ok, (r.status, r.seed_source, verdict.reasons)


def test_refined_from_the_first_hypothesis(planner, scenarios):
    s = scenarios[0]
    r = planner.plan(s.grid, s.start, s.goal)
    assert r.status == "refined" and r.seed_source == "network[0]" and r.ok
    assert r.search_status == "not_run" and r.g1 is False and r.feasible is None
    assert len(r.hypotheses) == len(r.scores) >= 1 and r.hypotheses[0] is r.network_path
    assert r.budget_ms == 100.0 and r.stage_ms["total"] <= r.budget_ms + BUDGET_SLACK_MS
    assert {"prepare", "network", "refine_network", "search", "refine_search", "total"} <= set(r.stage_ms)
    assert r.stage_ms["search"] == 0.0 and r.stage_ms["refine_network"] > 0
    assert [a.source for a in r.attempts] == ["network[0]"] and r.refined_path is r.path
    assert_exact(r, s.grid, s.start, s.goal)


def test_refined_from_the_search_seed_when_no_hypothesis_refines(planner):
    grid, start, goal, bad = over_the_wall()
    net = planner.network
    planner.network = Hypotheses([(bad, 0.9)])
    try:
        r = planner.plan(grid, start, goal, check=True)
    finally:
        planner.network = net
    assert r.status == "refined" and r.seed_source == "search", (r.status, r.reasons)
    assert [a.source for a in r.attempts] == ["network[0]", "search"] and not r.attempts[0].solved
    assert r.search_status == "found" and r.feasible and r.ok and r.scores == (0.9,)
    assert_exact(r, grid, start, goal)


def test_later_hypotheses_in_score_order_and_near_copies_skipped(planner):
    grid, start, goal, bad = over_the_wall()
    copy = BSplinePath(bad.control_points + 0.05, 7, bad.knots)  # within distinct_m of the first: not refined
    good = BSplinePath(np.column_stack([np.linspace(0, 16, 12), np.zeros(12)]), 7, clamped_knots(12, 7))
    problem = prepare(grid, start, goal, VEHICLE, planner.options)
    seeds = network_seeds(Hypotheses([(bad, 0.7), (copy, 0.2), (good, 0.1)]), problem)
    assert [s.source for s in seeds] == ["network[0]", "network[1]", "network[2]"]
    assert [s.score for s in seeds] == [0.7, 0.2, 0.1]
    # 300 ms: the first hypothesis may use its whole cap (40 ms) and leave enough for the third; the
    # anytime schedule without the search takes the same turns (with it, the search's slice comes second)
    for options in (dataclasses.replace(planner.options, schedule="sequential"),
                    dataclasses.replace(planner.options, schedule="anytime", search=False)):
        out = Pipeline(planner.refiner, VEHICLE, options).run(problem, seeds, problem.prepare_ms, budget_ms=300.0)
        assert out.status == "refined" and out.seed_source == "network[2]", options.schedule
        assert [a.source for a in out.attempts] == ["network[0]", "network[2]"]
        assert out.search_status in ("not_run", "disabled") and out.stage_ms["search"] == 0.0
    # a network without hypotheses gives its one path, score NaN
    one = network_seeds(type("One", (), {"plan_local": lambda self, g, p, k: good})(), problem)
    assert len(one) == 1 and one[0].source == "network[0]" and math.isnan(one[0].score)
    with pytest.raises(InputError):
        network_seeds(Hypotheses([]), problem)


def test_narrow_opening_is_found_by_the_search_seed(planner):
    grid, start, goal = in_window_opening()
    # the whole planner gets through (the network's seed may already do, since the SQP refiner)
    r, ms = plan_cpu_ms(planner, grid, start, goal, budget_ms=300.0, check=True)
    assert r.status in ("refined", "search_only"), (r.status, r.reasons)
    assert r.ok and r.feasible and ms <= 300.0 + BUDGET_SLACK_MS
    assert_exact(r, grid, start, goal)
    # and the search stage alone finds the opening: no hypothesis at all, the search seed is all there is
    problem = prepare(grid, start, goal, VEHICLE, planner.options)
    out = planner.pipeline.run(problem, (), problem.prepare_ms, budget_ms=300.0)
    assert out.status in ("refined", "search_only") and out.seed_source == "search", (out.status, out.search_status)
    assert out.search_status == "found"
    plan = out.path if out.path is not None else out.search_poses
    assert check_feasible(plan, grid, VEHICLE, start, goal).ok


def test_search_only_when_refinement_cannot_finish(planner):
    grid, start, goal = in_window_opening()
    problem = prepare(grid, start, goal, VEHICLE, planner.options)
    # no hypothesis, and 0.5 ms per refinement: the search's seed cannot be refined, the search path stays
    out = planner.pipeline.run(problem, (), problem.prepare_ms, budget_ms=300.0, time_limit_ms=0.5)
    assert out.status == "search_only" and out.seed_source == "search" and out.path is None
    poses = out.search_poses
    assert poses.shape[1] == 4 and check_feasible(poses, grid, VEHICLE, start, goal).ok
    assert [a.source for a in out.attempts] == ["search"] and not out.attempts[0].solved
    jumps = np.abs(np.diff(np.concatenate([[start.kappa], poses[:-1, 3]]))) > 1e-9
    assert out.g1 == bool(jumps.any())


@pytest.mark.parametrize("door", [0.0, 1.2])
def test_walled_off_goal_fails_within_the_budget(planner, door):
    grid, start, goal = in_window_room(door)
    r, ms = plan_cpu_ms(planner, grid, start, goal)
    assert r.status == "failed" and not r.ok and r.feasible is False
    assert ms <= r.budget_ms + BUDGET_SLACK_MS, ms
    assert r.stage_ms["total"] <= r.budget_ms + BUDGET_SLACK_MS
    assert r.search_status == ("no_path" if door == 0.0 else "time_limit")
    # the path is the least violating attempt's (the anytime schedule gives every hypothesis a turn)
    best = min(r.attempts, key=lambda a: (a.clearance_violation, a.curvature_violation))
    assert isinstance(r.path, BSplinePath) and r.refined_path is r.path and r.path is best.path
    assert r.seed_source == best.source and r.attempts[0].source == "network[0]"
    assert any(line.startswith("network[0]: refinement") for line in r.reasons)
    assert r.reasons[-1].startswith("search: ")
    checked = planner.plan(grid, start, goal, check=True)
    assert checked.status == "failed" and checked.feasible is False and checked.reasons


def test_a_smaller_budget_is_kept_too(planner):
    grid, start, goal = in_window_room(1.2)
    r, ms = plan_cpu_ms(planner, grid, start, goal, budget_ms=40.0)
    assert r.status == "failed" and ms <= 40.0 + BUDGET_SLACK_MS and r.budget_ms == 40.0
    with pytest.raises(InputError):
        planner.plan(grid, start, goal, budget_ms=0.0)
    with pytest.raises(InputError):
        planner.plan(grid, start, goal, time_limit_ms=-1.0)


def test_plan_batch_gives_the_statuses_of_plan(planner, scenarios):
    problems = [(s.grid, s.start, s.goal) for s in scenarios[:4]] + [in_window_opening(), in_window_room(0.0)]
    single = [planner.plan(*p, budget_ms=300.0) for p in problems]
    batch = planner.plan_batch(problems, workers=2, budget_ms=300.0)
    here = planner.plan_batch(problems, workers=1, budget_ms=300.0)
    for a, b, c in zip(single, batch, here):
        assert a.status == b.status == c.status and a.search_status == b.search_status == c.search_status
        if a.status != "failed":  # a failed plan reports its best attempt, and goes on from the least
            # violating iterates: which ones depends on where each time-limited refinement stopped (CPU
            # time), not on the worker it ran in
            assert a.seed_source == b.seed_source == c.seed_source
            assert [x.source for x in a.attempts] == [x.source for x in b.attempts]
        assert b.stage_ms["total"] <= 300.0 + BUDGET_SLACK_MS and b.budget_ms == 300.0
    assert {r.status for r in single} >= {"refined", "failed"}
    assert any(r.search_status == "no_path" for r in batch)  # the workers ran the search stage too


def test_no_result_but_failed_is_rejected_by_the_exact_checker(planner, scenarios):
    cases = [(s.grid, s.start, s.goal) for s in scenarios] + [in_window_opening(0.05), in_window_opening(0.2)]
    statuses = []
    for grid, start, goal in cases:
        r = planner.plan(grid, start, goal)
        statuses.append(r.status)
        assert_exact(r, grid, start, goal)
    assert statuses.count("refined") >= 18


def test_network_status_without_refinement(planner, scenarios):
    s = scenarios[1]
    r = planner.plan(s.grid, s.start, s.goal, refine=False)
    assert r.status == "network" and r.seed_source.startswith("network[") and not r.ok and r.attempts == ()
    assert r.path is r.network_path is r.hypotheses[0] and r.refine_ms == 0.0 and r.refine_status is None


def test_hypotheses_with_clear_footprints_come_first(planner):
    grid, start, goal, bad = over_the_wall()
    good = BSplinePath(np.column_stack([np.linspace(0, 16, 12), np.zeros(12)]), 7, clamped_knots(12, 7))
    kink = np.column_stack([np.linspace(0, 16, 12), np.zeros(12)])
    kink[5:7, 1] = [-3.0, 3.0]  # clear of the box, far too sharp for kappa_max
    bent = BSplinePath(kink, 7, clamped_knots(12, 7))
    problem = prepare(grid, start, goal, VEHICLE, planner.options)
    seeds = network_seeds(Hypotheses([(bad, 0.9), (bent, 0.5), (good, 0.1)]), problem)
    assert seeds_clear(seeds, problem.crop, VEHICLE).tolist() == [False, False, True]
    assert [s.source for s in rank_seeds(seeds, problem, VEHICLE)] == ["network[2]", "network[0]", "network[1]"]
    assert [s.source for s in rank_seeds(seeds[1:], problem, VEHICLE)] == ["network[2]", "network[1]"]
    # both clear, or neither: the score order stays
    assert [s.source for s in rank_seeds((seeds[2], seeds[2]), problem, VEHICLE)] == ["network[2]"] * 2
    assert [s.source for s in rank_seeds(seeds[:2], problem, VEHICLE)] == ["network[0]", "network[1]"]
    net = planner.network
    planner.network = Hypotheses([(bad, 0.9), (bent, 0.5), (good, 0.1)])
    try:
        r = planner.plan(grid, start, goal, refine=False, check=True)
        assert r.seed_source == "network[2]" and r.network_path is r.hypotheses[0] and r.feasible
        assert r.scores == (0.1, 0.9, 0.5)
        refined = planner.plan(grid, start, goal, check=True)
        assert refined.status == "refined" and refined.attempts[0].source == "network[2]" and refined.feasible
        with Planner(VEHICLE, net, planner.refiner, dataclasses.replace(planner.options, rank_hypotheses=False),
                     maneuver_network=None) as plain:
            plain.network = planner.network
            r = plain.plan(grid, start, goal, refine=False, check=True)
        assert r.seed_source == "network[0]" and r.scores == (0.9, 0.5, 0.1) and not r.feasible
    finally:
        planner.network = net
    with pytest.raises(InputError):
        PlannerOptions(rank_hypotheses=1)


def test_search_path_reasons_catch_what_the_search_must_not_return():
    grid, start, goal = in_window_opening()
    res = search_path(grid, start, goal, VEHICLE, budget_ms=2000.0)
    assert res.found and search_path_reasons(res.poses, start, goal, VEHICLE) == ()
    p = res.poses.copy()
    p[len(p) // 2, 2] += 0.05  # a heading that does not fit the arcs
    assert any("headings" in r for r in search_path_reasons(p, start, goal, VEHICLE))
    assert any("end at the goal" in r for r in search_path_reasons(res.poses[:-3], start, goal, VEHICLE))
    tight = Vehicle(kappa_max=0.5 * VEHICLE.kappa_max)
    assert any("curvature" in r for r in search_path_reasons(res.poses, start, goal, tight))
    assert any("apart" in r for r in search_path_reasons(res.poses[::5], start, goal, VEHICLE))
    back = res.poses[::-1].copy()
    assert search_path_reasons(back, goal, start, VEHICLE)  # driven backwards


def test_stages_take_plain_dataclasses(planner, scenarios):
    s = scenarios[2]
    problem = prepare(s.grid, s.start, s.goal, planner.vehicle, planner.options)
    worker = problem.for_worker()
    assert worker.grid is None and worker.local is None and worker.crop is problem.crop
    seeds = network_seeds(planner.network, problem)
    out = Pipeline(planner.refiner, planner.vehicle, planner.options).run(worker, seeds, problem.prepare_ms)
    assert out.status == "refined" and math.isfinite(out.cpu_ms) and out.wall_ms > 0
    hand = (Seed("network[0]", seeds[0].path, math.nan),)
    again = planner.pipeline.run(worker, hand, budget_ms=1.0)  # nothing can run in 1 ms
    assert again.status == "failed" and again.attempts == () and again.search_status == "not_run"
    assert again.path is seeds[0].path


def test_options_are_checked():
    for bad in ({"budget_ms": 0.0}, {"refine_ms": -1.0}, {"search_share": 1.0}, {"samples": 1},
                {"workers": 0}, {"torch_threads": 0}, {"budget_ms": math.nan}):
        with pytest.raises(InputError):
            PlannerOptions(**bad)


def test_the_facade_imports_neither_optimizer_nor_eval_at_module_level():
    import subprocess
    import sys

    code = ("import sys, nnwarmstart.planner, nnwarmstart.planning, nnwarmstart.workers; "
            "print(sorted(m for m in ('optimizer', 'eval') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def _wall_beside(d: float, res: float = 0.05) -> OccupancyGrid:
    """A 0.5 m thick wall ``d`` [m] left of a car at the origin (heading +x), as long as the car and 1.5 m more."""
    n = int(30 / res)
    occ = np.zeros((n, n), dtype=bool)
    i = n // 2
    oy = (VEHICLE.width / 2 + d) - i * res  # the wall's lower edge on a cell boundary at y = width / 2 + d
    ox = -10.0
    j0, j1 = int((-VEHICLE.rear - 1.0 - ox) / res), int((VEHICLE.front + 0.5 - ox) / res)
    occ[i:i + 10, j0:j1] = True
    return OccupancyGrid(occ, res, (ox, oy))


def test_an_end_too_close_for_the_verification_skips_the_refinements(planner):
    # the verification tests the end footprints grown by its allowance (10 mm): an end closer than that to
    # a cell fails every refined path, so none is tried; the search (2 mm near the ends) is the plan
    start, goal = Pose(0.0, 0.0, 0.0), Pose(12.0, -1.5, 0.0)
    refiner = planner.pipeline.refiner
    allowance = refiner.verify_grow(refiner.config.verify_spacing)
    assert 0.005 < allowance < 0.03
    assert refiner.unverifiable_ends(_wall_beside(0.03), start, goal) is None
    near = _wall_beside(0.005)
    why = refiner.unverifiable_ends(near, start, goal)
    assert why is not None and "start footprint" in why
    # the same end as a goal: reached from behind it
    assert "goal footprint" in refiner.unverifiable_ends(near, Pose(-8.0, -1.5, 0.0), start)
    r = planner.plan(near, start, goal)
    assert r.status == "search_only" and r.attempts == ()
    assert check_feasible(r.poses, near, VEHICLE, start, goal).ok
    # within the search's own 2 mm as well: failed at once, with both reasons
    r = planner.plan(_wall_beside(0.001), start, goal)
    assert r.status == "failed" and r.attempts == ()
    assert r.reasons[0].startswith("refinement: not tried: the start footprint")
    assert any(s.startswith("search: blocked") for s in r.reasons)
