"""The families at the vehicle's limits, the tight variants, the mixes and the hard split."""

from __future__ import annotations

import hashlib
import math
from collections import Counter

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart import Vehicle
from nnwarmstart.errors import InputError
from nnwarmstart.scenarios import (CATEGORIES, CATEGORY_NAMES, FAMILIES, MIXES, SPLITS, TIGHT_CATEGORIES, generate,
                                   generate_dataset, generate_one, mix_cycle, parse_mix, split_categories)
from nnwarmstart.scenarios.checks import dense_reference, footprint_clearance, reference_clearance, reference_problems
from nnwarmstart.scenarios.families import BAY_GAP
from nnwarmstart.scenarios.storage import read_manifest

VEHICLE = Vehicle()
KMAX = VEHICLE.kappa_max
SEED = 4242
N_FAMILY = 15
N_TIGHT = 5


def _scenarios(category: str, n: int) -> list:
    return [generate_one(SEED, k, [category]) for k in range(n)]


@pytest.fixture(scope="module")
def family() -> dict[str, list]:
    return {c: _scenarios(c, N_FAMILY) for c in FAMILIES}


@pytest.fixture(scope="module")
def tight() -> dict[str, list]:
    return {c: _scenarios(c, N_TIGHT) for c in TIGHT_CATEGORIES}


def _feasible(s) -> bool:
    return check_feasible(s.reference, s.grid, VEHICLE, s.start, s.goal).ok


def _kfrac(s) -> float:
    return float(np.abs(s.reference[:, 3]).max()) / KMAX


def _turn(s) -> float:
    return abs(math.degrees(s.goal.theta))


def test_family_references_pass_the_exact_checker(family: dict[str, list]) -> None:
    for cat, scenarios in family.items():
        for k, s in enumerate(scenarios):
            assert s.category == cat
            assert reference_problems(s, VEHICLE) == [], (cat, k)
            assert _feasible(s), (cat, k)


def test_tight_references_pass_the_exact_checker(tight: dict[str, list]) -> None:
    for cat, scenarios in tight.items():
        for k, s in enumerate(scenarios):
            assert s.category == cat
            assert _feasible(s), (cat, k)


def test_u_turn_and_side_street_ranges(family: dict[str, list]) -> None:
    for s in family["u_turn"]:
        assert 120.0 - 1.0 <= _turn(s) <= 180.0 + 1.0
        assert 0.85 - 1e-3 <= _kfrac(s) <= 0.95 + 1e-6
    for s in family["side_street"]:
        assert 80.0 - 1.0 <= _turn(s) <= 100.0 + 1.0
        assert 0.8 - 1e-3 <= _kfrac(s) <= 0.95 + 1e-6


def _lobes(ref: np.ndarray, threshold: float) -> list[float]:
    signs = []
    for k in ref[:, 3]:
        if abs(k) > threshold:
            sg = float(np.sign(k))
            if not signs or signs[-1] != sg:
                signs.append(sg)
    return signs


def test_chicane_has_two_or_three_alternating_lobes(family: dict[str, list]) -> None:
    for s in family["chicane"]:
        lobes = _lobes(s.reference, 0.3 * KMAX)
        assert len(lobes) in (2, 3)
        assert all(a == -b for a, b in zip(lobes, lobes[1:]))
        assert 0.8 - 1e-3 <= _kfrac(s) <= 0.95 + 1e-6
        assert _turn(s) < 1.0


def bay_gaps(s) -> tuple[float, float]:
    """Exact gap [m] between the parked car's footprint at the goal and the occupied cells beside it
    (within its length), right and left."""
    g = s.grid
    i, j = np.nonzero(np.asarray(g.occupied))
    centres = g.cell_centres(i, j)
    c, sn = math.cos(s.goal.theta), math.sin(s.goal.theta)
    dx, dy = centres[:, 0] - s.goal.x, centres[:, 1] - s.goal.y
    along, left = c * dx + sn * dy, c * dy - sn * dx
    band = (along > -VEHICLE.rear) & (along < VEHICLE.front)
    pose = np.array([[s.goal.x, s.goal.y, s.goal.theta]])
    return tuple(float(footprint_clearance(pose, centres[band & (side * left > 0)], g.resolution / 2, VEHICLE)[0])
                 for side in (-1, 1))


def test_bay_entry_gaps_per_side(family: dict[str, list]) -> None:
    gaps = np.array([bay_gaps(s) for s in family["bay_entry"]]).ravel()
    inside = (gaps >= BAY_GAP[0] - 0.02) & (gaps <= BAY_GAP[1] + 0.02)
    assert inside.mean() >= 0.8, np.round(gaps, 2)
    assert BAY_GAP[0] <= float(np.median(gaps)) <= BAY_GAP[1]
    for s in family["bay_entry"]:
        assert 45.0 - 1.0 <= _turn(s) <= 85.0 + 1.0


def test_tight_obstacles_hug_most_of_the_path(tight: dict[str, list]) -> None:
    near = []
    for cat, scenarios in tight.items():
        for s in scenarios:
            assert 0.08 <= reference_clearance(s, VEHICLE) <= 0.3, cat
            g = s.grid
            i, j = np.nonzero(np.asarray(g.occupied))
            d = footprint_clearance(dense_reference(s.reference, 0.1), g.cell_centres(i, j), g.resolution / 2, VEHICLE)
            near.append(float(np.mean(d <= 0.3)))
    assert float(np.median(near)) >= 0.8
    assert float(np.mean(np.array(near) >= 0.5)) >= 0.85


def test_tight_variant_keeps_the_path_of_its_category() -> None:
    for k in range(3):
        base, tight = generate_one(SEED, k, ["u_turn"]), generate_one(SEED, k, ["u_turn_tight"])
        assert tight.category == "u_turn_tight"
        assert reference_clearance(tight) < reference_clearance(base) + 0.3


def test_generation_is_deterministic() -> None:
    for cat in ("u_turn", "bay_entry_tight", "chicane"):
        assert generate_one(7, 3, [cat]) == generate_one(7, 3, [cat])
    mix = MIXES["hard"]
    assert generate(6, 9, weights=mix) == generate(6, 9, weights=mix)
    assert generate(6, 9, weights=mix) == generate(6, 9, mix_cycle(mix))


def test_existing_categories_are_unchanged() -> None:
    # the digest of the first 12 test-split scenarios as made before the families existed
    h = hashlib.sha256()
    for s in generate(12, SPLITS["test"][0]):
        h.update(np.asarray(s.grid.occupied).tobytes())
        h.update(s.reference.tobytes())
    assert h.hexdigest() == "c8f2a2e8dc96b71d3b0015b23d4e8513d3cdfabb87e6e312c263ee5de1909ee5"
    assert CATEGORY_NAMES[:8] == CATEGORIES + ("paper", "custom")
    assert split_categories("test") == CATEGORIES


def test_hard_split_mixes_all_families_and_tight_variants() -> None:
    seed, n = SPLITS["hard"]
    assert (seed, n) == (4004, 600)
    cats = split_categories("hard")
    expected = set(FAMILIES) | set(TIGHT_CATEGORIES)
    assert set(cats) == expected
    first = [generate_one(seed, k, cats).category for k in range(20)]
    assert set(first) == expected  # interleaved: the first 20 scenarios already hold every category
    counts = Counter(cats[k % len(cats)] for k in range(n))
    assert all(counts[c] == 75 for c in FAMILIES) and all(counts[c] == 30 for c in TIGHT_CATEGORIES)


def test_training_mix_fractions() -> None:
    seeds = {seed for seed, _ in SPLITS.values()}
    assert len(seeds) == len(SPLITS)
    cycle = mix_cycle(MIXES["train-mix"])
    counts = Counter(cycle)
    assert sum(counts[c] for c in CATEGORIES) / len(cycle) == pytest.approx(0.5)
    assert sum(counts[c] for c in FAMILIES) / len(cycle) == pytest.approx(0.25)
    assert sum(counts[c] for c in TIGHT_CATEGORIES) / len(cycle) == pytest.approx(0.25)
    assert split_categories("val-mix") == split_categories("train-mix")
    assert SPLITS["train-mix"][0] != SPLITS["val-mix"][0]
    hard_counts = Counter(split_categories("train-hard"))  # stage 4's data: the tight variants weigh more
    assert all(hard_counts[c] == 16 for c in CATEGORIES) and all(hard_counts[c] == 11 for c in FAMILIES)
    assert all(hard_counts[c] == 10 for c in TIGHT_CATEGORIES) and sum(hard_counts.values()) == 240
    custom = parse_mix("u_turn=1,chicane_tight=3")
    assert custom == {"u_turn": 0.25, "chicane_tight": 0.75}
    assert Counter(mix_cycle(custom)) == {"u_turn": 60, "chicane_tight": 180}
    with pytest.raises(InputError):
        parse_mix("u_turn=1,nonsense=2")
    with pytest.raises(InputError):
        parse_mix("u_turn=-1")
    with pytest.raises(InputError):
        generate(2, 1, categories=["u_turn"], weights={"u_turn": 1.0})


def test_dataset_with_a_mix_records_it(tmp_path) -> None:
    out = generate_dataset(tmp_path / "mix", 4, 5, shard_size=4, workers=1, progress=False,
                           weights={"u_turn": 0.5, "bay_entry_tight": 0.5})
    meta = read_manifest(out)
    assert meta["mix"] == {"u_turn": 0.5, "bay_entry_tight": 0.5}
    from nnwarmstart.scenarios import load_split

    loaded = load_split(out)
    assert [s.category for s in loaded] == [s.category for s in generate(4, 5, weights=meta["mix"])]
    assert {s.category for s in loaded} == {"u_turn", "bay_entry_tight"}


def test_world_frame_draws_the_new_families() -> None:
    for cat in ("u_turn", "bay_entry_tight"):
        s = generate_one(SEED, 1, [cat], frame="world", resolution=0.1)
        assert s.grid.resolution == 0.1 and s.category == cat
        assert _feasible(s)
        window = generate_one(SEED, 1, [cat])
        assert np.allclose(window.goal.relative_to(window.start).as_array(),
                           s.goal.relative_to(s.start).as_array(), atol=1e-6)


def test_cli_generate_with_a_mix_and_show_the_hard_split(tmp_path) -> None:
    from nnwarmstart.cli import main

    out = tmp_path / "mix"
    assert main(["generate", "--n", "3", "--seed", "2", "--mix", "u_turn=1,chicane=1", "--out", str(out),
                 "--workers", "1", "--quiet"]) == 0
    assert read_manifest(out)["mix"] == {"u_turn": 0.5, "chicane": 0.5}
    assert main(["generate", "--split", "hard", "--mix", "u_turn=1", "--out", str(tmp_path / "x")]) == 2
    assert main(["generate", "--n", "3", "--seed", "2", "--mix", "bogus=1", "--out", str(tmp_path / "y")]) == 2
    assert main(["generate", "--merge", str(out), str(out), "--exclude", "u_turn", "--out", str(tmp_path / "m")]) == 0
    merged = read_manifest(tmp_path / "m")
    assert merged["n"] == 2 * sum(c == "chicane" for c in read_manifest(out)["categories"][:3])
    assert main(["generate", "--merge", str(out), "--n", "3", "--out", str(tmp_path / "m2")]) == 2
    assert main(["generate", "--n", "3", "--seed", "2", "--exclude", "u_turn", "--out", str(tmp_path / "m3")]) == 2
    assert main(["show-scenarios", "--out", str(tmp_path), "--split", "hard", "--per-category", "1", "--dpi", "30",
                 "--name", "hard.png"]) == 0
    assert (tmp_path / "hard.png").stat().st_size > 0


def test_generic_family_draws_varied_feasible_maneuvers() -> None:
    from nnwarmstart.scenarios.generic import RANDOM_PATH

    scen = _scenarios(RANDOM_PATH, 40)
    assert CATEGORY_NAMES[-1] == RANDOM_PATH and scen[0].category_index == len(CATEGORY_NAMES) - 1
    for k, s in enumerate(scen):
        assert s.category == RANDOM_PATH
        assert reference_problems(s, VEHICLE) == [], k
        assert _feasible(s), k
        assert _kfrac(s) <= 0.95 + 1e-6
    turns = [abs(float(np.unwrap(s.reference[:, 2])[-1])) for s in scen]
    # no single kind: straight-ish, ordinary and hairpin-like heading changes, S-bends and near-limit arcs
    assert min(turns) < 0.3 and max(turns) > 2.0
    assert sum(len(_lobes(s.reference, 0.3 * KMAX)) >= 2 for s in scen) >= 5
    assert sum(_kfrac(s) > 0.8 for s in scen) >= 10
    assert [s.goal for s in _scenarios(RANDOM_PATH, 3)] == [s.goal for s in scen[:3]]
