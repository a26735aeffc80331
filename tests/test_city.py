"""City street maps (nnwarmstart.scenarios.city): seeded, drawn at any resolution, intersections of 3-5 arms,
curbs and obstacles where the layout puts them, and drivable poses that are free by the exact checker."""

import math

import numpy as np
import pytest

from nnwarmstart import InputError, Vehicle
from nnwarmstart.scenarios.city import CITY_STYLES, city, city_layout, city_map, draw_city, drivable_poses


def _arms(layout) -> list[int]:
    """Number of roads meeting at each intersection inside the map (ends shared by several roads)."""
    ends = np.concatenate([np.stack([r.points[0], r.points[-1]]) for r in layout.roads])
    keys, counts = np.unique(np.round(ends, 6), axis=0, return_counts=True)
    inside = (keys[:, 0] > 0) & (keys[:, 0] < layout.size_m) & (keys[:, 1] > 0) & (keys[:, 1] < layout.size_m)
    return counts[inside].tolist()


def test_same_seed_same_map_and_seeds_differ():
    a, b = city_map(5, 80.0, 0.2), city_map(5, 80.0, 0.2)
    assert np.array_equal(a.occupied, b.occupied) and a.resolution == 0.2 and a.shape == (400, 400)
    assert not np.array_equal(a.occupied, city_map(6, 80.0, 0.2).occupied)


@pytest.mark.parametrize("style", CITY_STYLES)
def test_layout_has_intersections_of_three_to_five_arms_and_curbs(style):
    arms = []
    for seed in range(4):
        layout = city_layout(seed, 160.0, style)
        arms += _arms(layout)
        assert layout.style == style and layout.roads and all(r.half_width >= 3.0 for r in layout.roads)
    assert max(arms) <= 5 and {3, 4} <= set(arms)
    cm = city(1, 120.0, 0.2, style)
    share = cm.drivable.mean()
    assert 0.15 < share < 0.75
    # every road cell next to a non-road cell is bordered by a curb: the road is closed in by occupied cells
    road = cm.drivable
    edge = road[1:-1, 1:-1] & ~(road[:-2, 1:-1] & road[2:, 1:-1] & road[1:-1, :-2] & road[1:-1, 2:])
    i, j = np.nonzero(edge)
    occ = cm.grid.occupied[1:-1, 1:-1]
    near = occ[np.clip(i - 1, 0, None), j] | occ[np.clip(i + 1, None, occ.shape[0] - 1), j] | occ[i, np.clip(j - 1, 0, None)] \
        | occ[i, np.clip(j + 1, None, occ.shape[1] - 1)] | occ[i, j]
    assert near.mean() > 0.97


def test_one_layout_at_two_resolutions_agrees():
    layout = city_layout(3, 100.0)
    fine, road_fine = draw_city(layout, 0.1)
    coarse, road_coarse = draw_city(layout, 0.2)
    assert fine.shape == (1000, 1000) and coarse.shape == (500, 500)
    # the coarse cell centres are corners of fine cells: compare the road surface at the centres of fine cells
    # next to them (they differ only along the curb)
    assert np.mean(road_fine[::2, ::2] == road_coarse) > 0.97
    # a parked car drawn at both resolutions covers about its area
    if len(layout.boxes):
        assert abs(fine.occupied.mean() - coarse.occupied.mean()) < 0.02


def test_drivable_poses_are_free_by_the_exact_checker_and_on_the_road():
    from eval.collision import CollisionWorld

    cm = city(2, 120.0, 0.1)
    vehicle = Vehicle()
    poses = drivable_poses(cm, 20, 0, vehicle, clearance=0.3)
    world = CollisionWorld(cm.grid)
    arr = np.array([p.as_array()[:3] for p in poses])
    assert not world.collides(arr, vehicle).any() and world.inside_map(arr, vehicle).all()
    for p in poses:
        assert cm.drivable[int(p.y / 0.1), int(p.x / 0.1)]
        assert world.pose_clearance(vehicle, p.x, p.y, p.theta) >= 0.3 - 1e-6
    assert arr.tolist() == np.array([p.as_array()[:3] for p in drivable_poses(cm, 20, 0, vehicle)]).tolist()


def test_bad_arguments_raise_input_errors():
    with pytest.raises(InputError):
        city_map(1, 80.0, 0.0)
    with pytest.raises(InputError):
        city_map(1, 5.0, 0.2)
    with pytest.raises(InputError):
        city_layout(1, 80.0, "maze")
    assert math.isclose(city_map(1, 60.0, 0.05).resolution, 0.05)
