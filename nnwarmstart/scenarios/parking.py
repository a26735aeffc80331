"""The ``parking`` split: maneuvers that need reversing (docs/design.md §15).

Families (drawn round robin, :data:`PARKING_FAMILIES`), each on a 25.6 m square map at 0.1 m in the start's
frame (start at the origin heading +x, the map centred on it so the car can reverse behind itself):

- ``parallel_left`` / ``parallel_right``: a street with a row of parked cars on one side and a gap of 1.3-2
  car lengths between two of them ahead; the goal is in the gap, parallel to the curb.
- ``bay_backward`` / ``bay_forward``: a parking aisle 5.5-7 m wide with perpendicular bays 2.5-2.9 m wide on
  one side (most of them taken) and parked cars or a wall opposite; the goal is in a free bay, backed in
  or nosed in.
- ``angled_backward`` / ``angled_forward``: the same with bays at 45-60 degrees.
- ``three_point``: a two-lane street narrower than a U-turn needs (7-9.5 m between walls); the goal faces the
  other way in the other lane. ``five_point``: the same at 6.4-7 m.
- ``dead_end``: a dead-end street 6.5-8.5 m wide whose end wall is 3-5 m ahead of the car's front; the goal
  faces the way out in the other lane.

A scenario is kept only when the project's reversing search (:func:`nnwarmstart.search.reverse.search_maneuver`
on the lattice ``REFERENCE_LATTICE``, with a budget of ``REFERENCE_EXPANSIONS`` expansions, which counts work
and not time, so the split is the same on every machine) finds a maneuver; that maneuver is the reference
(poses (R, 5) with a direction column). Otherwise the draw is repeated with the next sub-seed, so every scenario is solvable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..errors import InputError, PoseError
from ..footprint import Vehicle
from ..geometry import Pose
from ..grid import OccupancyGrid
from .scenario import Scenario

PARKING_FAMILIES: tuple[str, ...] = ("parallel_right", "bay_backward", "three_point", "angled_backward",
                                     "parallel_left", "bay_forward", "dead_end", "angled_forward", "five_point")
PARKING_SEED = 8008
PARKING_SIZE = 1000
REFERENCE_EXPANSIONS = 1000
#: The reference search's lattice, fixed here so that tuning the planner's reversing lattice
#: (``REVERSE_LATTICE``) leaves the split alone: 36 heading bins and heuristic weight 2.5 (thorough and slow),
#: not the planner's greedier defaults. A change to the search itself still redraws the split.
REFERENCE_LATTICE = MappingProxyType({"heading_bins": 36, "heuristic_weight": 2.5, "shot_distance": 10.0,
                                      "shot_every": 6, "shot_words": 4})
_REFERENCE_CPU_MS = 600_000.0  # a safety cap far above what the expansion budget takes
_RES = 0.1
_HALF = 12.8
_CELLS = int(round(2 * _HALF / _RES))
_MAX_TRIES = 8


class _Map:
    """A square map in the start frame and drawing of rotated rectangles (cells whose centres lie inside)."""

    def __init__(self) -> None:
        self.occ = np.zeros((_CELLS, _CELLS), dtype=bool)
        c = -_HALF + _RES * (np.arange(_CELLS) + 0.5)
        self.cx, self.cy = np.meshgrid(c, c)  # [i, j]: y along rows, x along columns

    def rect(self, x: float, y: float, heading: float, length: float, width: float) -> None:
        """A rectangle centred at (x, y) with its length along ``heading``."""
        c, s = math.cos(heading), math.sin(heading)
        dx, dy = self.cx - x, self.cy - y
        along, across = c * dx + s * dy, -s * dx + c * dy
        self.occ |= (np.abs(along) <= length / 2) & (np.abs(across) <= width / 2)

    def box(self, x0: float, x1: float, y0: float, y1: float) -> None:
        self.rect(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0, abs(x1 - x0), abs(y1 - y0))

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid(self.occ.copy(), _RES, (-_HALF, -_HALF))


def _car(m: _Map, rng: np.random.Generator, x: float, y: float, heading: float) -> None:
    """A parked car (4.2-4.8 m by 1.75-1.9 m) centred at (x, y)."""
    m.rect(x, y, heading, rng.uniform(4.2, 4.8), rng.uniform(1.75, 1.9))


def _centre_to_axle(v: Vehicle, x: float, y: float, heading: float) -> Pose:
    """The rear-axle pose of a car whose footprint is centred at (x, y) with ``heading``."""
    off = 0.5 * (v.front - v.rear)
    return Pose(x - off * math.cos(heading), y - off * math.sin(heading), heading)


def _parallel(rng: np.random.Generator, v: Vehicle, side: int) -> tuple[_Map, Pose]:
    m = _Map()
    gap = rng.uniform(1.3, 2.0) * v.length
    row = side * rng.uniform(2.3, 2.7)  # centre line of the parked cars
    m.box(-_HALF, _HALF, side * (abs(row) + 1.3), side * _HALF)  # curb and beyond
    m.box(-_HALF, _HALF, -side * rng.uniform(3.2, 4.5), -side * _HALF)  # the street's far side
    g0 = rng.uniform(2.0, 6.0)  # gap starts this far ahead of the start's rear axle
    g1 = g0 + gap
    x = g0 - rng.uniform(0.3, 0.8)
    while x > -_HALF:  # parked cars behind the gap
        length = rng.uniform(4.2, 4.8)
        m.rect(x - length / 2, row, 0.0, length, rng.uniform(1.75, 1.9))
        x -= length + rng.uniform(0.6, 1.5)
    x = g1 + rng.uniform(0.3, 0.8)
    while x < _HALF:
        length = rng.uniform(4.2, 4.8)
        m.rect(x + length / 2, row, 0.0, length, rng.uniform(1.75, 1.9))
        x += length + rng.uniform(0.6, 1.5)
    # the parked cars' edges: the gap really is g1 - g0 long between the two nearest cars
    goal = _centre_to_axle(v, 0.5 * (g0 + g1), row, 0.0)
    return m, goal


def _bays(rng: np.random.Generator, v: Vehicle, angle_range: tuple[float, float], backward: bool) -> tuple[_Map, Pose]:
    m = _Map()
    side = 1 if rng.random() < 0.5 else -1
    aisle = rng.uniform(5.5, 7.0)
    width = rng.uniform(2.5, 2.9)
    depth = rng.uniform(5.0, 5.5)
    angle = rng.uniform(*angle_range)  # bay axis against the aisle direction (+x), measured into the bay
    near = side * 1.3  # aisle edge on the bay side, the car drives 1.3 m from it
    far = near - side * aisle
    m.box(-_HALF, _HALF, far, -side * _HALF)  # opposite wall / parked row
    sa, ca = math.sin(angle), math.cos(angle)
    pitch = width / sa  # spacing of the bays along the aisle
    target = rng.uniform(5.0, 10.0)
    k_target = int(round(target / pitch))
    inward = side * angle  # direction from the aisle into the bay
    axis = (math.cos(inward), math.sin(inward))
    # back wall behind the bays
    m.box(-_HALF, _HALF, near + side * (depth * sa + 0.4), side * _HALF)
    for k in range(-12, 16):
        if k == k_target:
            continue
        # bay centre: on the aisle edge at k * pitch, then half the depth into the bay
        bx = k * pitch + axis[0] * depth / 2
        by = near + axis[1] * depth / 2
        if rng.random() < 0.8:
            _car(m, rng, bx, by, inward)
    cx = k_target * pitch + axis[0] * (depth / 2 + 0.1)
    cy = near + axis[1] * (depth / 2 + 0.1)
    heading = inward + math.pi if backward else inward
    heading = math.atan2(math.sin(heading), math.cos(heading))
    return m, _centre_to_axle(v, cx, cy, heading)


def _turn(rng: np.random.Generator, v: Vehicle, widths: tuple[float, float]) -> tuple[_Map, Pose]:
    m = _Map()
    w = rng.uniform(*widths)
    right = -w / 4 - rng.uniform(-0.2, 0.2)
    m.box(-_HALF, _HALF, right, -_HALF)
    m.box(-_HALF, _HALF, right + w, _HALF)
    goal_y = right + 0.75 * w
    # ahead of the start, so that the goal's footprint (its front towards -x) stays in the network's window
    return m, Pose(rng.uniform(4.0, 8.0), goal_y, math.pi - 1e-9)


def _dead_end(rng: np.random.Generator, v: Vehicle) -> tuple[_Map, Pose]:
    m = _Map()
    w = rng.uniform(6.5, 8.5)
    right = -w / 4 - rng.uniform(-0.2, 0.2)
    end = v.front + rng.uniform(3.0, 5.0)
    m.box(-_HALF, _HALF, right, -_HALF)
    m.box(-_HALF, _HALF, right + w, _HALF)
    m.box(end, _HALF, -_HALF, _HALF)  # the end wall and beyond
    return m, Pose(rng.uniform(2.5, end - v.rear - 0.5), right + 0.75 * w, math.pi - 1e-9)


def draw(rng: np.random.Generator, family: str, vehicle: Vehicle) -> tuple[OccupancyGrid, Pose, Pose]:
    """One map, start and goal of ``family`` (not yet checked for solvability)."""
    if family == "parallel_left":
        m, goal = _parallel(rng, vehicle, 1)
    elif family == "parallel_right":
        m, goal = _parallel(rng, vehicle, -1)
    elif family == "bay_backward":
        m, goal = _bays(rng, vehicle, (math.pi / 2, math.pi / 2), True)
    elif family == "bay_forward":
        m, goal = _bays(rng, vehicle, (math.pi / 2, math.pi / 2), False)
    elif family == "angled_backward":
        m, goal = _bays(rng, vehicle, (math.pi / 4, math.pi / 3), True)
    elif family == "angled_forward":
        m, goal = _bays(rng, vehicle, (math.pi / 4, math.pi / 3), False)
    elif family == "three_point":
        m, goal = _turn(rng, vehicle, (7.0, 9.5))
    elif family == "five_point":
        m, goal = _turn(rng, vehicle, (6.4, 7.0))
    elif family == "dead_end":
        m, goal = _dead_end(rng, vehicle)
    else:
        raise InputError(f"unknown parking family {family!r}; choose from {', '.join(PARKING_FAMILIES)}")
    return m.grid(), Pose(0.0, 0.0, 0.0), goal


def parking_scenario(seed: int, index: int, vehicle: Vehicle | None = None) -> Scenario:
    """Scenario ``index`` of the parking split drawn from ``seed`` (deterministic): family
    ``PARKING_FAMILIES[index % 9]``, redrawn until the reversing search solves it."""
    from ..search import SearchConfig
    from ..search.reverse import ReverseSearchConfig, search_maneuver

    cfg = ReverseSearchConfig(lattice=SearchConfig(**REFERENCE_LATTICE), max_expansions=REFERENCE_EXPANSIONS,
                              shortcut=False)
    vehicle = Vehicle() if vehicle is None else vehicle
    family = PARKING_FAMILIES[index % len(PARKING_FAMILIES)]
    for attempt in range(_MAX_TRIES):
        rng = np.random.default_rng([seed, index, attempt])
        grid, start, goal = draw(rng, family, vehicle)
        try:
            res = search_maneuver(grid, start, goal, vehicle, _REFERENCE_CPU_MS, cfg)
        except PoseError:
            continue
        if res.found:
            return Scenario(grid, start, goal, res.poses, family)
    raise InputError(f"parking scenario {seed}:{index} ({family}): no solvable draw in {_MAX_TRIES} tries")


@dataclass(frozen=True)
class ParkingScenario:
    """Scenario ``index`` of the parking split of ``seed``, generated when a worker needs it."""

    seed: int
    index: int

    @property
    def label(self) -> str:
        return f"parking:{self.seed}:{self.index}"

    def category_hint(self) -> str:
        return PARKING_FAMILIES[self.index % len(PARKING_FAMILIES)]

    def load(self) -> Scenario:
        return parking_scenario(self.seed, self.index)
