"""Pictures of scenarios: the map, the reference path and its footprint drawn at intervals."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..footprint import Vehicle
from .scenario import Scenario


def draw_scenario(ax: Any, scenario: Scenario, vehicle: Vehicle | None = None, footprint_every: float = 2.0,
                  title: str | None = None) -> None:
    """Draw one scenario on a matplotlib axis (x forward up, y to the left, as a driver sees it)."""
    from matplotlib.patches import Polygon

    vehicle = vehicle or Vehicle()
    g = scenario.grid
    xmin, xmax, ymin, ymax = g.extent
    # rotate so x (forward) points up and y (left) points left: image rows = -x, columns = -y
    img = np.asarray(g.occupied).T[::-1, ::-1]
    ax.imshow(img, cmap="Greys", vmin=0, vmax=1.6, extent=(ymax, ymin, xmin, xmax), interpolation="nearest")
    ref = scenario.reference
    if ref is not None:
        seg = np.hypot(np.diff(ref[:, 0]), np.diff(ref[:, 1]))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        marks = np.unique(np.concatenate([np.searchsorted(s, np.arange(0.0, s[-1], footprint_every)), [len(s) - 1]]))
        for k in marks:
            corners = vehicle.corners(ref[k])
            ax.add_patch(Polygon(corners[:, ::-1], closed=True, fill=False, lw=0.6, ec="tab:blue", alpha=0.8))
        ax.plot(ref[:, 1], ref[:, 0], color="tab:red", lw=1.0)
    for pose, colour in ((scenario.start, "tab:green"), (scenario.goal, "tab:orange")):
        corners = vehicle.corners(pose.as_array())
        ax.add_patch(Polygon(corners[:, ::-1], closed=True, fill=False, lw=1.2, ec=colour))
    ax.set_xlim(ymax, ymin)
    ax.set_ylim(xmin, xmax)
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=7)


def scenario_sheet(scenarios: Sequence[Scenario], path: str | Path, columns: int, titles: Sequence[str] | None = None,
                   dpi: int = 80, cell_inches: float = 2.2) -> Path:
    """Write a PNG grid of scenarios (``columns`` per row), e.g. one row per category."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = max(1, -(-len(scenarios) // columns))
    fig, axes = plt.subplots(rows, columns, figsize=(columns * cell_inches, rows * cell_inches), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k < len(scenarios):
            draw_scenario(ax, scenarios[k], title=titles[k] if titles else scenarios[k].category)
        else:
            ax.axis("off")
    fig.tight_layout(pad=0.3)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
