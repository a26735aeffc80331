"""The :class:`Scenario` record shared by the generator, the datasets, training and the evaluator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, ShapeError, as_float_array
from ..geometry import Pose
from ..grid import OccupancyGrid

#: The six original maneuver categories (the default mix of the generator and of the train/val/test splits),
#: in the order that defines their indices.
CATEGORIES: tuple[str, ...] = ("curved_road", "intersection", "narrow_passage", "parking", "lane_change", "open_area")
#: The families of maneuvers at the vehicle's limits (:mod:`nnwarmstart.scenarios.families`).
FAMILIES: tuple[str, ...] = ("u_turn", "side_street", "bay_entry", "chicane")
#: Suffix of a category's tight variant (``u_turn_tight``): same path, obstacles hugging it all along.
TIGHT_SUFFIX = "_tight"
#: The tight variants of the six categories and the four families.
TIGHT_CATEGORIES: tuple[str, ...] = tuple(c + TIGHT_SUFFIX for c in CATEGORIES + FAMILIES)
#: Problems on city street maps (:mod:`nnwarmstart.scenarios.city_split`): the category a mix names, and the
#: names a drawn problem carries (a clean map, a map with sensor noise).
CITY = "city"
CITY_CATEGORIES: tuple[str, ...] = ("city", "city_noisy")
#: Generic families that only broaden a training mix (:mod:`nnwarmstart.scenarios.generic`): never held out.
GENERIC: tuple[str, ...] = ("random_path",)
#: Every category the generator can draw (``city`` draws ``city`` or ``city_noisy``).
ALL_CATEGORIES: tuple[str, ...] = CATEGORIES + FAMILIES + TIGHT_CATEGORIES + (CITY,) + GENERIC
#: The category names with an index, which dataset shards store (the six originals, the paper's data,
#: ``custom``, the default of user files, then the families, the tight variants, city and the generic
#: families, appended so that older shards keep their indices). A user's own scenario may carry any other name.
CATEGORY_NAMES: tuple[str, ...] = (CATEGORIES + ("paper", "custom") + FAMILIES + TIGHT_CATEGORIES + CITY_CATEGORIES
                                   + GENERIC)
#: Number of poses of a stored reference path (evenly spaced in arc length).
REFERENCE_POSES = 64


def category_index(name: str) -> int:
    """Index of a category name in :data:`CATEGORY_NAMES`."""
    try:
        return CATEGORY_NAMES.index(name)
    except ValueError:
        raise InputError(f"unknown category {name!r}; known: {', '.join(CATEGORY_NAMES)}") from None


@dataclass(frozen=True, eq=False)
class Scenario:
    """One planning problem; grid, poses and reference share one frame.

    ``grid``: in the window frame the local window (128 x 128 cells of 0.2 m, car at the origin
    heading +x); in a world frame any map (a generated world map, a user's file);
    ``start``: the start pose with the start curvature ``kappa`` [1/m] (the origin with heading 0 in
    the window frame);
    ``goal``: the goal pose [m, rad] (its ``kappa`` is the reference's end curvature, unconstrained);
    ``reference``: (R, 4) poses x, y, theta, kappa along a feasible forward path from start to goal
    (evenly spaced in arc length), or (R, 5) with a direction column (+1 forward, -1 reverse) for a
    maneuver with reversing (the ``parking`` split), or ``None`` for a user problem without one;
    ``category``: a non-empty name, one of :data:`CATEGORY_NAMES` for generated data, free-form in
    user files (only :attr:`category_index`, which dataset shards need, requires a known name).
    """

    grid: OccupancyGrid
    start: Pose
    goal: Pose
    reference: np.ndarray | None
    category: str

    def __post_init__(self) -> None:
        if not isinstance(self.grid, OccupancyGrid):
            raise InputError(f"grid must be an OccupancyGrid, got {type(self.grid).__name__}")
        if not isinstance(self.start, Pose) or not isinstance(self.goal, Pose):
            raise InputError("start and goal must be Pose objects")
        if self.reference is not None:
            ref = as_float_array(self.reference, "reference", shape=None)
            if ref.ndim != 2 or ref.shape[1] not in (4, 5) or ref.shape[0] < 2:
                raise ShapeError(f"reference must have shape (R >= 2, 4 or 5), got {ref.shape}")
            ref = np.array(ref, copy=True)
            ref.setflags(write=False)
            object.__setattr__(self, "reference", ref)
        if not isinstance(self.category, str) or not self.category.strip():
            raise InputError(f"category must be a non-empty string, got {self.category!r}")

    @property
    def category_index(self) -> int:
        return category_index(self.category)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        same_ref = (self.reference is None and other.reference is None) or (
            self.reference is not None and other.reference is not None
            and np.array_equal(self.reference, other.reference))
        return (np.array_equal(self.grid.occupied, other.grid.occupied)
                and self.grid.resolution == other.grid.resolution and self.grid.origin == other.grid.origin
                and self.start == other.start and self.goal == other.goal and same_ref
                and self.category == other.category)

    __hash__ = None  # type: ignore[assignment]
