"""Reeds-Shepp curves against OMPL's ReedsSheppStateSpace, and their sampling."""

import math

import numpy as np
import pytest

from nnwarmstart.errors import InputError
from nnwarmstart.reeds_shepp import RSQuery, rs_distance, rs_paths, rs_shortest, sample_pieces

RHO = 1.0 / 0.227


def _random_pairs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q0 = np.column_stack([rng.uniform(-12, 12, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    q1 = np.column_stack([rng.uniform(-12, 12, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    return q0, q1


def test_distance_equals_ompl_on_random_pairs():
    ob = pytest.importorskip("ompl.base")
    space = ob.ReedsSheppStateSpace(RHO)
    a, b = space.allocState(), space.allocState()
    q0, q1 = _random_pairs(1500, 7)
    # near pairs too, where the CCCC and CCSCC words win
    q1[:500, :2] = q0[:500, :2] + np.random.default_rng(8).uniform(-3, 3, (500, 2))
    ours = np.array([rs_distance(p, q, RHO)[0] for p, q in zip(q0, q1)])
    ref = []
    for p, q in zip(q0, q1):
        a.setX(p[0]); a.setY(p[1]); a.setYaw(p[2])
        b.setX(q[0]); b.setY(q[1]); b.setYaw(q[2])
        ref.append(space.distance(a, b))
    np.testing.assert_allclose(ours, np.array(ref), atol=1e-9)


def test_every_path_driven_lands_on_the_goal_and_samples_are_dense():
    q0, q1 = _random_pairs(60, 3)
    for p, q in zip(q0, q1):
        paths = rs_paths(p, q, RHO)
        assert paths
        for path in paths[:5]:
            rows = sample_pieces(path.pieces(tuple(p)), 0.1)
            np.testing.assert_allclose(rows[-1, :2], q[:2], atol=1e-6)
            assert abs((rows[-1, 2] - q[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-6
            assert np.max(np.hypot(*np.diff(rows[:, :2], axis=0).T)) <= 0.1 + 1e-9
            assert set(np.unique(rows[:, 4])) <= {-1.0, 1.0}
        assert rs_shortest(p, q, RHO).length == pytest.approx(min(x.length for x in paths))


def test_costs_order_the_paths_and_cusps_are_counted():
    # a goal straight behind: the shortest path is one reverse straight (no cusp)
    path = rs_shortest((0.0, 0.0, 0.0), (-3.0, 0.0, 0.0), RHO)
    assert path.types == ("S",) and path.lengths[0] == pytest.approx(-3.0) and path.cusps == 0
    assert path.reverse_length == pytest.approx(3.0)
    ranked = rs_paths((0.0, 0.0, 0.0), (-3.0, 0.0, 0.0), RHO, reverse_cost=100.0, cusp_cost=5.0)
    costs = [p.length + 100.0 * p.reverse_length + 5.0 * p.cusps for p in ranked]
    assert costs == sorted(costs) and len(ranked) > 1


def test_a_limit_gives_the_cheapest_paths_of_the_full_ranking():
    q0, q1 = _random_pairs(40, 11)
    for p, q in zip(q0, q1):
        full = rs_paths(p, q, RHO, reverse_cost=0.5, cusp_cost=1.0)
        assert rs_paths(p, q, RHO, reverse_cost=0.5, cusp_cost=1.0, limit=3) == full[:3]
        query = RSQuery(tuple(p), tuple(q), RHO)
        assert query.distance == pytest.approx(rs_distance(p, q, RHO)[0], abs=1e-12)
        assert query.paths(0.5, 1.0) == full


def test_bad_input_raises_typed_errors():
    with pytest.raises(InputError):
        rs_distance([[0.0, 0.0, float("nan")]], (1.0, 0.0, 0.0), RHO)
    with pytest.raises(InputError):
        rs_paths((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), -1.0)
