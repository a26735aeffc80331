"""Problems on city street maps (nnwarmstart.scenarios.city_split): the fixed ``city`` split is valid, reachable
and reproducible; its training windows are the conservative window of the same problem; the mixes and the
eval command take it."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart import Vehicle
from nnwarmstart.grid import LOCAL_SIZE
from nnwarmstart.scenarios import MIXES, SPLITS, generate_one, mix_cycle, split_categories
from nnwarmstart.scenarios.checks import problem_issues
from nnwarmstart.scenarios.city_split import (GOAL_DISTANCE, RESOLUTIONS, add_sensor_noise, add_window_noise, city_problem,
                                              city_window, resample_path)
from nnwarmstart.scenarios.storage import WORLD_SPLITS, pack, unpack

SEED = SPLITS["city"][0]


@pytest.fixture(scope="module")
def problems():
    return [city_problem(SEED, k) for k in range(6)]


def test_city_problems_are_valid_reachable_and_in_range(problems):
    vehicle = Vehicle()
    for p in problems:
        sc = p.scenario
        assert sc.category in ("city", "city_noisy")
        assert any(math.isclose(sc.grid.resolution, r) for r in RESOLUTIONS)
        assert problem_issues(sc.grid, sc.start, sc.goal, vehicle) == []
        rel = sc.goal.relative_to(sc.start)
        assert GOAL_DISTANCE[0] <= math.hypot(rel.x, rel.y) <= GOAL_DISTANCE[1]
        # the reference is the search's forward path: the exact judge accepts it on the problem's own map
        ref = sc.reference
        assert ref.shape == (64, 4)
        assert np.allclose(ref[0, :3], [sc.start.x, sc.start.y, sc.start.theta])
        assert np.allclose(ref[-1, :3], [sc.goal.x, sc.goal.y, sc.goal.theta])
        assert check_feasible(ref, sc.grid, vehicle, sc.start, sc.goal).ok
        # the start stands on the road surface
        i = int((sc.start.y - sc.grid.origin[1]) / sc.grid.resolution)
        j = int((sc.start.x - sc.grid.origin[0]) / sc.grid.resolution)
        assert p.city.drivable[i, j]


def test_city_problem_is_deterministic_and_seeded(problems):
    again = city_problem(SEED, 0).scenario
    assert again == problems[0].scenario
    other = city_problem(SEED + 1, 0).scenario
    assert not (other.start == again.start and other.goal == again.goal)


def test_generate_one_city_matches_problem_and_window(problems):
    world = generate_one(SEED, 1, ("city",), frame="world")
    assert world == problems[1].scenario
    win = generate_one(SEED, 1, ("city",))
    assert win == city_window(SEED, 1)
    assert win.grid.shape == (LOCAL_SIZE, LOCAL_SIZE) and win.start.x == 0.0 and win.start.theta == 0.0
    # the window is conservative: every occupied cell of the map under the window shows as occupied
    sc = problems[1].scenario
    local = sc.grid.local(sc.start)
    assert np.array_equal(local.occupied, win.grid.occupied)
    rel = sc.goal.relative_to(sc.start)
    assert np.allclose([win.goal.x, win.goal.y, win.goal.theta], [rel.x, rel.y, rel.theta], atol=1e-4)
    # a window problem packs into a dataset shard and back
    assert unpack(pack([win]))[0].category == win.category


def test_sensor_noise_adds_speckle_and_unknown_but_keeps_footprints_free(problems):
    sc = problems[0].scenario
    rng = np.random.default_rng(3)
    keep = np.zeros(sc.grid.occupied.shape, dtype=bool)
    keep[:40, :40] = True
    noisy = add_sensor_noise(sc.grid, problems[0].city.drivable, keep, rng)
    assert noisy.occupied.sum() > sc.grid.occupied.sum()
    assert not noisy.occupied[keep].any()
    assert (noisy.occupied | ~sc.grid.occupied | keep).all()  # noise only adds occupancy


def test_window_noise_keeps_the_reference_feasible_and_looks_like_the_conservative_window(tmp_path):
    from scipy.ndimage import label

    from nnwarmstart.errors import InputError
    from nnwarmstart.scenarios.storage import generate_dataset, load_split, merge_datasets

    vehicle = Vehicle()
    win = city_window(SEED, 0)
    assert win.category == "city" and check_feasible(win.reference, win.grid, vehicle, win.start, win.goal).ok
    noisy = add_window_noise(win, np.random.default_rng(5))
    assert noisy.category == "city_noisy" and noisy.goal == win.goal
    assert noisy.grid.occupied.sum() > win.grid.occupied.sum() + 20
    assert (noisy.grid.occupied | ~win.grid.occupied).all()  # noise only adds occupancy
    assert check_feasible(noisy.reference, noisy.grid, vehicle, noisy.start, noisy.goal).ok
    assert np.array_equal(add_window_noise(win, np.random.default_rng(5)).grid.occupied, noisy.grid.occupied)
    added = noisy.grid.occupied & ~win.grid.occupied
    lab, n = label(added)
    sizes = np.bincount(lab.ravel())[1:]
    assert n >= 5 and 4 <= np.median(sizes) <= 6  # specks as the window shows a 0.2 m world speck
    # merged with a noise seed: every window noised, deterministically, references kept feasible
    src = generate_dataset(tmp_path / "a", 6, 3, shard_size=3, workers=1, categories=("parking", "u_turn"),
                           progress=False)
    one, two = (load_split(merge_datasets([src], tmp_path / d, noise_seed=9)) for d in ("n1", "n2"))
    clean = load_split(src)
    assert [s.category for s in one] == [s.category for s in clean]
    for a, b, c in zip(one, two, clean):
        assert np.array_equal(a.grid.occupied, b.grid.occupied) and a.grid.occupied.sum() > c.grid.occupied.sum()
        if check_feasible(c.reference, c.grid, vehicle, c.start, c.goal).ok:
            assert check_feasible(a.reference, a.grid, vehicle, a.start, a.goal).ok
    with pytest.raises(InputError, match="reference"):
        add_window_noise(type(win)(win.grid, win.start, win.goal, None, win.category), np.random.default_rng(0))


def test_resample_path_keeps_ends_and_spacing():
    s = np.linspace(0.0, 10.0, 101)
    poses = np.stack([s, np.zeros_like(s), np.zeros_like(s), np.zeros_like(s)], axis=1)
    poses[:, 1] = 0.01 * s ** 2
    out = resample_path(poses, 16)
    assert np.allclose(out[0], poses[0]) and np.allclose(out[-1], poses[-1])
    step = np.hypot(*np.diff(out[:, :2], axis=0).T)
    assert step.max() - step.min() < 0.02


def test_city_splits_and_mixes():
    assert SPLITS["city"][1] >= 1000 and "city" in WORLD_SPLITS
    assert set(split_categories("train-city")) == {"city"}
    cycle = mix_cycle(MIXES["train-city-hard"])
    assert cycle.count("city") == len(cycle) // 2
    assert set(cycle) - {"city"} == set(split_categories("train-hard"))


def test_eval_loads_city_split_on_own_maps():
    from nnwarmstart.commands.evaluate import load_scenarios

    args = argparse.Namespace(quick=False, n=3, frame="window", resolution=None, scenarios=None, data=None, split="city")
    sources = load_scenarios(args)
    assert len(sources) == 3 and all(s.frame == "world" for s in sources)
    assert sources[2].load() == city_problem(SEED, 2).scenario


def test_the_admitting_search_counts_work_not_time(monkeypatch):
    """A machine a thousand times slower (its thread clock runs that much faster) draws the same problems."""
    import time as real_time

    from nnwarmstart.search import hybrid_astar

    ref = [city_problem(8008, k) for k in range(7)]  # index 6 drops a draw whose goal the search cannot reach
    assert any(p.dropped for p in ref)

    class Slow:
        def __getattr__(self, name):
            return getattr(real_time, name)

        @staticmethod
        def thread_time():
            return 1000.0 * real_time.thread_time()

    monkeypatch.setattr(hybrid_astar, "time", Slow())
    again = [city_problem(8008, k) for k in range(7)]
    for a, b in zip(ref, again):
        assert (a.draw, a.dropped) == (b.draw, b.dropped)
        assert np.array_equal(a.scenario.reference, b.scenario.reference)
