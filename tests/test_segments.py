"""The multi-segment refiner (optimizer.segments): reversing-search maneuvers refined into verified B-spline
segments, one program per segment count, typed errors, and the planner's reversing stage using it."""

import json
import math

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart import Planner
from nnwarmstart.bspline import BSplinePath
from nnwarmstart.errors import InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose, wrap_angle
from nnwarmstart.maneuver import Maneuver, Segment
from nnwarmstart.planning import PlannerOptions
from nnwarmstart.search.reverse import ReverseSearchConfig, search_maneuver
from nnwarmstart.scenarios.parking import draw
from optimizer import Refiner
from optimizer.segments import MAX_SEGMENTS, SegmentRefiner, segment_refiner

V = Vehicle()
LIMIT_MS = 10_000.0  # generous: the machine running the tests is shared; the planner test holds the budget


def _searched(seed, family):
    grid, start, goal = draw(np.random.default_rng(seed), family, V)
    res = search_maneuver(grid, start, goal, V, 60_000.0, ReverseSearchConfig(max_expansions=1000))
    assert res.found
    return grid, start, goal, res.maneuver()


@pytest.fixture(scope="module")
def refiner():
    return SegmentRefiner(Refiner(V))


def _first_with(n_segments, families):
    """The first draw (seeds [1, 2, k]) of ``families`` whose searched maneuver has ``n_segments`` segments."""
    for k in range(30):
        for family in families:
            case = _searched([1, 2, k], family)
            if len(case[3].segments) == n_segments:
                return case
    pytest.fail(f"no draw with {n_segments} segments")


@pytest.fixture(scope="module")
def two():
    case = _first_with(2, ("bay_backward", "angled_backward"))
    assert case[3].directions in ((1, -1), (-1, 1))
    return case


@pytest.fixture(scope="module")
def three():
    case = _first_with(3, ("parallel_right", "parallel_left", "bay_backward"))
    assert len(case[3].directions) == 3 and case[3].cusps == 2
    return case


def _assert_refined(out, grid, start, goal, seed):
    assert out.solved and out.status == "solved", (out.status, out.ipopt_status, out.clearance_violation)
    m = out.maneuver
    assert m is not seed and m.directions == seed.directions
    assert all(isinstance(s.path, BSplinePath) for s in m.segments)
    verdict = check_feasible(m, grid, V, start, goal)
    assert verdict.ok, verdict.reasons
    for a, b in zip(m.segments[:-1], m.segments[1:]):
        e, f = a.last, b.first
        assert math.hypot(e[0] - f[0], e[1] - f[1]) < 1e-6
        assert abs(wrap_angle(float(e[2] - f[2]))) < 1e-6
    for s in m.segments:
        smp = s.path.sample_dense(0.02)
        assert np.abs(smp.kappa).max() <= V.kappa_max + 1e-4
    assert np.allclose(m.segments[0].first, start.as_array()[:3], atol=1e-6)
    assert np.allclose(m.segments[-1].last, goal.as_array()[:3], atol=1e-6)


def test_a_two_segment_maneuver_is_refined_and_passes_the_checker(refiner, two):
    grid, start, goal, seed = two
    _assert_refined(refiner.refine(grid, start, goal, seed, time_limit_ms=LIMIT_MS), grid, start, goal, seed)


def test_a_three_segment_maneuver_is_refined_and_passes_the_checker(refiner, three):
    grid, start, goal, seed = three
    _assert_refined(refiner.refine(grid, start, goal, seed, time_limit_ms=LIMIT_MS), grid, start, goal, seed)


def test_a_seed_that_meets_the_program_is_the_refined_maneuver(refiner, two):
    # IPOPT never stops at its start point; the refiner does when the seed meets every constraint of the
    # program and verifies exactly (a refined maneuver refined again), with 0 iterations
    grid, start, goal, seed = two
    first = refiner.refine(grid, start, goal, seed, time_limit_ms=LIMIT_MS)
    assert first.solved and first.iterations > 0  # the search's arcs, fitted, break the curvature bound
    again = refiner.refine(grid, start, goal, first.maneuver, time_limit_ms=LIMIT_MS)
    _assert_refined(again, grid, start, goal, first.maneuver)
    assert again.iterations == 0
    for a, b in zip(again.maneuver.segments, first.maneuver.segments):
        assert np.allclose(a.path.control_points, b.path.control_points, atol=1e-4)


def test_one_program_per_segment_count(refiner, two, three):
    for case in (two, three, two):
        refiner.refine(*case, time_limit_ms=LIMIT_MS)
    assert refiner.ready(2) and refiner.ready(3)
    builds = refiner.builds
    assert refiner.program(2) is refiner.program(2) and refiner.program(3) is not refiner.program(2)
    assert refiner.builds == builds <= 2
    shared = segment_refiner(Refiner(V))
    assert segment_refiner(Refiner(V)) is shared  # one per car and configuration in the process


def test_a_refinement_that_does_not_verify_keeps_the_search_maneuver(refiner, three):
    grid, start, goal, seed = three
    out = refiner.refine(grid, start, goal, seed, time_limit_ms=0.01)
    assert out.solved or (out.maneuver is seed and out.status != "solved")


def test_bad_input_raises_typed_errors(refiner, two):
    grid, start, goal, seed = two
    with pytest.raises(InputError):
        refiner.refine(grid, start, goal, seed.poses)
    with pytest.raises(InputError):
        refiner.refine(grid, Pose(start.x + 0.5, start.y, start.theta), goal, seed)
    with pytest.raises(InputError):
        refiner.refine(grid, start, goal, seed, time_limit_ms=0.0)
    with pytest.raises(InputError):
        refiner.refine(np.zeros((10, 10)), start, goal, seed)
    same = Maneuver(tuple(Segment(s.path, 1) for s in seed.segments))
    with pytest.raises(InputError):
        refiner.refine(grid, start, goal, same)
    with pytest.raises(InputError):
        refiner.program(MAX_SEGMENTS + 1)
    with pytest.raises(InputError):
        SegmentRefiner("not a refiner")


def test_the_planner_refines_a_reversing_plan(three, tmp_path):
    from nnwarmstart.commands.plan import write_plan

    grid, start, goal, _ = three
    # the search's maneuver refined (no maneuver network: its seed would make the search's refinement moot)
    planner = Planner(options=PlannerOptions(reverse="prefer", reverse_budget_ms=LIMIT_MS, refine_reverse=True),
                      maneuver_network=None)
    r = planner.plan(grid, start, goal, check=True)
    assert r.status == "refined" and r.seed_source == "reverse_search" and r.ok and r.feasible, r.reasons
    assert r.maneuver is not None and r.plan is r.maneuver and r.cusps == len(r.directions) - 1 >= 1
    assert all(isinstance(s.path, BSplinePath) for s in r.segments) and not r.g1
    assert r.poses.shape[1] == 4 and r.pose_directions.shape == (r.poses.shape[0],)
    assert np.hypot(*np.diff(r.poses[:, :2], axis=0).T).max() <= 0.1 + 1e-9
    assert set(np.unique(r.pose_directions)) == {-1.0, 1.0}
    assert check_feasible(r.plan, grid, V, start, goal).ok
    write_plan(r, grid, V, start, goal, tmp_path)
    doc = json.loads((tmp_path / "path.json").read_text())
    assert doc["status"] == "refined" and doc["cusps"] == r.cusps and len(doc["poses"]["rows"]) == r.poses.shape[0]


def test_maneuvers_are_refined_only_when_asked(three):
    grid, start, goal, _ = three
    # without the maneuver network, whose maneuver may pass as it is (then the plan is the network's)
    plain = Planner(options=PlannerOptions(reverse="prefer", reverse_budget_ms=LIMIT_MS),
                    maneuver_network=None).plan(grid, start, goal)
    assert plain.status == "search_only" and plain.g1 and "refine_reverse" not in plain.stage_ms
    with pytest.raises(InputError):
        PlannerOptions(refine_reverse="yes")
