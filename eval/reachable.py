"""Reachable sets (the paper's Fig. 5): for a grid of goal positions and headings in the local window,
which goals the planner reaches with a feasible path, network-only and refined.

The network runs once over all goals in large batches on the start's window; judging (exact checker)
and refinement run on worker processes that inherit the compiled refiner, on the user's own grid when
one is given (``user_grid`` and the start pose ``frame`` in it: docs/design.md §11), else on the window.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from nnwarmstart.bspline import BSplinePath
from nnwarmstart.errors import InputError
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid

from .feasibility import check_feasible

METHODS = ("network", "refined")


@dataclass(frozen=True, eq=False)
class ReachableSet:
    """Result of a sweep in the start's frame: goal positions ``xs`` (nx,), ``ys`` (ny,) [m], headings
    ``thetas`` (nh,) [rad]; ``valid`` (ny, nx, nh): goal admissible (ahead, far enough, footprint free);
    ``feasible[method]`` (ny, nx, nh): a feasible path was found; ``seconds[method]``: wall time."""

    grid: OccupancyGrid
    kappa0: float
    xs: np.ndarray
    ys: np.ndarray
    thetas: np.ndarray
    valid: np.ndarray
    feasible: dict[str, np.ndarray]
    seconds: dict[str, float]

    def share(self, method: str) -> np.ndarray:
        """(ny, nx) share of headings reached per goal position (NaN where no heading is admissible)."""
        f = self.feasible[method].sum(-1).astype(float)
        out = f / len(self.thetas)
        out[~self.valid.any(-1)] = np.nan
        return out


def goal_grid(grid: OccupancyGrid, stride: int, headings: int, min_distance: float, vehicle: Any
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Goal positions at every ``stride``-th cell centre, ``headings`` evenly spaced in [-pi, pi), and
    which (position, heading) pairs are admissible goals."""
    if stride < 1 or headings < 1:
        raise InputError(f"stride and headings must be >= 1, got {stride}, {headings}")
    i = np.arange(stride // 2, grid.height, stride)
    j = np.arange(stride // 2, grid.width, stride)
    xs = grid.cell_centres(np.zeros_like(j), j)[:, 0]
    ys = grid.cell_centres(i, np.zeros_like(i))[:, 1]
    thetas = -math.pi + 2 * math.pi * np.arange(headings) / headings
    valid = np.zeros((len(ys), len(xs), headings), bool)
    for a, y in enumerate(ys):
        for b, x in enumerate(xs):
            if x <= 0.0 or math.hypot(x, y) < min_distance or grid.occupied_at([[x, y]])[0]:
                continue
            for c, th in enumerate(thetas):
                valid[a, b, c] = not grid.rectangle_collides(vehicle.corners(np.array([x, y, th])))
    return xs, ys, thetas, valid


_STATE: dict[str, Any] = {}


def _work(job: tuple[int, BSplinePath, bool]) -> tuple[int, bool, bool]:
    k, seed, refine = job
    return _work_goal((k, seed, refine, _STATE["goals"][k]))


def _init_actor(vehicle: Any, config: Any, grid: OccupancyGrid, start: Pose, frame: Pose | None) -> None:
    """A Ray actor's state: its own compiled refiner, built once, and the map (and the start's frame on it)."""
    from types import SimpleNamespace

    from optimizer import Refiner

    _STATE.update(planner=SimpleNamespace(vehicle=vehicle, refiner=Refiner(vehicle, config)), grid=grid, start=start,
                  frame=frame)


def _work_goal(job: tuple[int, BSplinePath, bool, Pose]) -> tuple[int, bool, bool]:
    k, seed, refine, goal = job
    planner, grid, start = _STATE["planner"], _STATE["grid"], _STATE["start"]
    frame = _STATE.get("frame")
    if frame is not None:  # judge and refine in the user's frame, on the user's cells
        seed, goal = seed.transformed(frame), goal.to_world(frame)
    net_ok = check_feasible(seed, grid, planner.vehicle, start, goal).ok
    ref_ok = False
    if refine:
        res = planner.refiner.refine(grid, start, goal, seed)
        ref_ok = res.solved and check_feasible(res.path, grid, planner.vehicle, start, goal).ok
    return k, net_ok, ref_ok


def reachable_set(planner: Any, grid: OccupancyGrid, kappa0: float = 0.0, stride: int = 4, headings: int = 46,
                  methods: Sequence[str] = METHODS, workers: int = 2, batch: int = 1024,
                  progress: bool = True, user_grid: OccupancyGrid | None = None,
                  frame: Pose | None = None, ray_actors: int | None = None) -> ReachableSet:
    """Sweep goals over ``grid`` (a local window, start at the origin with curvature ``kappa0``).

    With ``user_grid`` (the map the window was resampled from) and ``frame`` (the start's pose on it), the
    paths are refined and judged on the user's cells, in its frame; the results stay indexed by the
    window's goals. ``ray_actors``: judge and refine on that many Ray actors (each with its own compiled
    refiner; needs a session, :func:`nnwarmstart.distributed.ray_session`) instead of ``workers`` processes."""
    import torch
    from tqdm import tqdm

    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise InputError(f"methods must be among {', '.join(METHODS)}, got {list(methods)}")
    start = Pose(0.0, 0.0, 0.0, kappa0)
    xs, ys, thetas, valid = goal_grid(grid, stride, headings, planner.options.min_goal_distance, planner.vehicle)
    idx = np.argwhere(valid)
    goals = [Pose(xs[b], ys[a], thetas[c]) for a, b, c in idx]
    t0 = time.perf_counter()
    ctrl: list[BSplinePath] = []
    occ = torch.from_numpy(grid.occupied.astype(np.uint8))
    sdf = torch.from_numpy(np.asarray(grid.sdf, dtype=np.float32))
    for lo in range(0, len(goals), batch):
        hi = min(lo + batch, len(goals))
        g = torch.tensor([[p.x, p.y, p.theta] for p in goals[lo:hi]], dtype=torch.float32)
        b = {"occupied": occ.expand(hi - lo, -1, -1), "goal": g, "kappa0": torch.full((hi - lo,), float(kappa0)),
             "sdf": sdf.expand(hi - lo, -1, -1)}
        ctrl.extend(planner.network.paths(b))
    net_s = time.perf_counter() - t0
    refine = "refined" in methods
    _STATE.update(planner=planner, grid=grid, start=start, goals=goals, frame=None)
    if (user_grid is None) != (frame is None):
        raise InputError("user_grid and frame go together")
    if user_grid is not None:
        from nnwarmstart.raster import window_crop

        _STATE.update(grid=window_crop(user_grid, frame), start=Pose(frame.x, frame.y, frame.theta, kappa0), frame=frame)
    jobs = [(k, ctrl[k], refine) for k in range(len(goals))]
    got: list[tuple[int, bool, bool]] = []
    t1 = time.perf_counter()
    bar = tqdm(total=len(jobs), desc="reachable", unit="goal", disable=not progress)
    try:
        if ray_actors is not None:
            from nnwarmstart.distributed import actor_map

            init = (planner.vehicle, planner.refiner.config, _STATE["grid"], _STATE["start"], _STATE.get("frame"))
            got = actor_map(_work_goal, [(k, s, r, goals[k]) for k, s, r in jobs], ray_actors, _init_actor, init,
                            chunk=64, progress=lambda part: bar.update(len(part)))
        elif workers > 1:
            with multiprocessing.get_context("fork").Pool(workers) as pool:
                for r in pool.imap_unordered(_work, jobs, chunksize=64):
                    got.append(r)
                    bar.update()
        else:
            for job in jobs:
                got.append(_work(job))
                bar.update()
    finally:
        bar.close()
        _STATE.clear()
    work_s = time.perf_counter() - t1
    feasible = {m: np.zeros_like(valid) for m in methods}
    for k, net_ok, ref_ok in got:
        a, b, c = idx[k]
        if "network" in feasible:
            feasible["network"][a, b, c] = net_ok
        if refine:
            feasible["refined"][a, b, c] = ref_ok
    seconds = {"network_inference": net_s, "judge_and_refine": work_s}
    return ReachableSet(grid, float(kappa0), xs, ys, thetas, valid, feasible, seconds)


def plot_reachable(rs: ReachableSet, path: str | Path) -> Path:
    """Heatmaps (driver's view) of the share of headings reached, one panel per method."""
    from nnwarmstart.plotting import draw_grid, save_figure, use_agg

    plt = use_agg()
    methods = list(rs.feasible)
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 4.6), squeeze=False)
    dx = (rs.xs[1] - rs.xs[0]) if len(rs.xs) > 1 else rs.grid.resolution
    dy = (rs.ys[1] - rs.ys[0]) if len(rs.ys) > 1 else rs.grid.resolution
    for ax, m in zip(axes[0], methods):
        draw_grid(ax, rs.grid, driver_view=True)
        share = rs.share(m)
        extent = (rs.ys[-1] + dy / 2, rs.ys[0] - dy / 2, rs.xs[0] - dx / 2, rs.xs[-1] + dx / 2)
        im = ax.imshow(share.T[::-1, ::-1], cmap="viridis", vmin=0, vmax=1, extent=extent, alpha=0.85,
                       interpolation="nearest")
        total = rs.feasible[m].sum() / max(rs.valid.sum(), 1)
        ax.set_title(f"{m}: {100 * total:.1f}% of admissible goals", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="share of headings reached")
    return save_figure(fig, path)
