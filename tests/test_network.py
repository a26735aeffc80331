import numpy as np
import pytest
import torch
from synthetic_scenarios import make_packed

from nnwarmstart import network
from nnwarmstart.bspline import BSplinePath, n_outputs
from nnwarmstart.errors import CheckpointError, InputError, ShapeError
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import LOCAL_ORIGIN, OccupancyGrid
from nnwarmstart.network import NetConfig, PlannerNet


@pytest.fixture(scope="module")
def data():
    return make_packed(12, seed=5)


def _segments_cross(xy: np.ndarray) -> bool:
    """True when two non-neighbouring segments of the polyline ``xy`` (M, 2) intersect."""
    a, b = xy[:-1], xy[1:]
    d = b - a

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    p1, p2 = a[:, None], b[:, None]
    q1, q2 = a[None], b[None]
    cross = (orient(p1, p2, q1) * orient(p1, p2, q2) < 0) & (orient(q1, q2, p1) * orient(q1, q2, p2) < 0)
    n = len(d)
    i, j = np.triu_indices(n, k=2)
    return bool(cross[i, j].any())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_network_paths_reach_goal_exactly_and_do_not_self_intersect(data, seed):
    torch.manual_seed(seed)
    net = PlannerNet(width=8, hidden=32).eval()
    with torch.no_grad():  # make the outputs large, not the tame near-zero start, to test the tree's guarantee
        net.head[-1].weight.mul_(30.0)
    batch = data.batch(torch.arange(len(data)))
    paths = net.paths(batch)
    assert len(paths) == len(data)
    for path, goal, k0 in zip(paths, batch["goal"].double().numpy(), batch["kappa0"].double().numpy()):
        start, end = path.start_pose(), path.end_pose()
        assert np.hypot(start.x, start.y) < 1e-12 and abs(start.theta) < 1e-9
        assert start.kappa == pytest.approx(k0, rel=1e-5, abs=1e-7)
        assert np.hypot(end.x - goal[0], end.y - goal[1]) < 1e-6
        assert abs(np.angle(np.exp(1j * (end.theta - goal[2])))) < 1e-5
        assert not _segments_cross(path.sample(400).xy)


def test_outputs_are_tanh_bounded_and_sized_by_depth(data):
    batch = data.batch(torch.arange(4))
    for depth in (2, 3, 4):
        net = PlannerNet(depth=depth, width=8, hidden=32)
        phi = net(batch)
        assert phi.shape == (4, n_outputs(depth)) and phi.abs().max() < 1
        assert net.control_points(batch).shape == (4, 2 ** depth + 4, 2)


def test_occupancy_only_network_ignores_sdf(data):
    net = PlannerNet(width=8, hidden=32, use_sdf=False)
    batch = data.batch(torch.arange(3))
    a = net(batch)
    batch["sdf"] = torch.randn_like(batch["sdf"])
    assert torch.equal(a, net(batch))
    del batch["sdf"]
    assert torch.equal(a, net(batch))


def test_gradients_reach_every_weight(data):
    net = PlannerNet(width=8, hidden=32)
    batch = data.batch(torch.arange(4))
    net.control_points(batch).pow(2).sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_plan_local_equals_batched_paths(data):
    net = PlannerNet(width=8, hidden=32).eval()
    batch = data.batch(torch.arange(1))
    grid = OccupancyGrid(batch["occupied"][0].numpy().astype(bool), 0.2, LOCAL_ORIGIN)
    goal = Pose(*batch["goal"][0].double().tolist())
    path = net.plan_local(grid, goal, float(batch["kappa0"][0]))
    assert isinstance(path, BSplinePath)
    batch["sdf"] = torch.tensor(np.array(grid.sdf), dtype=torch.float32)[None]
    np.testing.assert_allclose(path.control_points, net.paths(batch)[0].control_points, atol=1e-5)


def test_bad_inputs_give_typed_errors(data):
    net = PlannerNet(width=8, hidden=32)
    batch = data.batch(torch.arange(2))
    with pytest.raises(InputError):
        net({k: v for k, v in batch.items() if k != "goal"})
    with pytest.raises(ShapeError):
        net({**batch, "occupied": batch["occupied"][:, :64]})
    with pytest.raises(ShapeError):
        net({**batch, "kappa0": batch["kappa0"][:1]})
    with pytest.raises(ShapeError):
        net.plan_local(OccupancyGrid.empty(shape=(64, 64)), Pose(10, 0, 0))
    with pytest.raises(InputError):
        NetConfig(width=0)
    with pytest.raises(InputError):
        NetConfig.from_dict({"widht": 8})


def test_default_without_bundled_weights_says_how_to_make_them(tmp_path, monkeypatch):
    monkeypatch.setattr(network, "DEFAULT_WEIGHTS", tmp_path / "planner_default.pt")
    with pytest.raises(CheckpointError, match="nnws train"):
        PlannerNet.default()


def test_parameter_count_of_default_architecture_is_small():
    assert 2e5 < PlannerNet().n_parameters < 2e6


@pytest.mark.skipif(not network.DEFAULT_WEIGHTS.is_file(), reason="bundled weights not produced yet (nnws train)")
def test_bundled_weights_load_and_plan(data):
    net = PlannerNet.default()
    assert not net.training and network.DEFAULT_WEIGHTS.stat().st_size < 10 * 2 ** 20
    batch = data.batch(torch.arange(2))
    paths = net.paths(batch)
    assert all(np.allclose(p.control_points[-1], g[:2], atol=1e-5) for p, g in zip(paths, batch["goal"].numpy()))
