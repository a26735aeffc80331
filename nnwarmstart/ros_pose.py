"""Readers of ROS-shaped poses: a ``geometry_msgs/msg/Pose`` (or ``PoseStamped``) and a map's origin.

Duck-typed (any object with the fields will do; no rclpy), below the grid, which reads a
``nav_msgs/msg/OccupancyGrid`` with them (:func:`nnwarmstart.grid.grid_from_ros`). :mod:`nnwarmstart.ros`
re-exports every name; see it for the message conventions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import InputError, PoseError, check_finite_scalar
from .geometry import Pose

#: Largest |x|, |y| of a unit quaternion still read as a rotation about z alone (roll, pitch about 2e-6 rad).
PLANAR_TOLERANCE = 1e-6


def message_field(obj: Any, name: str, where: str) -> Any:
    """``obj.name``; a typed error naming ``where`` when the message has no such field."""
    try:
        return getattr(obj, name)
    except AttributeError:
        raise InputError(f"{where} has no field '{name}' (expected a ROS-shaped message)") from None


def yaw_from_quaternion(q: Any, where: str = "orientation") -> float:
    """Heading [rad] of a quaternion (fields ``x, y, z, w``) that rotates about z only.

    Normalises it first; raises :class:`PoseError` for a zero quaternion or one with roll or pitch."""
    vals = np.array([check_finite_scalar(message_field(q, k, where), f"{where}.{k}") for k in "xyzw"])
    norm = float(np.linalg.norm(vals))
    if norm < 1e-9:
        raise PoseError(f"{where} is a zero quaternion")
    x, y, z, w = vals / norm
    if abs(x) > PLANAR_TOLERANCE or abs(y) > PLANAR_TOLERANCE:
        raise PoseError(f"{where} ({x:.3g}, {y:.3g}, {z:.3g}, {w:.3g}) tilts out of the plane; a planar "
                        "pose rotates about z only")
    return math.atan2(2.0 * w * z, 1.0 - 2.0 * z * z)


def from_ros_pose(msg: Any, kappa: float = 0.0, frame: Pose | None = None) -> Pose:
    """A :class:`Pose` from a ``geometry_msgs/msg/Pose``-shaped object (``PoseStamped`` and
    ``PoseWithCovariance`` too: their ``pose`` field is read). ``kappa`` [1/m]: the path curvature at the
    pose (a Pose message has none; a car's steering angle ``b`` gives ``tan(b) / wheelbase``).
    ``frame``: express the pose in that frame (e.g. :func:`grid_frame` for ``rotated="grid"``)."""
    if not hasattr(msg, "position") and hasattr(msg, "pose"):
        return from_ros_pose(msg.pose, kappa, frame)
    position = message_field(msg, "position", "pose")
    pose = Pose(check_finite_scalar(message_field(position, "x", "pose.position"), "pose.position.x"),
                check_finite_scalar(message_field(position, "y", "pose.position"), "pose.position.y"),
                yaw_from_quaternion(message_field(msg, "orientation", "pose"), "pose.orientation"), kappa)
    return pose if frame is None else pose.relative_to(frame)


def grid_frame(msg: Any) -> Pose:
    """The pose (x, y [m], yaw [rad]) of the grid's cell (0, 0) corner and axes in the message's frame."""
    origin = message_field(message_field(msg, "info", "map"), "origin", "map.info")
    return from_ros_pose(origin)
