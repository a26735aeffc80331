"""Scenario generation: path first, then a world that keeps clear of its swept footprint.

Scenario ``k`` of a seed depends only on ``(seed, k)`` (its own :class:`numpy.random.Generator`),
so any split of the indices over processes gives the same scenarios as a serial run.

Two frames (DESIGN 11): ``frame="window"`` (default) gives the network's 128 x 128 window at 0.2 m
in the start's frame; ``frame="world"`` draws the same scene (same path, same objects) into a
user-style map: a :data:`WORLD_SIZE` metre square at ``resolution`` metres, cells aligned with the
map's axes, with the start at a random pose (any heading, sub-cell offsets) drawn from
``(seed, k)`` too. The world map is drawn from the scene's geometry at its own cells; nothing
rasterised is rotated.
"""

from __future__ import annotations

import math
from typing import Iterator, Mapping, Sequence

import numpy as np

from ..errors import InputError, NNWarmstartError
from ..footprint import Vehicle
from ..geometry import Pose, to_world
from ..grid import OccupancyGrid
from .families import BUILDERS as _NAMED_BUILDERS, CLEARANCE_RULES
from .generic import RANDOM_PATH, random_furnish, random_path
from .mixes import mix_cycle
from .checks import dense_reference
from .paths import CURVATURE_FRACTION, DensePath, integrate
from .scenario import ALL_CATEGORIES, CATEGORIES, CITY, REFERENCE_POSES, Scenario
from .world import OX, OY, RES, SWEEP_SPACING, Canvas, N, World

#: Every path-first category: the named ones (:data:`.families.BUILDERS`) and the generic family.
BUILDERS = {**_NAMED_BUILDERS, RANDOM_PATH: (random_path, random_furnish)}
#: Goal distance bounds [m] and the smallest goal x in the start frame [m].
GOAL_DISTANCE = (5.0, 25.0)
GOAL_MIN_X = 1.0
#: Margin [m] between every footprint of the path and the window's edge.
WINDOW_MARGIN = 0.2
#: Range of the curvature rate [1/m^2] of the path's clothoid ramps.
RATE_RANGE = (0.08, 0.25)
#: Largest angle [rad] between a stored reference pose's heading and the chord to its neighbour.
MAX_CHORD_ANGLE = 0.04
_ATTEMPTS = 40
#: The frames a scenario can be generated in.
FRAMES = ("window", "world")
#: Side [m] of a world-frame map, its default resolution [m] and the allowed resolution range [m].
WORLD_SIZE = 64.0
WORLD_RESOLUTION = 0.1
WORLD_RESOLUTION_RANGE = (0.02, 0.4)
#: Smallest distance [m] between the local window and the edge of a world-frame map.
WORLD_MARGIN = 0.5
#: Stream tag of the generator that places the start in a world map (beside ``(seed, index)``).
_WORLD_STREAM = 1


def world_placement(seed: int, index: int, resolution: float) -> tuple[Canvas, Pose]:
    """The world map of scenario ``index`` of ``seed``: its canvas and the start's pose in it.

    The heading is uniform in [-pi, pi); the local window lies anywhere in the map at least
    :data:`WORLD_MARGIN` from its edges; the map's origin is a random point in [-50, 50] m squared.
    Independent of ``resolution`` (so the start is the same at every resolution) except for the cells."""
    rng = np.random.default_rng([int(seed), int(index), _WORLD_STREAM])
    theta = float(rng.uniform(-math.pi, math.pi))
    origin = (float(rng.uniform(-50.0, 50.0)), float(rng.uniform(-50.0, 50.0)))
    half_window = math.hypot(N * RES / 2, N * RES / 2)
    reach = WORLD_SIZE / 2 - half_window - WORLD_MARGIN
    centre = (origin[0] + WORLD_SIZE / 2 + float(rng.uniform(-reach, reach)),
              origin[1] + WORLD_SIZE / 2 + float(rng.uniform(-reach, reach)))
    local_centre = OX + N * RES / 2
    start = Pose(centre[0] - math.cos(theta) * local_centre, centre[1] - math.sin(theta) * local_centre, theta)
    cells = int(round(WORLD_SIZE / resolution))
    return Canvas.world(origin, resolution, (cells, cells), start, rng), start


def check_frame(frame: str, resolution: float | None) -> float | None:
    """The world resolution [m] for ``frame`` (None in the window frame); raises on bad values."""
    if frame not in FRAMES:
        raise InputError(f"frame must be one of {', '.join(FRAMES)}, got {frame!r}")
    if frame == "window":
        if resolution is not None and not (isinstance(resolution, (int, float, np.floating))
                                           and math.isclose(float(resolution), RES)):
            raise InputError(f"the window frame has {RES} m cells; a resolution applies to frame='world'")
        return None
    res = WORLD_RESOLUTION if resolution is None else resolution
    lo, hi = WORLD_RESOLUTION_RANGE
    if isinstance(res, bool) or not isinstance(res, (int, float, np.floating)) or not (lo <= float(res) <= hi):
        raise InputError(f"resolution must be a number in [{lo}, {hi}] m, got {res!r}")
    return float(res)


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
                 vehicle: Vehicle | None = None, frame: str = "window", resolution: float | None = None) -> Scenario:
    """Scenario ``index`` of ``seed``; its category is ``categories[index % len(categories)]``.

    ``frame="world"`` draws it into a world map of ``resolution`` metres (default
    :data:`WORLD_RESOLUTION`) with the start at the pose of :func:`world_placement`; grid, start, goal
    and reference are then all in the map's frame. Path and objects are those of the window frame.
    Category ``city`` draws a problem on a city street map instead (:mod:`.city_split`): in the world
    frame its own map (at its drawn cell size unless ``resolution`` is given), in the window frame that
    map through the conservative window at the start."""
    cats = _check_categories(categories)
    world_res = check_frame(frame, resolution)
    vehicle = vehicle or Vehicle()
    category = cats[index % len(cats)]
    if category == CITY:
        from .city_split import city_problem, city_window

        if frame == "window":
            return city_window(seed, index, vehicle)
        return city_problem(seed, index, vehicle, resolution).scenario
    rng = np.random.default_rng([int(seed), int(index)])
    limit = CURVATURE_FRACTION * vehicle.kappa_max
    make_path, furnish = BUILDERS[category]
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
    rule = CLEARANCE_RULES.get(category)
    clearance = draw_clearance(rng) if rule is None else rule(rng, params)
    canvas = start = None
    if world_res is not None:
        canvas, start = world_placement(seed, index, world_res)
    world = World(sweep, s, clearance, vehicle, rng, canvas)
    furnish(world, params)
    world.artefacts(float(rng.uniform(0.2, 1.0)))
    if canvas is None or start is None:
        grid = OccupancyGrid(world.result(), RES, (OX, OY))
        return Scenario(grid, Pose(0.0, 0.0, 0.0, kappa0), Pose.from_array(reference[-1]), reference, category)
    grid = OccupancyGrid(world.result(), canvas.resolution, canvas.origin)
    ref = to_world(reference, start)
    return Scenario(grid, Pose.from_array(ref[0]), Pose.from_array(ref[-1]), ref, category)


def _check_categories(categories: Sequence[str] | None) -> tuple[str, ...]:
    if categories is None:
        return CATEGORIES
    if isinstance(categories, str):
        categories = [categories]
    cats = tuple(categories)
    unknown = [c for c in cats if c not in BUILDERS and c != CITY]
    if not cats or unknown:
        raise InputError(f"unknown categories {unknown}; choose from {', '.join(ALL_CATEGORIES)}")
    return cats


def iter_generate(n: int, seed: int, categories: Sequence[str] | None = None, vehicle: Vehicle | None = None,
                  start: int = 0, frame: str = "window", resolution: float | None = None,
                  weights: Mapping[str, float] | None = None) -> Iterator[Scenario]:
    """Scenarios ``start .. start+n-1`` of ``seed`` one at a time (a world-frame map at 0.05 m is
    1280 x 1280 cells: stream them rather than holding many). Arguments as :func:`generate`."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InputError(f"n must be a non-negative integer, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    if weights is not None:
        if categories is not None:
            raise InputError("give categories or weights, not both")
        categories = mix_cycle(weights)
    cats = _check_categories(categories)
    check_frame(frame, resolution)
    return (generate_one(int(seed), k, cats, vehicle, frame, resolution) for k in range(int(start), int(start) + int(n)))


def generate(n: int, seed: int, categories: Sequence[str] | None = None, vehicle: Vehicle | None = None,
             start: int = 0, frame: str = "window", resolution: float | None = None,
             weights: Mapping[str, float] | None = None) -> list[Scenario]:
    """Scenarios ``start .. start+n-1`` of ``seed``, in ``frame`` (``"window"`` or ``"world"`` at
    ``resolution`` metres; see :func:`generate_one`). Categories round robin over ``categories``
    (default: the six originals; repeat a name to give it more scenarios), or by the mix ``weights``
    (category -> fraction, e.g. ``mixes.MIXES["train-mix"]``; see :func:`.mixes.mix_cycle`)."""
    return list(iter_generate(n, seed, categories, vehicle, start, frame, resolution, weights))
