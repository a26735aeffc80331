"""ManeuverNet's direction patterns: stored in its config and checkpoints, grown from a network with fewer, and
the warm-up of new patterns in training."""

import json
import math

import numpy as np
import pytest
import torch

from nnwarmstart.errors import InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose, wrap_angle
from nnwarmstart.maneuver_net import (DEFAULT_MANEUVER_WEIGHTS, PATTERNS, ManeuverNet, ManeuverNetConfig,
                                      alternating_patterns, grow_patterns, load_maneuver_model, save_maneuver_model)
from nnwarmstart.scenarios.parking import draw
from nnwarmstart.training.maneuver import ManeuverTrainConfig, maneuver_loss

V = Vehicle()
FIVE = alternating_patterns((1, 2, 3, 4, 5))


def _gap(a, b):
    return max(math.hypot(a[0] - b[0], a[1] - b[1]), abs(float(wrap_angle(a[2] - b[2]))))


@pytest.fixture(scope="module")
def turn():
    return draw(np.random.default_rng([4, 4, 0]), "five_point", V)


def test_alternating_patterns_and_their_checks():
    assert alternating_patterns((1, 2, 3)) == PATTERNS
    assert alternating_patterns([4]) == ((1, -1, 1, -1, 1),)
    for bad in ((), (0,), (2, 2), ("x",)):
        with pytest.raises(InputError):
            alternating_patterns(bad)
    for bad in ((), ((1,),), ((1, 1),), ((1, -1), (1, -1)), ((1, 2),)):
        with pytest.raises(InputError):
            ManeuverNetConfig(patterns=bad)
    # a checkpoint's JSON stores lists; the config holds tuples
    stored = ManeuverNetConfig.from_dict({"patterns": [[1, -1], [1, -1, 1, -1, 1]]})
    assert stored.patterns == ((1, -1), (1, -1, 1, -1, 1))


def test_a_network_with_four_and_five_cusps_proposes_continuous_maneuvers(turn):
    torch.manual_seed(5)
    m = ManeuverNet(patterns=FIVE)
    with torch.no_grad():
        for head in m.heads:  # outputs far from the prior, so that the joins are tested on real offsets
            head.weight.normal_(0.0, 0.05)
            head.bias.normal_(0.0, 0.5)
    m.eval()
    grid, _, goal = turn
    start = Pose(0.0, 0.0, 0.0, 0.05)
    proposals = m.propose(grid, start, goal)
    assert sorted(p.directions for p, _ in proposals) == sorted(FIVE)
    assert sorted(p.cusps for p, _ in proposals) == [1, 2, 3, 4, 5]
    for p, _ in proposals:
        segs = p.segments
        assert _gap(segs[0].first, start.as_array()) < 1e-9 and _gap(segs[-1].last, goal.as_array()) < 1e-9
        for a, b in zip(segs[:-1], segs[1:]):
            assert _gap(a.last, b.first) < 1e-9 and a.direction == -b.direction
    (best, _), = m.propose(grid, start, goal, top=1)
    assert best.directions == proposals[0][0].directions


def test_checkpoints_keep_their_patterns_and_old_ones_have_the_three(tmp_path, turn):
    m = ManeuverNet(patterns=alternating_patterns((1, 4))).eval()
    back = load_maneuver_model(save_maneuver_model(tmp_path / "m.pt", m))
    assert back.patterns == ((1, -1), (1, -1, 1, -1, 1)) and len(back.heads) == 2
    # a checkpoint written before the patterns were stored names none: it loads with the default three
    data = torch.load(tmp_path / "m.pt", weights_only=True)
    old = ManeuverNet().eval()
    data["network"] = json.dumps({k: v for k, v in json.loads(data["network"]).items() if k != "patterns"})
    data["state_dict"] = {k: v.clone() for k, v in old.state_dict().items()}
    torch.save(data, tmp_path / "old.pt")
    loaded = load_maneuver_model(tmp_path / "old.pt")
    assert loaded.patterns == PATTERNS
    grid, start, goal = turn
    a, b = old.propose(grid, start, goal), loaded.propose(grid, start, goal)
    assert [s for _, s in a] == [s for _, s in b] and np.array_equal(a[0][0].poses, b[0][0].poses)


@pytest.mark.skipif(not DEFAULT_MANEUVER_WEIGHTS.is_file(), reason="no bundled maneuver network")
def test_the_bundled_weights_have_the_four_patterns():
    assert ManeuverNet.default().patterns == alternating_patterns((1, 2, 3, 4))


def test_growing_copies_the_weights_of_the_smaller_network(turn):
    torch.manual_seed(6)
    small = ManeuverNet()
    with torch.no_grad():
        for p in small.parameters():
            p.normal_(0.0, 0.05)
    small.eval()
    big = grow_patterns(small, FIVE).eval()
    assert big.patterns == FIVE
    for name, value in small.state_dict().items():
        if not name.startswith(("heads.", "score_head.")):
            assert torch.equal(big.state_dict()[name], value), name
    for k in range(3):  # the old patterns' heads and score rows
        assert torch.equal(big.heads[k].weight, small.heads[k].weight)
        assert torch.equal(big.heads[k].bias, small.heads[k].bias)
    assert torch.equal(big.score_head.weight[:3], small.score_head.weight)
    n_phi = (small.heads[2].weight.shape[0] - 12) // 4
    for k, cusps in ((3, 4), (4, 5)):  # from the 3-cusp head: its three cusps, its four segments, its score row
        new, old = big.heads[k], small.heads[2]
        assert new.weight.shape[0] == 4 * cusps + (cusps + 1) * n_phi
        assert torch.equal(new.weight[:12], old.weight[:12]) and torch.equal(new.bias[:12], old.bias[:12])
        lo = 4 * cusps
        assert torch.equal(new.weight[lo:lo + 4 * n_phi], old.weight[12:])
        assert torch.equal(new.bias[lo:lo + 4 * n_phi], old.bias[12:])
        # the rest small: its cusps at their priors, its segments' phi near 0
        assert not new.bias[12:lo].any() and not new.bias[lo + 4 * n_phi:].any()
        assert new.weight[12:lo].abs().max() < 0.1 and new.weight[lo + 4 * n_phi:].abs().max() < 0.1
        assert torch.equal(big.score_head.weight[k], small.score_head.weight[2])
    grid, start, goal = turn
    a = {p.directions: (p, s) for p, s in small.propose(grid, start, goal)}
    b = {p.directions: (p, s) for p, s in big.propose(grid, start, goal)}
    for d in PATTERNS:  # the old patterns' maneuvers and scores are unchanged (up to the matmul's rounding)
        assert b[d][1] == pytest.approx(a[d][1], abs=1e-6) and np.allclose(b[d][0].poses, a[d][0].poses, atol=1e-5)
    with pytest.raises(InputError, match="lack"):
        grow_patterns(small, alternating_patterns((1, 2, 4)))


def test_the_warm_up_trains_the_new_patterns_where_they_do_not_win():
    b, t = 2, torch.linspace(0.0, 1.0, 12, dtype=torch.float64)
    ctrls = []
    for k, pattern in enumerate(alternating_patterns((1, 2, 3, 4))):
        line = torch.stack([t * 4.0, torch.full_like(t, 0.3 * k)], -1)  # farther from the reference, the later
        ctrls.append(line[None, None].expand(b, len(pattern), 12, 2).clone().requires_grad_(True))
    ref = torch.zeros(b, 96, 3, dtype=torch.float64)
    ref[..., 0] = torch.linspace(0.0, 6.0, 96, dtype=torch.float64)
    occ = torch.zeros(b, 128, 128, dtype=torch.float64)
    sdf = torch.full((b, 128, 128), 5.0, dtype=torch.float64)
    batch = {"sdf": sdf, "occupied": occ, "reference": ref}
    cfg = ManeuverTrainConfig(track_weight=1.0)
    logits = torch.zeros(b, 4, dtype=torch.float64)
    plain = maneuver_loss(ctrls, logits, batch, V, cfg)
    warm = maneuver_loss(ctrls, logits, batch, V, cfg, also=(3,))
    assert (plain["winner"] == 0).all() and (warm["winner"] == 0).all()
    # the new pattern's loss joins in full instead of its winner-takes-all share
    added = warm["total"] - plain["total"]
    assert torch.allclose(added, (1.0 - cfg.wta_epsilon / 3) * plain["per"][:, 3])
    assert (plain["per"][:, 3] > 0).all()
    with pytest.raises(InputError):
        ManeuverTrainConfig(warmup_steps=-1)
    assert ManeuverTrainConfig(patterns=[[1, -1], [1, -1, 1]]).patterns == ((1, -1), (1, -1, 1))


def test_the_planner_takes_a_network_with_more_patterns(turn):
    from nnwarmstart import Planner
    from nnwarmstart.planning import PlannerOptions
    from nnwarmstart.planning.problem import prepare
    from nnwarmstart.planning.reverse import network_stage

    torch.manual_seed(7)
    net = ManeuverNet(patterns=FIVE).eval()
    with torch.no_grad():
        net.score_head.bias.copy_(torch.tensor([-3.0, -3.0, -3.0, 3.0, -3.0]))  # the 4-cusp maneuver scores best
    grid, start, goal = turn
    planner = Planner(maneuver_network=net, options=PlannerOptions(reverse="prefer"))
    problem = prepare(grid, start, goal, planner.vehicle, planner.options)
    (best, _), = net.propose(grid, start, goal, top=1)
    assert best.cusps == 4
    found, reasons, cpu = network_stage(problem, net, planner.refiner, 200.0)
    assert cpu > 0.0 and (found is not None or "did not pass" in reasons[0])
    r = planner.plan(grid, start, goal, check=True)
    assert r.status != "failed" and r.feasible


def test_max_cusps_leaves_out_the_longer_patterns(turn):
    # propose(max_cusps=k) keeps only the patterns with at most k cusps, best score first among them; the
    # planner's default leaves the bundled network's 4-cusp maneuvers to the search
    from nnwarmstart.planner import PlannerOptions

    grid, start, goal = turn
    net = ManeuverNet.default()
    every = net.propose(grid, start, goal)
    assert sorted(m.cusps for m, _ in every) == [1, 2, 3, 4]
    for k in (1, 2, 3, 4):
        some = net.propose(grid, start, goal, max_cusps=k)
        assert [m.cusps for m, _ in some] == [m.cusps for m, _ in every if m.cusps <= k]
        best = net.propose(grid, start, goal, top=1, max_cusps=k)
        assert len(best) == 1 and best[0][1] == some[0][1]
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InputError):
            net.propose(grid, start, goal, max_cusps=bad)
        with pytest.raises(InputError):
            PlannerOptions(reverse_network_max_cusps=bad)
    assert PlannerOptions().reverse_network_max_cusps == 3
