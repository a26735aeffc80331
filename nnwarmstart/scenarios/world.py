"""Drawing a map around a fixed reference path without ever touching its swept footprint.

The :class:`World` first marks the *forbidden* cells: every cell whose square comes within the
clearance of the footprint swept along the path (computed per sampled pose with the exact
point-to-rectangle distance, plus conservative margins for the cell size, the pose spacing and
the resampling of the stored reference). Obstacles are then drawn only outside that set: solid
objects (cars, pillars) are moved or dropped when they would overlap it, everything else (kerbs,
walls, noise) is clipped by it at the end.

The scene is geometry in the scenario's local frame (start at the origin, heading +x); a
:class:`Canvas` says at which cells it is drawn. The default canvas is the network's 128 x 128
window at 0.2 m. :meth:`Canvas.world` is a user-style map instead: cells aligned with the map's own
axes, at any resolution, with the local frame at an arbitrary pose in it. Every shape is evaluated at
those cells' centres (nothing rasterised is rotated), the forbidden set is computed for those cells,
and placement decisions (where a parked car ends up, whether it is dropped) are taken on the window
for every canvas, so that one ``(seed, index)`` gives the same objects in every frame.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
from scipy.ndimage import binary_dilation, binary_erosion, distance_transform_edt

from ..errors import InputError
from ..footprint import Vehicle
from ..geometry import Pose, to_world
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

#: The simulated lidar's position [m] in the local frame and its number of angle bins.
_SENSOR = (1.2, 0.0)
_ANGLE_BINS = 720


def _sensor_polar(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range [m] and angle bin of points seen from the sensor."""
    rng = np.hypot(x - _SENSOR[0], y - _SENSOR[1])
    abin = ((np.arctan2(y - _SENSOR[1], x - _SENSOR[0]) + math.pi) / (2 * math.pi) * _ANGLE_BINS).astype(np.int64)
    return rng, abin % _ANGLE_BINS


_RANGE, _ABIN = _sensor_polar(X, Y)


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


class Canvas:
    """The cells a scene is drawn at, and where the scenario's local frame lies among them.

    ``origin`` (x, y) [m] of cell (0, 0)'s lower-left corner, ``resolution`` [m] and ``shape`` (rows, cols)
    of a grid whose cells are aligned with its own axes (DESIGN 2); ``frame``: the pose of the local frame
    (the start, heading +x) in the grid's frame. ``X``, ``Y`` (rows, cols): local coordinates [m] of every
    cell centre. ``noise_rng`` draws the per-cell noise of the parts of the map outside the local window
    (the window's own part comes from the scene's generator, so every canvas sees the same noise there).
    Use :meth:`window` or :meth:`world`.
    """

    def __init__(self, origin: tuple[float, float], resolution: float, shape: tuple[int, int], frame: Pose,
                 noise_rng: np.random.Generator | None = None, _window: bool = False) -> None:
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        self.shape = (int(shape[0]), int(shape[1]))
        self.frame = frame
        self.is_window = _window
        self.noise_rng = noise_rng
        self._smooth_at: dict[int, tuple[np.ndarray, ...]] = {}
        self._lattice: tuple[np.ndarray, tuple[int, int], tuple[int, int]] | None = None
        if _window:
            self.X, self.Y = X, Y
        else:
            gx = self.origin[0] + (np.arange(self.shape[1]) + 0.5) * self.resolution - frame.x
            gy = self.origin[1] + (np.arange(self.shape[0]) + 0.5) * self.resolution - frame.y
            c, s = math.cos(frame.theta), math.sin(frame.theta)
            self.X = c * gx[None, :] + s * gy[:, None]
            self.Y = c * gy[:, None] - s * gx[None, :]
        #: Iterations of the one-cell morphological steps that make one window cell (0.2 m) of width.
        self.steps = 1 if _window else max(1, int(round(RES / self.resolution)))

    @classmethod
    def window(cls) -> "Canvas":
        """The network's local window: 128 x 128 cells of 0.2 m in the local frame itself."""
        return cls((OX, OY), RES, (N, N), Pose(0.0, 0.0, 0.0), _window=True)

    @classmethod
    def world(cls, origin: tuple[float, float], resolution: float, shape: tuple[int, int], frame: Pose,
              noise_rng: np.random.Generator) -> "Canvas":
        """A map with its own axes and ``resolution`` [m] in which the local frame lies at ``frame``."""
        if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
            raise InputError(f"resolution must be a positive number, got {resolution!r}")
        return cls(origin, resolution, shape, frame, noise_rng)

    def box(self, cx: float, cy: float, radius: float) -> tuple[int, int, int, int]:
        """Index ranges ``(i0, i1, j0, j1)`` holding every cell centre within ``radius`` [m] of the local
        point ``(cx, cy)`` (possibly empty)."""
        if self.is_window:
            wx, wy = cx, cy
        else:
            c, s = math.cos(self.frame.theta), math.sin(self.frame.theta)
            wx, wy = self.frame.x + c * cx - s * cy, self.frame.y + s * cx + c * cy
        ox, oy = self.origin
        r = self.resolution
        j0 = max(int((wx - radius - ox) / r), 0)
        j1 = min(int((wx + radius - ox) / r) + 2, self.shape[1])
        i0 = max(int((wy - radius - oy) / r), 0)
        i1 = min(int((wy + radius - oy) / r) + 2, self.shape[0])
        return i0, i1, j0, j1

    def to_grid(self, poses: np.ndarray) -> np.ndarray:
        """Local poses (P, >=3) in the grid's frame."""
        return poses if self.is_window else to_world(np.asarray(poses, dtype=np.float64), self.frame)

    @cached_property
    def sensor_polar(self) -> tuple[np.ndarray, np.ndarray]:
        """Range [m] and angle bin of every cell centre seen from the simulated lidar."""
        return (_RANGE, _ABIN) if self.is_window else _sensor_polar(self.X, self.Y)

    def per_cell(self, values: np.ndarray) -> np.ndarray:
        """Per-cell values drawn for the window (N, N) as a field on this canvas: every point takes the
        value of the window cell (0.2 m square of the local frame) it lies in; beyond the window, values
        of further such squares come from ``noise_rng``."""
        if self.is_window:
            return values
        if self._lattice is None:
            li = np.floor((self.Y - OY) / RES).astype(np.int64)
            lj = np.floor((self.X - OX) / RES).astype(np.int64)
            i_lo, j_lo = min(int(li.min()), 0), min(int(lj.min()), 0)
            size = (max(int(li.max()) + 1, N) - i_lo, max(int(lj.max()) + 1, N) - j_lo)
            self._lattice = ((li - i_lo) * size[1] + (lj - j_lo), (i_lo, j_lo), size)
        flat, (i_lo, j_lo), size = self._lattice
        assert self.noise_rng is not None
        field = self.noise_rng.random(size)
        field[-i_lo:N - i_lo, -j_lo:N - j_lo] = values
        return field.ravel()[flat]

    def smooth(self, coarse: np.ndarray) -> np.ndarray:
        """The smooth field of ``coarse`` (k, k) samples spread evenly over the window's cell centres
        (bilinear; constant beyond the window), at this canvas's cells."""
        k = coarse.shape[0]
        if self.is_window:
            u = _UPSAMPLE[k]
            return u @ coarse @ u.T
        if k not in self._smooth_at:
            py = np.clip((self.Y - YC[0]) / (YC[-1] - YC[0]) * (k - 1), 0, k - 1)
            px = np.clip((self.X - XC[0]) / (XC[-1] - XC[0]) * (k - 1), 0, k - 1)
            a = np.minimum(np.floor(py).astype(np.int64), k - 2)
            b = np.minimum(np.floor(px).astype(np.int64), k - 2)
            fy, fx = py - a, px - b
            self._smooth_at[k] = (a * k + b, (1 - fy) * (1 - fx), (1 - fy) * fx, fy * (1 - fx), fy * fx)
        at, w00, w01, w10, w11 = self._smooth_at[k]
        c = coarse.ravel()
        return w00 * c[at] + w01 * c[at + 1] + w10 * c[at + k] + w11 * c[at + k + 1]


def swept_forbidden(poses: np.ndarray, threshold: float, vehicle: Vehicle, chunk: int = 24,
                    canvas: Canvas | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cells of ``canvas`` (default: the window) whose square may come within ``threshold`` [m] of the
    footprint at any of ``poses`` (P, >=3; in the grid's frame).

    The test per cell and pose is conservative and nearly exact: with ``d`` the distance from the
    cell centre to the rectangle and ``n`` the unit direction from the rectangle's nearest point,
    the square (half side ``h``) is at least ``d - h (|n_x| + |n_y|)`` away. Returns the mask and,
    per cell, the index of one pose that marked it (-1 elsewhere).
    """
    canvas = canvas or Canvas.window()
    res = canvas.resolution
    ox, oy = canvas.origin
    rows_n, cols_n = canvas.shape
    hl = vehicle.length / 2.0
    hw = vehicle.width / 2.0
    off = (vehicle.front - vehicle.rear) / 2.0
    th = poses[:, 2]
    ct, st = np.cos(th), np.sin(th)
    cx = poses[:, 0] + ct * off
    cy = poses[:, 1] + st * off
    half = int(math.ceil((math.hypot(hl, hw) + threshold + res) / res))
    w = 2 * half + 1
    j0 = np.floor((cx - ox) / res).astype(np.int64) - half
    i0 = np.floor((cy - oy) / res).astype(np.int64) - half
    ar = np.arange(w)
    f32 = np.float32
    h = f32(res / 2)
    thr = f32(threshold)
    mask = np.zeros((rows_n, cols_n), dtype=bool)
    pidx = np.full((rows_n, cols_n), -1, dtype=np.int32)
    for a0 in range(0, len(poses), chunk):
        sl = slice(a0, a0 + chunk)
        jj = j0[sl, None] + ar
        ii = i0[sl, None] + ar
        dx = (ox + (jj + 0.5) * res - cx[sl, None]).astype(f32)[:, None, :]
        dy = (oy + (ii + 0.5) * res - cy[sl, None]).astype(f32)[:, :, None]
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
        ok = (rows >= 0) & (rows < rows_n) & (cols >= 0) & (cols < cols_n)
        mask[rows[ok], cols[ok]] = True
        pidx[rows[ok], cols[ok]] = p[ok] + a0
    return mask, pidx


class World:
    """A map under construction around reference ``poses`` (P, 4; local frame) at most
    :data:`SWEEP_SPACING` metres apart (arc lengths ``s``), keeping ``clearance`` [m] from their
    swept footprint, drawn at the cells of ``canvas`` (default: the local window).

    Attributes (arrays of the canvas's shape): ``X``, ``Y`` local coordinates [m] of the cell centres;
    ``forbidden`` cells that must stay free; ``dist`` distance [m] from each cell centre to the nearest
    forbidden cell centre; ``side`` +1 left / -1 right of the path (seen from the nearest path pose);
    ``s_near`` arc length [m] of that pose; ``occ`` the map. ``window``: the same scene's world on the
    local window, where placement decisions are taken (``self`` on the window canvas).
    """

    def __init__(self, poses: np.ndarray, s: np.ndarray, clearance: float, vehicle: Vehicle,
                 rng: np.random.Generator, canvas: Canvas | None = None) -> None:
        self.rng = rng
        self.poses = poses
        self.clearance = clearance
        self.vehicle = vehicle
        self.canvas = canvas or Canvas.window()
        self.X, self.Y = self.canvas.X, self.canvas.Y
        self.forbidden, pidx = swept_forbidden(self.canvas.to_grid(poses), clearance + sweep_margin(vehicle),
                                               vehicle, canvas=self.canvas)
        d, (ni, nj) = distance_transform_edt(~self.forbidden, return_indices=True)
        self.dist = d * self.canvas.resolution
        near = pidx[ni, nj]
        px, py = poses[near, 0], poses[near, 1]
        cross = np.cos(poses[:, 2])[near] * (self.Y - py) - np.sin(poses[:, 2])[near] * (self.X - px)
        self.side = np.where(cross >= 0, 1, -1).astype(np.int8)
        self.s_near = s[near]
        self.occ = np.zeros(self.canvas.shape, dtype=bool)
        self.solid = np.zeros(self.canvas.shape, dtype=bool)
        self.window = self if self.canvas.is_window else World(poses, s, clearance, vehicle, rng)

    # ------------------------------------------------------------ shapes
    def rect_cells(self, cx: float, cy: float, heading: float, length: float, width: float) -> tuple[np.ndarray, np.ndarray]:
        """Cells (rows, cols) whose centres lie in the rectangle centred at local ``(cx, cy)``."""
        i0, i1, j0, j1 = self.canvas.box(cx, cy, 0.5 * math.hypot(length, width))
        if j1 <= j0 or i1 <= i0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        dx = self.X[i0:i1, j0:j1] - cx
        dy = self.Y[i0:i1, j0:j1] - cy
        c, s = math.cos(heading), math.sin(heading)
        inside = (np.abs(c * dx + s * dy) <= 0.5 * length) & (np.abs(c * dy - s * dx) <= 0.5 * width)
        a, b = np.nonzero(inside)
        return a + i0, b + j0

    def disc_cells(self, cx: float, cy: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Cells whose centres lie within ``radius`` of local ``(cx, cy)``."""
        i0, i1, j0, j1 = self.canvas.box(cx, cy, radius)
        if j1 <= j0 or i1 <= i0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        inside = (self.X[i0:i1, j0:j1] - cx) ** 2 + (self.Y[i0:i1, j0:j1] - cy) ** 2 <= radius * radius
        a, b = np.nonzero(inside)
        return a + i0, b + j0

    def _gap(self, cells: tuple[np.ndarray, np.ndarray]) -> float:
        """Smallest distance [m] from the cells to the forbidden set (0 if they overlap it)."""
        if cells[0].size == 0:
            return math.inf
        return float(self.dist[cells].min())

    def noise(self, k: int) -> np.ndarray:
        """A smooth random field with values about in [0, 1] (k x k coarse samples over the window, bilinear)."""
        return self.canvas.smooth(self.rng.random((k, k)))

    def cell_random(self) -> np.ndarray:
        """Uniform random values per window cell (0.2 m squares of the local frame), on this canvas."""
        return self.canvas.per_cell(self.rng.random((N, N)))

    def place(self, shape: str, cx: float, cy: float, heading: float = 0.0, length: float = 1.0,
              width: float = 1.0, push: tuple[float, float] | None = None, tight: bool = False,
              hollow: bool = False) -> bool:
        """Add a solid object (``'rect'`` or ``'disc'`` of diameter ``length``) without touching the
        forbidden set.

        ``push`` is a unit direction toward the path: with ``tight`` the object first moves along
        it until nearly touching; on overlap it backs away along it (up to 2 m) or is dropped.
        Returns whether it was placed. ``hollow`` draws only the outline (as a lidar sees a car).
        The decisions are the window's; the object is then drawn at this world's cells.
        """
        win = self.window

        def cells_at(world: World, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
            if shape == "disc":
                return world.disc_cells(x, y, 0.5 * length)
            return world.rect_cells(x, y, heading, length, width)

        cells = cells_at(win, cx, cy)
        if cells[0].size == 0:
            return False
        gap = win._gap(cells)
        if push is not None and tight and gap > 0.3:
            t = gap - 0.2
            cx, cy = cx + push[0] * t, cy + push[1] * t
            cells = cells_at(win, cx, cy)
            gap = win._gap(cells)
        tries = 0
        while gap <= 0.0:
            if push is None or tries >= 10:
                return False
            cx, cy = cx - push[0] * 0.2, cy - push[1] * 0.2
            cells = cells_at(win, cx, cy)
            gap = win._gap(cells)
            tries += 1
        if cells[0].size == 0:
            return False
        if win is not self:
            cells = cells_at(self, cx, cy)
        if hollow and shape == "rect":
            blob = np.zeros(self.canvas.shape, dtype=bool)
            blob[cells] = True
            blob &= ~binary_erosion(blob, iterations=self.canvas.steps)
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
        lidar shadows behind obstacles and unobserved patches far from the path.

        Speckle and ragged edges come in window-cell squares (0.2 m) on every canvas, and the
        one-cell morphological steps take as many canvas cells as make 0.2 m, so a finer canvas
        shows the same artefacts rather than finer and denser ones."""
        rng = self.rng
        occ = self.occ
        steps = self.canvas.steps
        if strength <= 0:
            return
        rough = self.cell_random()
        grown = binary_dilation(occ, iterations=steps)
        occ |= grown & (rough < 0.35 * strength)
        edge = occ & ~binary_erosion(occ, iterations=steps)
        occ &= ~(edge & ~self.solid & (rough > 1 - 0.2 * strength))
        if rng.random() < 0.6 * strength + 0.2:
            occupied = binary_erosion(occ, iterations=steps).nonzero()
            if occupied[0].size:
                srange, sbin = self.canvas.sensor_polar
                first = np.full(_ANGLE_BINS, np.inf)
                np.minimum.at(first, sbin[occupied], srange[occupied])
                first = np.minimum(first, np.minimum(np.roll(first, 1), np.roll(first, -1)))
                depth = rng.uniform(0.6, 8.0)
                behind = srange - first[sbin]
                occ |= (behind > 0.4) & (behind < depth) & (self.dist > 1.5)
        if rng.random() < 0.6 * strength:
            far = rng.uniform(2.5, 6.0)
            patch = self.noise(10) > rng.uniform(0.7, 0.85)
            occ |= patch & (self.dist > far)
        density = rng.uniform(0.0, 0.01) * strength
        occ |= self.cell_random() < density
        clutter = self.noise(16) > 0.72
        occ |= clutter & (self.cell_random() < 0.25 * strength) & (self.dist > 0.6)

    def result(self) -> np.ndarray:
        """The final occupancy (canvas shape, bool), with the forbidden cells cleared."""
        return self.occ & ~self.forbidden
