"""The search's obstacle-aware 2-D heuristic: a Dijkstra distance from the goal on coarse cells, infinite
where the rear axle provably cannot pass (a sound proof of unreachability)."""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from ..geometry import Pose
from .collision import CellTable, _clamp


class _Heuristic2D:
    """Obstacle-aware distance [m] to the goal on coarse cells (Dijkstra, 8-connected); ``inf`` where
    the rear axle provably cannot go on to the goal."""

    def __init__(self, table: CellTable, goal: Pose, cell: float, clearance: float) -> None:
        r = table.resolution
        f = max(int(round(cell / r)), 1)
        self.cell = f * r
        self.origin = table.origin
        hc, wc = -(-table.height // f), -(-table.width // f)
        self.shape = (hc, wc)
        # blocked: an occupied cell overlaps the square of half side h - cell/2 around the coarse centre,
        # h = clearance / sqrt(2): then it lies within `clearance` of every point of the coarse cell.
        half = clearance / math.sqrt(2.0) - 0.5 * self.cell
        ci, cj = np.meshgrid(np.arange(hc), np.arange(wc), indexing="ij")
        if half > 0:
            mid_u, mid_v = (cj + 0.5) * f, (ci + 0.5) * f
            hu = half / r
            j0 = _clamp(np.floor(mid_u - hu), 0, table.width).astype(np.int64)
            j1 = _clamp(np.ceil(mid_u + hu), 0, table.width).astype(np.int64)
            i0 = _clamp(np.floor(mid_v - hu), 0, table.height).astype(np.int64)
            i1 = _clamp(np.ceil(mid_v + hu), 0, table.height).astype(np.int64)
            blocked = (j1 > j0) & (i1 > i0) & (table.count(i0, np.maximum(i1, i0), j0, np.maximum(j1, j0)) > 0)
        else:
            blocked = np.zeros((hc, wc), dtype=bool)
        free = ~blocked
        idx = np.arange(hc * wc).reshape(hc, wc)
        src, dst, wgt = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = idx[0:hc - di, max(-dj, 0):wc - max(dj, 0)]
            b = idx[di:hc, max(dj, 0):wc + min(dj, 0)]
            ok = free.ravel()[a.ravel()] & free.ravel()[b.ravel()]
            src.append(a.ravel()[ok])
            dst.append(b.ravel()[ok])
            wgt.append(np.full(int(ok.sum()), math.hypot(di, dj) * self.cell))
        src_a, dst_a, w_a = np.concatenate(src), np.concatenate(dst), np.concatenate(wgt)
        n = hc * wc
        graph = coo_matrix((w_a, (src_a, dst_a)), shape=(n, n)).tocsr()
        gi, gj = self._cell(np.array([goal.x]), np.array([goal.y]))
        self.dist = dijkstra(graph, directed=False, indices=int(gi[0] * wc + gj[0])).reshape(hc, wc)
        self.slack = math.sqrt(2.0) * self.cell

    def _cell(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        j = _clamp(np.floor((x - self.origin[0]) / self.cell).astype(np.int64), 0, self.shape[1] - 1)
        i = _clamp(np.floor((y - self.origin[1]) / self.cell).astype(np.int64), 0, self.shape[0] - 1)
        return i, j

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        i, j = self._cell(x, y)
        return np.maximum(self.dist[i, j] - self.slack, 0.0)
