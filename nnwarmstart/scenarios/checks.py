"""Measurements of a scenario's reference path: exact clearance to the obstacles and quick sanity checks.

These are the generator's own checks (numpy only); the evaluator's independent judge is
``eval.feasibility.check_feasible``. Both use the one contact rule of :mod:`nnwarmstart.collision`:
touching an occupied cell is a collision.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..collision import CONTACT_TOLERANCE, footprints_collide
from ..footprint import Vehicle
from ..geometry import Pose
from ..grid import OccupancyGrid, footprint_in_window
from .scenario import Scenario


def dense_reference(reference: np.ndarray, spacing: float = 0.05) -> np.ndarray:
    """The reference (R, 4) linearly interpolated (position, unwrapped heading, curvature) to at
    most ``spacing`` metres between poses."""
    seg = np.hypot(np.diff(reference[:, 0]), np.diff(reference[:, 1]))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], max(int(math.ceil(s[-1] / spacing)), 1) + 1)
    theta = np.unwrap(reference[:, 2])
    return np.stack([np.interp(t, s, reference[:, 0]), np.interp(t, s, reference[:, 1]), np.interp(t, s, theta),
                     np.interp(t, s, reference[:, 3])], -1)


def footprint_clearance(poses: np.ndarray, occupied_centres: np.ndarray, half_cell: float, vehicle: Vehicle,
                        cap: float = 2.0) -> np.ndarray:
    """Exact distance [m] from the footprint rectangle at each pose (P, >=3) to the nearest occupied
    cell square (centres (K, 2), half side ``half_cell``), capped at ``cap``; 0 on overlap."""
    out = np.full(len(poses), cap)
    if len(occupied_centres) == 0 or len(poses) == 0:
        return out
    hl, hw = vehicle.length / 2, vehicle.width / 2
    off = (vehicle.front - vehicle.rear) / 2
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    centres = np.stack([poses[:, 0] + c * off, poses[:, 1] + s * off], -1)
    tree = cKDTree(occupied_centres)
    near = tree.query_ball_point(centres, math.hypot(hl, hw) + half_cell * math.sqrt(2) + cap)
    counts = np.array([len(n) for n in near])
    if counts.sum() == 0:
        return out
    p = np.repeat(np.arange(len(poses)), counts)
    q = occupied_centres[np.concatenate([np.asarray(n, dtype=np.int64) for n in near])]
    cp, sp = c[p], s[p]
    # square corners against the rectangle, in the rectangle's frame
    signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.float64)
    sq = q[:, None, :] + half_cell * signs[None]
    dx = sq[..., 0] - centres[p, 0][:, None]
    dy = sq[..., 1] - centres[p, 1][:, None]
    u = np.abs(cp[:, None] * dx + sp[:, None] * dy) - hl
    v = np.abs(-sp[:, None] * dx + cp[:, None] * dy) - hw
    d1 = np.hypot(np.maximum(u, 0), np.maximum(v, 0)).min(1)
    # rectangle corners against the square
    body = np.array([[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw]])
    rx = centres[p, 0][:, None] + cp[:, None] * body[:, 0] - sp[:, None] * body[:, 1]
    ry = centres[p, 1][:, None] + sp[:, None] * body[:, 0] + cp[:, None] * body[:, 1]
    u2 = np.abs(rx - q[:, 0][:, None]) - half_cell
    v2 = np.abs(ry - q[:, 1][:, None]) - half_cell
    d2 = np.hypot(np.maximum(u2, 0), np.maximum(v2, 0)).min(1)
    d = np.minimum(np.minimum(d1, d2), cap)
    np.minimum.at(out, p, d)
    return out


def reference_clearance(scenario: Scenario, vehicle: Vehicle | None = None, spacing: float = 0.05,
                        cap: float = 2.0) -> float:
    """Smallest exact distance [m] between the footprint along the (interpolated) reference and any
    occupied cell, capped at ``cap``; 0 if they touch."""
    vehicle = vehicle or Vehicle()
    g = scenario.grid
    i, j = np.nonzero(np.asarray(g.occupied))
    poses = dense_reference(scenario.reference, spacing)
    return float(footprint_clearance(poses, g.cell_centres(i, j), g.resolution / 2, vehicle, cap).min())


def reference_problems(scenario: Scenario, vehicle: Vehicle | None = None, kappa_fraction: float = 0.95) -> list[str]:
    """Quick sanity checks of a generated reference; returns one line per problem (empty = fine).

    Start at the start pose with the start curvature, goal equal to the last pose, curvature within
    ``kappa_fraction * kappa_max``, forward motion (heading along the direction of travel), every
    footprint corner inside the map and on free cells, and a positive exact clearance.
    """
    vehicle = vehicle or Vehicle()
    ref = scenario.reference
    problems = []
    if ref is None:
        return ["no reference"]
    if not np.allclose(ref[0], scenario.start.as_array(), atol=1e-6):
        problems.append(f"reference starts at {ref[0]}, not at the start")
    if not np.allclose(ref[-1], scenario.goal.as_array(), atol=1e-6):
        problems.append("reference does not end at the goal")
    kmax = float(np.abs(ref[:, 3]).max())
    if kmax > kappa_fraction * vehicle.kappa_max + 1e-6:
        problems.append(f"curvature {kmax:.4f} exceeds {kappa_fraction} kappa_max")
    d = np.diff(ref[:, :2], axis=0)
    along = np.cos(ref[:-1, 2]) * d[:, 0] + np.sin(ref[:-1, 2]) * d[:, 1]
    if np.any(along <= 0):
        problems.append("reference does not move forward everywhere")
    dense = dense_reference(ref, 0.05)
    corners = vehicle.corners(dense)
    if not np.all(scenario.grid.contains(corners.reshape(-1, 2))):
        problems.append("footprint leaves the map")
    elif np.any(footprints_collide(scenario.grid, vehicle, dense)):
        problems.append("a footprint overlaps or touches an occupied cell")
    if reference_clearance(scenario, vehicle) <= CONTACT_TOLERANCE:
        problems.append("footprint touches an occupied cell")
    return problems


def problem_issues(grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None) -> list[str]:
    """Why a problem cannot be planned, one line per reason (empty = it can): start or goal off the map,
    a start or goal footprint that leaves the map or overlaps an occupied cell (exact, on ``grid``
    itself), a goal behind or on the start, or a goal footprint outside the start's local window
    (the network's input, DESIGN 2). The evaluator marks such problems ``invalid``."""
    vehicle = vehicle or Vehicle()
    issues = []
    for name, pose in (("start", start), ("goal", goal)):
        if not grid.contains([pose.xy])[0]:
            issues.append(f"{name} ({pose.x:.2f}, {pose.y:.2f}) is off the map")
            continue
        corners = vehicle.corners(np.array([pose.x, pose.y, pose.theta]))
        if grid.rectangle_collides(corners):
            where = "leaves the map" if not grid.contains(corners).all() else "is in collision with an obstacle"
            issues.append(f"{name} footprint {where}")
    rel = goal.relative_to(start)
    if rel.x <= 0.0 or math.hypot(rel.x, rel.y) < 1e-6:
        issues.append(f"goal lies behind or on the start (x = {rel.x:.2f} m in the start's frame)")
    if not footprint_in_window(vehicle.corners(np.array([rel.x, rel.y, rel.theta]))):
        issues.append(f"goal footprint leaves the start's local window (goal at ({rel.x:.2f}, {rel.y:.2f}) m "
                      f"in the start's frame)")
    return issues
