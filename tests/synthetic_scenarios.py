"""Small synthetic scenarios for the network, loss and training tests (no dependence on the generator).

A reference path is a tree path with random outputs and bounded curvature; boxes are scattered on the
local window and kept only when they stay clear of the reference's footprint, so every scenario is
solvable, while the naive ``phi = 0`` path often hits a box.
"""

from __future__ import annotations

import numpy as np

from nnwarmstart.bspline import BSplinePath, tree_control_points
from nnwarmstart.footprint import Vehicle, place_body_points
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.losses import footprint_outline
from nnwarmstart.training import PackedScenarios

VEHICLE = Vehicle()


def reference_poses(goal: np.ndarray, kappa0: float, phi: np.ndarray, r: int = 64) -> np.ndarray:
    path = BSplinePath(tree_control_points(goal, np.float64(kappa0), phi))
    smp = path.sample(1024)
    idx = np.round(np.linspace(0, 1023, r)).astype(int)
    return smp.poses[idx], smp


def make_scenarios(n: int, seed: int, boxes: int = 10, clearance: float = 0.3):
    """``n`` scenarios as ``(grids, goals (n, 3), kappa0 (n,), references (n, 64, 4))``."""
    rng = np.random.default_rng(seed)
    grids, goals, k0s, refs = [], [], [], []
    while len(grids) < n:
        x, y = rng.uniform(9, 20), rng.uniform(-4, 4)
        goal = np.array([x, y, np.arctan2(y, x) * rng.uniform(0.5, 2.0)])
        kappa0 = rng.uniform(-0.05, 0.05)
        phi = rng.uniform(-0.1, 0.1, 14)
        phi[1] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.7)  # the root bends the path away from the naive one
        ref, smp = reference_poses(goal, kappa0, phi)
        if np.abs(smp.kappa).max() > 0.9 * VEHICLE.kappa_max:
            continue
        outline = place_body_points(footprint_outline(VEHICLE, 0.1), smp.poses[::4]).reshape(-1, 2)
        grid = OccupancyGrid.empty()
        if (grid.sdf_at(outline) < 0.2).any():
            continue
        naive = reference_poses(goal, kappa0, np.zeros(14))[0]
        for b in range(boxes):
            if b % 2:
                cx, cy = naive[rng.integers(16, 64), :2] + rng.normal(0, 0.5, 2)
            else:
                cx, cy = rng.uniform(2, 22), rng.uniform(-10, 10)
            w, h = rng.uniform(0.6, 3.0, 2)
            trial = grid.with_box(cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2)
            if (trial.sdf_at(outline) >= clearance).all():
                grid = trial
        grids.append(grid)
        goals.append(goal)
        k0s.append(kappa0)
        refs.append(ref)
    return grids, np.array(goals), np.array(k0s), np.array(refs)


def make_packed(n: int, seed: int, **kw) -> PackedScenarios:
    grids, goals, k0s, refs = make_scenarios(n, seed, **kw)
    occ = np.stack([g.occupied for g in grids]).astype(np.uint8)
    sdf = np.stack([g.sdf for g in grids]).astype(np.float32)
    return PackedScenarios(occ, sdf, goals, k0s, refs)
