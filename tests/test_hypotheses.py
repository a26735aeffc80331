"""K hypotheses per inference: network, loss, fine-tuning, checkpoints with their vehicle,
the Planner's vehicle checks and the ONNX export of all K."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from synthetic_scenarios import make_packed

from nnwarmstart.bspline import BSplinePath
from nnwarmstart.checkpoint import load_checkpoint, load_model, save_checkpoint
from nnwarmstart.errors import CheckpointError, InputError, ShapeError, VehicleMismatchError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.losses import LOCAL_ORIGIN, LossConfig, hypothesis_loss, planner_loss
from nnwarmstart.network import NetConfig, PlannerNet
from nnwarmstart.training import INIT_SCORE_LEAD, DataConfig, OptimConfig, TrainConfig, init_from_checkpoint, train
from nnwarmstart.training.finetune import frozen_entries

FIXTURES = Path(__file__).resolve().parent / "data"
TINY = dict(width=8, hidden=32, use_sdf=False)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def data():
    return make_packed(12, seed=21)


def _grid(batch, i):
    return OccupancyGrid(batch["occupied"][i].numpy().astype(bool), 0.2, LOCAL_ORIGIN)


def _goal(batch, i):
    return Pose(*batch["goal"][i].double().tolist())


def _spread(net: PlannerNet, seed: int = 0, scale: float = 1.0) -> PlannerNet:
    """Heads and scores far apart (a fresh network's are all near phi = 0 and logit 0)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        net.head[-1].bias.copy_(scale * torch.randn(net.head[-1].bias.shape, generator=gen))
        if net.score_head is not None:
            net.score_head.bias.copy_(3 * torch.randn(net.score_head.bias.shape, generator=gen))
    return net.eval()


# ------------------------------------------------------------------ network
def test_k_hypotheses_shapes_and_best_scored_forward(data):
    torch.manual_seed(0)
    net = _spread(PlannerNet(**TINY, hypotheses=5))
    batch = data.batch(torch.arange(4))
    with torch.no_grad():
        phi, logits = net(batch, hypotheses=True)
        best = net(batch)
    assert phi.shape == (4, 5, 14) and logits.shape == (4, 5)
    assert (phi.abs() < 1).all()
    assert torch.equal(best, phi[torch.arange(4), logits.argmax(1)])
    ctrl = net.hypothesis_control_points(batch, phi)
    assert ctrl.shape == (4, 5, 12, 2)
    goals = batch["goal"][:, None, :2].expand(-1, 5, -1)
    assert torch.allclose(ctrl[:, :, -1], goals, atol=1e-4)  # every hypothesis ends at the goal
    assert (phi[:, 0] - phi[:, 1]).abs().max() > 0.1  # the heads differ


def test_hypotheses_of_a_batch_equal_single_calls(data):
    torch.manual_seed(1)
    net = _spread(PlannerNet(**TINY, hypotheses=4), seed=1)
    batch = data.batch(torch.arange(6))
    many = net.hypotheses_of(batch)
    assert len(many) == 6
    for i, hyps in enumerate(many):
        single = net.plan_hypotheses(_grid(batch, i), _goal(batch, i), float(batch["kappa0"][i]))
        assert len(single) == len(hyps) == 4
        scores = [s for _, s in single]
        assert scores == sorted(scores, reverse=True) and all(0 < s < 1 for s in scores)
        for (pa, sa), (pb, sb) in zip(single, hyps):
            assert isinstance(pa, BSplinePath)
            np.testing.assert_allclose(pa.control_points, pb.control_points, atol=1e-6, rtol=0)
            assert sa == pytest.approx(sb, abs=1e-6)
        best = net.plan_local(_grid(batch, i), _goal(batch, i), float(batch["kappa0"][i]))
        np.testing.assert_allclose(best.control_points, single[0][0].control_points, atol=1e-12, rtol=0)


def test_k1_network_is_the_network_of_before():
    """An old-format checkpoint (no vehicle, no hypotheses; tests/data/legacy_k1.pt, made by
    commit 96e554e's code) loads as K = 1 for the default car and gives the same outputs as then."""
    ref = np.load(FIXTURES / "legacy_k1_outputs.npz")
    data = make_packed(4, seed=5)
    batch = data.batch(torch.arange(4))
    raw = torch.load(FIXTURES / "legacy_k1.pt", weights_only=True)
    assert "vehicle" not in raw and "hypotheses" not in raw["network"]
    net = load_model(FIXTURES / "legacy_k1.pt")
    assert net.hypotheses == 1 and net.score_head is None and net.vehicle == Vehicle()
    # another CPU picks other float32 kernels: equal to the reference up to float32 rounding (outputs ~0.1,
    # rounding ~1e-8), far below any change of weights or architecture
    with torch.no_grad():
        np.testing.assert_allclose(net(batch).numpy(), ref["tiny_phi"], atol=1e-6, rtol=0)
    for i in range(4):  # single-scenario inference runs other CPU kernels: float32 rounding apart
        path = net.plan_local(_grid(batch, i), _goal(batch, i), float(batch["kappa0"][i]))
        np.testing.assert_allclose(path.control_points, ref["tiny_plan_local"][i], atol=1e-6, rtol=0)
        (only, score), = net.plan_hypotheses(_grid(batch, i), _goal(batch, i), float(batch["kappa0"][i]))
        np.testing.assert_array_equal(only.control_points, path.control_points)
        assert score == 0.5  # no score head: uninformative


def test_bad_hypotheses_settings_raise_typed_errors(data):
    with pytest.raises(InputError):
        NetConfig(hypotheses=0)
    with pytest.raises(InputError):
        PlannerNet(**TINY, vehicle="car")
    net = PlannerNet(**TINY, hypotheses=2)
    batch = data.batch(torch.arange(2))
    with pytest.raises(ShapeError):
        net.hypothesis_control_points(batch, torch.zeros(2, 14))


# ------------------------------------------------------------------ loss
def test_wta_loss_is_the_loss_of_the_best_hypothesis(data):
    torch.manual_seed(2)
    net = _spread(PlannerNet(**TINY, hypotheses=3), seed=2)
    batch = data.batch(torch.arange(8))
    phi, logits = net(batch, hypotheses=True)
    ctrl = net.hypothesis_control_points(batch, phi)
    cfg = LossConfig(samples=256, select_samples=None)
    per = torch.stack([planner_loss(ctrl[:, k], batch["sdf"], batch["reference"], config=cfg).total for k in range(3)], 1)
    terms = hypothesis_loss(ctrl, logits, batch["sdf"], batch["reference"], config=cfg)
    assert torch.equal(terms.winner, per.argmin(1))
    assert torch.allclose(terms.path.total, per.min(1).values, rtol=1e-5, atol=1e-6)
    others = (per.sum(1) - per.min(1).values) / 2
    assert torch.allclose(terms.others, others, rtol=1e-5, atol=1e-6)
    expected = terms.path.total + cfg.wta_epsilon * others + cfg.score_weight * terms.score
    assert torch.allclose(terms.total, expected, rtol=1e-5, atol=1e-6)
    assert terms.feasible.shape == (8, 3) and terms.feasible.dtype == torch.bool
    # the winner gets the full gradient, the others only epsilon of theirs
    terms.total.sum().backward()
    assert net.head[-1].weight.grad.abs().sum() > 0 and net.score_head.weight.grad.abs().sum() > 0


def test_cheap_selection_picks_the_winner_on_the_cheap_loss_and_scores_the_full_one(data):
    torch.manual_seed(3)
    net = _spread(PlannerNet(**TINY, hypotheses=4), seed=3)
    batch = data.batch(torch.arange(8))
    with torch.no_grad():
        phi, logits = net(batch, hypotheses=True)
        ctrl = net.hypothesis_control_points(batch, phi)
        cfg = LossConfig(samples=512, collision_stride=8, select_samples=128)
        cheap = replace(cfg, samples=128, collision_stride=2)
        per = torch.stack([planner_loss(ctrl[:, k], batch["sdf"], batch["reference"], config=cheap).total
                           for k in range(4)], 1)
        terms = hypothesis_loss(ctrl, logits, batch["sdf"], batch["reference"], config=cfg)
        full = planner_loss(ctrl[torch.arange(8), terms.winner], batch["sdf"], batch["reference"], config=cfg)
    assert torch.equal(terms.winner, per.argmin(1))
    assert torch.allclose(terms.path.total, full.total, rtol=1e-5, atol=1e-6)


def test_k1_hypothesis_loss_is_the_planner_loss(data):
    net = PlannerNet(**TINY)
    batch = data.batch(torch.arange(4))
    with torch.no_grad():
        phi, logits = net(batch, hypotheses=True)
        ctrl = net.hypothesis_control_points(batch, phi)
        terms = hypothesis_loss(ctrl, logits, batch["sdf"], batch["reference"])
        plain = planner_loss(net.control_points(batch), batch["sdf"], batch["reference"])
    assert torch.allclose(terms.total, plain.total) and terms.feasible is None
    with pytest.raises(ShapeError):
        hypothesis_loss(ctrl[:, 0], logits, batch["sdf"], batch["reference"])
    with pytest.raises(InputError):
        LossConfig(score_target="exact")


@pytest.mark.parametrize("target", ["loss", "sdf"])
def test_score_loss_decreases_on_a_tiny_overfit(data, target):
    torch.manual_seed(4)
    net = _spread(PlannerNet(**TINY, hypotheses=3), seed=4, scale=0.15).train()
    batch = data.batch(torch.arange(8))
    cfg = LossConfig(samples=128, collision_stride=4, select_samples=None, score_target=target, score_samples=128)
    opt = torch.optim.Adam(net.score_head.parameters(), lr=3e-2)  # the score alone: targets stay fixed

    def score():
        phi, logits = net(batch, hypotheses=True)
        return hypothesis_loss(net.hypothesis_control_points(batch, phi), logits, batch["sdf"], batch["reference"],
                               config=cfg)

    first = score()
    assert 0 < first.feasible.float().mean() < 1
    for _ in range(60):
        opt.zero_grad()
        score().score.mean().backward()
        opt.step()
    last = score()
    assert torch.equal(first.feasible, last.feasible)
    assert last.score.mean() < 0.5 * first.score.mean()


# ------------------------------------------------------------------ fine-tuning and checkpoints
def test_init_from_a_k1_checkpoint(tmp_path):
    torch.manual_seed(5)
    old = PlannerNet(**TINY, vehicle=Vehicle(width=1.9, kappa_max=0.2))
    save_checkpoint(tmp_path / "k1.pt", old)
    new = init_from_checkpoint(PlannerNet(**TINY, hypotheses=4), tmp_path / "k1.pt", seed=7, noise=0.1)
    again = init_from_checkpoint(PlannerNet(**TINY, hypotheses=4), tmp_path / "k1.pt", seed=7, noise=0.1)
    assert new.vehicle == Vehicle(width=1.9, kappa_max=0.2)
    for name, value in old.state_dict().items():
        if not name.startswith("head.4."):
            assert torch.equal(new.state_dict()[name], value), name
    w, b = new.head[-1].weight, new.head[-1].bias
    assert torch.equal(w[:14], old.head[-1].weight) and torch.equal(b[:14], old.head[-1].bias)
    for k in range(1, 4):
        assert not torch.equal(b[14 * k:14 * (k + 1)], old.head[-1].bias)
    with torch.no_grad():  # small perturbations: 0.1 of the stored weights' spread
        spread = (w[14:] - old.head[-1].weight.repeat(3, 1)).std() / old.head[-1].weight.std()
        assert 0.07 < spread < 0.13 and 0.07 < (b[14:] - old.head[-1].bias.repeat(3)).std() < 0.13
    assert torch.equal(w, again.head[-1].weight) and torch.equal(b, again.head[-1].bias)  # seeded
    batch = make_packed(6, seed=41).batch(torch.arange(6))
    with torch.no_grad():  # the best-scored hypothesis starts as the stored network's path
        assert torch.equal(new.eval()(batch), old.eval()(batch))
        assert (new(batch, hypotheses=True)[1].argmax(1) == 0).all()
    with pytest.raises(CheckpointError, match="width"):
        init_from_checkpoint(PlannerNet(width=16, hidden=32, use_sdf=False, hypotheses=2), tmp_path / "k1.pt")
    save_checkpoint(tmp_path / "k4.pt", new)
    with pytest.raises(CheckpointError, match="hypotheses"):
        init_from_checkpoint(PlannerNet(**TINY, hypotheses=2), tmp_path / "k4.pt")
    with pytest.raises(CheckpointError, match="multiple"):
        init_from_checkpoint(PlannerNet(**TINY, hypotheses=6), tmp_path / "k4.pt")


def test_init_k8_from_a_k4_checkpoint_keeps_its_hypotheses_and_ranking(tmp_path):
    torch.manual_seed(9)
    k4 = PlannerNet(**TINY, hypotheses=4)
    save_checkpoint(tmp_path / "k4.pt", k4)
    k8 = init_from_checkpoint(PlannerNet(**TINY, hypotheses=8), tmp_path / "k4.pt", seed=3, noise=0.1)
    w4, w8 = k4.head[-1].weight, k8.head[-1].weight
    assert torch.equal(w8[:56], w4) and not torch.equal(w8[56:], w4)
    batch = make_packed(6, seed=43).batch(torch.arange(6))
    with torch.no_grad():
        phi4, s4 = k4.eval()(batch, hypotheses=True)
        phi8, s8 = k8.eval()(batch, hypotheses=True)
    assert torch.equal(phi8[:, :4], phi4) and torch.allclose(s8[:, :4], s4)
    assert torch.allclose(s8[:, 4:], s4 - INIT_SCORE_LEAD)  # each copy ranks below its original
    assert torch.equal(k8(batch), k4(batch))


def test_init_from_a_narrower_checkpoint_widens_it_and_keeps_its_paths(tmp_path):
    torch.manual_seed(13)
    narrow = _spread(PlannerNet(**TINY, hypotheses=4), seed=2)
    save_checkpoint(tmp_path / "narrow.pt", narrow)
    wide = init_from_checkpoint(PlannerNet(width=8, hidden=64, use_sdf=False, hypotheses=4), tmp_path / "narrow.pt", seed=4)
    assert wide.config.hidden == 64 and wide.n_parameters > narrow.n_parameters
    batch = make_packed(6, seed=45).batch(torch.arange(6))
    with torch.no_grad():
        phi_n, s_n = narrow(batch, hypotheses=True)
        phi_w, s_w = wide.eval()(batch, hypotheses=True)
    assert torch.allclose(phi_w, phi_n, atol=1e-6) and torch.allclose(s_w, s_n, atol=1e-5)
    # the new units are live (their inputs are initialised, so training moves their outputs) but silent
    assert wide.head[0].weight[32:].abs().sum() > 0 and wide.head[-1].weight[:, 16:].abs().sum() == 0
    k8 = init_from_checkpoint(PlannerNet(width=8, hidden=64, use_sdf=False, hypotheses=8), tmp_path / "narrow.pt")
    with torch.no_grad():
        assert torch.allclose(k8.eval()(batch, hypotheses=True)[0][:, :4], phi_n, atol=1e-6)
    with pytest.raises(CheckpointError, match="hidden"):  # narrowing is not offered
        save_checkpoint(tmp_path / "wide.pt", wide)
        init_from_checkpoint(PlannerNet(**TINY, hypotheses=4), tmp_path / "wide.pt")


def test_freeze_init_keeps_the_stored_hypotheses_while_the_added_ones_learn(data, tmp_path):
    torch.manual_seed(17)
    stored = _spread(PlannerNet(**TINY, hypotheses=2), seed=6, scale=0.3)
    save_checkpoint(tmp_path / "k2.pt", stored)
    net_cfg = NetConfig(width=8, hidden=64, use_sdf=False, hypotheses=4)
    opts = dict(init_from=str(tmp_path / "k2.pt"), epochs=2, batch_size=4, lr=3e-3, seed=2, checkpoint_every=100)
    cfg = TrainConfig(DataConfig(val_limit=None), net_cfg, LossConfig(), OptimConfig(**opts, freeze_init=True))
    run = train(cfg, tmp_path / "frozen", train_data=data, val_data=data, progress=False)
    start = init_from_checkpoint(PlannerNet.from_config(net_cfg), tmp_path / "k2.pt", seed=2).eval()
    trained = load_model(run.last_path)
    batch = make_packed(6, seed=49).batch(torch.arange(6))
    with torch.no_grad():
        phi_s, s_s = stored(batch, hypotheses=True)
        phi_0, s_0 = start(batch, hypotheses=True)
        phi_t, s_t = trained(batch, hypotheses=True)
    assert torch.allclose(phi_t[:, :2], phi_s, atol=1e-6) and torch.allclose(s_t[:, :2], s_s, atol=1e-5)
    assert (phi_t[:, 2:] - phi_0[:, 2:]).abs().max() > 1e-3  # the added hypotheses moved
    free = TrainConfig(DataConfig(val_limit=None), net_cfg, LossConfig(), OptimConfig(**opts))
    moved = load_model(train(free, tmp_path / "free", train_data=data, val_data=data, progress=False).last_path)
    with torch.no_grad():  # without freeze_init the stored hypotheses move too
        assert (moved(batch, hypotheses=True)[0][:, :2] - phi_s).abs().max() > 1e-4
    with pytest.raises(InputError, match="init_from"):
        OptimConfig(freeze_init=True)
    # a later stage: start from the trained K = 4 network, hold only the stored K = 2 network's units fixed
    later = OptimConfig(**{**opts, "init_from": str(run.last_path)}, freeze_init=True, freeze_from=str(tmp_path / "k2.pt"))
    again = load_model(train(TrainConfig(DataConfig(val_limit=None), net_cfg, LossConfig(), later), tmp_path / "later",
                             train_data=data, val_data=data, progress=False).last_path)
    with torch.no_grad():
        phi_a, s_a = again(batch, hypotheses=True)
    assert torch.allclose(phi_a[:, :2], phi_s, atol=1e-6) and torch.allclose(s_a[:, :2], s_s, atol=1e-5)
    assert (phi_a[:, 2:] - phi_t[:, 2:]).abs().max() > 1e-3  # the units the first stage added kept learning
    with pytest.raises(InputError, match="freeze_init"):
        OptimConfig(init_from="a.pt", freeze_from="b.pt")
    with pytest.raises(CheckpointError, match="cannot hold"):
        frozen_entries(PlannerNet(**TINY, hypotheses=4), PlannerNet(width=8, hidden=64, use_sdf=False, hypotheses=4))


def test_mirrored_batches_mirror_the_scene_and_keep_the_loss():
    from nnwarmstart.training.data import mirror_batch

    batch = make_packed(4, seed=47).batch(torch.arange(4))
    mask = torch.tensor([True, False, True, False])
    mirrored = mirror_batch(batch, mask)
    assert torch.equal(mirrored["occupied"][0], batch["occupied"][0].flip(0))
    assert torch.equal(mirrored["occupied"][1], batch["occupied"][1])
    assert torch.equal(mirrored["goal"][2], batch["goal"][2] * torch.tensor([1.0, -1.0, -1.0]))
    assert mirrored["kappa0"][0] == -batch["kappa0"][0] and torch.equal(batch["goal"], make_packed(4, seed=47).batch(torch.arange(4))["goal"])
    assert torch.equal(mirror_batch(mirrored, mask)["sdf"], batch["sdf"])  # twice is the identity
    # the loss of a path equals the loss of its mirror image on the mirrored scene
    torch.manual_seed(3)
    net = _spread(PlannerNet(**TINY, hypotheses=1), seed=5, scale=0.5)
    with torch.no_grad():
        ctrl = net.control_points(batch)
    flipped = ctrl * torch.tensor([1.0, -1.0])
    everyone = torch.ones(4, dtype=torch.bool)
    m = mirror_batch(batch, everyone)
    a = planner_loss(ctrl, batch["sdf"], batch["reference"], net.vehicle).total
    b = planner_loss(flipped, m["sdf"], m["reference"], net.vehicle).total
    assert torch.allclose(a, b, rtol=1e-4, atol=1e-5)
    with pytest.raises(ShapeError, match="mirror mask"):
        mirror_batch(batch, [True])
    with pytest.raises(InputError, match="mirror"):
        OptimConfig(mirror=1.5)


def test_checkpoint_round_trip_keeps_vehicle_and_hypotheses(data, tmp_path):
    torch.manual_seed(6)
    car = Vehicle(wheelbase=2.8, front_overhang=0.9, rear_overhang=0.8, width=1.85, kappa_max=0.19)
    net = _spread(PlannerNet(**TINY, hypotheses=3, vehicle=car))
    save_checkpoint(tmp_path / "c.pt", net)
    assert load_checkpoint(tmp_path / "c.pt")["vehicle"] == car
    back = load_model(tmp_path / "c.pt")
    assert back.vehicle == car and back.hypotheses == 3
    batch = data.batch(torch.arange(3))
    with torch.no_grad():
        a, b = net(batch, hypotheses=True), back(batch, hypotheses=True)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    bad = torch.load(tmp_path / "c.pt", weights_only=True)
    bad["vehicle"] = '{"width": 1.0}'
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="vehicle"):
        load_model(tmp_path / "bad.pt")


def test_training_a_k_network_from_a_k1_checkpoint_logs_both_accuracies_and_resumes(tmp_path):
    train_data, val_data = make_packed(16, seed=31), make_packed(8, seed=32)
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "k1.pt", PlannerNet(**TINY))
    net_cfg = NetConfig(**TINY, hypotheses=3)

    def cfg(epochs):
        return TrainConfig(DataConfig(val_limit=None, cache_dir=None), net_cfg, LossConfig(samples=128, collision_stride=4),
                           OptimConfig(seed=1, epochs=epochs, batch_size=8, checkpoint_every=1,
                                       init_from=str(tmp_path / "k1.pt")))

    res = train(cfg(1), tmp_path / "run", train_data=train_data, val_data=val_data, progress=False)
    row = res.history[-1]
    assert 0 <= row["val_accuracy"] <= row["val_accuracy_any"] <= 1 and row["samples_per_s"] > 0
    assert "val_accuracy_any" in (tmp_path / "run" / "history.csv").read_text().splitlines()[0]
    res2 = train(cfg(2), tmp_path / "run", resume=True, train_data=train_data, val_data=val_data, progress=False)
    assert len(res2.history) == 2
    assert load_model(res2.last_path).hypotheses == 3


# ------------------------------------------------------------------ planner
def test_planner_refuses_a_network_or_refiner_for_another_vehicle(tmp_path):
    from optimizer import Refiner

    from nnwarmstart import Planner

    other = Vehicle(width=2.0)
    with pytest.raises(VehicleMismatchError, match="width"):
        Planner(vehicle=other)  # the bundled network was trained for the default car
    with pytest.raises(VehicleMismatchError, match="network"):
        Planner(vehicle=other, network=PlannerNet(**TINY))
    save_checkpoint(tmp_path / "n.pt", PlannerNet(**TINY))
    with pytest.raises(VehicleMismatchError):
        Planner(vehicle=other, model=tmp_path / "n.pt")
    refiner = Refiner(other)
    with pytest.raises(VehicleMismatchError, match="refiner"):
        Planner(network=PlannerNet(**TINY), refiner=refiner)
    planner = Planner(vehicle=other, network=PlannerNet(**TINY, vehicle=other), refiner=refiner)
    assert planner.network.vehicle == other
    planner.close()
    assert issubclass(VehicleMismatchError, InputError)


# ------------------------------------------------------------------ ONNX
def test_onnx_export_of_k_hypotheses_matches_torch(data, tmp_path):
    pytest.importorskip("onnxruntime")
    from nnwarmstart.onnx_backend import OnnxNetwork, export_onnx

    torch.manual_seed(8)
    car = Vehicle(kappa_max=0.25)
    net = _spread(PlannerNet(**TINY, hypotheses=4, vehicle=car), seed=8)
    model = OnnxNetwork(export_onnx(net, tmp_path / "k4.onnx"))
    assert model.hypotheses == 4 and model.vehicle == car
    batch = data.batch(torch.arange(5))
    ours, theirs = net.hypotheses_of(batch), model.hypotheses_of(batch)
    for i in range(5):
        single = model.plan_hypotheses(_grid(batch, i), _goal(batch, i), float(batch["kappa0"][i]))
        for (pa, sa), (pb, sb), (pc, sc) in zip(ours[i], theirs[i], single):
            np.testing.assert_allclose(pa.control_points, pb.control_points, atol=1e-4)
            np.testing.assert_allclose(pb.control_points, pc.control_points, atol=1e-5)
            assert sa == pytest.approx(sb, abs=1e-5) and sb == pytest.approx(sc, abs=1e-6)
        best = model.plan_local(_grid(batch, i), _goal(batch, i), float(batch["kappa0"][i]))
        np.testing.assert_allclose(best.control_points, single[0][0].control_points, atol=1e-6)
    from nnwarmstart import Planner

    with pytest.raises(VehicleMismatchError, match="kappa_max"):
        Planner(backend="onnxruntime", model=tmp_path / "k4.onnx")


# ------------------------------------------------------------------ ablation
def test_ablate_hypotheses_study_truncates_one_network(tmp_path):
    import json

    from nnwarmstart.cli import main

    torch.manual_seed(9)
    save_checkpoint(tmp_path / "k4.pt", _spread(PlannerNet(hypotheses=4, use_sdf=False), seed=9, scale=0.3))
    code = main(["ablate", "--out", str(tmp_path / "out"), "--n", "3", "--weights", str(tmp_path / "k4.pt"),
                 "--studies", "hypotheses", "--k-values", "1,2,4,8", "--quiet"])
    assert code == 0
    rows = json.loads((tmp_path / "out" / "ablation.json").read_text())["studies"]["(5) hypotheses per inference"]
    assert [r["setting"] for r in rows] == ["K = 1 (top 1 of 4)", "K = 2 (top 2 of 4)", "K = 4"]  # 8 > K_max
    any_acc = [r["network_accuracy"] for r in rows]
    assert any_acc == sorted(any_acc) and rows[0]["network_accuracy"] == rows[0]["network_best_accuracy"]
    assert len({r["network_best_accuracy"] for r in rows}) == 1
    refined = [r["refined_accuracy"] for r in rows]
    assert refined == sorted(refined) and all(1 <= r["refined_tries_mean"] <= 4 for r in rows)
    assert all(r["inference_ms_median"] > 0 for r in rows)
