"""Pictures of an evaluation: accuracy against time, time histograms, and example plans."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import to_world
from nnwarmstart.grid import LOCAL_EXTENT
from nnwarmstart.plotting import draw_footprint, draw_grid, draw_path, save_figure, use_agg
from nnwarmstart.scenarios import Scenario

COLOURS = {"network": "tab:blue", "refined": "tab:red", "planner": "tab:orange", "refined-naive": "tab:purple", "reference": "tab:gray",
           "bitstar-dubins": "tab:green", "rrtstar-dubins": "tab:olive", "rrtconnect-dubins": "tab:cyan"}


def colour(name: str) -> str:
    return COLOURS.get(name, "black")


def accuracy_vs_time(summary: dict[str, Any], path: str | Path) -> Path:
    """Scatter of accuracy [%] against median time [ms] (log scale) per method, p95 as a bar."""
    plt = use_agg()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, m in summary["methods"].items():
        t = m["time_ms"]
        if not np.isfinite(t["median"]) or t["median"] <= 0:
            continue
        acc = 100 * m["accuracy"]
        ax.errorbar([t["median"]], [acc], xerr=[[0], [max(t["p95"] - t["median"], 0)]], fmt="o",
                    color=colour(name), capsize=3)
        ax.annotate(name, (t["median"], acc), textcoords="offset points", xytext=(6, 4), fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("median time per plan [ms] (bar: p95)")
    ax.set_ylabel("accuracy [%]")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def time_histograms(rows: Sequence[dict[str, Any]], names: Sequence[str], path: str | Path) -> Path:
    """One histogram of wall time per method (log-spaced bins)."""
    plt = use_agg()
    timed = [n for n in names if any(r["method"] == n and r["time_ms"] > 0 for r in rows)]
    fig, axes = plt.subplots(len(timed) or 1, 1, figsize=(6, 1.6 * max(len(timed), 1)), squeeze=False)
    for ax, name in zip(axes[:, 0], timed):
        t = np.array([r["time_ms"] for r in rows if r["method"] == name and r["time_ms"] > 0])
        bins = np.logspace(np.log10(max(t.min(), 1e-2)), np.log10(t.max() * 1.01 + 1e-9), 40)
        ax.hist(t, bins=bins, color=colour(name))
        ax.set_xscale("log")
        ax.set_ylabel(name, fontsize=8)
    axes[-1, 0].set_xlabel("time per plan [ms]")
    fig.tight_layout()
    return save_figure(fig, path)


def example_sheet(scenarios: Sequence[Scenario], plans: Sequence[dict[str, Any]], path: str | Path,
                  vehicle: Vehicle | None = None, columns: int = 3) -> Path:
    """Scenarios with each method's path (and footprints every 3 m): a start-frame window as a driver
    sees it, any other map (a world frame, a user's file) in its own frame, zoomed to the start's
    local window.

    ``plans[k]`` maps method name -> (poses (M, >=3) or None, feasible: bool) for ``scenarios[k]``.
    """
    plt = use_agg()
    vehicle = Vehicle() if vehicle is None else vehicle
    rows = max(1, -(-len(scenarios) // columns))
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 3.4 * rows), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= len(scenarios):
            ax.axis("off")
            continue
        sc = scenarios[k]
        driver = sc.start.x == 0.0 and sc.start.y == 0.0 and sc.start.theta == 0.0
        draw_grid(ax, sc.grid, driver_view=driver)
        for name, (poses, ok) in plans[k].items():
            if poses is None:
                continue
            draw_path(ax, poses, vehicle, colour(name), f"{name} {'ok' if ok else 'x'}", footprint_every=3.0,
                      driver_view=driver, lw=1.0)
        draw_footprint(ax, sc.goal, vehicle, "tab:orange", lw=1.2, driver_view=driver)
        if not driver:
            x0, x1, y0, y1 = LOCAL_EXTENT
            window = to_world(np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]]), sc.start)
            ax.set_xlim(window[:, 0].min(), window[:, 0].max())
            ax.set_ylim(window[:, 1].min(), window[:, 1].max())
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(sc.category, fontsize=8)
        ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout(pad=0.3)
    return save_figure(fig, path, dpi=90)
