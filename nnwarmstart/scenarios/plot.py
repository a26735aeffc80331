"""Pictures of scenarios: the map, the reference path and its footprint drawn at intervals."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence


from ..footprint import Vehicle
from ..plotting import draw_footprint, draw_grid, draw_path, use_agg
from .scenario import Scenario


def draw_scenario(ax: Any, scenario: Scenario, vehicle: Vehicle | None = None, footprint_every: float = 2.0,
                  title: str | None = None) -> None:
    """Draw one scenario on a matplotlib axis (x forward up, y to the left, as a driver sees it)."""
    vehicle = vehicle or Vehicle()
    draw_grid(ax, scenario.grid, driver_view=True)
    if scenario.reference is not None:
        draw_path(ax, scenario.reference, vehicle, "tab:red", footprint_every=footprint_every, driver_view=True,
                  lw=1.0, footprint_colour="tab:blue")
    for pose, colour in ((scenario.start, "tab:green"), (scenario.goal, "tab:orange")):
        draw_footprint(ax, pose, vehicle, colour, lw=1.2, driver_view=True)
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=7)


def scenario_sheet(scenarios: Sequence[Scenario], path: str | Path, columns: int, titles: Sequence[str] | None = None,
                   dpi: int = 80, cell_inches: float = 2.2) -> Path:
    """Write a PNG grid of scenarios (``columns`` per row), e.g. one row per category."""
    plt = use_agg()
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
