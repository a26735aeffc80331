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

from .errors import InputError, check_finite_scalar
from .geometry import Pose, to_world
from .grid import ROTATED, OccupancyGrid, grid_from_ros  # noqa: F401 (re-exported)
from .ros_pose import PLANAR_TOLERANCE, from_ros_pose, grid_frame, yaw_from_quaternion  # noqa: F401 (re-exported)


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
    """``nav_msgs/msg/Path``: a header and the poses along the path; ``directions``: the direction of travel
    leaving each pose (+1 forward, -1 reverse) for a maneuver with reversing (``()`` when not given).
    ``nav_msgs/Path`` has no such field, so a ROS message built from this one drops it; the headings stay
    the car's, so controllers that infer cusps from heading against motion (Nav2's) still see them."""

    header: Header = Header()
    poses: tuple[PoseStamped, ...] = ()
    directions: tuple[int, ...] = ()


# ---------------------------------------------------------------------- conversions
def quaternion_from_yaw(theta: float) -> Quaternion:
    """The unit quaternion of a rotation by ``theta`` [rad] about z."""
    return Quaternion(0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta))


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
    msg = path_message(poses, frame_id, stamp, frame)
    d = getattr(result, "pose_directions", None)
    if d is None or np.all(np.asarray(d) > 0):
        return msg
    return PathMsg(msg.header, msg.poses, tuple(int(v) for v in np.where(np.asarray(d) >= 0, 1, -1)))
