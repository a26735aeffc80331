"""Occupancy grids (ROS convention), their signed distance field, file formats and local windows.

Convention (docs/design.md §2): ``occupied[i, j]``, row ``i`` along y, column ``j`` along x; cell ``(i, j)``
covers ``x in [ox + j*res, ox + (j+1)*res)`` and ``y in [oy + i*res, oy + (i+1)*res)``.
Images have row 0 at the top, so readers and writers flip them, as ROS ``map_server`` does.

Unknown cells (ROS ``-1``, a negative value in any numeric array, an image pixel between the
thresholds) follow one policy everywhere: occupied unless a loader is told ``unknown_occupied=False``.
A planner that treats unknown space as free may plan through a wall it has not seen yet.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import distance_transform_edt

from ._array import array_module, is_torch
from .collision import rectangle_collides
from .errors import InputError, MapFileError, ShapeError, as_float_array, check_finite_scalar
from .geometry import Pose, to_world
from .local_window import LOCAL_EXTENT, LOCAL_ORIGIN, LOCAL_REAR, LOCAL_RESOLUTION, LOCAL_SIZE  # noqa: F401 (re-exported)
from .raster import window_occupancy
from .ros_pose import grid_frame, message_field


class MapAssumptionWarning(UserWarning):
    """A map file was read with a resolution or origin the file does not carry and the caller did not give."""


def _occupancy(values: np.ndarray, unknown_occupied: bool, threshold: float) -> np.ndarray:
    """Boolean occupancy of numeric ``values``: above ``threshold`` occupied, negative = unknown."""
    if not np.issubdtype(values.dtype, np.number):
        raise InputError(f"occupied must be boolean or numeric, got dtype {values.dtype}")
    if not np.all(np.isfinite(values)):
        raise InputError("occupied contains NaN or infinity")
    occ = values > threshold
    if unknown_occupied:
        occ |= values < 0
    return occ


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A boolean occupancy grid: ``occupied`` (H, W), cell size ``resolution`` [m], ``origin`` (x, y) [m]
    of the lower-left corner of cell (0, 0). The array is copied and made read-only.

    A numeric ``occupied`` is read as occupancy values: above 0.5 occupied, negative (ROS ``-1``)
    unknown and therefore occupied. :meth:`from_array` sets the threshold and the unknown policy,
    :meth:`from_ros` reads a ``nav_msgs/OccupancyGrid`` message."""

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        occ = self.occupied
        if is_torch(occ):
            occ = occ.detach().cpu().numpy()
        if not isinstance(occ, np.ndarray):
            raise InputError(f"occupied must be a numpy array, got {type(occ).__name__}")
        if occ.ndim != 2 or occ.shape[0] < 2 or occ.shape[1] < 2:
            raise ShapeError(f"occupied must be a 2-D array of at least 2 x 2 cells, got shape {occ.shape}")
        if occ.dtype != np.bool_:
            occ = _occupancy(occ, True, 0.5)
        occ = np.array(occ, dtype=bool, copy=True)
        occ.setflags(write=False)
        res = check_finite_scalar(self.resolution, "resolution")
        if res <= 0:
            raise InputError(f"resolution must be positive, got {res}")
        origin = as_float_array(self.origin, "origin", shape=(2,))
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", (float(origin[0]), float(origin[1])))

    # ----------------------------------------------------------------- constructors
    def cells(self, i0: int, i1: int, j0: int, j1: int) -> "OccupancyGrid":
        """Rows ``i0:i1`` and columns ``j0:j1`` (in range, at least 2 x 2) as a grid in the same frame, sharing
        this grid's read-only array instead of copying it (a crop of a 0.05 m map under the planner's window
        is about 0.5 M cells, copied on every plan otherwise); nothing is validated again."""
        crop = object.__new__(type(self))
        object.__setattr__(crop, "occupied", self.occupied[i0:i1, j0:j1])
        object.__setattr__(crop, "resolution", self.resolution)
        object.__setattr__(crop, "origin", (self.origin[0] + j0 * self.resolution, self.origin[1] + i0 * self.resolution))
        return crop

    @classmethod
    def empty(cls, shape: tuple[int, int] = (LOCAL_SIZE, LOCAL_SIZE), resolution: float = LOCAL_RESOLUTION,
              origin: tuple[float, float] = LOCAL_ORIGIN) -> "OccupancyGrid":
        """An obstacle-free grid; defaults to the paper's local window."""
        return cls(np.zeros(shape, dtype=bool), resolution, origin)

    def with_box(self, xmin: float, xmax: float, ymin: float, ymax: float) -> "OccupancyGrid":
        """A copy with every cell that overlaps the open box ``(xmin, xmax) x (ymin, ymax)`` [m] occupied."""
        ox, oy = self.origin
        r = self.resolution
        j0 = max(int(math.floor((xmin - ox) / r)), 0)
        j1 = min(int(math.ceil((xmax - ox) / r)), self.width)
        i0 = max(int(math.floor((ymin - oy) / r)), 0)
        i1 = min(int(math.ceil((ymax - oy) / r)), self.height)
        occ = self.occupied.copy()
        if j1 > j0 and i1 > i0:
            occ[i0:i1, j0:j1] = True
        return OccupancyGrid(occ, r, self.origin)

    @classmethod
    def from_array(cls, values: Any, resolution: float, origin: tuple[float, float] = (0.0, 0.0),
                   unknown_occupied: bool = True, occupied_threshold: float = 0.5) -> "OccupancyGrid":
        """Occupancy from numeric ``values`` (H, W), ROS row order: a cell is occupied when its value is
        above ``occupied_threshold``; negative values (ROS ``-1``) are unknown and occupied unless
        ``unknown_occupied=False``. Boolean arrays are taken as they are."""
        arr = values.detach().cpu().numpy() if is_torch(values) else np.asarray(values)
        if arr.dtype != np.bool_:
            if not isinstance(unknown_occupied, (bool, np.bool_)):
                raise InputError(f"unknown_occupied must be a bool, got {unknown_occupied!r}")
            arr = _occupancy(arr, bool(unknown_occupied), check_finite_scalar(occupied_threshold, "occupied_threshold"))
        return cls(arr, resolution, origin)

    @classmethod
    def from_rotated(cls, occupied: Any, resolution: float, frame: Pose,
                     target_resolution: float | None = None) -> "OccupancyGrid":
        """Resample a grid whose axes are rotated (a ROS map origin with a yaw) into an axis-aligned one.

        ``occupied`` (H, W) boolean in the grid's own rows and columns, ``resolution`` [m] its cell size,
        ``frame`` the pose (x, y [m], yaw [rad]) of the lower-left corner of cell (0, 0) and of the grid
        axes. The result has cells of ``target_resolution`` (default ``resolution``) aligned with the
        frame ``frame`` is given in, covering the rotated map's bounding box. Conservative, exactly: a
        target cell is occupied when its interior overlaps the interior of an occupied source cell or
        reaches off the source map, so a footprint that is free on the result is free on the source
        (obstacles grow by up to about one cell), by :func:`nnwarmstart.raster.window_occupancy`. With a zero
        yaw the cells are copied unchanged.
        """
        if not isinstance(frame, Pose):
            raise InputError(f"frame must be a Pose, got {type(frame).__name__}")
        src = cls(occupied, resolution, (0.0, 0.0))
        r = src.resolution
        rt = r if target_resolution is None else check_finite_scalar(target_resolution, "target_resolution")
        if rt <= 0:
            raise InputError(f"target_resolution must be positive, got {rt}")
        c, s = math.cos(frame.theta), math.sin(frame.theta)
        if abs(s) < 1e-12 and c > 0 and rt == r:
            return cls(src.occupied, r, (frame.x, frame.y))
        h, w = src.shape
        corners = to_world(np.array([[0.0, 0.0], [w * r, 0.0], [w * r, h * r], [0.0, h * r]]), frame)
        ox, oy = (float(v) for v in corners.min(axis=0))
        wt = max(int(math.ceil((corners[:, 0].max() - ox) / rt - 1e-9)), 2)
        ht = max(int(math.ceil((corners[:, 1].max() - oy) / rt - 1e-9)), 2)
        # the target grid is a window on the source whose frame, in the source's own frame, is frame's inverse
        inverse = Pose(0.0, 0.0, 0.0).relative_to(frame)
        return cls(window_occupancy(src, inverse, (ht, wt), rt, (ox, oy), outside_occupied=True), rt, (ox, oy))

    @classmethod
    def from_ros(cls, msg: Any, unknown_occupied: bool = True, occupied_threshold: float = 50.0,
                 rotated: str = "resample") -> "OccupancyGrid":
        """From an object shaped like ``nav_msgs/msg/OccupancyGrid`` (no rclpy needed); see
        :func:`nnwarmstart.ros.grid_from_ros` for the unknown policy, the threshold and rotated origins."""
        return grid_from_ros(msg, unknown_occupied, occupied_threshold, rotated)

    # ----------------------------------------------------------------- geometry
    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) = (rows along y, columns along x)."""
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def height(self) -> int:
        return self.occupied.shape[0]

    @property
    def width(self) -> int:
        return self.occupied.shape[1]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the covered area [m]."""
        ox, oy = self.origin
        return ox, ox + self.width * self.resolution, oy, oy + self.height * self.resolution

    def world_to_cell(self, points: Any) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices ``(i, j)`` of world points ``(..., 2)`` (may lie outside the grid)."""
        p = as_float_array(points, "points")
        if p.shape[-1:] != (2,):
            raise ShapeError(f"points must have shape (..., 2), got {p.shape}")
        j = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        i = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return i, j

    def cell_centres(self, i: Any, j: Any) -> np.ndarray:
        """World coordinates ``(..., 2)`` of the centres of cells ``(i, j)``."""
        i = np.asarray(i, dtype=np.float64)
        j = np.asarray(j, dtype=np.float64)
        return np.stack([self.origin[0] + (j + 0.5) * self.resolution,
                         self.origin[1] + (i + 0.5) * self.resolution], -1)

    def contains(self, points: Any) -> np.ndarray:
        """Boolean ``(...)``: which world points ``(..., 2)`` lie inside the grid."""
        i, j = self.world_to_cell(points)
        return (i >= 0) & (i < self.height) & (j >= 0) & (j < self.width)

    def contains_point(self, x: float, y: float) -> bool:
        """:meth:`contains` for one point ``(x, y)`` [m], on Python floats (the same cell arithmetic)."""
        j = math.floor((float(x) - self.origin[0]) / self.resolution)
        i = math.floor((float(y) - self.origin[1]) / self.resolution)
        return 0 <= i < self.height and 0 <= j < self.width

    def occupied_at(self, points: Any, outside: bool = True) -> np.ndarray:
        """Boolean ``(...)``: occupancy of the cells holding world points; ``outside`` for points off the grid."""
        i, j = self.world_to_cell(points)
        inside = (i >= 0) & (i < self.height) & (j >= 0) & (j < self.width)
        out = np.full(i.shape, bool(outside))
        out[inside] = self.occupied[i[inside], j[inside]]
        return out

    def rectangle_collides(self, corners: Any) -> bool:
        """Whether the rectangle with ``corners`` (4, 2) [m], in order around it, collides with an occupied
        cell (overlap or touch, the one contact rule of :mod:`nnwarmstart.collision`) or leaves the grid.
        Exact, for a few footprints such as a planner's start and goal."""
        return rectangle_collides(self, corners)

    # ----------------------------------------------------------------- distance field
    @cached_property
    def sdf(self) -> np.ndarray:
        """Signed distance [m] from each cell centre to the nearest obstacle boundary, (H, W) float64.

        Positive in free space, negative inside obstacles: the distance from the cell centre to the
        square of the nearest cell of the other kind (nearest by centre distance, so exact for
        straight and diagonal neighbours). Space outside the grid counts as an obstacle, so the field
        also keeps footprints on the map. Computed once and cached.
        """
        occ = np.pad(self.occupied, 1, constant_values=True)
        d_free = _distance_to_squares(occ) * self.resolution
        if occ.all():
            d_occ = np.full(occ.shape, float(max(occ.shape)) * self.resolution)
        else:
            d_occ = _distance_to_squares(~occ) * self.resolution
        field = np.where(occ, -d_occ, d_free)[1:-1, 1:-1]
        field = np.ascontiguousarray(field)
        field.setflags(write=False)
        return field

    def sdf_at(self, points: Any) -> Any:
        """Bilinearly interpolated signed distance [m] at world points ``(..., 2)`` (numpy or torch).

        Beyond the outermost cell centres the value decreases linearly with the distance outside,
        so it stays negative off the map. With a torch input the result is differentiable.
        """
        if is_torch(points):
            import torch

            values = torch.tensor(np.array(self.sdf), dtype=points.dtype, device=points.device)
        else:
            points = as_float_array(points, "points")
            values = self.sdf
        if points.shape[-1] != 2:
            raise ShapeError(f"points must have shape (..., 2), got {tuple(points.shape)}")
        return bilinear(values, points, self.resolution, self.origin)

    # ----------------------------------------------------------------- local window
    def local(self, start: Pose, size: int = LOCAL_SIZE, resolution: float = LOCAL_RESOLUTION,
              rear: float = LOCAL_REAR, outside_occupied: bool = True) -> "OccupancyGrid":
        """Resample this map into ``start``'s frame as the network expects (docs/design.md §2, §11).

        The result is ``size x size`` cells of ``resolution`` metres with the car at the origin
        heading +x, ``rear`` metres from the rear edge and centred across. Truly conservative at any
        heading and source resolution: a local cell is occupied exactly when its square overlaps an
        occupied source cell with positive area (or leaves the source map when ``outside_occupied``),
        by an exact area test on a crop of the map (:func:`nnwarmstart.raster.window_occupancy`).
        So it inflates obstacles by up to a window cell: an input for the network, never the judge.
        """
        if not isinstance(start, Pose):
            raise InputError(f"start must be a Pose, got {type(start).__name__}")
        if int(size) < 2:
            raise InputError(f"size must be >= 2, got {size}")
        resolution = check_finite_scalar(resolution, "resolution")
        if resolution <= 0:
            raise InputError(f"resolution must be positive, got {resolution}")
        size = int(size)
        origin = (-float(rear), -size * resolution / 2.0)
        occ = window_occupancy(self, start, size, resolution, origin, outside_occupied)
        return OccupancyGrid(occ, resolution, origin)

    # ----------------------------------------------------------------- files
    @classmethod
    def load(cls, path: str | Path, resolution: float | None = None,
             origin: tuple[float, float] | None = None, unknown_occupied: bool = True) -> "OccupancyGrid":
        """Read a map by suffix: ROS ``.yaml`` (+ image), ``.png``/``.pgm`` image, or ``.npy`` array.

        ``resolution`` and ``origin`` are needed for images and arrays, which do not carry them; when
        left out, the paper's local window is assumed (0.2 m, origin (-1.4, -12.8) m: the car at the
        origin) and a :class:`MapAssumptionWarning` says so. YAML carries its own and refuses them.
        Unknown cells are occupied unless ``unknown_occupied=False``.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix in (".yaml", ".yml"):
            if resolution is not None or origin is not None:
                raise InputError("a ROS YAML map carries its own resolution and origin; do not pass them")
            return cls.from_ros_yaml(path, unknown_occupied=unknown_occupied)
        res = LOCAL_RESOLUTION if resolution is None else resolution
        org = LOCAL_ORIGIN if origin is None else origin
        if suffix in (".png", ".pgm", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff"):
            grid = cls.from_image(path, res, org, unknown_occupied=unknown_occupied)
        elif suffix == ".npy":
            grid = cls.from_npy(path, res, org, unknown_occupied=unknown_occupied)
        else:
            raise MapFileError(f"{path}: unknown map format {suffix!r} (use .yaml, .png, .pgm or .npy)")
        assumed = [f"resolution {res} m"] * (resolution is None) + [f"origin {tuple(org)} m"] * (origin is None)
        if assumed:
            warnings.warn(f"{path}: the file carries no geometry; assumed {' and '.join(assumed)} (the paper's "
                          "local window with the car at the origin); pass resolution and origin to silence this",
                          MapAssumptionWarning, stacklevel=2)
        return grid

    @classmethod
    def from_image(cls, path: str | Path, resolution: float, origin: tuple[float, float] = (0.0, 0.0),
                   negate: bool = False, occupied_thresh: float = 0.65, free_thresh: float = 0.196,
                   unknown_occupied: bool = True) -> "OccupancyGrid":
        """Read an image as ROS ``map_server`` does (dark = occupied unless ``negate``); unknown
        pixels (between the thresholds) count as occupied unless ``unknown_occupied=False``."""
        from PIL import Image, UnidentifiedImageError

        path = Path(path)
        try:
            with Image.open(path) as img:
                pix = np.asarray(img.convert("L"), dtype=np.float64)
        except FileNotFoundError as exc:
            raise MapFileError(f"{path}: no such map image") from exc
        except (UnidentifiedImageError, OSError, ValueError) as exc:
            raise MapFileError(f"{path}: not a readable image ({exc})") from exc
        occ_prob = pix / 255.0 if negate else (255.0 - pix) / 255.0
        occupied = occ_prob > occupied_thresh
        if unknown_occupied:
            occupied |= occ_prob >= free_thresh
        try:
            return cls(np.flipud(occupied), resolution, origin)
        except ShapeError as exc:
            raise MapFileError(f"{path}: {exc}") from exc

    def to_image(self, path: str | Path) -> Path:
        """Write a PNG or PGM (by suffix): occupied 0 (black), free 254, row 0 at the top."""
        from PIL import Image

        path = Path(path)
        pix = np.where(np.flipud(self.occupied), 0, 254).astype(np.uint8)
        path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(pix, mode="L").save(path)
        return path

    @classmethod
    def from_ros_yaml(cls, path: str | Path, unknown_occupied: bool = True) -> "OccupancyGrid":
        """Read a ROS ``map_server`` YAML file and the image it names. A non-zero yaw in ``origin`` is
        resampled conservatively into cells aligned with the map frame (:meth:`from_rotated`)."""
        import yaml

        path = Path(path)
        try:
            meta = yaml.safe_load(path.read_text())
        except FileNotFoundError as exc:
            raise MapFileError(f"{path}: no such map file") from exc
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise MapFileError(f"{path}: not a readable YAML map ({exc})") from exc
        if not isinstance(meta, dict) or "image" not in meta or "resolution" not in meta:
            raise MapFileError(f"{path}: a ROS map YAML needs at least 'image' and 'resolution'")
        origin = meta.get("origin", [0.0, 0.0, 0.0])
        try:
            ox, oy = float(origin[0]), float(origin[1])
            yaw = float(origin[2]) if len(origin) > 2 else 0.0
            res = float(meta["resolution"])
        except (TypeError, ValueError, IndexError) as exc:
            raise MapFileError(f"{path}: malformed 'origin' or 'resolution' ({exc})") from exc
        image = Path(str(meta["image"]))
        if not image.is_absolute():
            image = path.parent / image
        try:
            grid = cls.from_image(image, res, (ox, oy), negate=bool(meta.get("negate", 0)),
                                  occupied_thresh=float(meta.get("occupied_thresh", 0.65)),
                                  free_thresh=float(meta.get("free_thresh", 0.196)), unknown_occupied=unknown_occupied)
            return grid if yaw == 0.0 else cls.from_rotated(grid.occupied, res, Pose(ox, oy, yaw))
        except InputError as exc:
            raise MapFileError(f"{path}: {exc}") from exc

    def to_ros_yaml(self, path: str | Path) -> Path:
        """Write ``path`` (YAML) and a PGM image beside it, readable by ROS ``map_server``."""
        import yaml

        path = Path(path)
        image = path.with_suffix(".pgm")
        self.to_image(image)
        meta = {"image": image.name, "resolution": self.resolution,
                "origin": [self.origin[0], self.origin[1], 0.0], "negate": 0,
                "occupied_thresh": 0.65, "free_thresh": 0.196}
        path.write_text(yaml.safe_dump(meta, sort_keys=False))
        return path

    @classmethod
    def from_npy(cls, path: str | Path, resolution: float, origin: tuple[float, float] = (0.0, 0.0),
                 unknown_occupied: bool = True) -> "OccupancyGrid":
        """Read a 2-D boolean or numeric ``.npy`` array in ROS row order (row 0 = lowest y); numeric
        values as :meth:`from_array` reads them (above 0.5 occupied, negative unknown)."""
        path = Path(path)
        try:
            arr = np.load(path, allow_pickle=False)
        except FileNotFoundError as exc:
            raise MapFileError(f"{path}: no such map file") from exc
        except (OSError, ValueError) as exc:
            raise MapFileError(f"{path}: not a readable .npy array ({exc})") from exc
        try:
            return cls.from_array(arr, resolution, origin, unknown_occupied=unknown_occupied)
        except ShapeError as exc:
            raise MapFileError(f"{path}: {exc}") from exc

    def to_npy(self, path: str | Path) -> Path:
        """Write the boolean array (resolution and origin are not stored in ``.npy``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, np.asarray(self.occupied))
        return path


def _distance_to_squares(target: np.ndarray) -> np.ndarray:
    """In cells: for each cell not in ``target``, the distance from its centre to the square of the
    ``target`` cell with the nearest centre (0 for cells in ``target``)."""
    ii, jj = distance_transform_edt(~target, return_distances=False, return_indices=True)
    rows, cols = np.indices(target.shape)
    di = np.maximum(np.abs(ii - rows) - 0.5, 0.0)
    dj = np.maximum(np.abs(jj - cols) - 0.5, 0.0)
    return np.where(target, 0.0, np.hypot(di, dj))


#: [cells] how far :attr:`OccupancyGrid.sdf`'s free-space value (and :func:`region_sdf`'s), the distance to
#: the square of the occupied cell with the nearest *centre*, can exceed the distance to the nearest
#: occupied square: (sqrt 2 - 1) / 2, as for offsets (0, 7) and (5, 5) (plus rounding)
SQUARE_SLACK = (math.sqrt(2.0) - 1.0) / 2.0 + 1e-9


#: tables of :func:`_offset_table` up to this many offsets are kept (the refiner's regions, at most its
#: compiled field shape: 320 x 320 for the default); larger ones are built per call
_TABLE_CACHE_MAX = 512 * 512


@functools.lru_cache(maxsize=8)
def _offset_table(rows: int, cols: int, resolution: float) -> np.ndarray:
    """:func:`region_sdf`'s values [m] for every offset ``(di, dj)`` [cells] in ``[0, rows) x [0, cols)`` from a
    cell to the transform's target, flattened: entry ``di * cols + dj`` for a free cell (the distance to the
    target's square, ``sqrt(max(2 di - 1, 0)^2 + max(2 dj - 1, 0)^2) / 2`` cells), entry ``rows * cols + di *
    cols + dj`` for an occupied one (``-(sqrt(di^2 + dj^2) + 1/2)`` cells), read-only: one gather per call
    instead of a dozen passes over the region. The squares are integers, so only the square roots are floats."""
    di, dj = np.arange(rows, dtype=np.int64)[:, None], np.arange(cols, dtype=np.int64)[None, :]
    hi, hj = np.maximum(2 * di - 1, 0), np.maximum(2 * dj - 1, 0)
    free = np.sqrt(hi * hi + hj * hj, dtype=np.float64)
    free *= 0.5
    inside = np.sqrt(di * di + dj * dj, dtype=np.float64)
    inside += 0.5
    np.negative(inside, out=inside)
    table = np.concatenate([free.ravel(), inside.ravel()])
    table *= resolution
    table.setflags(write=False)
    return table


def region_sdf(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """A signed distance field [m] (h, w) of the occupancy ``occupied`` (h, w) of cells of ``resolution``
    [m], beyond which everything counts as occupied, from one Euclidean feature transform instead of the two
    of ``OccupancyGrid.sdf`` (``optimizer``'s field on a pooled region of a user's map, where those two were
    the largest cost of a world-frame call after the network).

    The transform's targets are the *boundary* cells: occupied cells with a free 4-neighbour. A free cell's
    nearest occupied cell by centre is always a boundary cell (an interior one has a neighbour one step
    closer), so in free space this is ``OccupancyGrid.sdf``'s rule: the distance from the cell centre to the
    square of the nearest occupied cell by centre (the same value, up to which of several equally near
    centres the transform picks); it is what the certified-clear pre-test of the verification relies on.
    Inside obstacles it is ``-(d + 1/2)`` cells, ``d`` the centre distance to the nearest boundary cell:
    ``-1/2`` cell on the boundary as in ``OccupancyGrid.sdf``, and for deeper cells the depth to within a
    cell (it only steers the optimizer out of obstacles; nothing certifies with negative values). So the
    field is 1-Lipschitz in cells across the boundary, as the two-transform field is. The values for each
    integer offset to the target come from a table (:func:`_offset_table`, one gather)."""
    h, w = occupied.shape
    occ = np.ones((h + 4, w + 4), dtype=bool)
    occ[2:-2, 2:-2] = occupied
    # boundary cells of the map padded by one ring of obstacle (the outer ring here only supplies neighbours)
    edge = occ[1:-1, 1:-1].copy()
    full = occ[:-2, 1:-1] & occ[2:, 1:-1]
    full &= occ[1:-1, :-2]
    full &= occ[1:-1, 2:]
    edge &= ~full
    if not edge.any():  # no free cell: everything is deep inside
        return np.full((h, w), -float(max(h, w) + 2) * resolution)
    ii, jj = distance_transform_edt(~edge, return_distances=False, return_indices=True)
    # offsets are at most h rows and w columns; table sizes in steps of 64, so regions share tables
    rows, cols = -(-(h + 1) // 64) * 64, -(-(w + 1) // 64) * 64
    di = ii[1:-1, 1:-1].astype(np.int64)
    di -= np.arange(1, h + 1)[:, None]  # [cells], integers
    np.abs(di, out=di)
    dj = jj[1:-1, 1:-1] - np.arange(1, w + 1, dtype=jj.dtype)[None, :]
    np.abs(dj, out=dj)
    di *= cols
    di += dj
    di += occupied * (rows * cols)
    table = _offset_table if rows * cols <= _TABLE_CACHE_MAX else _offset_table.__wrapped__
    return table(rows, cols, float(resolution)).take(di)


def bilinear(values: Any, points: Any, resolution: float, origin: tuple[float, float]) -> Any:
    """Bilinear interpolation of cell-centred ``values`` (H, W) or (B, H, W) at ``points`` (..., 2)
    or (B, ..., 2), numpy or torch. Outside the centres it continues the border value minus the
    distance outside. Shared by the grid lookup, the training losses and anything else that samples
    a field on a grid."""
    xp = array_module(values, points)
    h, w = values.shape[-2], values.shape[-1]
    u = (points[..., 0] - origin[0]) / resolution - 0.5
    v = (points[..., 1] - origin[1]) / resolution - 0.5
    uc = xp.clip(u, 0.0, w - 1.0)
    vc = xp.clip(v, 0.0, h - 1.0)
    j0 = xp.clip(xp.floor(uc), 0, w - 2)
    i0 = xp.clip(xp.floor(vc), 0, h - 2)
    fu = uc - j0
    fv = vc - i0
    if xp is np:
        j0, i0 = j0.astype(np.int64), i0.astype(np.int64)
    else:
        j0, i0 = j0.long(), i0.long()
    idx = i0 * w + j0
    if values.ndim == 2:
        flat = values.reshape(-1)

        def take(k: Any) -> Any:
            return flat[k]
    else:
        b = values.shape[0]
        flat = values.reshape(b, -1)
        shape = idx.shape

        def take(k: Any) -> Any:
            k2 = k.reshape(b, -1)
            got = np.take_along_axis(flat, k2, 1) if xp is np else xp.take_along_dim(flat, k2, 1)
            return got.reshape(shape)
    v00, v01, v10, v11 = take(idx), take(idx + 1), take(idx + w), take(idx + w + 1)
    interp = (v00 * (1 - fu) + v01 * fu) * (1 - fv) + (v10 * (1 - fu) + v11 * fu) * fv
    outside = xp.sqrt((u - uc) ** 2 + (v - vc) ** 2 + 1e-12) - 1e-6
    return interp - outside * resolution


def bilinear_batch(values: Any, points: Any, resolution: float, origin: tuple[float, float]) -> Any:
    """The field of :func:`bilinear` for torch batches, computed by one fused ``grid_sample`` kernel:
    ``values`` (B, H, W), ``points`` (B, ..., 2) -> (B, ...). Same values (to float rounding) and
    differentiable in ``points``; several times faster in training, where it is called on ~1e5 points."""
    import torch
    import torch.nn.functional as F

    if not (is_torch(values) and is_torch(points)) or values.ndim != 3 or points.shape[0] != values.shape[0]:
        raise ShapeError("bilinear_batch needs torch values (B, H, W) and points (B, ..., 2) with the same B")
    h, w = values.shape[-2], values.shape[-1]
    u = (points[..., 0] - origin[0]) / resolution - 0.5
    v = (points[..., 1] - origin[1]) / resolution - 0.5
    grid = torch.stack([(2.0 * u + 1.0) / w - 1.0, (2.0 * v + 1.0) / h - 1.0], -1).reshape(points.shape[0], -1, 1, 2)
    interp = F.grid_sample(values[:, None].to(points.dtype), grid, mode="bilinear", padding_mode="border",
                           align_corners=False).reshape(points.shape[:-1])
    uc = torch.clamp(u, 0.0, w - 1.0)
    vc = torch.clamp(v, 0.0, h - 1.0)
    outside = torch.sqrt((u - uc) ** 2 + (v - vc) ** 2 + 1e-12) - 1e-6
    return interp - outside * resolution


def is_local_window(grid: "OccupancyGrid") -> bool:
    """True when ``grid`` has the local window's cells: ``LOCAL_SIZE`` squared cells of ``LOCAL_RESOLUTION``
    with its lower-left corner at ``LOCAL_ORIGIN`` (the network's input)."""
    # np.allclose's test (rtol 1e-5, atol 1e-8) on the two origin coordinates, without its array overhead
    return (grid.shape == (LOCAL_SIZE, LOCAL_SIZE) and math.isclose(grid.resolution, LOCAL_RESOLUTION)
            and all(abs(a - b) <= 1e-8 + 1e-5 * abs(b) for a, b in zip(grid.origin, LOCAL_ORIGIN)))


def require_local_window(grid: Any) -> None:
    """Raise a typed error unless ``grid`` is an :class:`OccupancyGrid` with the local window's cells."""
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    if not is_local_window(grid):
        raise ShapeError(f"the network needs the local window ({LOCAL_SIZE} x {LOCAL_SIZE} cells of "
                         f"{LOCAL_RESOLUTION} m, origin {LOCAL_ORIGIN}); use OccupancyGrid.local(start)")


def footprint_in_window(corners: Any) -> bool:
    """Whether footprint ``corners`` (4, 2) [m], given in the start's frame, lie inside the local window."""
    c = np.asarray(corners, dtype=np.float64)
    x0, x1, y0, y1 = LOCAL_EXTENT
    return bool(c[:, 0].min() >= x0 and c[:, 0].max() <= x1 and c[:, 1].min() >= y0 and c[:, 1].max() <= y1)


# ---------------------------------------------------------------------- ROS messages
#: ``rotated`` choices of :func:`grid_from_ros`.
ROTATED = ("resample", "grid")


def grid_from_ros(msg: Any, unknown_occupied: bool = True, occupied_threshold: float = 50.0,
                  rotated: str = "resample") -> OccupancyGrid:
    """An :class:`OccupancyGrid` from a ``nav_msgs/msg/OccupancyGrid``-shaped object.

    Reads ``info.resolution`` [m], ``info.width``, ``info.height``, ``info.origin`` (a Pose) and
    ``data`` (``width * height`` values, row-major from cell (0, 0) at the origin, ``-1`` unknown).
    A cell is occupied when its value exceeds ``occupied_threshold`` (in 0..100) or, with
    ``unknown_occupied`` (default), when it is unknown. ``rotated`` (:mod:`nnwarmstart.ros`): ``"resample"``
    (default) returns a grid in the message's frame, ``"grid"`` the exact cells in :func:`grid_frame`.
    Malformed messages raise :class:`MapFileError` (a bad field value :class:`InputError`).
    """
    if rotated not in ROTATED:
        raise InputError(f"rotated must be one of {ROTATED}, got {rotated!r}")
    threshold = check_finite_scalar(occupied_threshold, "occupied_threshold")
    if not 0.0 <= threshold < 100.0:
        raise InputError(f"occupied_threshold must lie in [0, 100), got {threshold}")
    info = message_field(msg, "info", "map")
    res = check_finite_scalar(message_field(info, "resolution", "map.info"), "map.info.resolution")
    try:
        width, height = int(message_field(info, "width", "map.info")), int(message_field(info, "height", "map.info"))
    except (TypeError, ValueError) as exc:
        raise MapFileError(f"map.info.width and height must be integers ({exc})") from exc
    frame = grid_frame(msg)
    data = message_field(msg, "data", "map")
    if isinstance(data, (bytes, bytearray, memoryview)):
        values = np.frombuffer(bytes(data), dtype=np.int8)
    else:
        try:
            values = np.asarray(data)
        except (TypeError, ValueError) as exc:
            raise MapFileError(f"map.data is not numeric ({exc})") from exc
        if values.dtype == object or not np.issubdtype(values.dtype, np.number):
            raise MapFileError(f"map.data must hold integers, got dtype {values.dtype}")
    if values.ndim != 1 or values.size != width * height or width < 2 or height < 2:
        raise MapFileError(f"map.data holds {values.size} values; info says {width} x {height} (at least 2 x 2)")
    if not np.issubdtype(values.dtype, np.integer):
        if not np.all(np.isfinite(values)) or np.any(values != np.round(values)):
            raise MapFileError("map.data must hold integers (-1 unknown, 0..100)")
    values = values.astype(np.int16)
    if values.min() < -1 or values.max() > 100:
        raise MapFileError(f"map.data values must be -1 (unknown) or 0..100, found {values.min()}..{values.max()}")
    cells = values.reshape(height, width)
    occupied = cells > threshold
    if unknown_occupied:
        occupied |= cells < 0
    if rotated == "grid":
        return OccupancyGrid(occupied, res, (0.0, 0.0))
    return OccupancyGrid.from_rotated(occupied, res, frame)
