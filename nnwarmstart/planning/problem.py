"""Input checks: ``(grid, start, goal)`` -> a :class:`Problem`, the one thing every later stage reads.

Two frames of work (docs/design.md §11): the network sees the start's 25.6 m window, resampled
conservatively (``local``); everything that decides feasibility (refinement, its verification, the
search, ``check=True``) works on the caller's own cells under that window (``crop``: same frame, same
resolution, nothing rotated; grown past the window where the goal's footprint sticks out of it), so
nothing downstream scans the caller's whole map.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bspline import local_goal
from ..collision import CONTACT_TOLERANCE, rectangle_collides
from ..errors import GoalError, GoalOutOfReachError, InputError, PoseError
from ..footprint import Vehicle
from ..geometry import Pose, as_pose
from ..grid import LOCAL_EXTENT, OccupancyGrid, footprint_in_window, is_local_window
from ..raster import window_crop
from .options import PlannerOptions


#: How far [m] the crop of the user's cells reaches beyond a goal footprint that leaves the network's window:
#: a minimum turning radius of the paper's car (1 / kappa_max = 4.4 m), room for the path's final turn into
#: the goal and for the refiner's field around it.
GOAL_CROP_MARGIN = 4.5


@dataclass(frozen=True, eq=False)
class Problem:
    """One checked planning problem, in the caller's frame unless said otherwise.

    ``grid``: the caller's map (``None`` in a worker process, which needs only the crop); ``start``,
    ``goal``: the poses; ``local``: the network's window around the start (start frame; ``None`` in a
    worker); ``goal_local``: the goal in the start's frame; ``crop``: the caller's cells under the
    window, grown past it to cover a goal footprint that sticks out; ``prepare_ms``: CPU time [ms] of the checks and the window (the budget's clock).
    """

    grid: OccupancyGrid | None
    start: Pose
    goal: Pose
    local: OccupancyGrid | None
    goal_local: Pose
    crop: OccupancyGrid
    prepare_ms: float

    def for_worker(self) -> "Problem":
        """What a worker process needs: the poses and the crop, neither the whole grid nor the window."""
        return dataclasses.replace(self, grid=None, local=None)


def prepare(grid: Any, start: Any, goal: Any, vehicle: Vehicle, options: PlannerOptions) -> Problem:
    """Check ``(grid, start, goal)`` and build the window and the crop; bad input raises a typed
    :mod:`nnwarmstart.errors` error (off the map, too close, end footprints in collision when
    ``options.check_endpoints``; a goal pose outside the network's window raises
    :class:`~nnwarmstart.errors.GoalOutOfReachError`). A goal whose pose is inside the window but whose
    footprint leaves it is planned: the crop then grows past the window to cover it."""
    t0 = time.thread_time()
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    start = as_pose(start, "start")
    goal = as_pose(goal, "goal")
    for name, pose in (("start", start), ("goal", goal)):
        if not grid.contains_point(pose.x, pose.y):
            xmin, xmax, ymin, ymax = grid.extent
            raise PoseError(f"{name} ({pose.x:.2f}, {pose.y:.2f}) is off the map "
                            f"[{xmin:.2f}, {xmax:.2f}] x [{ymin:.2f}, {ymax:.2f}]")
    g = local_goal(start, goal)
    dist = math.hypot(g.x, g.y)
    if dist < options.min_goal_distance:
        raise GoalError(f"goal is {dist:.2f} m from the start; at least {options.min_goal_distance} m is needed")
    x0, x1, y0, y1 = LOCAL_EXTENT
    if not (x0 <= g.x <= x1 and y0 <= g.y <= y1):
        raise GoalOutOfReachError(f"goal pose ({g.x:.2f}, {g.y:.2f}) in the start's frame lies outside the network's "
                                  f"local window (x in [{x0}, {x1}] m, y in [{y0}, {y1}] m): the network cannot "
                                  f"plan to it; give a goal within the window (an intermediate goal on the way)")
    # the user's cells under the window, grown past it (by GOAL_CROP_MARGIN) where the goal's footprint sticks
    # out: the refinement, its verification and the search work on these cells, the network on its window.
    # Both end footprints lie inside the crop (the start's within 1.4 m behind and 12.8 m beside the start),
    # so checks on the crop are checks on ``grid``, and nothing here scans the whole map
    goal_corners = vehicle.corners(np.array([goal.x, goal.y, goal.theta]))
    if footprint_in_window(vehicle.corners(np.array([g.x, g.y, g.theta]))):
        crop = window_crop(grid, start)
    else:
        crop = window_crop(grid, start, goal_corners, GOAL_CROP_MARGIN)
    at_origin = start.x == 0.0 and start.y == 0.0 and start.theta == 0.0
    local = grid if at_origin and is_local_window(grid) else grid.local(start)
    if options.check_endpoints:
        for name, pose, here in (("start", start, (0.0, 0.0, 0.0)), ("goal", goal, (g.x, g.y, g.theta))):
            # the window is conservative (its occupied cells cover the user's, off-map included): a footprint
            # clear of them, grown by a further CONTACT_TOLERANCE (far beyond the window's 1e-9-cell rounding
            # band), is clear on the user's cells; the exact test on the crop only for the others (on a
            # 0.05 m map it costs about 0.4 ms a footprint, and about 19 in 20 end poses are certified here)
            if local is not crop and not rectangle_collides(local, vehicle.corners(np.array(here)),
                                                             2.0 * CONTACT_TOLERANCE):
                continue
            corners = goal_corners if name == "goal" else vehicle.corners(np.array([pose.x, pose.y, pose.theta]))
            if crop.rectangle_collides(corners):
                where = "leaves the map" if not grid.contains(corners).all() else "is in collision with an obstacle"
                raise PoseError(f"{name} footprint {where}")
    return Problem(grid, start, goal, local, g, crop, (time.thread_time() - t0) * 1e3)
