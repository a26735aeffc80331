"""The planner front's fast paths give what the general code gives.

Bit for bit where the fast path runs the same float operations (the level-wise tree construction, the
one-pose transforms and footprints, the one-point map test, the functional torch layers, the start/goal
pre-filter); to float32 rounding where the kernels differ (the torch CPU map encoder: patches as one
matrix product, channels-last convolutions) or the runtime does (``backend="auto"`` on onnxruntime),
with the ends of every path exact in all. Also the cached ONNX export (one file per weights, a new one for new
weights), the auto backend's fallbacks to torch, and ``plan_batch`` sending chunks while the network runs
(its results are ``plan``'s; a bad problem further on still raises the typed error).
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import torch

from nnwarmstart import Planner
from nnwarmstart import bspline as B
from nnwarmstart.collision import CONTACT_TOLERANCE, polygons_overlap, rectangle_collides
from nnwarmstart.errors import PoseError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose, to_local
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.network import PlannerNet


def _loop_tree(goal, kappa0, phi, depth):
    """The node-by-node construction (tree_control_points' torch branch) in float64, as numpy."""
    t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64))  # noqa: E731
    return B.tree_control_points(t(goal), t(kappa0), t(phi), depth).numpy()


@pytest.mark.parametrize("depth", [1, 2, 3, 4])
@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_numpy_tree_equals_the_node_by_node_loop(depth, shape):
    rng = np.random.default_rng(depth)
    goal = np.stack([rng.uniform(3, 20, shape), rng.uniform(-8, 8, shape), rng.uniform(-1, 1, shape)], -1)
    kappa0 = rng.uniform(-0.2, 0.2, shape)
    phi = rng.uniform(-1, 1, shape + (B.n_outputs(depth),))
    ours = B.tree_control_points(goal, kappa0, phi, depth)
    assert ours.shape == shape + (B.n_control_points(depth), 2)
    np.testing.assert_array_equal(ours, _loop_tree(goal, kappa0, phi, depth))


def test_paths_share_the_clamped_knots_and_keep_their_checks():
    ctrl = np.column_stack([np.linspace(0, 10, 12), np.zeros(12)])
    a, b = B.BSplinePath(ctrl), B.BSplinePath(ctrl + 1.0, 7, B.clamped_knots(12, 7))
    assert a.knots is b.knots and not a.knots.flags.writeable
    k = B.clamped_knots(12, 7)
    k[0] = 5.0  # the public function still hands out a fresh, writable copy
    assert B.clamped_knots(12, 7)[0] == 0.0 and a.knots[0] == 0.0
    np.testing.assert_array_equal(a.sample(64).xy, B.basis_at(a.knots, 7, np.linspace(0, 1, 64)) @ ctrl)
    other = np.concatenate([np.zeros(8), [0.3, 0.4, 0.6, 0.7], np.ones(8)])
    c = B.BSplinePath(ctrl, 7, other)
    assert c.knots is not a.knots and np.array_equal(c.knots, other)
    with pytest.raises(Exception):
        B.BSplinePath(ctrl, 7, other[::-1])  # not non-decreasing: still refused
    assert a.transformed(Pose(0.0, 0.0, 0.0)) is a
    moved = a.transformed(Pose(1.0, 2.0, 0.5))
    assert moved.knots is a.knots and not np.allclose(moved.control_points, a.control_points)


def test_one_pose_paths_equal_the_array_code():
    rng = np.random.default_rng(3)
    car = Vehicle()
    for _ in range(500):
        p = Pose(*rng.uniform(-50, 50, 2), rng.uniform(-7, 7))
        f = Pose(*rng.uniform(-50, 50, 2), rng.uniform(-7, 7))
        r = p.relative_to(f)
        np.testing.assert_array_equal([r.x, r.y, r.theta], to_local(np.array([[p.x, p.y, p.theta]]), f)[0])
        pose = np.array([p.x, p.y, p.theta])
        np.testing.assert_array_equal(car.corners(pose), car.corners(pose[None])[0])
        grid = OccupancyGrid(np.zeros((30, 40), bool), 0.3, tuple(rng.uniform(-10, 10, 2)))
        x, y = rng.uniform(-15, 15, 2)
        assert grid.contains_point(x, y) == grid.contains([[x, y]])[0]
    edge = OccupancyGrid(np.zeros((4, 4), bool), 0.5, (1.0, 2.0))
    assert edge.contains_point(1.0, 2.0) and not edge.contains_point(3.0, 2.0) and not edge.contains_point(1.0, 4.0)


def _scanline_only(grid, corners, tolerance=CONTACT_TOLERANCE):
    """rectangle_collides without its empty-box pre-filter."""
    lo, hi = corners.min(0), corners.max(0)
    xmin, xmax, ymin, ymax = grid.extent
    if lo[0] < xmin or hi[0] > xmax or lo[1] < ymin or hi[1] > ymax:
        return True
    u, v = corners[1] - corners[0], corners[3] - corners[0]
    u = u / max(math.hypot(*u), 1e-12) * tolerance
    v = v / max(math.hypot(*v), 1e-12) * tolerance
    grown = corners + np.array([-u - v, u - v, u + v, -u + v])
    return bool(polygons_overlap(grid, grown[None], outside=False)[0])


def test_rectangle_prefilter_keeps_the_verdicts():
    rng = np.random.default_rng(7)
    car = Vehicle()
    verdicts = []
    for _ in range(60):
        occ = rng.random((200, 240)) < rng.uniform(0.00005, 0.002)
        grid = OccupancyGrid(occ, float(rng.choice([0.05, 0.1, 0.2])), tuple(rng.uniform(-3, 3, 2)))
        x0, x1, y0, y1 = grid.extent
        poses = [np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-np.pi, np.pi)]) for _ in range(30)]
        for i, j in np.argwhere(occ)[:10]:  # the front edge exactly on an occupied cell's left edge: touching
            poses.append(np.array([grid.origin[0] + j * grid.resolution - car.front,
                                   grid.origin[1] + (i + 0.5) * grid.resolution, 0.0]))
        for pose in poses:
            c = car.corners(pose)
            verdict = rectangle_collides(grid, c)
            assert verdict == _scanline_only(grid, c)
            verdicts.append(verdict)
    assert 0.1 < np.mean(verdicts) < 0.9  # both kinds of verdict were tested


@pytest.mark.parametrize("config", [dict(hypotheses=1), dict(hypotheses=3, use_sdf=True), dict(hypotheses=4)])
def test_functional_inference_is_the_module_forward(config, monkeypatch):
    torch.manual_seed(0)
    net = PlannerNet(width=8, hidden=32, **config).eval()
    grid = OccupancyGrid.empty().with_box(6.0, 8.0, -4.0, -1.0)
    goal, kappa0 = Pose(14.0, 2.5, 0.3), 0.05
    with torch.no_grad():
        ref_phi, ref_logits = net(net._single_batch(grid, goal, kappa0), hypotheses=True)
    with torch.inference_mode():
        phi, logits = net._infer(*net._single_inputs(grid, goal, kappa0))
        assert net._fast_map_ok(net._single_inputs(grid, goal, kappa0)[0])
    # the fast map encoder: other kernels, the same values to float32 rounding
    torch.testing.assert_close(phi, ref_phi, atol=1e-6, rtol=0)
    torch.testing.assert_close(logits, ref_logits, atol=1e-6, rtol=0)
    best = net.plan_local(grid, goal, kappa0)
    ranked = net.plan_hypotheses(grid, goal, kappa0)
    np.testing.assert_array_equal(best.control_points, ranked[0][0].control_points)
    # without it, the functional layers are the modules bit for bit
    monkeypatch.setattr(PlannerNet, "_fast_map_ok", lambda self, maps: False)
    with torch.inference_mode():
        phi, logits = net._infer(*net._single_inputs(grid, goal, kappa0))
    assert torch.equal(ref_phi, phi) and torch.equal(ref_logits, logits)
    ref_best = ref_phi[0, int(ref_logits[0].argmax())].double().numpy()
    np.testing.assert_array_equal(net.plan_local(grid, goal, kappa0).control_points,
                                  B.tree_control_points(np.array([goal.x, goal.y, goal.theta]), np.float64(kappa0),
                                                        ref_best, net.depth))


def test_fast_map_encoder_follows_weight_updates():
    torch.manual_seed(2)
    net = PlannerNet(width=8, hidden=32, hypotheses=2).eval()
    grid = OccupancyGrid.empty().with_box(6.0, 8.0, -4.0, -1.0)
    goal = Pose(14.0, 2.5, 0.3)
    before = net.plan_hypotheses(grid, goal)
    with torch.no_grad():  # an in-place update of a channels-last-cached weight, as an optimizer step makes
        net.map_encoder[4].weight.mul_(-1.5)
    after = net.plan_hypotheses(grid, goal)
    with torch.no_grad():
        phi, logits = net(net._single_batch(grid, goal, 0.0), hypotheses=True)
    expected = net._rank(phi, logits, np.array([[goal.x, goal.y, goal.theta]]), np.array([0.0]))[0]
    assert not np.allclose(before[0][0].control_points, after[0][0].control_points)
    for (pa, _), (pb, _) in zip(after, expected):
        np.testing.assert_allclose(pa.control_points, pb.control_points, atol=1e-5, rtol=0)
    net.load_state_dict(PlannerNet(width=8, hidden=32, hypotheses=2).state_dict())  # copy_ into the same tensors
    with torch.no_grad():
        phi, logits = net(net._single_batch(grid, goal, 0.0), hypotheses=True)
    expected = net._rank(phi, logits, np.array([[goal.x, goal.y, goal.theta]]), np.array([0.0]))[0]
    for (pa, _), (pb, _) in zip(net.plan_hypotheses(grid, goal), expected):
        np.testing.assert_allclose(pa.control_points, pb.control_points, atol=1e-5, rtol=0)


def test_cached_export_is_written_once_per_weights(tmp_path):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from nnwarmstart.onnx_backend import cached_export

    torch.manual_seed(0)
    net = PlannerNet(width=8, hidden=32, hypotheses=2)
    first = cached_export(net, tmp_path)
    stamp = first.stat().st_mtime_ns
    assert cached_export(net, tmp_path) == first and first.stat().st_mtime_ns == stamp
    with torch.no_grad():
        net.head[-1].bias.add_(0.01)
    second = cached_export(net, tmp_path)
    assert second != first and second.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([first.name, second.name])  # no temporary left


def test_auto_backend_runs_onnxruntime_with_torch_hypotheses(tmp_path, monkeypatch):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    monkeypatch.setenv("NNWARMSTART_CACHE", str(tmp_path))
    auto, plain = Planner(), Planner(backend="torch")
    assert auto.backend == "onnxruntime" and plain.backend == "torch" and isinstance(plain.network, PlannerNet)
    assert list((tmp_path / "onnx").glob("*.onnx"))
    world = OccupancyGrid.empty((300, 400), 0.2, (-10.0, -30.0)).with_box(50.0, 52.0, 0.0, 4.0)
    for start, goal in [(Pose(40.0, 0.0, 0.6), Pose(50.0, 9.0, 0.9)), (Pose(0.0, 0.0, 0.0, 0.05), Pose(14.0, -3.0, -0.4))]:
        a = auto.plan(world, start, goal, refine=False)
        b = plain.plan(world, start, goal, refine=False)
        assert len(a.hypotheses) == len(b.hypotheses) == plain.network.hypotheses > 1
        for pa, pb in zip(a.hypotheses, b.hypotheses):
            np.testing.assert_allclose(pa.control_points, pb.control_points, atol=1e-4)
        np.testing.assert_allclose(a.scores, b.scores, atol=1e-5)
        for r in (a, b):  # the ends are exact on both runtimes
            assert r.poses[0, :2] == pytest.approx([start.x, start.y], abs=1e-9)
            assert r.poses[-1, :2] == pytest.approx([goal.x, goal.y], abs=1e-9)
            assert r.poses[0, 3] == pytest.approx(start.kappa, abs=1e-9)


def test_auto_backend_falls_back_to_torch(tmp_path, monkeypatch):
    import nnwarmstart.planner as planner_module

    import nnwarmstart.onnx_backend as onnx_module

    blocked = tmp_path / "not_a_folder"
    blocked.write_text("")
    with monkeypatch.context() as m:  # the ONNX cache cannot be written
        m.setattr(onnx_module, "cache_directory", lambda: blocked / "onnx")
        assert Planner().backend == "torch"
    monkeypatch.setenv("NNWARMSTART_CACHE", str(tmp_path))
    monkeypatch.setattr(planner_module, "TWIN_TOLERANCE", -1.0)  # no twin can pass the probe
    assert Planner().backend == "torch"
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # not installed
    p = Planner()
    assert p.backend == "torch" and isinstance(p.network, PlannerNet)


def test_plan_batch_streams_to_the_workers_and_raises_typed_errors():
    rng = np.random.default_rng(4)
    problems = []
    for k in range(10):
        grid = OccupancyGrid.empty().with_box(7.0 + k % 3, 8.5 + k % 3, -2.0 - k % 2, 1.0)
        problems.append((grid, Pose(0.0, 0.0, 0.0), Pose(15.0 + rng.uniform(0, 3), rng.uniform(-4, 4), rng.uniform(-0.3, 0.3))))
    with Planner.default() as planner:
        single = [planner.plan(*p, time_limit_ms=20000.0, budget_ms=100000.0) for p in problems]
        batch = planner.plan_batch(problems, time_limit_ms=20000.0, budget_ms=100000.0, workers=2)
        for a, b in zip(single, batch):
            assert (a.status, a.seed_source, a.refine_status, a.iterations) == (b.status, b.seed_source, b.refine_status,
                                                                               b.iterations)
            np.testing.assert_array_equal(a.poses, b.poses)
        bad = problems[:6] + [(problems[0][0], Pose(-30.0, 0.0, 0.0), Pose(10.0, 0.0, 0.0))] + problems[6:]
        with pytest.raises(PoseError):
            planner.plan_batch(bad, workers=2)
        again = planner.plan_batch(problems[:3], time_limit_ms=20000.0, budget_ms=100000.0, workers=2)
        assert [r.status for r in again] == [r.status for r in single[:3]]
