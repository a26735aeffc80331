"""The exact checker of ``eval`` and the fast SDF judgement of the losses agree on random cases."""

import numpy as np
import pytest
import torch

from eval import check_feasible
from nnwarmstart.bspline import BSplinePath, tree_control_points
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.losses import feasible_by_sdf
from nnwarmstart.scenarios import generate

V = Vehicle()


@pytest.fixture(scope="module")
def cases():
    """Generated scenarios, each with a naive (phi = 0) and two randomly bent tree paths."""
    scenarios = generate(120, seed=4242)
    rng = np.random.default_rng(7)
    goals, k0s, sdfs, grids, phis = [], [], [], [], []
    for sc in scenarios:
        for scale in (0.0, 0.05, 0.15):
            goals.append([sc.goal.x, sc.goal.y, sc.goal.theta])
            k0s.append(sc.start.kappa)
            sdfs.append(np.asarray(sc.grid.sdf))
            grids.append(sc.grid)
            phis.append(rng.uniform(-1, 1, 14) * scale)
    ctrl = tree_control_points(torch.tensor(goals, dtype=torch.float64), torch.tensor(k0s, dtype=torch.float64),
                               torch.tensor(np.array(phis)))
    return ctrl, torch.tensor(np.stack(sdfs)), grids, goals, k0s


def test_checker_and_sdf_judgement_agree_on_99_percent(cases):
    ctrl, sdf, grids, goals, k0s = cases
    fast = feasible_by_sdf(ctrl, sdf).numpy()
    exact = np.array([check_feasible(BSplinePath(c.numpy()), g, V, Pose(0.0, 0.0, 0.0, k), Pose(*goal)).ok
                      for c, g, goal, k in zip(ctrl, grids, goals, k0s)])
    assert 0.1 < exact.mean() < 0.9, "the cases must mix feasible and infeasible paths"
    disagree = np.nonzero(fast != exact)[0]
    report = [f"case {i}: sdf says {bool(fast[i])}, checker says {bool(exact[i])}" for i in disagree]
    print(f"{len(disagree)} disagreements in {len(exact)} cases ({100 * exact.mean():.1f}% feasible)", *report, sep="\n")
    assert len(disagree) <= 0.01 * len(exact), report
