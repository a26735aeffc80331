"""ROS 2 message adapters that need no ROS installation: duck-typed readers and message-shaped writers.

A car's planning node receives ``nav_msgs/msg/OccupancyGrid`` and ``geometry_msgs/msg/Pose`` and
publishes ``nav_msgs/msg/Path``. The readers here accept *any* object with those fields (an rclpy
message, a ``types.SimpleNamespace``, a deserialised dict wrapped in one), so neither rclpy nor a ROS
workspace is needed to use or test them; the writer returns frozen dataclasses with the field names
and nesting of the ROS messages, which a node copies into real messages (README, "ROS 2").

Occupancy (``data``, row-major from cell (0, 0), ``-1`` unknown, ``0..100`` occupancy probability or
cost): a cell is occupied when its value is above ``occupied_threshold`` (default 50); unknown cells
are occupied unless ``unknown_occupied=False`` (the same policy as :class:`OccupancyGrid` everywhere).

A map origin with a yaw (``info.origin.orientation``) means the grid's rows and columns are not
aligned with the message's frame. Two correct readings, chosen by ``rotated``:

* ``"resample"`` (default): resample conservatively into cells aligned with the message's frame
  (:meth:`OccupancyGrid.from_rotated`: a cell is occupied when it overlaps any occupied or off-map
  source cell). Start, goal and path stay in the message's frame; anything feasible on the result is
  feasible on the message's cells, and obstacles grow by up to about one cell.
* ``"grid"``: keep the message's cells exactly (docs/design.md §11: the user's grid is the truth, never rotate
  occupancy) in the grid's own frame, whose origin is :func:`grid_frame`. Plan there: read poses with
  ``from_ros_pose(p, frame=grid_frame(msg))`` and publish with ``to_ros_path(..., frame=grid_frame(msg))``.
  Exact; costs the two transforms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .errors import InputError, MapFileError, PoseError, check_finite_scalar
from .geometry import Pose, to_world
from .grid import OccupancyGrid

#: ``rotated`` choices of :func:`grid_from_ros`.
ROTATED = ("resample", "grid")
#: Largest |x|, |y| of a unit quaternion still read as a rotation about z alone (roll, pitch about 2e-6 rad).
PLANAR_TOLERANCE = 1e-6


# ---------------------------------------------------------------------- message-shaped structures
@dataclass(frozen=True)
class Time:
    """``builtin_interfaces/msg/Time``: ``sec`` [s] and ``nanosec`` [ns]."""

    sec: int = 0
    nanosec: int = 0


@dataclass(frozen=True)
class Header:
    """``std_msgs/msg/Header``: ``stamp`` and ``frame_id``."""

    stamp: Any = Time()
    frame_id: str = ""


@dataclass(frozen=True)
class Point:
    """``geometry_msgs/msg/Point`` [m]."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


@dataclass(frozen=True)
class Quaternion:
    """``geometry_msgs/msg/Quaternion`` (unit; ``w`` last, as ROS orders it)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0


@dataclass(frozen=True)
class PoseMsg:
    """``geometry_msgs/msg/Pose``: ``position`` [m] and ``orientation``."""

    position: Point = Point()
    orientation: Quaternion = Quaternion()


@dataclass(frozen=True)
class PoseStamped:
    """``geometry_msgs/msg/PoseStamped``."""

    header: Header = Header()
    pose: PoseMsg = PoseMsg()


@dataclass(frozen=True)
class PathMsg:
    """``nav_msgs/msg/Path``: a header and the poses along the path."""

    header: Header = Header()
    poses: tuple[PoseStamped, ...] = ()


# ---------------------------------------------------------------------- conversions
def _field(obj: Any, name: str, where: str) -> Any:
    try:
        return getattr(obj, name)
    except AttributeError:
        raise InputError(f"{where} has no field '{name}' (expected a ROS-shaped message)") from None


def yaw_from_quaternion(q: Any, where: str = "orientation") -> float:
    """Heading [rad] of a quaternion (fields ``x, y, z, w``) that rotates about z only.

    Normalises it first; raises :class:`PoseError` for a zero quaternion or one with roll or pitch."""
    vals = np.array([check_finite_scalar(_field(q, k, where), f"{where}.{k}") for k in "xyzw"])
    norm = float(np.linalg.norm(vals))
    if norm < 1e-9:
        raise PoseError(f"{where} is a zero quaternion")
    x, y, z, w = vals / norm
    if abs(x) > PLANAR_TOLERANCE or abs(y) > PLANAR_TOLERANCE:
        raise PoseError(f"{where} ({x:.3g}, {y:.3g}, {z:.3g}, {w:.3g}) tilts out of the plane; a planar "
                        "pose rotates about z only")
    return math.atan2(2.0 * w * z, 1.0 - 2.0 * z * z)


def quaternion_from_yaw(theta: float) -> Quaternion:
    """The unit quaternion of a rotation by ``theta`` [rad] about z."""
    return Quaternion(0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta))


def from_ros_pose(msg: Any, kappa: float = 0.0, frame: Pose | None = None) -> Pose:
    """A :class:`Pose` from a ``geometry_msgs/msg/Pose``-shaped object (``PoseStamped`` and
    ``PoseWithCovariance`` too: their ``pose`` field is read). ``kappa`` [1/m]: the path curvature at the
    pose (a Pose message has none; a car's steering angle ``b`` gives ``tan(b) / wheelbase``).
    ``frame``: express the pose in that frame (e.g. :func:`grid_frame` for ``rotated="grid"``)."""
    if not hasattr(msg, "position") and hasattr(msg, "pose"):
        return from_ros_pose(msg.pose, kappa, frame)
    position = _field(msg, "position", "pose")
    pose = Pose(check_finite_scalar(_field(position, "x", "pose.position"), "pose.position.x"),
                check_finite_scalar(_field(position, "y", "pose.position"), "pose.position.y"),
                yaw_from_quaternion(_field(msg, "orientation", "pose"), "pose.orientation"), kappa)
    return pose if frame is None else pose.relative_to(frame)


def grid_frame(msg: Any) -> Pose:
    """The pose (x, y [m], yaw [rad]) of the grid's cell (0, 0) corner and axes in the message's frame."""
    origin = _field(_field(msg, "info", "map"), "origin", "map.info")
    return from_ros_pose(origin)


def grid_from_ros(msg: Any, unknown_occupied: bool = True, occupied_threshold: float = 50.0,
                  rotated: str = "resample") -> OccupancyGrid:
    """An :class:`OccupancyGrid` from a ``nav_msgs/msg/OccupancyGrid``-shaped object.

    Reads ``info.resolution`` [m], ``info.width``, ``info.height``, ``info.origin`` (a Pose) and
    ``data`` (``width * height`` values, row-major from cell (0, 0) at the origin, ``-1`` unknown).
    A cell is occupied when its value exceeds ``occupied_threshold`` (in 0..100) or, with
    ``unknown_occupied`` (default), when it is unknown. ``rotated`` (module docstring): ``"resample"``
    (default) returns a grid in the message's frame, ``"grid"`` the exact cells in :func:`grid_frame`.
    Malformed messages raise :class:`MapFileError` (a bad field value :class:`InputError`).
    """
    if rotated not in ROTATED:
        raise InputError(f"rotated must be one of {ROTATED}, got {rotated!r}")
    threshold = check_finite_scalar(occupied_threshold, "occupied_threshold")
    if not 0.0 <= threshold < 100.0:
        raise InputError(f"occupied_threshold must lie in [0, 100), got {threshold}")
    info = _field(msg, "info", "map")
    res = check_finite_scalar(_field(info, "resolution", "map.info"), "map.info.resolution")
    try:
        width, height = int(_field(info, "width", "map.info")), int(_field(info, "height", "map.info"))
    except (TypeError, ValueError) as exc:
        raise MapFileError(f"map.info.width and height must be integers ({exc})") from exc
    frame = grid_frame(msg)
    data = _field(msg, "data", "map")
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


def _stamp(stamp: Any) -> Any:
    if isinstance(stamp, (int, float, np.integer, np.floating)) and not isinstance(stamp, bool):
        t = check_finite_scalar(stamp, "stamp")
        if t < 0:
            raise InputError(f"stamp must not be negative, got {t}")
        sec = int(math.floor(t))
        return Time(sec, min(int(round((t - sec) * 1e9)), 999_999_999))
    if hasattr(stamp, "sec") and hasattr(stamp, "nanosec"):
        return stamp
    raise InputError(f"stamp must be seconds (a number) or a Time-shaped object with sec and nanosec, got "
                     f"{type(stamp).__name__}")


def path_message(poses: Any, frame_id: str, stamp: Any = 0.0, frame: Pose | None = None) -> PathMsg:
    """A ``nav_msgs/msg/Path``-shaped :class:`PathMsg` from poses (M, >= 3) rows x [m], y [m], theta [rad].

    ``frame_id``: the ROS frame the poses are in; ``stamp``: seconds or a ``Time``-shaped object
    (rclpy's ``node.get_clock().now().to_msg()``), used for the path and every pose; ``frame``:
    the poses are given in that frame's local coordinates (``rotated="grid"``) and are moved out of it.
    """
    if not isinstance(frame_id, str):
        raise InputError(f"frame_id must be a string, got {type(frame_id).__name__}")
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 3 or arr.shape[0] < 1 or not np.all(np.isfinite(arr[:, :3])):
        raise InputError(f"poses must be a finite (M, >= 3) array of x, y, theta, got shape {arr.shape}")
    xyt = arr[:, :3] if frame is None else to_world(arr[:, :3], frame)
    header = Header(_stamp(stamp), frame_id)
    out: Sequence[PoseStamped] = tuple(
        PoseStamped(header, PoseMsg(Point(float(x), float(y), 0.0), quaternion_from_yaw(float(t)))) for x, y, t in xyt)
    return PathMsg(header, tuple(out))


def to_ros_path(result: Any, frame_id: str, stamp: Any = 0.0, frame: Pose | None = None) -> PathMsg:
    """The ``nav_msgs/msg/Path``-shaped message of a :class:`~nnwarmstart.planner.PlanResult`
    (its ``poses``: ``PlannerOptions.samples`` poses along the returned path)."""
    poses = getattr(result, "poses", None)
    if poses is None:
        raise InputError(f"result must be a PlanResult, got {type(result).__name__}")
    return path_message(poses, frame_id, stamp, frame)
