"""Motion primitives of the search lattice: circular arcs (straights at zero curvature) sampled along
their length, and chains of such pieces turned into pose arrays."""

from __future__ import annotations

import math

import numpy as np


def arc_poses(x: np.ndarray, y: np.ndarray, theta: np.ndarray, kappa: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses (..., 3) after arc length ``s`` along circles of curvature ``kappa`` from (x, y, theta);
    all inputs broadcast."""
    th1 = theta + kappa * s
    small = np.abs(kappa * s) < 1e-9
    ks = np.where(small, 1.0, kappa)
    dx = np.where(small, s * np.cos(theta + 0.5 * kappa * s), (np.sin(th1) - np.sin(theta)) / ks)
    dy = np.where(small, s * np.sin(theta + 0.5 * kappa * s), (np.cos(theta) - np.cos(th1)) / ks)
    return np.stack(np.broadcast_arrays(x + dx, y + dy, th1), -1)


def _pieces_poses(pieces: list[tuple[float, float, float, float, float]], spacing: float) -> np.ndarray:
    """Sample pieces (x, y, theta, kappa, length) at most ``spacing`` apart: rows x, y, theta, kappa;
    each piece's end is the next piece's start; the last row is the end of the last piece."""
    rows = []
    for x, y, th, k, length in pieces:
        n = max(int(math.ceil(length / spacing - 1e-9)), 1)
        s = length * np.arange(n) / n
        p = arc_poses(np.float64(x), np.float64(y), np.float64(th), np.float64(k), s)
        rows.append(np.column_stack([p, np.full(n, k)]))
    x, y, th, k, length = pieces[-1]
    end = arc_poses(np.float64(x), np.float64(y), np.float64(th), np.float64(k), np.float64(length))
    rows.append(np.array([[end[0], end[1], end[2], k]]))
    return np.vstack(rows)
