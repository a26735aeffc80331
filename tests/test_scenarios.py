"""Scenario generator: determinism, balance, goal and curvature rules, clearance, storage round trip."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nnwarmstart import Vehicle
from nnwarmstart.errors import InputError, MapFileError
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.scenarios import (CATEGORIES, CATEGORY_NAMES, REFERENCE_POSES, SPLITS, Scenario, generate,
                                   generate_dataset, generate_one, load_split)
from nnwarmstart.scenarios.checks import reference_clearance, reference_problems
from nnwarmstart.scenarios.storage import read_manifest, shard_name

KMAX = Vehicle().kappa_max


@pytest.fixture(scope="module")
def batch() -> list[Scenario]:
    return generate(48, 12345)


def test_same_seed_same_scenarios_and_other_seed_differs() -> None:
    a = generate(8, 7)
    b = generate(8, 7)
    assert all(x == y for x, y in zip(a, b))
    c = generate(8, 8)
    assert not any(np.array_equal(x.grid.occupied, y.grid.occupied) for x, y in zip(a, c))


def test_scenario_depends_only_on_seed_and_index() -> None:
    serial = generate(12, 3)
    tail = generate(6, 3, start=6)
    assert all(x == y for x, y in zip(serial[6:], tail))
    assert generate_one(3, 9) == serial[9]


def test_categories_balanced_and_named(batch: list[Scenario]) -> None:
    counts = Counter(s.category for s in batch)
    assert set(counts) == set(CATEGORIES)
    assert set(counts.values()) == {len(batch) // len(CATEGORIES)}
    assert all(CATEGORY_NAMES[s.category_index] == s.category for s in batch)


def test_only_requested_categories() -> None:
    got = generate(4, 1, categories=["parking"])
    assert {s.category for s in got} == {"parking"}
    with pytest.raises(InputError):
        generate(2, 1, categories=["flying"])
    with pytest.raises(InputError):
        generate(-1, 1)


def test_goal_rules_start_curvature_and_curvature_bound(batch: list[Scenario]) -> None:
    for s in batch:
        d = math.hypot(s.goal.x, s.goal.y)
        assert 5.0 < d <= 25.0
        assert s.goal.x > 1.0
        assert (s.start.x, s.start.y, s.start.theta) == (0.0, 0.0, 0.0)
        assert abs(s.start.kappa) <= KMAX / 2 + 1e-9
        assert s.reference.shape == (REFERENCE_POSES, 4)
        assert np.abs(s.reference[:, 3]).max() <= 0.95 * KMAX + 1e-6
        assert np.array_equal(s.reference[-1], s.goal.as_array())
        assert s.reference[0, 3] == s.start.kappa


def test_start_curvatures_vary(batch: list[Scenario]) -> None:
    k0 = np.array([s.start.kappa for s in batch])
    assert (np.abs(k0) > 0.02).mean() > 0.3
    assert k0.min() < 0 < k0.max()


def test_grids_are_the_local_window(batch: list[Scenario]) -> None:
    for s in batch:
        assert s.grid.shape == (128, 128) and s.grid.resolution == 0.2
        assert s.grid.origin == pytest.approx((-1.4, -12.8))
    fill = np.array([np.asarray(s.grid.occupied).mean() for s in batch])
    assert 0.03 < fill.mean() < 0.6


def test_references_pass_the_sanity_checks(batch: list[Scenario]) -> None:
    for s in batch:
        assert reference_problems(s) == [], s.category


def test_clearance_is_sometimes_tight_and_never_zero(batch: list[Scenario]) -> None:
    clear = np.array([reference_clearance(s) for s in batch])
    assert clear.min() > 0.0
    assert (clear <= 0.3).mean() >= 0.2


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), index=st.integers(0, 10**6))
def test_any_scenario_has_a_clear_reference(seed: int, index: int) -> None:
    s = generate_one(seed, index)
    assert reference_problems(s) == []
    assert reference_clearance(s) > 0.0


def test_clearance_detects_an_obstacle_on_the_path(batch: list[Scenario]) -> None:
    s = batch[0]
    x, y = s.reference[REFERENCE_POSES // 2, :2]
    blocked = Scenario(s.grid.with_box(x - 0.1, x + 0.1, y - 0.1, y + 0.1), s.start, s.goal, s.reference, s.category)
    assert reference_clearance(blocked) == 0.0
    assert reference_problems(blocked)


def test_splits_are_fixed() -> None:
    assert SPLITS["test"][1] == 1000 and SPLITS["val"][1] == 2000 and SPLITS["train"][1] >= 100_000
    assert len({seed for seed, _ in SPLITS.values()}) == len(SPLITS)


def test_storage_round_trip_and_resume(tmp_path) -> None:
    out = tmp_path / "ds"
    generate_dataset(out, 14, 21, shard_size=5, workers=1, progress=False)
    meta = read_manifest(out)
    assert meta["n"] == 14 and meta["seed"] == 21 and meta["categories"] == list(CATEGORIES)
    assert sorted(p.name for p in out.glob("shard-*.npz")) == [shard_name(k) for k in range(3)]
    expected = generate(14, 21)
    assert all(a == b for a, b in zip(load_split(out), expected))
    first = (out / shard_name(1)).read_bytes()
    (out / shard_name(1)).unlink()
    generate_dataset(out, 14, 21, shard_size=5, workers=1, progress=False)
    assert (out / shard_name(1)).read_bytes() == first
    with pytest.raises(InputError):
        generate_dataset(out, 14, 22, shard_size=5, workers=1, progress=False)


def test_parallel_dataset_equals_serial(tmp_path) -> None:
    generate_dataset(tmp_path / "a", 12, 5, shard_size=3, workers=2, progress=False)
    generate_dataset(tmp_path / "b", 12, 5, shard_size=3, workers=1, progress=False)
    for k in range(4):
        a = np.load(tmp_path / "a" / shard_name(k))
        b = np.load(tmp_path / "b" / shard_name(k))
        for key in b.files:
            assert np.array_equal(a[key], b[key])


def test_dataset_items_match_generated(tmp_path) -> None:
    import torch
    from torch.utils.data import DataLoader

    from nnwarmstart.dataset import ScenarioDataset

    generate_dataset(tmp_path, 10, 4, shard_size=4, workers=1, progress=False)
    ds = ScenarioDataset(tmp_path, cache_shards=1)
    assert len(ds) == 10
    for i, s in enumerate(generate(10, 4)):
        item = ds[i]
        assert item["occupied"].dtype == torch.uint8 and item["occupied"].shape == (128, 128)
        assert np.array_equal(item["occupied"].numpy().astype(bool), s.grid.occupied)
        assert np.allclose(item["sdf"].numpy(), s.grid.sdf, atol=1e-5)
        assert item["sdf"].dtype == torch.float32
        assert np.array_equal(item["goal"].numpy(), np.float32([s.goal.x, s.goal.y, s.goal.theta]))
        assert item["kappa0"].shape == () and float(item["kappa0"]) == s.start.kappa
        assert np.array_equal(item["reference"].numpy(), s.reference.astype(np.float32))
        assert int(item["category"]) == s.category_index
    assert ds[-1]["category"] == ds[9]["category"]
    with pytest.raises(IndexError):
        ds[10]
    batch = next(iter(DataLoader(ds, batch_size=4)))
    assert batch["occupied"].shape == (4, 128, 128) and batch["reference"].shape == (4, REFERENCE_POSES, 4)
    assert batch["kappa0"].shape == (4,) and batch["category"].dtype == torch.int64


def test_merge_keeps_the_chosen_categories_and_ranges_exactly(tmp_path) -> None:
    from nnwarmstart.scenarios.storage import generate_dataset, load_split, merge_datasets

    a = generate_dataset(tmp_path / "a", 9, 5, shard_size=4, workers=1, categories=("parking", "u_turn"),
                         progress=False)
    b = generate_dataset(tmp_path / "b", 6, 6, shard_size=4, workers=1, categories=("chicane",), progress=False)
    out = merge_datasets([a, b], tmp_path / "m", exclude=("u_turn",), shard_size=3)
    merged, want = load_split(out), [s for s in load_split(a) if s.category != "u_turn"] + load_split(b)
    assert len(merged) == len(want) == 11
    for x, y in zip(merged, want):
        assert x.category == y.category and x.goal == y.goal
        assert np.array_equal(x.grid.occupied, y.grid.occupied) and np.array_equal(x.reference, y.reference)
    meta = read_manifest(out)
    assert [r["kept"] for r in meta["merged_from"]] == [5, 6] and meta["exclude"] == ["u_turn"]
    part = load_split(merge_datasets([a, b], tmp_path / "r", only=("parking", "chicane"), ranges=[(1, 4), None]))
    assert [s.goal for s in part[:3]] == [s.goal for s in want[1:4]] and len(part) == 9
    with pytest.raises(InputError, match="already holds"):
        merge_datasets([a], out)
    with pytest.raises(InputError, match="unknown categories"):
        merge_datasets([a], tmp_path / "x", only=("parkin",))
    with pytest.raises(InputError, match="asks for more"):
        merge_datasets([a], tmp_path / "y", only=("parking",), ranges=[(0, 6)])
    with pytest.raises(InputError, match="no scenario"):
        merge_datasets([b], tmp_path / "z", only=("parking",))


def test_dataset_errors(tmp_path) -> None:
    from nnwarmstart.dataset import ScenarioDataset

    with pytest.raises(MapFileError):
        ScenarioDataset(tmp_path)
    generate_dataset(tmp_path, 4, 4, shard_size=2, workers=1, progress=False)
    (tmp_path / shard_name(1)).unlink()
    with pytest.raises(MapFileError):
        ScenarioDataset(tmp_path)
    (tmp_path / shard_name(1)).write_bytes(b"not a zip")
    with pytest.raises(MapFileError):
        ScenarioDataset(tmp_path)[3]


def test_scenario_validates_its_fields(batch: list[Scenario]) -> None:
    s = batch[0]
    with pytest.raises(InputError):
        Scenario(np.zeros((4, 4)), s.start, s.goal, s.reference, s.category)
    with pytest.raises(InputError):
        Scenario(s.grid, s.start, s.goal, s.reference[:, :3], s.category)
    with pytest.raises(InputError):
        Scenario(s.grid, s.start, s.goal, s.reference, "")
    with pytest.raises(InputError):
        Scenario(s.grid, s.start, s.goal, s.reference, "teleport").category_index
    other = Scenario(OccupancyGrid.empty(), s.start, s.goal, None, "custom")
    assert other != s and other == Scenario(OccupancyGrid.empty(), s.start, s.goal, None, "custom")
