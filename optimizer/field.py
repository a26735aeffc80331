"""A C2-smooth signed distance field for the NLP: cubic B-spline coefficients of the grid's SDF.

The map enters the compiled problem as parameter data, never as structure: per call, the part of the
caller's grid the path can reach is taken in the grid's own frame and axes and its cells merged into
blocks that fit the compiled node count (:func:`pooled_grid`; nothing is rotated or resampled, and the
pooled obstacles contain the grid's, so the field never overstates a clearance); its signed distance
field (+ free, - occupied, outside = obstacle: :func:`nnwarmstart.grid.region_sdf`, one feature transform, on a user's grid;
``OccupancyGrid.sdf`` on the network's own window) is placed in
a fixed-size array padded with the distance outside the map, turned into interpolating cubic
B-spline coefficients (the values themselves, see :func:`spline_field`), and passed to the solver as a parameter
vector. Inside the NLP each query point gathers its 4 x 4 coefficients by parametric indexing
(``MX[index]`` with index computed by ``floor``: zero derivative) and evaluates the tensor cubic
B-spline, so the field and its gradient are continuous (a bilinear interpolant's gradient jumps at
every cell edge, which stalls IPOPT), and each evaluation costs 16 multiply-adds whatever the map.

Beyond the padded array a query is clamped to it and the field decreases by the distance to the
clamped point: the SDF is 1-Lipschitz, so this extension never overstates the clearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.ndimage import map_coordinates, spline_filter

from nnwarmstart.collision import block_any
from nnwarmstart.errors import ShapeError, as_float_array
from nnwarmstart.grid import OccupancyGrid


@dataclass(frozen=True, eq=False)
class SplineField:
    """Cubic B-spline coefficients ``coeffs`` (Hp, Wp) of a padded SDF; node ``(i, j)`` sits at
    ``origin + (j + 0.5, i + 0.5) * resolution`` [m] (a cell centre)."""

    coeffs: np.ndarray
    origin: tuple[float, float]
    resolution: float

    def __call__(self, points: Any) -> np.ndarray:
        """Field value [m] at world points ``(..., 2)``, with the same clamped extension as the NLP."""
        p = as_float_array(points, "points")
        if p.shape[-1:] != (2,):
            raise ShapeError(f"points must have shape (..., 2), got {p.shape}")
        hp, wp = self.coeffs.shape
        u = (p[..., 0] - self.origin[0]) / self.resolution - 0.5
        v = (p[..., 1] - self.origin[1]) / self.resolution - 0.5
        uc = np.clip(u, 1.0, wp - 3.0)
        vc = np.clip(v, 1.0, hp - 3.0)
        inner = map_coordinates(self.coeffs, [vc.ravel(), uc.ravel()], order=3, prefilter=False, mode="mirror")
        outside = self.resolution * np.hypot(u - uc, v - vc)
        return inner.reshape(u.shape) - outside


def padded_sdf(grid: OccupancyGrid, shape: tuple[int, int], pad: int) -> tuple[np.ndarray, tuple[float, float]]:
    """The grid's SDF [m] placed at the lower-left of a ``(shape[0] + 2 pad, shape[1] + 2 pad)`` array.

    Cells off the grid get minus their centre's distance to the grid rectangle, which continues the
    SDF's convention that outside the map is obstacle. Grids larger than ``shape`` raise ShapeError.
    Returns the array and the world origin of its cell (0, 0).
    """
    h, w = grid.shape
    if h > shape[0] or w > shape[1]:
        raise ShapeError(f"grid of {h} x {w} cells is larger than the {shape[0]} x {shape[1]} cells the "
                         "problem was compiled for (RefinerConfig.grid_shape)")
    return padded_values(grid.sdf, grid.origin, grid.resolution, shape, pad)


def padded_values(sdf: np.ndarray, origin: tuple[float, float], resolution: float, shape: tuple[int, int],
                  pad: int) -> tuple[np.ndarray, tuple[float, float]]:
    """:func:`padded_sdf` of a signed distance array ``sdf`` (h, w) [m] whose cell (0, 0) has its lower-left
    corner at ``origin`` [m], cells of ``resolution`` [m]; ``shape`` >= (h, w)."""
    h, w = sdf.shape
    res = resolution
    hp, wp = shape[0] + 2 * pad, shape[1] + 2 * pad
    ox, oy = origin[0] - pad * res, origin[1] - pad * res
    xs = ox + (np.arange(wp) + 0.5) * res
    ys = oy + (np.arange(hp) + 0.5) * res
    x0, x1, y0, y1 = origin[0], origin[0] + w * res, origin[1], origin[1] + h * res
    dx = np.maximum(np.maximum(x0 - xs, xs - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - ys, ys - y1), 0.0)
    # only the frame around the SDF is computed: beside it one of dx, dy is 0 (centres of its rows and
    # columns lie inside the rectangle), and hypot(d, 0) = d exactly
    values = np.empty((hp, wp))
    values[:pad] = np.hypot(dy[:pad, None], dx[None, :])
    values[pad + h:] = np.hypot(dy[pad + h:, None], dx[None, :])
    values[pad:pad + h, :pad] = dx[:pad]
    values[pad:pad + h, pad + w:] = dx[pad + w:]
    np.negative(values, out=values)
    values[pad:pad + h, pad:pad + w] = sdf
    return values, (ox, oy)


def spline_field(grid: OccupancyGrid, shape: tuple[int, int], pad: int, interpolate: bool = False) -> SplineField:
    """Cubic B-spline of :func:`padded_sdf`.

    By default the SDF values themselves are the coefficients (the Schoenberg quasi-interpolant): it
    reproduces linear fields exactly (the SDF beside a straight wall), never rings, and elsewhere is
    off by ``h^2 f'' / 6`` (at 0.2 m cells about 7 mm / r beside a convex corner r metres away, inside
    the margin), and needs no prefilter (1.4 ms per 160 x 160 map). ``interpolate=True`` prefilters
    (``spline_filter``) so the spline is exact at every cell centre instead.
    """
    values, origin = padded_sdf(grid, shape, pad)
    coeffs = spline_filter(values, order=3, mode="mirror") if interpolate else values
    coeffs.setflags(write=False)
    return SplineField(coeffs, origin, grid.resolution)


def _cubic_weights(t: Any) -> list[Any]:
    """Uniform cubic B-spline weights of the four nodes around fractional position ``t`` in [0, 1]."""
    t2 = t * t
    t3 = t2 * t
    return [(1 - t) ** 3 / 6, (3 * t3 - 6 * t2 + 4) / 6, (-3 * t3 + 3 * t2 + 3 * t + 1) / 6, t3 / 6]


def patch_values(cells: ca.SX, fl: ca.SX, coeffs16: ca.SX, shape: tuple[int, int], resolution: Any,
                 eps: float = 1e-3) -> ca.SX:
    """Field values (K, 1) [m] at points ``cells`` (2, K) in node coordinates (x, y) [cells], i.e.
    ``(world - origin) / resolution - 0.5``, from the floors ``fl`` (2, K) and the 16 coefficients
    around each point (16, K) that :func:`gather` picked. Smooth in ``cells`` (C2 inside the array)."""
    hp, wp = shape
    lo = [1.0, 1.0]
    hi = [wp - 3.0, hp - 3.0]
    out = []
    for k in range(cells.shape[1]):
        uc = [ca.fmin(ca.fmax(cells[r, k], lo[r]), hi[r]) for r in range(2)]
        wx = _cubic_weights(uc[0] - fl[0, k])
        wy = _cubic_weights(uc[1] - fl[1, k])
        val = 0
        for a in range(4):
            row = 0
            for b in range(4):
                row += wx[b] * coeffs16[4 * a + b, k]
            val += wy[a] * row
        off2 = (cells[0, k] - uc[0]) ** 2 + (cells[1, k] - uc[1]) ** 2
        out.append(val - resolution * (ca.sqrt(off2 + eps * eps) - eps))
    return ca.vertcat(*out)


#: the uniform cubic B-spline weights of :func:`_cubic_weights` as polynomials: ``w = [1, t, t^2, t^3] @ _CUBIC``
_CUBIC = np.array([[1.0, 4.0, 1.0, 0.0], [-3.0, 0.0, 3.0, 0.0], [3.0, -6.0, 3.0, 0.0], [-1.0, 3.0, -3.0, 1.0]]) / 6.0
_CUBIC_DT = _CUBIC[1:] * np.array([[1.0], [2.0], [3.0]])  # d/dt: [1, t, t^2] @ _CUBIC_DT


def _cubic_weights_np(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_cubic_weights` (K, 4) and their derivatives in ``t`` (K, 4), numpy."""
    powers = np.empty((t.size, 4))
    powers[:, 0] = 1.0
    powers[:, 1] = t
    np.multiply(t, t, out=powers[:, 2])
    np.multiply(powers[:, 2], t, out=powers[:, 3])
    return powers @ _CUBIC, powers[:, :3] @ _CUBIC_DT


_STENCIL_ROWS, _STENCIL_COLS = np.divmod(np.arange(16), 4)  # stencil slot 4 a + b: row offset a, column offset b


def patch_numpy(coeffs: np.ndarray, cells: np.ndarray, resolution: float, eps: float = 1e-3,
                gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`patch_values` in numpy on a whole coefficient array ``coeffs`` (Hp, Wp): values (K,) [m] at
    node coordinates ``cells`` (2, K) and their gradients (2, K) [m per node] in those coordinates (where a
    point is clamped, the spline part's derivative is zero, as CasADi's ``fmin``/``fmax`` give); None for
    the gradients when ``gradient`` is False."""
    hp, wp = coeffs.shape
    lo = 1.0
    ux = np.clip(cells[0], lo, wp - 3.0)
    uy = np.clip(cells[1], lo, hp - 3.0)
    fx, fy = np.floor(ux), np.floor(uy)
    wx, dwx = _cubic_weights_np(ux - fx)
    wy, dwy = _cubic_weights_np(uy - fy)
    base = (fy.astype(np.int64) - 1) * wp + (fx.astype(np.int64) - 1)
    c = coeffs.ravel()[base[:, None] + (_STENCIL_ROWS * wp + _STENCIL_COLS)]          # (K, 16)
    val = np.einsum("ka,kb,kab->k", wy, wx, c.reshape(-1, 4, 4), optimize=False)
    ox, oy = cells[0] - ux, cells[1] - uy
    root = np.sqrt(ox * ox + oy * oy + eps * eps)
    val = val - resolution * (root - eps)
    if not gradient:
        return val, None
    c4 = c.reshape(-1, 4, 4)
    gx = np.einsum("ka,kb,kab->k", wy, dwx, c4, optimize=False) * ((cells[0] > lo) & (cells[0] < wp - 3.0))
    gy = np.einsum("ka,kb,kab->k", dwy, wx, c4, optimize=False) * ((cells[1] > lo) & (cells[1] < hp - 3.0))
    return val, np.stack([gx - resolution * ox / root, gy - resolution * oy / root])


def gather(cells: ca.MX, coeffs: ca.MX, shape: tuple[int, int]) -> tuple[ca.MX, ca.MX]:
    """Floors (2, K) and the 4 x 4 stencils of coefficients (16, K) around points ``cells`` (2, K)
    [node coordinates], picked from the flattened (row-major) ``coeffs`` of ``shape`` (Hp, Wp) by
    parametric indexing, so the map is plain parameter data. Both are constants for differentiation
    (the floor's derivative is zero; the function is declared non-differentiable, which also spares
    copying the coefficients): derivatives flow through :func:`patch_values` alone."""
    hp, wp = shape
    k = cells.shape[1]
    u = ca.MX.sym("u", 2, k)
    c = ca.MX.sym("c", hp * wp)
    lo = ca.repmat(ca.DM([1.0, 1.0]), 1, k)
    hi = ca.repmat(ca.DM([wp - 3.0, hp - 3.0]), 1, k)
    fl = ca.floor(ca.fmin(ca.fmax(u, lo), hi))
    base = (fl[1, :] - 1) * wp + (fl[0, :] - 1)
    offsets = ca.DM([a * wp + b for a in range(4) for b in range(4)])
    idx = ca.repmat(base, 16, 1) + ca.repmat(offsets, 1, k)
    fn = ca.Function("sdf_gather", [u, c], [fl, c[idx]], {"is_diff_in": [False, False], "is_diff_out": [False, False]})
    fl_out, c16 = fn(cells, coeffs)
    return fl_out, c16


def pooled_grid(grid: OccupancyGrid, region: tuple[float, float, float, float], nodes: tuple[int, int],
                min_spacing: float) -> OccupancyGrid:
    """The part of ``grid`` under ``region`` ``(xmin, xmax, ymin, ymax)`` [m], in the grid's own frame and
    axes, with its cells merged into blocks of ``k x k`` (a block is occupied when any of its cells is).

    ``k`` is the smallest integer that makes the block at least ``min_spacing`` metres and fits the region
    into ``nodes`` (rows, columns) blocks, so one compiled problem serves every map and resolution. The
    blocks start at a cell edge of the grid, so every block is a union of whole grid cells: the pooled map
    contains the grid's obstacles and its distance field never overstates a clearance (it understates it
    by at most ``(k - 1) * resolution * sqrt(2)``). Blocks beyond the grid count as occupied (off the map).
    """
    r = grid.resolution
    ox, oy = grid.origin
    h, w = grid.shape
    j0 = min(max(int(math.floor((region[0] - ox) / r)), 0), w - 1)
    j1 = min(max(int(math.ceil((region[1] - ox) / r)), j0 + 1), w)
    i0 = min(max(int(math.floor((region[2] - oy) / r)), 0), h - 1)
    i1 = min(max(int(math.ceil((region[3] - oy) / r)), i0 + 1), h)
    k = max(1, int(math.ceil(min_spacing / r - 1e-9)),
            int(math.ceil((i1 - i0) / nodes[0])), int(math.ceil((j1 - j0) / nodes[1])))
    rows, cols = -(-(i1 - i0) // k), -(-(j1 - j0) // k)
    rows, cols = max(rows, 2), max(cols, 2)
    i1, j1 = min(i0 + rows * k, h), min(j0 + cols * k, w)  # whole blocks of map cells where the map allows
    occ = np.ones((rows * k, cols * k), dtype=bool)
    occ[:i1 - i0, :j1 - j0] = grid.occupied[i0:i1, j0:j1]
    if k > 1:
        occ = block_any(occ, k)
    return OccupancyGrid(occ, k * r, (ox + j0 * r, oy + i0 * r))
