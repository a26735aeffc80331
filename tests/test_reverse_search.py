"""The reversing search, the maneuver data model and the checker's judgement of segments."""

import math

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart.errors import InputError, ShapeError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.maneuver import Maneuver, Segment, pose_metrics
from nnwarmstart.search.reverse import ManeuverSession, ReverseSearchConfig, search_maneuver
from nnwarmstart.scenarios.parking import PARKING_FAMILIES, draw, parking_scenario
from nnwarmstart.search import search_path
from nnwarmstart.workclock import WorkClock

V = Vehicle()


def _parallel():
    return draw(np.random.default_rng([1, 2, 0]), "parallel_right", V)


def test_parallel_parking_needs_reversing_and_the_found_maneuver_passes_the_checker():
    grid, start, goal = _parallel()
    assert not search_path(grid, start, goal, V, 300.0).found  # no forward path into the gap
    res = search_maneuver(grid, start, goal, V, 3000.0)
    assert res.found and res.cusps >= 1 and res.reverse_length > 0
    assert res.poses.shape[1] == 5 and np.max(np.hypot(*np.diff(res.poses[:, :2], axis=0).T)) <= 0.1 + 1e-9
    np.testing.assert_allclose(res.poses[-1, :3], [goal.x, goal.y, goal.theta], atol=1e-9)
    m = res.maneuver()
    assert m.cusps == res.cusps and len(m.directions) == m.cusps + 1
    assert pose_metrics(res.poses) == (res.cusps, pytest.approx(res.reverse_length))
    verdict = check_feasible(m, grid, V, start, goal)
    assert verdict.ok, verdict.reasons
    assert check_feasible(res.poses, grid, V, start, goal).ok


def test_a_session_in_slices_finds_what_one_call_finds():
    grid, start, goal = _parallel()
    cfg = ReverseSearchConfig(max_expansions=400)
    whole = search_maneuver(grid, start, goal, V, 60000.0, cfg)
    session = ManeuverSession(grid, start, goal, V, cfg)
    done = None
    while done is None:
        done = session.advance(2.0)
    assert done.status == whole.status == "found" and done.expansions == whole.expansions
    np.testing.assert_array_equal(done.poses, whole.poses)


def _bay():
    return draw(np.random.default_rng([1, 0, 0]), "bay_backward", V)


def _cost(res, cfg=ReverseSearchConfig()):
    return res.length + (cfg.reverse_cost - 1.0) * res.reverse_length + cfg.cusp_cost * res.cusps


def test_the_shortcut_removes_the_cusps_the_lattice_added_and_the_maneuver_stays_feasible():
    grid, start, goal = _bay()
    raw = search_maneuver(grid, start, goal, V, 60000.0, ReverseSearchConfig(max_expansions=3000, shortcut=False))
    short = search_maneuver(grid, start, goal, V, 60000.0, ReverseSearchConfig(max_expansions=3000))
    assert raw.found and short.found and short.expansions == raw.expansions
    # the lattice backs into the bay with two extra cusps; one cusp does: forward past the bay, reverse in
    assert raw.cusps == 3 and short.cusps == 1 and short.length < raw.length
    np.testing.assert_allclose(short.poses[0, :3], [start.x, start.y, start.theta], atol=1e-12)
    np.testing.assert_allclose(short.poses[-1, :3], [goal.x, goal.y, goal.theta], atol=1e-12)
    assert np.max(np.hypot(*np.diff(short.poses[:, :2], axis=0).T)) <= 0.1 + 1e-9
    verdict = check_feasible(short.maneuver(), grid, V, start, goal)
    assert verdict.ok, verdict.reasons


@pytest.mark.parametrize("family,draw_index", [("parallel_right", 1), ("three_point", 0), ("angled_backward", 1),
                                               ("dead_end", 2), ("five_point", 0)])
def test_the_shortcut_never_adds_cusps_or_cost_nor_makes_a_maneuver_infeasible(family, draw_index):
    grid, start, goal = draw(np.random.default_rng([1, draw_index, 0]), family, V)
    raw = search_maneuver(grid, start, goal, V, 60000.0, ReverseSearchConfig(max_expansions=3000, shortcut=False))
    short = search_maneuver(grid, start, goal, V, 60000.0, ReverseSearchConfig(max_expansions=3000))
    assert raw.found and short.found
    assert short.cusps < raw.cusps or (short.cusps == raw.cusps and _cost(short) <= _cost(raw) + 1e-3)
    verdict = check_feasible(short.poses, grid, V, start, goal)
    assert verdict.ok, verdict.reasons


def test_a_search_stopped_while_shortcutting_returns_the_maneuver_found_so_far():
    grid, start, goal = _bay()
    clock = WorkClock(1.0)
    raw = search_maneuver(grid, start, goal, V, 1e6, ReverseSearchConfig(shortcut=False), clock=clock)
    whole = search_maneuver(grid, start, goal, V, 1e6, ReverseSearchConfig(), clock=WorkClock(1.0))
    assert whole.cusps < raw.cusps
    # a work budget that runs out just after the search found its maneuver, inside the shortcut
    for extra in (0, 5):
        cut = search_maneuver(grid, start, goal, V, clock.ms + extra, ReverseSearchConfig(), clock=WorkClock(1.0))
        assert cut.found and whole.cusps <= cut.cusps <= raw.cusps
        assert check_feasible(cut.poses, grid, V, start, goal).ok


def test_checker_judges_each_segment_in_its_direction():
    grid, start, goal = _parallel()
    res = search_maneuver(grid, start, goal, V, 3000.0)
    poses = np.array(res.poses)
    # all labelled forward: the reverse stretches reverse the car inside a forward plan
    fwd = poses.copy()
    fwd[:, 4] = 1.0
    assert any("reverses direction" in r for r in check_feasible(fwd, grid, V, start, goal).reasons)
    # directions flipped: every segment now runs against its label
    flipped = poses.copy()
    flipped[:, 4] = -flipped[:, 4]
    assert not check_feasible(flipped, grid, V, start, goal).ok
    # a broken cusp: the second segment moved sideways by 5 cm
    m = res.maneuver()
    segs = list(m.segments)
    moved = np.array(segs[1].path)
    moved[:, 1] += 0.05
    broken = Maneuver(tuple(segs[:1] + [Segment(moved, segs[1].direction)] + segs[2:]))
    assert any(r.startswith("cusp 0") for r in check_feasible(broken, grid, V, start, goal).reasons)


def test_forward_plans_are_judged_as_before():
    grid, start, goal = _parallel()
    line = np.column_stack([np.linspace(0, 3, 31), np.zeros(31), np.zeros(31)])
    a = check_feasible(line, grid, V, start, Pose(3.0, 0.0, 0.0))
    b = check_feasible(Maneuver((Segment(line, 1),)), grid, V, start, Pose(3.0, 0.0, 0.0))
    assert a.ok and b.ok and a.length == pytest.approx(b.length) and a.n_footprints == b.n_footprints


def test_a_closed_goal_is_no_path_and_bad_input_raises():
    grid, start, goal = _parallel()
    occ = grid.occupied.copy()
    # wall off the start's surroundings in a ring the car cannot pass
    from nnwarmstart.grid import OccupancyGrid
    r, (ox, oy) = grid.resolution, grid.origin
    i0, i1 = int((-1.2 - oy) / r), int((1.2 - oy) / r)
    j0, j1 = int((-1.2 - ox) / r), int((3.9 - ox) / r)
    occ[i0:i1, j0] = occ[i0:i1, j1] = True
    occ[i0, j0:j1] = occ[i1, j0:j1] = True
    res = search_maneuver(OccupancyGrid(occ, r, (ox, oy)), start, goal, V, 2000.0)
    assert res.status == "no_path" and res.poses.shape == (0, 5)
    with pytest.raises(InputError):
        search_maneuver(grid, start, goal, V, -1.0)
    with pytest.raises(InputError):
        ReverseSearchConfig(reverse_cost=0.5)
    with pytest.raises(InputError):
        ReverseSearchConfig(max_expansions=0)
    with pytest.raises(InputError):
        ReverseSearchConfig(shortcut=1)
    with pytest.raises(ShapeError):
        Maneuver.from_poses(np.zeros((3, 4)))
    with pytest.raises(InputError):
        Segment(np.zeros((3, 3)), 0)


def test_parking_split_is_deterministic_and_solvable():
    a = parking_scenario(8008, 0)
    b = parking_scenario(8008, 0)
    assert a == b and a.category == PARKING_FAMILIES[0]
    assert a.reference.shape[1] == 5
    assert check_feasible(a.reference, a.grid, V, a.start, a.goal).ok
    assert math.isclose(a.start.x, 0.0) and math.isclose(a.start.theta, 0.0)
