"""Hand-made problems for the fallback search (tests and ``benchmarks/bench_search.py``).

Walls are drawn with ``OccupancyGrid.with_box`` (every cell the box overlaps is occupied) with edges on
cell boundaries, so an opening's free width is exactly what is asked, rounded down to whole cells.
"""

from __future__ import annotations

import math

import numpy as np

from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid

VEHICLE = Vehicle()


def _snap_down(value: float, res: float) -> float:
    return math.floor(value / res + 1e-9) * res


def narrow_opening(gap_per_side: float = 0.2, resolution: float = 0.1, wall_x: float = 14.0,
                   wall_thickness: float = 0.4, opening_y: float = 10.0) -> tuple[OccupancyGrid, Pose, Pose]:
    """A 32 m x 24 m map with a wall across it and one opening of ``width + 2 gap_per_side`` (rounded down
    to whole cells); the start lies before the wall, off the opening's axis, the goal behind it."""
    res = resolution
    occ = np.zeros((int(round(24.0 / res)), int(round(32.0 / res))), dtype=bool)
    grid = OccupancyGrid(occ, res, (0.0, 0.0))
    width = _snap_down(VEHICLE.width + 2.0 * gap_per_side, res)
    lo = _snap_down(opening_y, res)
    hi = lo + width
    x1 = wall_x + _snap_down(wall_thickness, res)
    grid = grid.with_box(wall_x, x1, -1.0, lo).with_box(wall_x, x1, hi, 25.0)
    return grid, Pose(3.0, 6.0, 0.4, 0.0), Pose(26.0, 15.0, 0.3)


def walled_off(gap: float = 0.0, resolution: float = 0.1) -> tuple[OccupancyGrid, Pose, Pose]:
    """The goal inside a closed room (``gap = 0``) or one whose only door is ``gap`` metres wide."""
    res = resolution
    occ = np.zeros((int(round(24.0 / res)), int(round(32.0 / res))), dtype=bool)
    grid = OccupancyGrid(occ, res, (0.0, 0.0))
    t = 0.4
    grid = (grid.with_box(16.0, 30.0, 6.0, 6.0 + t).with_box(16.0, 30.0, 18.0 - t, 18.0)
            .with_box(30.0 - t, 30.0, 6.0, 18.0).with_box(16.0, 16.0 + t, 6.0, 11.0))
    door = _snap_down(gap, res)
    grid = grid.with_box(16.0, 16.0 + t, 11.0 + door, 18.0) if door > 0 else grid.with_box(16.0, 16.0 + t, 10.0, 18.0)
    return grid, Pose(3.0, 12.0, 0.0, 0.0), Pose(24.0, 12.0, 0.0)


def rotated_world(resolution: float = 0.05, heading_deg: float = 37.0) -> tuple[OccupancyGrid, Pose, Pose]:
    """A 40 m x 40 m world at ``resolution`` with boxes between a start heading ``heading_deg`` and a goal
    about 16 m ahead of it (world-aligned cells, any start heading)."""
    res = resolution
    occ = np.zeros((int(round(40.0 / res)), int(round(40.0 / res))), dtype=bool)
    grid = OccupancyGrid(occ, res, (-5.0, -7.0))
    th = math.radians(heading_deg)
    start = Pose(3.0, 2.0, th, 0.05)
    fwd, left = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    for along, side, half in ((6.5, 1.8, 1.0), (10.5, -2.8, 1.0), (13.0, 5.0, 1.0), (4.0, -4.5, 1.0)):
        c = np.array([start.x, start.y]) + along * fwd + side * left
        grid = grid.with_box(c[0] - half, c[0] + half, c[1] - half, c[1] + half)
    g = np.array([start.x, start.y]) + 16.0 * fwd + 1.5 * left
    return grid, start, Pose(float(g[0]), float(g[1]), th + 0.2)
