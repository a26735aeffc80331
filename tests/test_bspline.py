import math

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from nnwarmstart import BSplinePath, GoalError, InputError, NonFiniteError, Pose, ShapeError, Vehicle, tree_path
from nnwarmstart.bspline import (
    basis_at,
    basis_matrices,
    clamped_knots,
    curvature,
    evaluate,
    n_control_points,
    n_outputs,
    tree_control_points,
)

KMAX = Vehicle().kappa_max


def test_knot_vector_of_the_paper():
    k = clamped_knots(12, 7)
    np.testing.assert_allclose(k, [0] * 8 + [0.2, 0.4, 0.6, 0.8] + [1] * 8, atol=1e-15)
    assert n_control_points(3) == 12 and n_outputs(3) == 14


@pytest.mark.parametrize("n_ctrl,m", [(8, 50), (12, 1024), (20, 333)])
def test_basis_rows_sum_to_one_and_exact_at_end(n_ctrl, m):
    b = basis_matrices(7, n_ctrl, m)
    np.testing.assert_allclose(b.b0.sum(1), 1.0, atol=1e-12)
    np.testing.assert_allclose(b.b1.sum(1), 0.0, atol=1e-9)
    np.testing.assert_allclose(b.b2.sum(1), 0.0, atol=1e-7)
    assert b.b0[-1, -1] == 1.0 and b.b0[0, 0] == 1.0
    assert basis_matrices(7, n_ctrl, m) is b  # cached


@pytest.mark.parametrize("deriv", [0, 1, 2])
def test_basis_matches_scipy(deriv):
    knots = np.array([0] * 8 + [0.1, 0.45, 0.5, 0.8] + [1] * 8, float)
    t = np.linspace(0, 1, 97)
    ours = basis_at(knots, 7, t, deriv)
    eye = np.eye(12)
    ref = np.stack([BSpline(knots, eye[i], 7)(t, nu=deriv) for i in range(12)], 1)
    np.testing.assert_allclose(ours, ref, atol=1e-8 * (1 + np.abs(ref).max()))


def test_torch_basis_and_sampling_agree_with_numpy():
    ctrl = np.random.default_rng(0).normal(size=(5, 12, 2))
    b = basis_matrices(7, 12, 1024)
    bt = basis_matrices(7, 12, 1024, like=torch.zeros(1, dtype=torch.float64))
    out_np = evaluate(ctrl, b)
    out_t = evaluate(torch.tensor(ctrl), bt)
    for a, t in zip(out_np, out_t):
        np.testing.assert_allclose(a, t.numpy(), atol=1e-10)
    np.testing.assert_allclose(curvature(out_np[1], out_np[2]), curvature(out_t[1], out_t[2]).numpy(), atol=1e-8)


poses = st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(-math.pi, math.pi))
goals_local = st.tuples(st.floats(5.0, 25.0), st.floats(-1.2, 1.2), st.floats(-1.6, 1.6))


def goal_from_local(start: Pose, dist: float, bearing: float, heading: float) -> Pose:
    return Pose(dist * math.cos(bearing), dist * math.sin(bearing), heading).to_world(start)


@settings(max_examples=60, deadline=None)
@given(poses, st.floats(-KMAX, KMAX), goals_local, st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_paths_start_and_end_exactly_with_start_curvature(sp, kappa0, gl, depth, seed):
    start = Pose(*sp, kappa0)
    goal = goal_from_local(start, *gl)
    assume(goal.relative_to(start).x > 0.5)
    phi = np.random.default_rng(seed).uniform(-1, 1, n_outputs(depth))
    path = tree_path(start, goal, phi, depth=depth)
    s0, s1 = path.start_pose(), path.end_pose()
    assert (s0.x, s0.y) == pytest.approx((start.x, start.y), abs=1e-9)
    assert (s1.x, s1.y) == pytest.approx((goal.x, goal.y), abs=1e-9)
    assert math.cos(s0.theta - start.theta) == pytest.approx(1.0, abs=1e-12)
    assert math.sin(s0.theta - start.theta) == pytest.approx(0.0, abs=1e-9)
    assert math.sin(s1.theta - goal.theta) == pytest.approx(0.0, abs=1e-9)
    assert math.cos(s1.theta - goal.theta) > 0
    assert s0.kappa == pytest.approx(kappa0, rel=1e-6, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.floats(-KMAX, KMAX), goals_local, st.integers(0, 2**31 - 1))
def test_torch_tree_agrees_and_is_differentiable(kappa0, gl, seed):
    goal = np.array([gl[0] * math.cos(gl[1]), gl[0] * math.sin(gl[1]), gl[2]])
    assume(goal[0] > 0.5)
    phi = np.random.default_rng(seed).uniform(-1, 1, (3, 14))
    goals = np.repeat(goal[None], 3, 0)
    k0 = np.full(3, kappa0)
    ref = tree_control_points(goals, k0, phi)
    phi_t = torch.tensor(phi, requires_grad=True)
    out = tree_control_points(torch.tensor(goals), torch.tensor(k0), phi_t)
    np.testing.assert_allclose(out.detach().numpy(), ref, atol=1e-6)
    out.pow(2).sum().backward()
    assert torch.isfinite(phi_t.grad).all() and phi_t.grad.abs().sum() > 0
    single = tree_path(Pose(0, 0, 0, kappa0), Pose(*goal), phi[0]).control_points
    np.testing.assert_allclose(single, ref[0], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**31 - 1))
def test_insert_knots_keeps_the_curve(k, seed):
    rng = np.random.default_rng(seed)
    path = BSplinePath(np.cumsum(rng.uniform(0, 2, (12, 2)), 0))
    more = path.insert_knots(k)
    assert more.n_control == 12 + k
    assert np.max(np.abs(more.sample(512).xy - path.sample(512).xy)) < 1e-9
    t = rng.uniform(0, 1, 50)
    assert np.max(np.abs(more.evaluate(t, 1) - path.evaluate(t, 1))) < 1e-7


def segments_intersect(xy: np.ndarray) -> bool:
    """True if any two non-adjacent segments of the polyline cross."""
    a, b = xy[:-1], xy[1:]
    n = len(a)
    for i in range(n):
        j = np.arange(i + 2, n)
        if len(j) == 0:
            continue
        p, r = a[i], b[i] - a[i]
        q, s = a[j], b[j] - a[j]
        den = r[0] * s[:, 1] - r[1] * s[:, 0]
        qp = q - p
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / den
            u = (qp[:, 0] * r[1] - qp[:, 1] * r[0]) / den
        if np.any((den != 0) & (t > 0) & (t < 1) & (u > 0) & (u < 1)):
            return True
    return False


@settings(max_examples=40, deadline=None)
@given(st.floats(-KMAX / 2, KMAX / 2), goals_local)
def test_zero_phi_gives_smooth_simple_path(kappa0, gl):
    start = Pose(0.0, 0.0, 0.0, kappa0)
    goal = goal_from_local(start, *gl)
    assume(goal.x > 0.5)
    path = tree_path(start, goal, np.zeros(14))
    smp = path.sample(400)
    assert not segments_intersect(smp.xy)
    fine, finer = path.sample(1024), path.sample(2047)
    assert np.all(np.isfinite(fine.kappa))
    # curvature is continuous: halving the sample step halves the largest jump (a step would not shrink)
    assert np.abs(np.diff(finer.kappa)).max() < 0.6 * np.abs(np.diff(fine.kappa)).max() + 1e-12
    assert np.all(np.diff(fine.s) > 0)  # never stops or reverses
    assert path.length >= goal.distance_to(start) - 1e-9


def test_straight_path_length_and_dense_sampling():
    path = tree_path(Pose(0, 0, 0), Pose(10, 0, 0), np.zeros(14))
    assert path.length == pytest.approx(10.0, abs=1e-9)
    np.testing.assert_allclose(path.sample().kappa, 0.0, atol=1e-12)
    dense = path.sample_dense(0.05)
    assert np.diff(dense.s).max() <= 0.05 and dense.s[-1] == pytest.approx(10.0, abs=1e-6)


def test_transformed_is_rigid():
    path = tree_path(Pose(0, 0, 0, 0.1), Pose(12, 3, 0.5), np.linspace(-0.5, 0.5, 14))
    frame = Pose(3.0, -2.0, 1.1)
    moved = path.transformed(frame)
    assert moved.length == pytest.approx(path.length, rel=1e-12)
    np.testing.assert_allclose(moved.sample().kappa, path.sample().kappa, atol=1e-9)


def test_bad_inputs_raise_typed_errors():
    start = Pose(0, 0, 0)
    with pytest.raises(GoalError):
        tree_path(start, Pose(-5, 1, 0), np.zeros(14))
    with pytest.raises(ShapeError):
        tree_path(start, Pose(10, 0, 0), np.zeros(13))
    with pytest.raises(NonFiniteError):
        tree_path(start, Pose(10, 0, 0), np.full(14, np.nan))
    with pytest.raises(InputError):
        tree_path(start, Pose(10, 0, 0), np.full(14, 2.0))
    with pytest.raises(InputError):
        tree_path(start, Pose(10, 0, 0), np.zeros(2), depth=0)
    with pytest.raises(ShapeError):
        BSplinePath(np.zeros((5, 2)))
    with pytest.raises(ShapeError):
        BSplinePath(np.zeros((12, 3)))
    with pytest.raises(ShapeError):
        BSplinePath(np.zeros((12, 2)), knots=np.linspace(0, 1, 10))
    with pytest.raises(InputError):
        BSplinePath(np.zeros((12, 2)), knots=np.r_[np.zeros(8), 0.5, 0.3, 0.6, 0.8, np.ones(8)])
    with pytest.raises(InputError):
        BSplinePath(np.zeros((12, 2))).insert_knot(1.0)
    with pytest.raises(InputError):
        BSplinePath(np.zeros((12, 2))).evaluate([1.5])
