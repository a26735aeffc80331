"""Scenario generation: path first, then a world that keeps clear of its swept footprint.

Scenario ``k`` of a seed depends only on ``(seed, k)`` (its own :class:`numpy.random.Generator`),
so any split of the indices over processes gives the same scenarios as a serial run.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import InputError, NNWarmstartError
from ..footprint import Vehicle
from ..geometry import Pose
from ..grid import OccupancyGrid
from .categories import CATEGORY_BUILDERS
from .checks import dense_reference
from .paths import DensePath, integrate
from .scenario import CATEGORIES, REFERENCE_POSES, Scenario
from .world import OX, OY, RES, SWEEP_SPACING, N, World

#: Goal distance bounds [m] and the smallest goal x in the start frame [m].
GOAL_DISTANCE = (5.0, 25.0)
GOAL_MIN_X = 1.0
#: Margin [m] between every footprint of the path and the window's edge.
WINDOW_MARGIN = 0.2
#: Bound on path curvature as a fraction of the vehicle's limit.
CURVATURE_FRACTION = 0.95
#: Range of the curvature rate [1/m^2] of the path's clothoid ramps.
RATE_RANGE = (0.08, 0.25)
#: Largest angle [rad] between a stored reference pose's heading and the chord to its neighbour.
MAX_CHORD_ANGLE = 0.04
_ATTEMPTS = 40


def draw_clearance(rng: np.random.Generator) -> float:
    """The clearance [m] kept between the swept footprint and every obstacle (often tight)."""
    u = rng.random()
    if u < 0.45:
        return float(rng.uniform(0.05, 0.2))
    if u < 0.75:
        return float(rng.uniform(0.2, 0.4))
    return float(rng.uniform(0.4, 0.7))


def path_fits(path: DensePath, vehicle: Vehicle) -> bool:
    """Goal 5-25 m away and ahead (x > 1 m), every footprint inside the window with margin, and
    stored poses close enough for straight segments between them to follow the headings."""
    gx, gy = path.poses[-1, :2]
    dist = math.hypot(gx, gy)
    if not (GOAL_DISTANCE[0] < dist <= GOAL_DISTANCE[1]) or gx <= GOAL_MIN_X:
        return False
    # the judge reads the stored poses as straight segments whose direction must stay within
    # 0.05 rad of the headings: bound kappa * spacing / 2 (the spacing is length / (R - 1))
    if float(np.abs(path.poses[:, 3]).max()) * path.length / (2 * (REFERENCE_POSES - 1)) > MAX_CHORD_ANGLE:
        return False
    corners = vehicle.corners(path.every(0.1))
    m = WINDOW_MARGIN
    return bool(corners[..., 0].min() >= OX + m and corners[..., 0].max() <= OX + N * RES - m
                and corners[..., 1].min() >= OY + m and corners[..., 1].max() <= OY + N * RES - m)


def _quantise(a: np.ndarray) -> np.ndarray:
    """Round to float32 precision so stored shards reproduce scenarios exactly."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def generate_one(seed: int, index: int, categories: Sequence[str] | None = None,
                 vehicle: Vehicle | None = None) -> Scenario:
    """Scenario ``index`` of ``seed``; its category is ``categories[index % len(categories)]``."""
    cats = _check_categories(categories)
    vehicle = vehicle or Vehicle()
    category = cats[index % len(cats)]
    rng = np.random.default_rng([int(seed), int(index)])
    limit = CURVATURE_FRACTION * vehicle.kappa_max
    make_path, furnish = CATEGORY_BUILDERS[category]
    for _ in range(_ATTEMPTS):
        kappa0 = 0.0 if rng.random() < 0.3 else float(rng.uniform(-0.5, 0.5) * vehicle.kappa_max)
        kappa0 = float(np.float32(kappa0))
        profile, params = make_path(rng, kappa0, float(rng.uniform(*RATE_RANGE)), limit)
        path = integrate(profile)
        if path_fits(path, vehicle):
            break
    else:
        raise NNWarmstartError(f"no path fitted the window for {category} (seed {seed}, index {index})")
    reference = _quantise(path.resample(REFERENCE_POSES))
    reference[0] = (0.0, 0.0, 0.0, kappa0)
    # the world keeps clear of the stored reference as the judge reads it (linear interpolation)
    sweep = dense_reference(reference, SWEEP_SPACING)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(sweep[:, 0]), np.diff(sweep[:, 1])))])
    world = World(sweep, s, draw_clearance(rng), vehicle, rng)
    furnish(world, params)
    world.artefacts(float(rng.uniform(0.2, 1.0)))
    grid = OccupancyGrid(world.result(), RES, (OX, OY))
    return Scenario(grid, Pose(0.0, 0.0, 0.0, kappa0), Pose.from_array(reference[-1]), reference, category)


def _check_categories(categories: Sequence[str] | None) -> tuple[str, ...]:
    if categories is None:
        return CATEGORIES
    if isinstance(categories, str):
        categories = [categories]
    cats = tuple(categories)
    unknown = [c for c in cats if c not in CATEGORY_BUILDERS]
    if not cats or unknown:
        raise InputError(f"unknown categories {unknown}; choose from {', '.join(CATEGORIES)}")
    return cats


def generate(n: int, seed: int, categories: Sequence[str] | None = None, vehicle: Vehicle | None = None,
             start: int = 0) -> list[Scenario]:
    """Scenarios ``start .. start+n-1`` of ``seed``, categories mixed evenly (round robin)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InputError(f"n must be a non-negative integer, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    cats = _check_categories(categories)
    return [generate_one(int(seed), k, cats, vehicle) for k in range(int(start), int(start) + int(n))]
