import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from nnwarmstart.bspline import tree_control_points
from nnwarmstart.errors import InputError, ShapeError
from nnwarmstart.footprint import Vehicle, place_body_points
from nnwarmstart.grid import OccupancyGrid, bilinear, bilinear_batch
from nnwarmstart.losses import (LOCAL_ORIGIN, LossConfig, feasible_by_sdf, footprint_outline, outline_clearance,
                                path_samples, planner_loss)

V = Vehicle()


def batch_of(grids, goals, kappa0=None, phi=None):
    goals = torch.tensor(np.asarray(goals, dtype=np.float64))
    b = goals.shape[0]
    k0 = torch.zeros(b, dtype=torch.float64) if kappa0 is None else torch.tensor(kappa0, dtype=torch.float64)
    phi = torch.zeros(b, 14, dtype=torch.float64) if phi is None else phi
    phi = phi.clone().requires_grad_(True)
    sdf = torch.tensor(np.stack([np.array(g.sdf) for g in grids]))
    ctrl = tree_control_points(goals, k0, phi)
    return phi, ctrl, sdf


def straight_reference(goal_x, b=1, r=64):
    ref = torch.zeros(b, r, 4, dtype=torch.float64)
    ref[..., 0] = torch.linspace(0, goal_x, r)
    return ref


def test_feasible_straight_path_has_zero_violation_terms_and_zero_curv_gradient():
    phi, ctrl, sdf = batch_of([OccupancyGrid.empty()], [[15.0, 0.0, 0.0]])
    terms = planner_loss(ctrl, sdf, straight_reference(15.0))
    assert terms.curv.item() == 0 and terms.coll.item() == 0 and terms.sdf.item() == 0
    assert terms.gate.item() == 1.0
    (g,) = torch.autograd.grad(terms.curv.sum(), phi, allow_unused=True, retain_graph=True)
    assert g is None or torch.all(g == 0)
    total = terms.curv + terms.coll + terms.gate * 0.1 * terms.tcurv
    assert torch.allclose(terms.total, total)


def test_tcurv_gradient_finite_and_nonzero_for_a_bent_feasible_path():
    phi0 = torch.zeros(1, 14, dtype=torch.float64)
    phi0[0, 1] = 0.3
    phi, ctrl, sdf = batch_of([OccupancyGrid.empty()], [[15.0, 1.0, 0.0]], phi=phi0)
    terms = planner_loss(ctrl, sdf, straight_reference(15.0))
    assert terms.gate.item() == 1.0 and terms.tcurv.item() > 0
    (g,) = torch.autograd.grad(terms.total.sum(), phi)
    assert torch.isfinite(g).all() and g.abs().max() > 0


def test_path_through_obstacle_has_collision_and_sdf_gradients():
    grid = OccupancyGrid.empty().with_box(7.0, 8.0, -0.5, 0.5)
    ref = torch.zeros(1, 64, 4, dtype=torch.float64)  # a reference that bypasses the box on the left
    x = torch.linspace(0, 15, 64, dtype=torch.float64)
    ref[0, :, 0], ref[0, :, 1] = x, 3.0 * torch.sin(np.pi * x / 15) ** 2
    phi, ctrl, sdf = batch_of([grid], [[15.0, 0.0, 0.0]])
    terms = planner_loss(ctrl, sdf, ref)
    assert terms.coll.item() > 0 and terms.sdf.item() > 0 and terms.gate.item() == 0
    for term in (terms.coll, terms.sdf):
        (g,) = torch.autograd.grad(term.sum(), phi, retain_graph=True)
        assert torch.isfinite(g).all() and g.abs().max() > 1e-6
    # a small step against the gradient lowers the collision terms
    (g,) = torch.autograd.grad((terms.coll + terms.sdf).sum(), phi)
    ctrl2 = tree_control_points(torch.tensor([[15.0, 0.0, 0.0]], dtype=torch.float64), torch.zeros(1, dtype=torch.float64),
                                (phi - 1e-3 * g / g.norm()).detach())
    t2 = planner_loss(ctrl2, sdf, ref)
    assert (t2.coll + t2.sdf).item() < (terms.coll + terms.sdf).item()


def test_curvature_violation_has_gradient_and_switches_gate_off():
    phi0 = torch.zeros(1, 14, dtype=torch.float64)
    phi0[0, :] = 0.9
    phi, ctrl, sdf = batch_of([OccupancyGrid.empty()], [[10.0, 4.0, 1.5]], phi=phi0)
    terms = planner_loss(ctrl, sdf, straight_reference(10.0))
    assert terms.curv.item() > 0 and terms.gate.item() == 0
    (g,) = torch.autograd.grad(terms.curv.sum(), phi)
    assert torch.isfinite(g).all() and g.abs().max() > 0


def test_off_map_path_is_penalised():
    phi0 = torch.zeros(1, 14, dtype=torch.float64)
    phi0[0, 1] = 1.0  # bulge far to the left
    phi0[0, 3] = phi0[0, 5] = 1.0
    phi, ctrl, sdf = batch_of([OccupancyGrid.empty()], [[20.0, 10.0, 0.0]], phi=phi0)
    terms = planner_loss(ctrl, sdf, straight_reference(20.0))
    assert terms.sdf.item() > 0
    assert not feasible_by_sdf(ctrl.detach(), sdf).item()


def test_collision_term_is_an_integral_not_a_sample_count():
    grid = OccupancyGrid.empty().with_box(7.0, 8.0, -0.5, 0.5)
    ref = straight_reference(15.0)
    ref[..., 1] = 3.0
    _, ctrl, sdf = batch_of([grid], [[15.0, 0.0, 0.0]])
    a = planner_loss(ctrl, sdf, ref, config=LossConfig(collision_stride=4, outline_poses=64)).coll.item()
    b = planner_loss(ctrl, sdf, ref, config=LossConfig(collision_stride=8, outline_poses=32)).coll.item()
    assert a > 0 and abs(a - b) / a < 0.15


def test_batched_terms_equal_single_terms():
    grids = [OccupancyGrid.empty(), OccupancyGrid.empty().with_box(6, 7, -1, 1)]
    goals = [[12.0, 2.0, 0.3], [15.0, 0.0, 0.0]]
    rng = np.random.default_rng(3)
    phi = torch.tensor(rng.uniform(-0.3, 0.3, (2, 14)))
    ref = torch.cat([straight_reference(12.0), straight_reference(15.0)])
    _, ctrl, sdf = batch_of(grids, goals, [0.02, -0.03], phi)
    both = planner_loss(ctrl, sdf, ref)
    for i in range(2):
        one = planner_loss(ctrl[i:i + 1], sdf[i:i + 1], ref[i:i + 1])
        assert torch.allclose(both.total[i], one.total[0])


def test_feasible_by_sdf_judges_clear_blocked_and_too_curved_paths():
    grids = [OccupancyGrid.empty(), OccupancyGrid.empty().with_box(7.0, 8.0, -0.5, 0.5), OccupancyGrid.empty()]
    phi = torch.zeros(3, 14, dtype=torch.float64)
    phi[2] = 0.9
    goals = [[15.0, 0.0, 0.0], [15.0, 0.0, 0.0], [10.0, 4.0, 1.5]]
    _, ctrl, sdf = batch_of(grids, goals, phi=phi)
    assert feasible_by_sdf(ctrl.detach(), sdf).tolist() == [True, False, False]


def test_feasible_by_sdf_sees_a_wall_passed_closely_or_touched():
    # a wall 14 cm beside the footprint side (y = 0.86) is clear, one reaching 6 cm into it is not
    for edge, want in ((1.0, True), (0.8, False)):
        occ = np.zeros((128, 128), bool)
        first_row = int(round((edge - LOCAL_ORIGIN[1]) / 0.2))
        occ[first_row:first_row + 5, 40:60] = True
        _, ctrl, sdf = batch_of([OccupancyGrid(occ, 0.2, LOCAL_ORIGIN)], [[20.0, 0.0, 0.0]])
        assert feasible_by_sdf(ctrl.detach(), sdf).item() is want


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_bilinear_batch_equals_bilinear(seed):
    rng = np.random.default_rng(seed)
    values = torch.tensor(rng.normal(size=(3, 9, 7)))
    pts = torch.tensor(rng.uniform(-2, 3, (3, 11, 2)), requires_grad=True)
    a = bilinear(values, pts, 0.3, (-0.5, -0.4))
    b = bilinear_batch(values, pts, 0.3, (-0.5, -0.4))
    assert torch.allclose(a, b, atol=1e-9)
    ga, = torch.autograd.grad(a.sum(), pts)
    gb, = torch.autograd.grad(b.sum(), pts)
    assert torch.allclose(ga, gb, atol=1e-6)


def test_outline_points_lie_on_the_rectangle_and_are_dense():
    pts = footprint_outline(V, 0.1)
    on_x = np.isclose(pts[:, 0], V.front) | np.isclose(pts[:, 0], -V.rear)
    on_y = np.isclose(np.abs(pts[:, 1]), V.width / 2)
    assert np.all(on_x | on_y)
    closed = np.vstack([pts, pts[:1]])
    assert np.hypot(*np.diff(closed, axis=0).T).max() <= 0.1 + 1e-12
    for c in V.body_corners():
        assert np.min(np.hypot(*(pts - c).T)) < 1e-12


def test_outline_clearance_matches_grid_lookup():
    grid = OccupancyGrid.empty().with_box(5, 6, 1, 2)
    poses = torch.tensor([[[2.0, 0.0, 0.1], [4.0, 0.5, 0.2]]], dtype=torch.float64)
    got = outline_clearance(V, poses, torch.tensor(np.array(grid.sdf))[None])
    want = grid.sdf_at(place_body_points(footprint_outline(V, 0.1), poses[0].numpy())).min(-1)
    np.testing.assert_allclose(got[0].numpy(), want, atol=1e-9)


def test_path_samples_shapes_and_heading():
    ctrl = tree_control_points(torch.tensor([[10.0, 0.0, 0.0]]), torch.zeros(1), torch.zeros(1, 14))
    poses, kappa, d1 = path_samples(ctrl, 64)
    assert poses.shape == (1, 64, 3) and kappa.shape == (1, 64) and d1.shape == (1, 64, 2)
    assert torch.allclose(poses[0, :, 2], torch.zeros(64), atol=1e-6)


def test_bad_inputs_raise_typed_errors():
    with pytest.raises(InputError):
        LossConfig(collision_stride=0)
    with pytest.raises(InputError):
        LossConfig(sdf_margin=-1.0)
    with pytest.raises(InputError):
        LossConfig(outline_spacing=0.0)
    ctrl = torch.zeros(2, 12, 2)
    with pytest.raises(ShapeError):
        planner_loss(ctrl, torch.zeros(3, 128, 128), torch.zeros(2, 8, 4))
    with pytest.raises(ShapeError):
        planner_loss(ctrl, torch.zeros(2, 128, 128), torch.zeros(2, 8))
    with pytest.raises(ShapeError):
        feasible_by_sdf(torch.zeros(2, 12), torch.zeros(2, 128, 128))


def test_kappa_margin_penalises_curvature_below_the_limit():
    # a bend whose largest curvature lies within 10 % below kappa_max: no curvature term at margin 0,
    # a positive one with a gradient at margin 0.1; a margin outside [0, 0.5) is refused
    from nnwarmstart.bspline import curvature, basis_matrices

    for scale in np.linspace(0.05, 1.5, 60):
        phi0 = torch.zeros(1, 14, dtype=torch.float64)
        phi0[0, 1] = float(scale)
        _, ctrl, _ = batch_of([OccupancyGrid.empty()], [[12.0, 3.0, 0.6]], phi=phi0)
        basis = basis_matrices(7, ctrl.shape[-2], 1024, like=ctrl)
        peak = curvature(basis.b1 @ ctrl, basis.b2 @ ctrl).abs().max().item()
        if 0.92 * V.kappa_max < peak < 0.99 * V.kappa_max:
            break
    else:
        pytest.fail("no bend with its peak curvature just below the limit")
    phi, ctrl, sdf = batch_of([OccupancyGrid.empty()], [[12.0, 3.0, 0.6]], phi=phi0)
    ref = straight_reference(12.0)
    assert planner_loss(ctrl, sdf, ref).curv.item() == 0
    curv = planner_loss(ctrl, sdf, ref, config=LossConfig(kappa_margin=0.1)).curv
    assert curv.item() > 0
    (g,) = torch.autograd.grad(curv.sum(), phi)
    assert torch.any(g != 0)
    for bad in (-0.1, 0.5, float("nan")):
        with pytest.raises(InputError):
            LossConfig(kappa_margin=bad)
