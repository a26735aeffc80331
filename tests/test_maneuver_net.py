"""The learned reversing seed: ManeuverNet's maneuvers, its window, checkpoints, training and the pipeline."""

import math

import numpy as np
import pytest
import torch

from nnwarmstart import Planner
from nnwarmstart.errors import CheckpointError, InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose, wrap_angle
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.maneuver_net import (CENTRE_SHIFT, DEFAULT_MANEUVER_WEIGHTS, PATTERNS, ManeuverNet, centred_window,
                                      load_maneuver_model, prior_turn, save_maneuver_model, segment_control_points)
from nnwarmstart.network import PlannerNet, load_model
from nnwarmstart.planning import PlannerOptions
from nnwarmstart.scenarios.parking import draw
from nnwarmstart.training.maneuver import (ManeuverData, ManeuverTrainConfig, maneuver_loss, segment_lengths,
                                          track_distance, train_maneuver)

V = Vehicle()


def _gap(a, b):
    return max(math.hypot(a[0] - b[0], a[1] - b[1]), abs(float(wrap_angle(a[2] - b[2]))))


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(3)
    with torch.no_grad():
        m = ManeuverNet()
        for head in m.heads:  # outputs far from the prior, so that the joins are tested on real offsets
            head.weight.normal_(0.0, 0.05)
            head.bias.normal_(0.0, 0.5)
    return m.eval()


@pytest.fixture(scope="module")
def turn():
    return draw(np.random.default_rng([4, 4, 0]), "three_point", V)


def test_every_proposal_meets_the_start_the_goal_and_itself_at_its_cusps(net, turn):
    grid, _, goal = turn
    start = Pose(0.0, 0.0, 0.0, 0.05)
    proposals = net.propose(grid, start, goal)
    assert sorted(m.directions for m, _ in proposals) == sorted(PATTERNS)
    scores = [p for _, p in proposals]
    assert scores == sorted(scores, reverse=True) and all(0.0 < p < 1.0 for p in scores)
    for m, _ in proposals:
        segs = m.segments
        assert _gap(segs[0].first, start.as_array()) < 1e-9 and _gap(segs[-1].last, goal.as_array()) < 1e-9
        for a, b in zip(segs[:-1], segs[1:]):
            assert _gap(a.last, b.first) < 1e-9 and a.direction == -b.direction
        assert m.cusps == len(segs) - 1
        # the first segment starts with the car's curvature (a forward tree curve from the start)
        assert abs(segs[0].poses()[0, 3] - 0.05) < 1e-6


def test_segment_construction_is_differentiable_and_matches_its_directions():
    raw = torch.randn(3, 4 * 2 + 3 * 14, dtype=torch.float64, requires_grad=True)
    goal = torch.tensor([[6.0, -4.0, math.pi], [3.0, 5.0, 1.0], [-5.0, 2.0, -2.0]], dtype=torch.float64)
    ctrl, nodes = segment_control_points(raw, goal, torch.zeros(3, dtype=torch.float64), (1, -1, 1), 3)
    assert ctrl.shape == (3, 3, 12, 2) and nodes.shape == (3, 4, 3)
    # forward segments start at their first node, the reverse one (a forward curve from its end) at its second
    assert torch.allclose(ctrl[:, 0, 0], nodes[:, 0, :2]) and torch.allclose(ctrl[:, 0, -1], nodes[:, 1, :2])
    assert torch.allclose(ctrl[:, 1, 0], nodes[:, 2, :2]) and torch.allclose(ctrl[:, 1, -1], nodes[:, 1, :2])
    assert torch.allclose(nodes[:, -1], goal)
    ctrl.sum().backward()
    assert raw.grad is not None and torch.isfinite(raw.grad).all() and raw.grad.abs().sum() > 0


def test_a_half_turn_gets_the_same_prior_in_float32_and_float64_and_mirrored():
    # the turning families' goals head pi - 1e-9: float32 rounds it past pi (wrapping to -pi), float64 not
    goal = np.array([[5.8, 4.4, math.pi - 1e-9], [5.8, -4.4, -(math.pi - 1e-9)], [3.0, 2.0, 1.0]])
    raw = np.random.default_rng(0).normal(0.0, 0.3, (3, 4 * 2 + 3 * 14))
    wide, _ = segment_control_points(raw, goal, np.zeros(3), (1, -1, 1), 3)
    narrow, _ = segment_control_points(torch.tensor(raw, dtype=torch.float32), torch.tensor(goal, dtype=torch.float32),
                                       torch.zeros(3), (1, -1, 1), 3)
    assert np.abs(narrow.numpy() - wide).max() < 1e-3
    turns = prior_turn(goal)
    assert turns[0] == pytest.approx(-math.pi) and turns[1] == pytest.approx(math.pi) and turns[2] == pytest.approx(1.0)
    assert torch.allclose(prior_turn(torch.tensor(goal, dtype=torch.float32)), torch.tensor(turns, dtype=torch.float32))


def test_the_centred_window_sees_behind_the_start():
    occ = np.zeros((256, 256), dtype=bool)
    occ[120:136, 10:20] = True  # a block 10.8-11.8 m behind the start (cells of 0.1 m, map centred on it)
    grid = OccupancyGrid(occ, 0.1, (-12.8, -12.8))
    win = centred_window(grid, Pose(0.0, 0.0, 0.0))
    assert win.occupied.shape == (128, 128) and win.resolution == 0.2
    # in the window's frame the start lies CENTRE_SHIFT ahead of the virtual pose: the block at x = -11.4 + ..
    x = win.origin[0] + 0.2 * (np.nonzero(win.occupied.any(0))[0] + 0.5) - CENTRE_SHIFT
    inside = (x > -12.0) & (x < -10.5)
    assert inside.any() and not win.occupied[:, 100:].any()


def test_goals_outside_the_window_get_no_proposal(net):
    grid = OccupancyGrid(np.zeros((400, 400), dtype=bool), 0.1, (-20.0, -20.0))
    assert net.propose(grid, Pose(0.0, 0.0, 0.0), Pose(14.0, 0.0, 0.0)) == []
    with pytest.raises(InputError):
        net.propose(grid, (0.0, 0.0, 0.0), Pose(5.0, 0.0, 0.0))


def test_checkpoints_round_trip_and_refuse_the_other_network(net, tmp_path, turn):
    path = save_maneuver_model(tmp_path / "m.pt", net, {"note": "test"})
    back = load_maneuver_model(path)
    grid, start, goal = turn
    a, b = net.propose(grid, start, goal), back.propose(grid, start, goal)
    assert [m.directions for m, _ in a] == [m.directions for m, _ in b]
    assert np.allclose(a[0][0].poses, b[0][0].poses)
    with pytest.raises(CheckpointError):
        load_model(path)  # a maneuver checkpoint is not a forward planner checkpoint
    from nnwarmstart.checkpoint_format import save_checkpoint

    forward = save_checkpoint(tmp_path / "f.pt", PlannerNet())
    with pytest.raises(CheckpointError, match="not a maneuver network"):
        load_maneuver_model(forward)
    with pytest.raises(CheckpointError):
        load_maneuver_model(tmp_path / "missing.pt")


def test_the_encoder_starts_from_the_forward_network():
    fwd = PlannerNet(use_sdf=False)
    m = ManeuverNet()
    m.init_encoder_from(fwd)
    w = m.map_encoder[0].weight
    assert torch.equal(w[:, :1], fwd.map_encoder[0].weight) and not w[:, 1:].any()
    assert torch.equal(m.map_encoder[9].weight, fwd.map_encoder[9].weight)
    with pytest.raises(InputError):
        m.init_encoder_from(PlannerNet(width=16))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("maneuver")
    cfg = ManeuverTrainConfig(n_train=18, n_val=6, steps=4, batch=6, checkpoint_every=2, init_forward=False)
    best = train_maneuver(out, cfg, progress=False)
    return out, cfg, best


def test_training_writes_checkpoints_history_and_resumes(trained):
    out, cfg, best = trained
    assert best.is_file() and (out / "last.pt").is_file()
    rows = (out / "history.csv").read_text().strip().splitlines()
    assert rows[0].startswith("step,loss") and [r.split(",")[0] for r in rows[1:]] == ["2", "4"]
    load_maneuver_model(best)
    longer = ManeuverTrainConfig(**{**cfg.__dict__, "steps": 6})
    with pytest.raises(CheckpointError, match="other settings"):
        train_maneuver(out, longer, resume=True, progress=False)
    train_maneuver(out, cfg, resume=True, progress=False)  # finished: resuming adds no step
    assert (out / "history.csv").read_text().strip().splitlines()[-1].split(",")[0] == "4"


def test_mirrored_batches_mirror_the_scene(trained):
    out, _, _ = trained
    data = ManeuverData(next(out.glob("maneuver_train_*.npz")))
    plain, mirrored = data.batch([0, 1]), data.batch([0, 1], [True, False])
    assert torch.equal(mirrored["occupied"][0], plain["occupied"][0].flip(0))
    assert torch.allclose(mirrored["goal"][0], plain["goal"][0] * torch.tensor([1.0, -1.0, -1.0]))
    assert torch.allclose(mirrored["reference"][0, :, 1], -plain["reference"][0, :, 1])
    assert torch.equal(mirrored["goal"][1], plain["goal"][1])


def test_the_loss_falls_when_fitting_one_batch(trained):
    out, cfg, _ = trained
    data = ManeuverData(next(out.glob("maneuver_train_*.npz")))
    batch = data.batch(range(4))
    torch.manual_seed(0)
    m = ManeuverNet().train()
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    losses = []
    for _ in range(12):
        ctrls, _, logits = m(batch)
        terms = maneuver_loss(ctrls, logits, batch, V, cfg)
        loss = terms["total"].mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert terms["per"].shape == (4, len(PATTERNS)) and terms["winner"].shape == (4,)
    assert losses[-1] < 0.7 * losses[0]


def test_the_top_proposals_are_the_best_scored_ones_built_alone(net, turn):
    grid, _, goal = turn
    start = Pose(0.0, 0.0, 0.0, 0.05)
    every = net.propose(grid, start, goal)
    (best, score), = net.propose(grid, start, goal, top=1)
    assert score == every[0][1] and best.directions == every[0][0].directions
    assert np.array_equal(best.poses, every[0][0].poses)
    assert [p for _, p in net.propose(grid, start, goal, top=2)] == [p for _, p in every[:2]]
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InputError):
            net.propose(grid, start, goal, top=bad)


def test_a_low_score_skips_the_verification(net, turn):
    from nnwarmstart.planning.problem import prepare
    from nnwarmstart.planning.reverse import network_stage

    grid, start, goal = turn
    planner = Planner(maneuver_network=net, options=PlannerOptions(reverse="prefer"))
    problem = prepare(grid, start, goal, planner.vehicle, planner.options)
    score = net.propose(grid, start, goal, top=1)[0][1]
    found, reasons, cpu = network_stage(problem, net, planner.refiner, 200.0, min_score=min(score + 1e-6, 0.999999))
    assert found is None and "not verified" in reasons[0] and cpu > 0.0
    _, reasons, _ = network_stage(problem, net, planner.refiner, 200.0, min_score=0.0)
    assert all("not verified" not in r for r in reasons)
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(InputError):
            PlannerOptions(reverse_network_min_score=bad)


def test_planner_options_and_construction_of_the_maneuver_network(net, tmp_path):
    with pytest.raises(InputError):
        PlannerOptions(reverse_network="yes")
    with pytest.raises(InputError):
        PlannerOptions(reverse_network_ms=-1.0)
    assert Planner(maneuver_network=None).maneuver_network is None
    assert Planner(maneuver_network=net, options=PlannerOptions(reverse="never")).maneuver_network is None
    assert Planner(maneuver_network=net, options=PlannerOptions(reverse_network=False)).maneuver_network is None
    with pytest.raises(InputError):
        Planner(maneuver_network=object())
    path = save_maneuver_model(tmp_path / "m.pt", net)
    assert isinstance(Planner(maneuver_network=str(path)).maneuver_network, ManeuverNet)


def test_a_seed_that_does_not_refine_leaves_the_plan_to_the_search(net, turn):
    grid, start, goal = turn
    planner = Planner(maneuver_network=net, options=PlannerOptions(reverse="prefer"))
    r = planner.plan(grid, start, goal, check=True)
    assert r.status in ("search_only", "refined") and r.feasible
    if r.seed_source == "reverse_search":
        assert r.stage_ms["network_reverse"] > 0.0
    else:
        assert r.seed_source == "network_reverse" and r.status == "refined"


@pytest.mark.skipif(not DEFAULT_MANEUVER_WEIGHTS.is_file(), reason="no bundled maneuver network")
def test_the_bundled_network_seeds_reversing_plans_that_pass_the_checker():
    from eval.feasibility import check_feasible
    from nnwarmstart.scenarios.parking import parking_scenario

    planner = Planner(options=PlannerOptions(reverse="prefer"))
    assert planner.maneuver_network is not None
    sources = []
    for i in range(9):  # one of each parking family
        s = parking_scenario(8008, i)
        r = planner.plan(s.grid, s.start, s.goal, check=True)
        assert r.status != "failed" and r.feasible and check_feasible(r.plan, s.grid, V, s.start, s.goal).ok
        sources.append(r.seed_source)
    assert sources.count("network_reverse") >= 2, sources


def _straight(a, b):
    from nnwarmstart.bspline import BSplinePath

    return BSplinePath(np.linspace(a, b, 12))


def test_verifying_a_spline_maneuver_agrees_with_the_checker():
    from eval.feasibility import check_feasible
    from nnwarmstart.maneuver import Maneuver, Segment
    from optimizer import Refiner
    from optimizer.segments import segment_refiner

    seg = segment_refiner(Refiner())
    start, goal = Pose(0.0, 0.0, 0.0), Pose(2.0, 0.0, 0.0)
    # forward to (6, 0), then back to (2, 0): the reverse segment is stored as the forward curve goal -> cusp
    m = Maneuver((Segment(_straight([0.0, 0.0], [6.0, 0.0]), 1), Segment(_straight([2.0, 0.0], [6.0, 0.0]), -1)))
    free = OccupancyGrid(np.zeros((256, 256), dtype=bool), 0.1, (-12.8, -12.8))
    out = seg.verify(free, start, goal, m)
    assert out.solved and out.iterations == 0 and check_feasible(m, free, V, start, goal).ok
    occ = np.zeros((256, 256), dtype=bool)
    occ[128:131, 128 + 75:128 + 78] = True  # in front of the cusp, where the car's nose comes at x = 6 m
    blocked = OccupancyGrid(occ, 0.1, (-12.8, -12.8))
    out = seg.verify(blocked, start, goal, m)
    assert out.status == "infeasible" and not check_feasible(m, blocked, V, start, goal).ok
    poses = Maneuver((Segment(np.array([[0.0, 0.0, 0.0], [6.0, 0.0, 0.0]]), 1),
                      Segment(np.array([[6.0, 0.0, 0.0], [2.0, 0.0, 0.0]]), -1)))
    assert seg.verify(free, start, goal, poses).status == "no_seed"


def test_a_held_out_family_is_left_out_of_the_data(trained):
    out, _, _ = trained
    path = next(out.glob("maneuver_train_*.npz"))
    every = ManeuverData(path)
    held = every.family[0]
    rest = ManeuverData(path, (held,))
    assert held not in rest.family and len(rest) == len(every) - every.family.count(held) > 0
    assert rest.goal.shape[0] == rest.occupied.shape[0] == len(rest)
    with pytest.raises(InputError):
        ManeuverTrainConfig(exclude=("no_such_family",))
    assert ManeuverTrainConfig(exclude=["three_point"]).exclude == ("three_point",)


def _straight_maneuvers(lengths, offset=0.0):
    """Per pattern, maneuvers (B, S, 12, 2) of straight segments along y = ``offset`` with the given lengths, on
    a free map with a reference along y = 0 (a batch for :func:`maneuver_loss`)."""
    b = len(lengths)
    t = torch.linspace(0.0, 1.0, 12, dtype=torch.float64)
    line = torch.stack([t, torch.full_like(t, offset)], -1)
    ctrls = [torch.stack([line * torch.tensor([ln, 1.0], dtype=torch.float64) for ln in lengths])[:, None]
             .expand(b, len(p), 12, 2).clone() for p in PATTERNS]
    ref = torch.zeros(b, 96, 3, dtype=torch.float64)
    ref[..., 0] = torch.linspace(0.0, 6.0, 96, dtype=torch.float64)
    batch = {"sdf": torch.full((b, 128, 128), 5.0, dtype=torch.float64), "reference": ref}
    return ctrls, torch.zeros(b, len(PATTERNS), dtype=torch.float64), batch


def test_the_length_term_costs_a_longer_maneuver_more():
    ctrls, logits, batch = _straight_maneuvers([1.0, 4.0])
    assert torch.allclose(segment_lengths(ctrls[0][:, 0], 256), torch.tensor([1.0, 4.0], dtype=torch.float64))
    plain = maneuver_loss(ctrls, logits, batch, V, ManeuverTrainConfig())["per"]
    weighted = maneuver_loss(ctrls, logits, batch, V, ManeuverTrainConfig(length_weight=0.5))["per"]
    added = weighted - plain
    # every segment of the pattern counts: 0.5 per metre of each of its S segments
    expected = 0.5 * torch.tensor([[ln * len(p) for p in PATTERNS] for ln in (1.0, 4.0)], dtype=torch.float64)
    assert torch.allclose(added, expected, atol=1e-6)
    assert (added[1] > added[0]).all()


def test_the_track_term_costs_a_maneuver_away_from_the_reference_more():
    on, logits, batch = _straight_maneuvers([4.0, 4.0])
    off, _, _ = _straight_maneuvers([4.0, 4.0], offset=1.0)
    assert torch.allclose(track_distance(off[0], batch["reference"], 64), torch.ones(2, dtype=torch.float64), atol=1e-3)
    cfg, plain = ManeuverTrainConfig(track_weight=2.0), ManeuverTrainConfig()
    near = maneuver_loss(on, logits, batch, V, cfg)["per"] - maneuver_loss(on, logits, batch, V, plain)["per"]
    far = maneuver_loss(off, logits, batch, V, cfg)["per"] - maneuver_loss(off, logits, batch, V, plain)["per"]
    # on the reference only the spacing of its poses (6 cm) counts; 1 m beside it, 2.0 per metre
    assert (near.abs() < 0.05).all() and torch.allclose(far, torch.full_like(far, 2.0), atol=1e-2)


def test_the_curvature_margin_costs_an_arc_just_inside_the_limit():
    from nnwarmstart.bspline import basis_matrices
    from nnwarmstart.losses import path_samples

    radius = 1.0 / (0.99 * V.kappa_max)  # a quarter circle just inside the limit, fitted by 12 control points
    a = np.linspace(0.0, math.pi / 2, 400)
    arc = np.stack([radius * np.sin(a), radius * (1.0 - np.cos(a))], -1)
    fit = torch.tensor(np.linalg.lstsq(basis_matrices(7, 12, 400).b0, arc, rcond=None)[0])
    kappa = path_samples(fit[None], 256)[1].abs()
    assert (kappa > 0.96 * V.kappa_max).all() and (kappa < V.kappa_max).all()
    ctrls, logits, batch = _straight_maneuvers([4.0])
    ctrls = [c.clone() for c in ctrls]
    for c in ctrls:
        c[:, 0] = fit + torch.tensor([-2.0, 0.0], dtype=torch.float64)
    plain = maneuver_loss(ctrls, logits, batch, V, ManeuverTrainConfig())
    tight = maneuver_loss(ctrls, logits, batch, V, ManeuverTrainConfig(kappa_margin=0.05))
    assert (plain["per"] < 1.0).all() and (tight["per"] > plain["per"] + 1.0).all()
    assert plain["feasible"].all() and not tight["feasible"].any()


def test_the_sdf_margin_sets_the_clearance_the_hinge_asks_for():
    # 0.1 m of clearance everywhere: within the default 0.05 m target, short of a 0.15 m one
    ctrls, logits, batch = _straight_maneuvers([4.0])
    batch["sdf"] = torch.full_like(batch["sdf"], 0.1)
    plain = maneuver_loss(ctrls, logits, batch, V, ManeuverTrainConfig())
    same = maneuver_loss(ctrls, logits, batch, V, ManeuverTrainConfig(sdf_margin=0.05))
    wide = maneuver_loss(ctrls, logits, batch, V, ManeuverTrainConfig(sdf_margin=0.15))
    assert torch.allclose(plain["per"], same["per"])
    assert (wide["per"] > plain["per"] + 0.01).all()


def test_boosted_families_are_drawn_more_often(trained):
    out, _, _ = trained
    data = ManeuverData(next(out.glob("maneuver_train_*.npz")))
    w = data.draw_weights(("three_point",), 3.0)
    turns = np.array([f == "three_point" for f in data.family])
    assert turns.any() and w.sum() == pytest.approx(1.0)
    assert np.allclose(w[turns], 3.0 * w[~turns][0]) and np.allclose(w[~turns], w[~turns][0])
    assert np.allclose(data.draw_weights(), 1.0 / len(data))


@pytest.mark.parametrize("field,value", [("length_weight", -0.1), ("track_weight", -0.1), ("kappa_margin", -0.01),
                                         ("kappa_margin", 0.5), ("sdf_margin", -0.1), ("sdf_margin", 2.0),
                                         ("boost", ("roundabout",)), ("boost_factor", 0.0)])
def test_the_optional_loss_settings_are_checked(field, value):
    with pytest.raises(InputError, match=field):
        ManeuverTrainConfig(**{field: value})
