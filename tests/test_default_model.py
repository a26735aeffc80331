"""The bundled network: it loads safely, and the default planner solves test scenarios with timings."""

import numpy as np

from nnwarmstart import Planner
from nnwarmstart.network import DEFAULT_WEIGHTS, PlannerNet
from nnwarmstart.scenarios import SPLITS, generate


def test_bundled_weights_are_small_and_load():
    assert DEFAULT_WEIGHTS.is_file(), "bundled weights missing: see the README's training section"
    assert DEFAULT_WEIGHTS.stat().st_size < 10 * 2**20
    net = PlannerNet.default()
    assert not net.training and net.n_parameters > 0


def test_default_planner_returns_feasible_refined_paths_with_timings():
    planner = Planner.default()
    scenarios = generate(12, SPLITS["test"][0])
    results = [planner.plan(s.grid, s.start, s.goal, check=True) for s in scenarios]
    good = [r for r in results if r.status == "refined" and r.feasible]
    assert len(good) >= 10, [(r.status, r.reasons) for r in results]
    for r in results:
        assert r.network_ms > 0 and r.total_ms >= r.network_ms
        assert (r.refine_ms > 0) == (r.refine_status is not None)
    net_ok = [planner.plan(s.grid, s.start, s.goal, refine=False, check=True).feasible for s in scenarios]
    assert np.mean(net_ok) >= 0.6
