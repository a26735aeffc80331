"""The CasADi/IPOPT refiner: feasibility judged by the exact checker, failures as results, typed errors."""

import dataclasses
import math
import shutil

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eval.feasibility import check_feasible
from nnwarmstart.bspline import BSplinePath, tree_path
from nnwarmstart.errors import GoalError, InputError, NonFiniteError, ShapeError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid
from optimizer import REFINE_STATUSES, Refiner, RefinerConfig
from optimizer.compiled import compile_functions
from optimizer.field import gather, patch_values, spline_field
from optimizer.fit import fit_reference, perturb

START = Pose(0.0, 0.0, 0.0, 0.0)
GOAL = Pose(18.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def refiner():
    # a generous time limit: solves end on convergence or the iteration cap, so results are repeatable
    return Refiner(Vehicle(), RefinerConfig(time_limit=5.0))


def naive(start=START, goal=GOAL):
    return tree_path(start, goal, np.zeros(14))


def test_box_on_the_straight_line_is_avoided(refiner):
    grid = OccupancyGrid.empty().with_box(8.0, 10.0, -1.5, 1.0)
    seed = naive()
    assert not check_feasible(seed, grid, refiner.vehicle, START, GOAL).ok
    # a straight seed through the box is far from the answer: let the optimizer see the whole grid
    res = refiner.refine(grid, START, GOAL, seed, region=grid.extent)
    assert res.status == "solved", res.ipopt_status
    verdict = check_feasible(res.path, grid, refiner.vehicle, START, GOAL)
    assert verdict.ok, verdict.reasons
    assert res.max_violation == 0.0
    assert res.seed is seed


def test_curvature_limit_is_restored_and_start_curvature_kept(refiner):
    start = Pose(0.0, 0.0, 0.0, 0.1)
    goal = Pose(16.0, 3.0, 0.3)
    phi = 0.4 * np.array([1, -1, -1, 1, 1, -1, -1, 1, 1, -1, -1, 1, 1, -1.0])
    seed = tree_path(start, goal, phi)
    assert np.abs(seed.sample(1024).kappa).max() > 2 * refiner.vehicle.kappa_max
    grid = OccupancyGrid.empty()
    res = refiner.refine(grid, start, goal, seed)
    assert res.status == "solved", res.ipopt_status
    verdict = check_feasible(res.path, grid, refiner.vehicle, start, goal)
    assert verdict.ok, verdict.reasons
    assert res.path.start_pose().kappa == pytest.approx(0.1, abs=1e-9)
    end = res.path.end_pose()
    assert (end.x, end.y, end.theta) == pytest.approx((16.0, 3.0, 0.3), abs=1e-9)


def test_walled_off_goal_is_a_result_not_an_exception(refiner):
    grid = OccupancyGrid.empty().with_box(9.0, 10.0, -13.0, 13.0)
    res = refiner.refine(grid, START, GOAL, naive())
    assert res.status in REFINE_STATUSES and res.status != "solved"
    assert not res.solved
    assert res.max_violation > 0.0
    assert isinstance(res.path, BSplinePath)


def test_same_input_same_output(refiner):
    grid = OccupancyGrid.empty().with_box(6.0, 8.0, 0.5, 3.0).with_box(12.0, 13.0, -3.0, -0.5)
    a = refiner.refine(grid, START, GOAL, naive())
    b = refiner.refine(grid, START, GOAL, naive())
    assert a.status == b.status and a.iterations == b.iterations
    np.testing.assert_array_equal(a.path.control_points, b.path.control_points)


def test_other_frames_and_smaller_grids(refiner):
    # the start need not be at the grid's origin; a grid smaller than the compiled one is padded with obstacle
    start = Pose(3.0, 2.0, 0.4, 0.0)
    goal = Pose(3.0 + 14.0 * math.cos(0.4), 2.0 + 14.0 * math.sin(0.4), 0.4)
    grid = OccupancyGrid.empty(shape=(100, 110), origin=(-2.0, -6.0))
    res = refiner.refine(grid, start, goal, naive(start, goal))
    assert res.status == "solved", res.ipopt_status
    assert check_feasible(res.path, grid, refiner.vehicle, start, goal).ok


def test_bad_inputs_raise_typed_errors(refiner):
    grid = OccupancyGrid.empty()
    seed = naive()
    with pytest.raises(InputError, match="region"):
        refiner.refine(grid, START, GOAL, seed, region=(5.0, 1.0, 0.0, 3.0))
    with pytest.raises(NonFiniteError):
        refiner.refine(grid, np.array([0.0, math.nan, 0.0]), GOAL, seed)
    with pytest.raises(GoalError):
        refiner.refine(grid, START, Pose(-5.0, 0.0, 0.0), seed)
    with pytest.raises(ShapeError, match="control points"):
        refiner.refine(grid, START, GOAL, tree_path(START, GOAL, np.zeros(30), depth=4))
    with pytest.raises(InputError, match="start position"):
        refiner.refine(grid, START, Pose(17.0, 0.0, 0.0), seed)
    with pytest.raises(InputError):
        refiner.refine(grid, START, GOAL, seed.control_points)
    with pytest.raises(InputError):
        refiner.refine(grid.occupied, START, GOAL, seed)
    with pytest.raises(InputError, match="time_limit_ms"):
        refiner.refine(grid, START, GOAL, seed, time_limit_ms=-1.0)


def test_per_call_time_limit(refiner):
    grid = OccupancyGrid.empty().with_box(8.0, 10.0, -1.5, 1.0)
    res = refiner.refine(grid, START, GOAL, naive(), time_limit_ms=0.5)
    assert res.status == "time_limit"
    assert res.solve_ms < 50.0


@pytest.mark.parametrize("change", [{"n_samples": 0}, {"hessian": "bfgs"}, {"margin": -0.1}, {"kappa_margin": 1.0},
                                    {"grid_shape": (128,)}, {"time_limit": math.inf}, {"compile": 1},
                                    {"ipopt_options": (("tol",),)}, {"time_limit_clock": "sun"}, {"solver": "newton"},
                                    {"sqp_qpsol": "simplex"}, {"sqp_samples": 1}, {"sqp_retry_samples": -1},
                                    {"sqp_max_iter": 0}, {"compile_fallback": "yes"}])
def test_config_validation(change):
    with pytest.raises(InputError):
        dataclasses.replace(RefinerConfig(), **change)


def test_refiner_argument_types():
    with pytest.raises(InputError):
        Refiner(config=Vehicle())
    with pytest.raises(InputError):
        Refiner(vehicle=RefinerConfig())


def test_spline_field_matches_sdf_beside_a_wall():
    # the quasi-interpolant reproduces linear fields: beside a straight wall it equals the SDF
    grid = OccupancyGrid.empty().with_box(10.0, 30.0, -20.0, 20.0)
    field = spline_field(grid, (128, 128), 16)
    pts = np.column_stack([np.linspace(5.0, 9.6, 40), np.linspace(-3.0, 3.0, 40)])
    np.testing.assert_allclose(field(pts), grid.sdf_at(pts), atol=1e-9)
    # off the map the field is negative (outside counts as obstacle)
    assert np.all(field(np.array([[-3.0, 0.0], [5.0, 14.0], [5.0, -30.0]])) < 0)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.tuples(st.floats(-8.0, 30.0), st.floats(-18.0, 18.0)), min_size=1, max_size=6))
def test_casadi_field_equals_numpy_field(points):
    grid = OccupancyGrid.empty().with_box(5.0, 7.0, -2.0, 3.0)
    field = spline_field(grid, (128, 128), 16)
    pts = np.array(points)
    k = len(pts)
    cells = ca.MX.sym("c", 2, k)
    coeffs = ca.MX.sym("v", field.coeffs.size)
    fl, c16 = gather(cells, coeffs, field.coeffs.shape)
    u, f, c = ca.SX.sym("u", 2, k), ca.SX.sym("f", 2, k), ca.SX.sym("c", 16, k)
    patch = ca.Function("p", [u, f, c], [patch_values(u, f, c, field.coeffs.shape, field.resolution, eps=0.0)])
    fn = ca.Function("g", [cells, coeffs], [patch(cells, fl, c16)])
    node = ((pts - np.array(field.origin)) / field.resolution - 0.5).T
    got = np.array(fn(node, field.coeffs.ravel())).ravel()
    np.testing.assert_allclose(got, field(pts), atol=1e-9)


def test_fit_reference_follows_a_smooth_reference():
    radius = 30.0
    ang = np.linspace(0.0, 0.5, 200)
    ref = np.column_stack([radius * np.sin(ang), radius * (1 - np.cos(ang))])
    start = Pose(0.0, 0.0, 0.0, 1.0 / radius)
    goal = Pose(ref[-1, 0], ref[-1, 1], 0.5)
    path = fit_reference(start, goal, ref)
    assert path.start_pose().kappa == pytest.approx(1.0 / radius, abs=1e-9)
    xy = path.sample(400).xy
    dist = np.min(np.hypot(xy[:, None, 0] - ref[None, :, 0], xy[:, None, 1] - ref[None, :, 1]), axis=1)
    assert dist.max() < 0.1
    noisy = perturb(path, 0.3, np.random.default_rng(3))
    np.testing.assert_array_equal(noisy.control_points[[0, 1, 2, -2, -1]], path.control_points[[0, 1, 2, -2, -1]])
    assert not np.allclose(noisy.control_points, path.control_points)
    np.testing.assert_array_equal(perturb(path, 0.3, np.random.default_rng(3)).control_points, noisy.control_points)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_compiled_functions_agree(tmp_path):
    x = ca.SX.sym("x", 3)
    f = ca.Function("tiny_refiner_test", [x], [ca.sin(x) * ca.sumsqr(x)])
    (g,) = compile_functions([f], "tiny", directory=tmp_path)
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(np.array(g(v)).ravel(), np.array(f(v)).ravel(), rtol=1e-12)
    assert len(list(tmp_path.glob("tiny_*.so"))) == 1
    compile_functions([f], "tiny", directory=tmp_path)
    assert len(list(tmp_path.glob("tiny_*.so"))) == 1


def test_missing_compiler_is_a_typed_error(tmp_path):
    from nnwarmstart.errors import CompileError

    x = ca.SX.sym("x")
    with pytest.raises(CompileError):
        compile_functions([ca.Function("f_missing_cc", [x], [x * x])], "missing", compiler="no-such-cc-here",
                          directory=tmp_path)


def test_goal_close_to_a_wall_ahead(refiner):
    # the disc cover reaches 0.64 m beyond the bumpers; a goal 0.22 m before a wall is still feasible,
    # so samples near the goal need only the clearance the goal pose itself has
    grid = OccupancyGrid.empty().with_box(18.6, 20.0, -3.0, 3.0)
    goal = Pose(15.0, 1.0, 0.0)
    res = refiner.refine(grid, START, goal, naive(START, goal))
    assert res.status == "solved", res.ipopt_status
    assert check_feasible(res.path, grid, refiner.vehicle, START, goal).ok



@pytest.mark.parametrize("frame, resolution", [("window", None), ("world", 0.05)])
def test_distance_field_pretest_keeps_the_exact_verdicts(refiner, frame, resolution):
    # the SQP's field (the grid's own SDF where it is cached, else the pooled region's) only skips poses it
    # proves clear: violations, first collisions and curvature agree with the exact test on every pose, for
    # clear and colliding paths alike
    from nnwarmstart.raster import window_crop
    from nnwarmstart.scenarios import SPLITS, generate
    from optimizer.field import pooled_grid

    rng = np.random.default_rng(3)
    colliding = 0
    for sc in generate(12, SPLITS["test"][0], frame=frame, resolution=resolution):
        grid = window_crop(sc.grid, sc.start)
        if frame == "window":
            grid.sdf  # noqa: B018  (cached: the field takes the grid's own distances)
        for sigma in (0.0, 0.4, 1.0):
            seed = fit_reference(sc.start, sc.goal, sc.reference, 12)
            if sigma:
                seed = perturb(seed, sigma, rng)
            pooled = pooled_grid(grid, refiner.region(grid, seed), refiner.config.grid_shape, refiner.config.field_spacing)
            cover, _ = refiner._near_field(grid, pooled)
            exact = refiner._verify(seed.control_points, grid)
            assert refiner._verify(seed.control_points, grid, cover) == exact
            colliding += exact[0] > 0
    assert colliding >= 5


def test_no_compiler_falls_back_to_interpreted_functions(monkeypatch):
    import optimizer.build as refine_module
    from nnwarmstart.errors import CompileError

    def no_compiler(functions, name, **kwargs):
        raise CompileError("C compiler 'gcc' not found")

    monkeypatch.setattr(refine_module, "compile_functions", no_compiler)
    with pytest.warns(refine_module.CompilerWarning, match="interpreted"):
        ref = Refiner(Vehicle(), RefinerConfig(compile=True, time_limit=5.0))
    grid = OccupancyGrid.empty().with_box(8.0, 10.0, -1.5, 1.0)
    res = ref.refine(grid, START, GOAL, naive(), region=grid.extent)
    assert res.solved and check_feasible(res.path, grid, Vehicle(), START, GOAL).ok


def test_sqp_and_ipopt_alone_both_solve_the_box(refiner):
    # the SQP's result, and IPOPT's when it runs alone, pass the exact checker on the same problem
    grid = OccupancyGrid.empty().with_box(8.0, 10.0, -1.5, 1.0)
    alone = Refiner(Vehicle(), RefinerConfig(solver="ipopt", time_limit=5.0))
    for ref in (refiner, alone):
        res = ref.refine(grid, START, GOAL, naive(), region=grid.extent)
        assert res.solved, res.ipopt_status
        assert check_feasible(res.path, grid, Vehicle(), START, GOAL).ok
    assert refiner.refine(grid, START, GOAL, naive(), region=grid.extent).ipopt_status.startswith("sqp")


@pytest.mark.parametrize("half_width, fits", [(0.92, True), (0.84, False)])
def test_corridor_narrower_than_the_disc_cover_is_judged_by_the_exact_verification(refiner, half_width, fits):
    # the 8-disc cover plus margin needs about 2 m; a straight 1.84 m corridor takes the 1.72 m car: the NLP
    # cannot meet its margins, the exact verification passes the straight path, so it is solved, and the
    # checker agrees; a corridor narrower than the car is never solved
    grid = OccupancyGrid(np.zeros((200, 480), bool), 0.05, (-2.0, -5.0))
    grid = grid.with_box(-2.0, 22.0, -5.0, -half_width).with_box(-2.0, 22.0, half_width, 5.0)
    res = refiner.refine(grid, START, GOAL, naive())
    assert res.solved == fits, (res.status, res.ipopt_status)
    if fits:
        assert not res.ipopt_status.endswith("feasible")  # the solver itself did not meet the NLP's constraints
        assert check_feasible(res.path, grid, refiner.vehicle, START, GOAL).ok
    else:
        assert res.clearance_violation > 0


def test_verification_refuses_a_reversal(refiner):
    # a straight spline that runs out and back has zero curvature wherever it is defined, but reverses:
    # the verification reports an unbounded curvature violation, as the checker refuses it
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 5.0, 4.0, 3.5, 3.2, 3.0])
    ctrl = np.column_stack([x, np.zeros_like(x)])
    grid = OccupancyGrid.empty()
    _, _, curv = refiner._verify(ctrl, grid)
    assert curv == math.inf
    assert not check_feasible(BSplinePath(ctrl, 7), grid, refiner.vehicle, START, Pose(3.0, 0.0, math.pi)).ok
    forward = np.column_stack([np.linspace(0.0, 18.0, 12), np.zeros(12)])
    assert refiner._verify(forward, grid) == (0.0, None, 0.0)


def test_numpy_field_equals_the_nlp_field_and_its_gradient():
    # the SQP's field (values and node-coordinate gradients in numpy) is the IPOPT NLP's, inside the array,
    # on its clamped border and beyond it
    from optimizer.field import patch_numpy

    rng = np.random.default_rng(5)
    coeffs = rng.normal(size=(30, 40))
    k = 300
    cells = np.stack([rng.uniform(-5, 45, k), rng.uniform(-5, 35, k)])
    u, fl, c16 = ca.SX.sym("u", 2, k), ca.SX.sym("fl", 2, k), ca.SX.sym("c", 16, k)
    v = patch_values(u, fl, c16, coeffs.shape, 0.2)
    f = ca.Function("f", [u, fl, c16], [v, ca.jacobian(v, u)])
    hp, wp = coeffs.shape
    floors = np.floor(np.stack([np.clip(cells[0], 1, wp - 3), np.clip(cells[1], 1, hp - 3)]))
    idx = ((floors[1] - 1)[None, :] + np.repeat(np.arange(4), 4)[:, None]) * wp \
        + (floors[0] - 1)[None, :] + np.tile(np.arange(4), 4)[:, None]
    val, jac = (np.array(a) for a in f(cells, floors, coeffs.ravel()[idx.astype(int)]))
    got, grad = patch_numpy(coeffs, cells, 0.2)
    assert np.allclose(got, val.ravel(), atol=1e-12)
    assert np.allclose(grad[0], np.diag(jac[:, 0::2]), atol=1e-12)
    assert np.allclose(grad[1], np.diag(jac[:, 1::2]), atol=1e-12)
    assert np.array_equal(patch_numpy(coeffs, cells, 0.2, gradient=False)[0], got)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 40), st.integers(2, 40), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1),
       st.sampled_from([0.05, 0.1, 0.2]))
def test_region_sdf_is_the_grid_sdf_in_free_space_and_a_depth_inside(h, w, density, seed, res):
    # the one-transform field of a user's region: in free space the grid SDF's own rule (what the
    # verification's pre-test reads as a lower bound), inside obstacles negative, at least half a cell deep,
    # and within a cell of the two-transform depth
    from nnwarmstart.grid import region_sdf

    occ = np.random.default_rng(seed).random((h, w)) < density
    exact = OccupancyGrid(occ, res).sdf
    got = region_sdf(occ, res)
    assert got.shape == exact.shape
    np.testing.assert_allclose(got[~occ], exact[~occ], rtol=0, atol=1e-12)
    assert np.all(got[occ] <= -0.5 * res + 1e-12)
    assert np.all(np.abs(got[occ] - exact[occ]) <= res + 1e-12)
    # no jumps between 4-neighbours, across the boundary too: 1-Lipschitz up to the nearest-centre rule,
    # which overstates a cell's clearance by up to (sqrt 2 - 1) / 2 cell (OccupancyGrid.sdf shares it: a
    # 2-cell map at 0.05 m steps 0.0538 m between neighbours), so at most sqrt 2 cells a step
    bound = np.sqrt(2.0) * res + 1e-12
    assert np.all(np.abs(np.diff(got, axis=0)) <= bound)
    assert np.all(np.abs(np.diff(got, axis=1)) <= bound)


def test_region_sdf_of_a_large_region_builds_its_table_per_call():
    # regions beyond the cached tables' size (nnwarmstart.grid._TABLE_CACHE_MAX) take the same values
    from nnwarmstart.grid import _TABLE_CACHE_MAX, _offset_table, region_sdf

    occ = np.random.default_rng(4).random((700, 420)) < 0.02
    assert 704 * 448 > _TABLE_CACHE_MAX
    before = _offset_table.cache_info().currsize
    got = region_sdf(occ, 0.1)
    assert _offset_table.cache_info().currsize == before
    exact = OccupancyGrid(occ, 0.1).sdf
    np.testing.assert_allclose(got[~occ], exact[~occ], rtol=0, atol=1e-12)
    assert np.all(np.abs(got[occ] - exact[occ]) <= 0.1 + 1e-12)


def test_region_sdf_of_a_full_region_is_deep_inside():
    from nnwarmstart.grid import region_sdf

    assert np.all(region_sdf(np.ones((5, 7), dtype=bool), 0.1) <= -0.5)


def test_near_field_of_a_user_grid_is_one_transform_and_of_the_window_the_grid_sdf(refiner):
    # the network's own window keeps the two-transform field (window-frame results unchanged); any other
    # grid (a user's map, pooled or not) gets nnwarmstart.grid.region_sdf, which IPOPT's field then reuses
    from optimizer.field import pooled_grid

    from nnwarmstart.grid import region_sdf

    window = OccupancyGrid.empty().with_box(8.0, 10.0, -1.5, 1.0)
    seed = naive()
    cfg = refiner.config
    pooled = pooled_grid(window, refiner.region(window, seed), cfg.grid_shape, cfg.field_spacing)
    near, own = refiner._near_field(window, pooled)
    assert own is None
    np.testing.assert_array_equal(near.coeffs[4:-4, 4:-4], pooled.sdf)
    user = OccupancyGrid(np.kron(window.occupied, np.ones((4, 4), dtype=bool)), 0.05, window.origin)
    pooled = pooled_grid(user, refiner.region(user, seed), cfg.grid_shape, cfg.field_spacing)
    assert pooled.resolution == pytest.approx(0.1)
    near, own = refiner._near_field(user, pooled)
    np.testing.assert_array_equal(own, region_sdf(pooled.occupied, pooled.resolution))
    np.testing.assert_array_equal(near.coeffs[4:-4, 4:-4], own)
    ipopt = refiner.field(user, refiner.region(user, seed))  # the public field: IPOPT's, from the same values
    pad, (h, w) = cfg.pad_cells, own.shape
    np.testing.assert_array_equal(ipopt.coeffs[pad:pad + h, pad:pad + w], own)
    # the straight seed runs through the box: the whole grid as the region, as on the window above
    res = refiner.refine(user, START, GOAL, seed, region=user.extent)
    assert res.solved and check_feasible(res.path, user, refiner.vehicle, START, GOAL).ok


def test_pooled_grid_blocks_are_the_any_of_their_cells():
    from optimizer.field import pooled_grid

    rng = np.random.default_rng(5)
    grid = OccupancyGrid(rng.random((83, 61)) < 0.05, 0.03, (-1.0, 2.0))
    pooled = pooled_grid(grid, (-0.5, 0.6, 2.2, 4.1), (256, 256), 0.1)
    k = int(round(pooled.resolution / grid.resolution))
    j0 = int(round((pooled.origin[0] - grid.origin[0]) / grid.resolution))
    i0 = int(round((pooled.origin[1] - grid.origin[1]) / grid.resolution))
    rows, cols = pooled.shape
    big = np.ones((rows * k, cols * k), dtype=bool)
    part = grid.occupied[i0:i0 + rows * k, j0:j0 + cols * k]
    big[:part.shape[0], :part.shape[1]] = part
    np.testing.assert_array_equal(pooled.occupied, big.reshape(rows, k, cols, k).any(axis=(1, 3)))


def test_pretest_slack_covers_the_nearest_centre_rule():
    # the field's free-space value is the distance to the square of the nearest-*centre* occupied cell, which
    # can exceed the distance to the nearest square (offsets (0, 7): 6.5 cells, (5, 5): 6.36 cells); the
    # verification's pre-test subtracts nnwarmstart.grid.SQUARE_SLACK for it, a bound checked here by brute force
    from nnwarmstart.grid import SQUARE_SLACK, region_sdf

    occ = np.zeros((40, 40), dtype=bool)
    occ[20, 27] = occ[25, 25] = True
    assert region_sdf(occ, 1.0)[20, 20] == pytest.approx(6.5)
    assert 6.5 - math.hypot(4.5, 4.5) <= SQUARE_SLACK
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(40):
        occ = rng.random((20, 20)) < rng.uniform(0.005, 0.05)
        field = region_sdf(occ, 1.0)
        pad = np.pad(occ, 1, constant_values=True)
        ii, jj = np.nonzero(pad)
        for i, j in zip(*np.nonzero(~occ)):
            dx = np.maximum(np.maximum(jj - (j + 1.5), (j + 1.5) - (jj + 1)), 0.0)
            dy = np.maximum(np.maximum(ii - (i + 1.5), (i + 1.5) - (ii + 1)), 0.0)
            worst = max(worst, field[i, j] - float(np.min(np.hypot(dx, dy))))
    assert 0.0 < worst <= SQUARE_SLACK


def test_band_field_on_user_grids_gives_the_whole_windows_verdicts(refiner):
    # on a user's grid the field covers the seed's band (disc cover + RefinerConfig.user_field_slack), not the
    # whole window: on world-frame problems at 0.2 m (the same nodes either way) and seeds near and farther
    # from the reference, the verdicts agree with the field over the whole crop, and solved paths pass the checker
    from nnwarmstart.raster import window_crop
    from nnwarmstart.scenarios import SPLITS, generate

    rng = np.random.default_rng(11)
    solved = 0
    for sc in generate(10, SPLITS["test"][0], frame="world", resolution=0.2):
        crop = window_crop(sc.grid, sc.start)
        for sigma in (0.0, 0.3):
            seed = fit_reference(sc.start, sc.goal, sc.reference, 12)
            if sigma:
                seed = perturb(seed, sigma, rng)
            band = refiner.region(crop, seed)
            assert (band[1] - band[0]) * (band[3] - band[2]) < 0.8 * (crop.extent[1] - crop.extent[0]) ** 2
            a = refiner.refine(crop, sc.start, sc.goal, seed)
            b = refiner.refine(crop, sc.start, sc.goal, seed, region=crop.extent)
            assert (a.solved, a.verified) == (b.solved, b.verified), (sc.category, sigma, a.status, b.status)
            if a.solved:
                assert check_feasible(a.path, crop, refiner.vehicle, sc.start, sc.goal).ok
            solved += a.solved
    assert solved >= 15


@pytest.mark.parametrize("boxed", [False, True])
def test_a_path_beyond_the_field_region_is_judged_on_the_user_grid(refiner, boxed):
    # the field counts everything beyond its region as obstacle (it pushes the optimizer back); a region that
    # misses most of the path leaves the NLP unable to meet its margins, and the exact verification on the
    # user's own cells decides: on an empty map the seed's straight line is solved, through a box never
    window = OccupancyGrid.empty().with_box(8.0, 10.0, -1.5, 1.0) if boxed else OccupancyGrid.empty()
    user = OccupancyGrid(np.kron(window.occupied, np.ones((4, 4), dtype=bool)), 0.05, window.origin)
    seed = naive()
    res = refiner.refine(user, START, GOAL, seed, region=(-2.0, 3.0, -2.0, 2.0))
    assert res.status in REFINE_STATUSES
    assert res.solved == res.verified
    ok = check_feasible(res.path, user, refiner.vehicle, START, GOAL).ok
    if res.solved:
        assert ok
    assert res.solved == (not boxed)
    # the default band (seed's disc cover + user_field_slack) is too narrow for this detour around the box:
    # whatever the optimizer does, a solved result is one the checker accepts
    res = refiner.refine(user, START, GOAL, seed)
    assert res.solved == res.verified
    if res.solved:
        assert check_feasible(res.path, user, refiner.vehicle, START, GOAL).ok
