"""Matplotlib drawing of maps, paths and footprints, shared by every picture the project makes.

``driver_view=True`` draws a start-frame local window as a driver sees it (x forward pointing up,
y to the left); otherwise maps are drawn in their own frame (x right, y up).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .footprint import Vehicle
from .geometry import Pose
from .grid import OccupancyGrid


def use_agg() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (no screen needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _view(points: np.ndarray, driver_view: bool) -> np.ndarray:
    return points[..., ::-1] if driver_view else points


def draw_grid(ax: Any, grid: OccupancyGrid, driver_view: bool = False) -> None:
    """Occupied cells in grey on white, limits set to the map."""
    xmin, xmax, ymin, ymax = grid.extent
    occ = np.asarray(grid.occupied, dtype=float)
    if driver_view:
        ax.imshow(occ.T[::-1, ::-1], cmap="Greys", vmin=0, vmax=1.6, extent=(ymax, ymin, xmin, xmax),
                  interpolation="nearest")
        ax.set_xlim(ymax, ymin)
        ax.set_ylim(xmin, xmax)
    else:
        ax.imshow(occ, cmap="Greys", vmin=0, vmax=1.6, origin="lower", extent=(xmin, xmax, ymin, ymax),
                  interpolation="nearest")
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")


def draw_footprint(ax: Any, pose: Any, vehicle: Vehicle, colour: str, lw: float = 0.8, alpha: float = 1.0,
                   driver_view: bool = False) -> None:
    """The footprint rectangle at one pose (a :class:`Pose` or ``(x, y, theta, ...)``)."""
    from matplotlib.patches import Polygon

    p = pose.as_array() if isinstance(pose, Pose) else np.asarray(pose, dtype=float)
    corners = _view(vehicle.corners(p[:3]), driver_view)
    ax.add_patch(Polygon(corners, closed=True, fill=False, lw=lw, ec=colour, alpha=alpha))


def draw_path(ax: Any, poses: np.ndarray, vehicle: Vehicle, colour: str, label: str | None = None,
              footprint_every: float | None = 2.0, driver_view: bool = False, lw: float = 1.2,
              footprint_colour: str | None = None) -> None:
    """A path given as poses (M, >=3): its line and, every ``footprint_every`` metres, the footprint
    (in ``footprint_colour``, default the line's)."""
    poses = np.asarray(poses, dtype=float)
    xy = _view(poses[:, :2], driver_view)
    ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=lw, label=label)
    if footprint_every:
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
        marks = np.unique(np.r_[np.searchsorted(s, np.arange(0.0, s[-1], footprint_every)), len(s) - 1])
        for k in marks:
            draw_footprint(ax, poses[k], vehicle, footprint_colour or colour, lw=0.5, alpha=0.7, driver_view=driver_view)


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Save and close ``fig``, creating the folder."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path
