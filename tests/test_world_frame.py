"""World-frame scenarios: the window's scenes drawn into user-style maps (own axes, any resolution, random start)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eval.feasibility import check_feasible
from nnwarmstart import Vehicle
from nnwarmstart.errors import InputError
from nnwarmstart.geometry import Pose, to_local, wrap_angle
from nnwarmstart.scenarios import CATEGORIES, SPLITS, generate, generate_one
from nnwarmstart.scenarios import generator as gen
from nnwarmstart.scenarios.checks import dense_reference, problem_issues, reference_problems
from nnwarmstart.scenarios.world import OX, OY, RES, SWEEP_SPACING, Canvas, N, World

SEED = SPLITS["test"][0]


def test_identity_placement_reproduces_the_window_exactly(monkeypatch) -> None:
    # the world drawing (shapes at the canvas's own cell centres, per-cell noise, smooth fields,
    # lidar shadows) is the window's geometry: with the window itself as the world map, every cell agrees
    def identity(seed: int, index: int, resolution: float) -> tuple[Canvas, Pose]:
        return Canvas.world((OX, OY), RES, (N, N), Pose(0.0, 0.0, 0.0), np.random.default_rng(0)), Pose(0.0, 0.0, 0.0)

    monkeypatch.setattr(gen, "world_placement", identity)
    for k in range(12):
        world = gen.generate_one(SEED, k, frame="world", resolution=RES)
        window = gen.generate_one(SEED, k)
        assert np.array_equal(world.grid.occupied, window.grid.occupied), (k, window.category)
        assert np.allclose(world.reference, window.reference, atol=1e-12)


@pytest.mark.parametrize("resolution", [0.2, 0.1, 0.05])
def test_reference_passes_the_exact_checker_in_the_world_map(resolution: float) -> None:
    vehicle = Vehicle()
    for k in range(len(CATEGORIES)):
        s = generate_one(SEED, k, frame="world", resolution=resolution)
        side = int(round(gen.WORLD_SIZE / resolution))
        assert s.grid.shape == (side, side) and s.grid.resolution == resolution
        verdict = check_feasible(s.reference, s.grid, vehicle, s.start, s.goal)
        assert verdict.ok, (k, s.category, verdict.reasons)
        assert reference_problems(s) == [], (k, s.category)
        assert problem_issues(s.grid, s.start, s.goal, vehicle) == []
        # obstacles were drawn: the map is not empty near the path
        assert s.grid.occupied.mean() > 0.01


def test_world_scenarios_are_deterministic_per_seed() -> None:
    a = generate(3, SEED, frame="world", resolution=0.2, start=4)
    b = [generate_one(SEED, k, frame="world", resolution=0.2) for k in (4, 5, 6)]
    assert a == b
    other = generate_one(SEED + 1, 4, frame="world", resolution=0.2)
    assert other != a[0]
    assert not np.array_equal(other.grid.occupied, a[0].grid.occupied)


def test_world_scenario_is_the_window_scenario_moved() -> None:
    # same path and goal as the window frame, expressed at the random start pose
    window = generate_one(SEED, 7)
    world = generate_one(SEED, 7, frame="world", resolution=0.1)
    assert world.category == window.category and world.start.kappa == window.start.kappa
    back = to_local(world.reference, world.start)
    assert np.allclose(back[:, :2], window.reference[:, :2], atol=1e-9)
    assert np.allclose(wrap_angle(back[:, 2] - window.reference[:, 2]), 0.0, atol=1e-9)
    # most of the window's occupancy shows at the same local points of the world map (the rest: cells
    # cut differently at another resolution, and speckle clipped differently near the path)
    i, j = np.nonzero(np.ones(window.grid.shape, bool))
    centres = window.grid.cell_centres(i, j)
    c, s = math.cos(world.start.theta), math.sin(world.start.theta)
    pts = np.stack([world.start.x + c * centres[:, 0] - s * centres[:, 1],
                    world.start.y + s * centres[:, 0] + c * centres[:, 1]], -1)
    agree = world.grid.occupied_at(pts) == window.grid.occupied[i, j]
    assert agree.mean() > 0.9


def test_start_poses_are_random_headings_and_sub_cell_offsets() -> None:
    res = 0.05
    starts = [gen.world_placement(SEED, k, res)[1] for k in range(48)]
    headings = np.array([p.theta for p in starts])
    assert np.all((headings >= -math.pi) & (headings < math.pi))
    assert len({int((h + math.pi) // (math.pi / 2)) for h in headings}) == 4  # every quadrant
    canvases = [gen.world_placement(SEED, k, res)[0] for k in range(48)]
    frac = np.array([((p.x - cv.origin[0]) / res) % 1.0 for p, cv in zip(starts, canvases)])
    assert frac.std() > 0.2  # not snapped to cell centres or corners
    # the start is the same at every resolution; only the cells differ
    for k in (0, 9):
        assert gen.world_placement(SEED, k, 0.2)[1] == gen.world_placement(SEED, k, 0.05)[1]


def test_world_cells_are_the_geometry_at_their_own_centres() -> None:
    # a rectangle placed in the local frame covers exactly the world cells whose centres (in the
    # world's axes) fall in it: shapes are evaluated per world cell, not rotated from a raster
    start = Pose(3.3, -7.1, 0.61)
    canvas = Canvas.world((-20.0, -30.0), 0.05, (900, 900), start, np.random.default_rng(1))
    poses = np.array([[0.0, 0.0, 0.0, 0.0], [6.0, 0.0, 0.0, 0.0]])
    sweep = dense_reference(poses, SWEEP_SPACING)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(sweep[:, :2], axis=0).T))])
    world = World(sweep, s, 0.3, Vehicle(), np.random.default_rng(2), canvas)
    assert world.place("rect", 10.0, 4.0, 0.3, 4.0, 1.8)
    i, j = np.nonzero(np.ones(canvas.shape, bool))
    centres = np.stack([canvas.origin[0] + (j + 0.5) * 0.05, canvas.origin[1] + (i + 0.5) * 0.05], -1)
    local = to_local(centres, start)
    c, sn = math.cos(0.3), math.sin(0.3)
    dx, dy = local[:, 0] - 10.0, local[:, 1] - 4.0
    inside = (np.abs(c * dx + sn * dy) <= 2.0) & (np.abs(c * dy - sn * dx) <= 0.9)
    assert np.array_equal(world.occ[i, j], inside)
    assert 0.95 < inside.sum() * 0.05 ** 2 / (4.0 * 1.8) < 1.05


def test_frame_arguments_are_checked() -> None:
    with pytest.raises(InputError):
        generate_one(SEED, 0, frame="sky")
    with pytest.raises(InputError):
        generate_one(SEED, 0, frame="world", resolution=0.0)
    with pytest.raises(InputError):
        generate_one(SEED, 0, frame="world", resolution=float("nan"))
    with pytest.raises(InputError):
        generate_one(SEED, 0, resolution=0.05)  # a resolution needs frame="world"
