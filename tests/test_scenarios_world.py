"""Building blocks of the generator: curvature profiles and the conservative swept-footprint test."""

from __future__ import annotations


import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from nnwarmstart import Vehicle
from nnwarmstart.scenarios.checks import dense_reference, footprint_clearance
from nnwarmstart.scenarios.paths import CurvatureProfile, integrate
from nnwarmstart.scenarios.world import SWEEP_SPACING, World, X, Y

LIMIT = 0.95 * Vehicle().kappa_max


@settings(max_examples=60, deadline=None)
@given(kappa0=st.floats(-0.11, 0.11), rate=st.floats(0.05, 0.3), delta=st.floats(-1.8, 1.8),
       peak=st.floats(0.02, 0.25))
def test_turn_reaches_the_heading_change_within_bounds(kappa0: float, rate: float, delta: float, peak: float) -> None:
    p = CurvatureProfile(kappa0, rate, LIMIT).turn(delta, peak)
    assert abs(p.heading - delta) < 1e-6
    k = np.asarray(p.k)
    assert np.abs(k).max() <= max(LIMIT, abs(kappa0)) + 1e-12
    if len(k) > 1:
        slopes = np.abs(np.diff(k)) / np.maximum(np.diff(p.s), 1e-12)
        assert slopes.max() <= rate * (1 + 1e-9)
    assert abs(k[-1]) < 1e-9
    path = integrate(p)
    assert abs(path.poses[-1, 2] - delta) < 1e-3


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10**6), clearance=st.floats(0.02, 0.6))
def test_cells_outside_the_forbidden_set_keep_the_clearance(seed: int, clearance: float) -> None:
    rng = np.random.default_rng(seed)
    p = CurvatureProfile(rng.uniform(-0.1, 0.1), rng.uniform(0.08, 0.25), LIMIT)
    for _ in range(3):
        p.ramp(rng.uniform(-LIMIT, LIMIT)).hold(rng.uniform(0.5, 3.0))
    ref = integrate(p).resample(64)
    sweep = dense_reference(ref, SWEEP_SPACING)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(sweep[:, :2], axis=0).T))])
    world = World(sweep, s, clearance, Vehicle(), rng)
    near = ~world.forbidden & (world.dist < 1.0)
    centres = np.stack([X[near], Y[near]], -1)
    exact = footprint_clearance(dense_reference(ref, 0.01), centres, 0.1, Vehicle(), cap=3.0)
    assert exact.min() >= clearance - 1e-9
    # and the set is not wastefully large: some free cell lies within 0.3 m of the clearance
    assert exact.min() <= clearance + 0.3
