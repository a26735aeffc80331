"""Drawing a local map around a fixed reference path without ever touching its swept footprint.

The :class:`World` first marks the *forbidden* cells: every cell whose square comes within the
clearance of the footprint swept along the path (computed per sampled pose with the exact
point-to-rectangle distance, plus conservative margins for the cell size, the pose spacing and
the resampling of the stored reference). Obstacles are then drawn only outside that set: solid
objects (cars, pillars) are moved or dropped when they would overlap it, everything else (kerbs,
walls, noise) is clipped by it at the end.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import binary_dilation, binary_erosion, distance_transform_edt

from ..footprint import Vehicle
from ..grid import LOCAL_ORIGIN, LOCAL_RESOLUTION, LOCAL_SIZE

RES = LOCAL_RESOLUTION
N = LOCAL_SIZE
OX, OY = LOCAL_ORIGIN
#: x of column centres and y of row centres of the local window [m].
XC = OX + (np.arange(N) + 0.5) * RES
YC = OY + (np.arange(N) + 0.5) * RES
X, Y = np.meshgrid(XC, YC)

#: Spacing [m] of the poses at which the swept footprint is rasterised.
SWEEP_SPACING = 0.1


def sweep_margin(vehicle: Vehicle) -> float:
    """Extra distance [m] added to the clearance for the motion between sampled poses: a footprint
    between two samples pokes out of theirs by at most the corners' sideways speed per metre
    (``kappa_max * front``, 0.77) times half the spacing (0.036 m measured); plus rounding."""
    return vehicle.kappa_max * vehicle.front * SWEEP_SPACING / 2 + 0.005

_SENSOR = (1.2, 0.0)
_RANGE = np.hypot(X - _SENSOR[0], Y - _SENSOR[1])
_ANGLE_BINS = 720
_ABIN = ((np.arctan2(Y - _SENSOR[1], X - _SENSOR[0]) + math.pi) / (2 * math.pi) * _ANGLE_BINS).astype(np.int64) % _ANGLE_BINS


def _upsample_matrix(k: int) -> np.ndarray:
    """(N, k) linear interpolation matrix from k coarse samples to N cells."""
    pos = np.linspace(0, k - 1, N)
    lo = np.clip(np.floor(pos).astype(int), 0, k - 2)
    f = pos - lo
    m = np.zeros((N, k))
    m[np.arange(N), lo] = 1 - f
    m[np.arange(N), lo + 1] = f
    return m


_UPSAMPLE = {k: _upsample_matrix(k) for k in (6, 10, 16)}


def smooth_noise(rng: np.random.Generator, k: int = 10) -> np.ndarray:
    """A smooth random field (N, N) with values about in [0, 1] (k x k coarse samples, bilinear)."""
    u = _UPSAMPLE[k]
    return u @ rng.random((k, k)) @ u.T


def swept_forbidden(poses: np.ndarray, threshold: float, vehicle: Vehicle,
                    chunk: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Cells whose square may come within ``threshold`` [m] of the footprint at any of ``poses`` (P, >=3).

    The test per cell and pose is conservative and nearly exact: with ``d`` the distance from the
    cell centre to the rectangle and ``n`` the unit direction from the rectangle's nearest point,
    the square (half side ``h``) is at least ``d - h (|n_x| + |n_y|)`` away. Returns the mask (N, N)
    and, per cell, the index of one pose that marked it (-1 elsewhere).
    """
    hl = vehicle.length / 2.0
    hw = vehicle.width / 2.0
    off = (vehicle.front - vehicle.rear) / 2.0
    th = poses[:, 2]
    ct, st = np.cos(th), np.sin(th)
    cx = poses[:, 0] + ct * off
    cy = poses[:, 1] + st * off
    half = int(math.ceil((math.hypot(hl, hw) + threshold + RES) / RES))
    w = 2 * half + 1
    j0 = np.floor((cx - OX) / RES).astype(np.int64) - half
    i0 = np.floor((cy - OY) / RES).astype(np.int64) - half
    ar = np.arange(w)
    f32 = np.float32
    h = f32(RES / 2)
    thr = f32(threshold)
    mask = np.zeros((N, N), dtype=bool)
    pidx = np.full((N, N), -1, dtype=np.int32)
    for a0 in range(0, len(poses), chunk):
        sl = slice(a0, a0 + chunk)
        jj = j0[sl, None] + ar
        ii = i0[sl, None] + ar
        dx = (OX + (jj + 0.5) * RES - cx[sl, None]).astype(f32)[:, None, :]
        dy = (OY + (ii + 0.5) * RES - cy[sl, None]).astype(f32)[:, :, None]
        c = ct[sl].astype(f32)[:, None, None]
        s = st[sl].astype(f32)[:, None, None]
        qx = c * dx + s * dy
        qy = c * dy - s * dx
        a = np.maximum(np.abs(qx) - f32(hl), 0)
        b = np.maximum(np.abs(qy) - f32(hw), 0)
        np.copysign(a, qx, out=a)
        np.copysign(b, qy, out=b)
        d = np.sqrt(a * a + b * b)
        spread = np.abs(c * a - s * b) + np.abs(s * a + c * b)
        hit = d * d - h * spread <= thr * d
        p, r, q = np.nonzero(hit)
        rows = ii[p, r]
        cols = jj[p, q]
        ok = (rows >= 0) & (rows < N) & (cols >= 0) & (cols < N)
        mask[rows[ok], cols[ok]] = True
        pidx[rows[ok], cols[ok]] = p[ok] + a0
    return mask, pidx


class World:
    """A local map under construction around reference ``poses`` (P, 4) at most
    :data:`SWEEP_SPACING` metres apart (arc lengths ``s``), keeping ``clearance`` [m] from their
    swept footprint.

    Attributes: ``forbidden`` (N, N) cells that must stay free; ``dist`` distance [m] from each
    cell centre to the nearest forbidden cell centre; ``side`` +1 left / -1 right of the path
    (seen from the nearest path pose); ``s_near`` arc length [m] of that pose; ``occ`` the map.
    """

    def __init__(self, poses: np.ndarray, s: np.ndarray, clearance: float, vehicle: Vehicle,
                 rng: np.random.Generator) -> None:
        self.rng = rng
        self.poses = poses
        self.clearance = clearance
        self.forbidden, pidx = swept_forbidden(poses, clearance + sweep_margin(vehicle), vehicle)
        d, (ni, nj) = distance_transform_edt(~self.forbidden, return_indices=True)
        self.dist = d * RES
        near = pidx[ni, nj]
        px, py, pth = poses[near, 0], poses[near, 1], poses[near, 2]
        cross = np.cos(pth) * (Y - py) - np.sin(pth) * (X - px)
        self.side = np.where(cross >= 0, 1, -1).astype(np.int8)
        self.s_near = s[near]
        self.occ = np.zeros((N, N), dtype=bool)
        self.solid = np.zeros((N, N), dtype=bool)

    # ------------------------------------------------------------ shapes
    @staticmethod
    def rect_cells(cx: float, cy: float, heading: float, length: float, width: float) -> tuple[np.ndarray, np.ndarray]:
        """Cells (rows, cols) whose centres lie in the rectangle centred at ``(cx, cy)``."""
        r = 0.5 * math.hypot(length, width)
        j0 = max(int((cx - r - OX) / RES), 0)
        j1 = min(int((cx + r - OX) / RES) + 2, N)
        i0 = max(int((cy - r - OY) / RES), 0)
        i1 = min(int((cy + r - OY) / RES) + 2, N)
        if j1 <= j0 or i1 <= i0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        dx = X[i0:i1, j0:j1] - cx
        dy = Y[i0:i1, j0:j1] - cy
        c, s = math.cos(heading), math.sin(heading)
        inside = (np.abs(c * dx + s * dy) <= 0.5 * length) & (np.abs(c * dy - s * dx) <= 0.5 * width)
        a, b = np.nonzero(inside)
        return a + i0, b + j0

    @staticmethod
    def disc_cells(cx: float, cy: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Cells whose centres lie within ``radius`` of ``(cx, cy)``."""
        j0 = max(int((cx - radius - OX) / RES), 0)
        j1 = min(int((cx + radius - OX) / RES) + 2, N)
        i0 = max(int((cy - radius - OY) / RES), 0)
        i1 = min(int((cy + radius - OY) / RES) + 2, N)
        if j1 <= j0 or i1 <= i0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        inside = (X[i0:i1, j0:j1] - cx) ** 2 + (Y[i0:i1, j0:j1] - cy) ** 2 <= radius * radius
        a, b = np.nonzero(inside)
        return a + i0, b + j0

    def _gap(self, cells: tuple[np.ndarray, np.ndarray]) -> float:
        """Smallest distance [m] from the cells to the forbidden set (0 if they overlap it)."""
        if cells[0].size == 0:
            return math.inf
        return float(self.dist[cells].min())

    def place(self, shape: str, cx: float, cy: float, heading: float = 0.0, length: float = 1.0,
              width: float = 1.0, push: tuple[float, float] | None = None, tight: bool = False,
              hollow: bool = False) -> bool:
        """Add a solid object (``'rect'`` or ``'disc'`` of diameter ``length``) without touching the
        forbidden set.

        ``push`` is a unit direction toward the path: with ``tight`` the object first moves along
        it until nearly touching; on overlap it backs away along it (up to 2 m) or is dropped.
        Returns whether it was placed. ``hollow`` draws only the outline (as a lidar sees a car).
        """
        def cells_at(x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
            if shape == "disc":
                return self.disc_cells(x, y, 0.5 * length)
            return self.rect_cells(x, y, heading, length, width)

        cells = cells_at(cx, cy)
        if cells[0].size == 0:
            return False
        gap = self._gap(cells)
        if push is not None and tight and gap > 0.3:
            t = gap - 0.2
            cx, cy = cx + push[0] * t, cy + push[1] * t
            cells = cells_at(cx, cy)
            gap = self._gap(cells)
        tries = 0
        while gap <= 0.0:
            if push is None or tries >= 10:
                return False
            cx, cy = cx - push[0] * 0.2, cy - push[1] * 0.2
            cells = cells_at(cx, cy)
            gap = self._gap(cells)
            tries += 1
        if cells[0].size == 0:
            return False
        if hollow and shape == "rect":
            blob = np.zeros((N, N), dtype=bool)
            blob[cells] = True
            blob &= ~binary_erosion(blob)
            self.occ |= blob
        else:
            self.occ[cells] = True
        self.solid[cells] = True
        return True

    def car(self, cx: float, cy: float, heading: float, push: tuple[float, float] | None = None,
            tight: bool = False, big: bool = False) -> bool:
        """A parked car (or a van with ``big``) of random size centred at ``(cx, cy)``."""
        rng = self.rng
        if big:
            length, width = rng.uniform(5.0, 7.5), rng.uniform(2.0, 2.5)
        else:
            length, width = rng.uniform(3.9, 4.9), rng.uniform(1.7, 1.95)
        return self.place("rect", cx, cy, heading + rng.normal(0, 0.03), length, width, push, tight,
                          hollow=rng.random() < 0.15)

    # ------------------------------------------------------------ artefacts and result
    def artefacts(self, strength: float) -> None:
        """Sensor-like artefacts scaled by ``strength`` in [0, 1]: ragged edges, speckle noise,
        lidar shadows behind obstacles and unobserved patches far from the path."""
        rng = self.rng
        occ = self.occ
        if strength <= 0:
            return
        rough = rng.random((N, N))
        grown = binary_dilation(occ)
        occ |= grown & (rough < 0.35 * strength)
        edge = occ & ~binary_erosion(occ)
        occ &= ~(edge & ~self.solid & (rough > 1 - 0.2 * strength))
        if rng.random() < 0.6 * strength + 0.2:
            occupied = binary_erosion(occ).nonzero()
            if occupied[0].size:
                first = np.full(_ANGLE_BINS, np.inf)
                np.minimum.at(first, _ABIN[occupied], _RANGE[occupied])
                first = np.minimum(first, np.minimum(np.roll(first, 1), np.roll(first, -1)))
                depth = rng.uniform(0.6, 8.0)
                behind = _RANGE - first[_ABIN]
                occ |= (behind > 0.4) & (behind < depth) & (self.dist > 1.5)
        if rng.random() < 0.6 * strength:
            far = rng.uniform(2.5, 6.0)
            patch = smooth_noise(rng, 10) > rng.uniform(0.7, 0.85)
            occ |= patch & (self.dist > far)
        density = rng.uniform(0.0, 0.01) * strength
        occ |= rng.random((N, N)) < density
        clutter = smooth_noise(rng, 16) > 0.72
        occ |= clutter & (rng.random((N, N)) < 0.25 * strength) & (self.dist > 0.6)

    def result(self) -> np.ndarray:
        """The final occupancy (N, N) bool, with the forbidden cells cleared."""
        return self.occ & ~self.forbidden
