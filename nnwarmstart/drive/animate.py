"""Pictures of a drive: ``route.png`` (the map, the route, the driven path) and ``drive.gif`` (the map, the
route, the plan being tracked and the car, frame by frame; matplotlib and pillow, frames subsampled so that
the file stays small)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..footprint import Vehicle
from ..grid import OccupancyGrid
from .simulate import DriveResult


def _map_axes(ax, grid: OccupancyGrid, result: DriveResult, margin: float = 15.0) -> None:
    xmin, xmax, ymin, ymax = grid.extent
    ax.imshow(np.where(grid.occupied, 0.15, 1.0), origin="lower", cmap="gray", vmin=0, vmax=1,
              extent=(xmin, xmax, ymin, ymax), interpolation="nearest")
    pts = np.concatenate([result.route.points, result.trajectory[:, 1:3]])
    ax.set_xlim(max(pts[:, 0].min() - margin, xmin), min(pts[:, 0].max() + margin, xmax))
    ax.set_ylim(max(pts[:, 1].min() - margin, ymin), min(pts[:, 1].max() + margin, ymax))
    ax.set_aspect("equal")
    ax.plot(*result.route.points.T, color="tab:green", lw=1.2, ls="--", label="route")


def route_png(result: DriveResult, grid: OccupancyGrid, path: str | Path, vehicle: Vehicle) -> Path:
    """The map with the route, the driven path and the start and goal footprints."""
    from ..plotting import save_figure, use_agg

    plt = use_agg()
    fig, ax = plt.subplots(figsize=(7, 7))
    _map_axes(ax, grid, result)
    ax.plot(*result.trajectory[:, 1:3].T, color="tab:red", lw=1.5, label="driven")
    for pose, colour in ((result.start, "tab:blue"), (result.goal, "tab:orange")):
        c = vehicle.corners(pose.as_array())
        ax.fill(c[:, 0], c[:, 1], color=colour, alpha=0.7)
    ax.set_title(f"route {result.route.length:.0f} m, {'reached' if result.reached else result.reason}")
    ax.legend(loc="upper right", fontsize=8)
    path = Path(path)
    save_figure(fig, path)
    return path


def drive_gif(result: DriveResult, grid: OccupancyGrid, path: str | Path, vehicle: Vehicle, frames: int = 80,
              fps: int = 10, view: float | None = 40.0, dpi: int = 60) -> Path:
    """An animation of the drive: ``frames`` evenly spaced moments (at most), each showing the map, the route,
    the plan being tracked then and the car's footprint; ``view`` [m]: side of a window that follows the car
    (None: the whole drive)."""
    from matplotlib import animation

    from ..plotting import use_agg

    plt = use_agg()
    traj = result.trajectory
    idx = np.unique(np.linspace(0, len(traj) - 1, min(frames, len(traj))).astype(int))
    plan_t = np.array([t for t, _ in result.plans]) if result.plans else np.zeros(0)
    fig, ax = plt.subplots(figsize=(5, 5))
    _map_axes(ax, grid, result)
    ax.plot(*traj[:, 1:3].T, color="tab:red", lw=0.8, alpha=0.4)
    plan_line, = ax.plot([], [], color="tab:blue", lw=1.6, label="plan")
    boxes = []
    for t_box, (x0, x1, y0, y1) in result.appear:  # obstacles that appear during the drive
        patch = ax.fill([x0, x1, x1, x0], [y0, y0, y1, y1], color="tab:purple", alpha=0.8)[0]
        patch.set_visible(False)
        boxes.append((t_box, patch))
    car = ax.fill([0, 0, 0, 0], [0, 0, 0, 0], color="tab:red", alpha=0.85)[0]
    ax.legend(loc="upper right", fontsize=7)
    title = ax.set_title("t = 000.0 s   v = 0.0 m/s", fontsize=9)
    fig.tight_layout()

    def draw(k: int):
        row = traj[k]
        c = vehicle.corners(row[1:4])
        car.set_xy(c)
        if plan_t.size:
            j = int(np.searchsorted(plan_t, row[0], side="right")) - 1
            if j >= 0:
                plan_line.set_data(*result.plans[j][1][:, :2].T)
        if view is not None:
            ax.set_xlim(row[1] - view / 2, row[1] + view / 2)
            ax.set_ylim(row[2] - view / 2, row[2] + view / 2)
        for t_box, patch in boxes:
            patch.set_visible(row[0] >= t_box)
        title.set_text(f"t = {row[0]:5.1f} s   v = {row[4]:.1f} m/s")
        return car, plan_line, title

    anim = animation.FuncAnimation(fig, draw, frames=list(idx), blit=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(str(path), writer=animation.PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return path
