"""A small rclpy client of the planner node: publish a map, a start pose and goals; collect paths and status.

Used by the tests and ``benchmarks/bench_ros_node.py``, and handy in scripts: it speaks only the
node's topics, as any ROS 2 program would. Import it in a process prepared by
:func:`nnwarmstart.ros2.dds.prepare_process` (or started with :func:`~nnwarmstart.ros2.dds.ros_environment`).
"""

from __future__ import annotations

import array
import math
import threading
import time
from typing import Any, Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid as GridMsg
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from ..errors import InputError
from ..geometry import Pose
from ..grid import OccupancyGrid
from ..ros import quaternion_from_yaw
from .node import LATCHED, LATEST, RELIABLE


def grid_message(grid: OccupancyGrid | None = None, frame_id: str = "map", *, cells: np.ndarray | None = None,
                 resolution: float | None = None, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> GridMsg:
    """A ``nav_msgs/OccupancyGrid``: from ``grid`` (occupied 100, free 0, its origin), or from raw ``cells``
    (H, W) int8 values in ROS row order at ``resolution`` [m] with ``origin`` (x [m], y [m], yaw [rad])."""
    msg = GridMsg()
    msg.header.frame_id = frame_id
    if grid is not None:
        cells = np.where(grid.occupied, 100, 0).astype(np.int8)
        resolution, origin = grid.resolution, (grid.origin[0], grid.origin[1], 0.0)
    if cells is None or resolution is None:
        raise InputError("give a grid, or cells and a resolution")
    cells = np.asarray(cells, dtype=np.int8)
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = int(cells.shape[0]), int(cells.shape[1])
    msg.info.origin.position.x, msg.info.origin.position.y = float(origin[0]), float(origin[1])
    q = quaternion_from_yaw(float(origin[2]))
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = q.z, q.w
    msg.data = array.array("b", cells.tobytes())
    return msg


def pose_stamped(pose: Pose | tuple[float, float, float], frame_id: str = "map") -> PoseStamped:
    """A ``geometry_msgs/PoseStamped`` at (x [m], y [m], theta [rad]) (any floats, NaN included)."""
    x, y, theta = (pose.x, pose.y, pose.theta) if isinstance(pose, Pose) else pose
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    with np.errstate(invalid="ignore"):
        msg.pose.orientation.z, msg.pose.orientation.w = float(np.sin(0.5 * theta)), float(np.cos(0.5 * theta))
    return msg


def path_poses(msg: Path) -> np.ndarray:
    """(M, 3) x [m], y [m], theta [rad] of a ``nav_msgs/Path``'s poses."""
    out = np.empty((len(msg.poses), 3))
    for k, ps in enumerate(msg.poses):
        p, q = ps.pose.position, ps.pose.orientation
        out[k] = p.x, p.y, math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return out


class PlanClient:
    """A client node with its own executor thread. ``node_name``: the planner node's fully qualified name
    (its status is told apart by it); topics as the planner's parameters. Call :meth:`close` at the end."""

    def __init__(self, namespace: str = "", node_name: str = "/nnws_planner", map_topic: str = "/map",
                 goal_topic: str = "/goal_pose", pose_topic: str = "/initialpose", pose_type: str = "initialpose",
                 plan_topic: str = "/plan", status_topic: str = "/diagnostics", name: str = "nnws_client") -> None:
        if not rclpy.ok():
            rclpy.init()
        self.node = Node(name, namespace=namespace)
        self.planner_name = node_name
        self._cond = threading.Condition()
        self.statuses: list[dict[str, str]] = []
        self.paths: list[tuple[float, Path]] = []
        self.map_pub = self.node.create_publisher(GridMsg, map_topic, LATCHED)
        pose_msg = {"initialpose": PoseWithCovarianceStamped, "odometry": Odometry, "pose": PoseStamped}[pose_type]
        self.pose_type = pose_type
        self.pose_pub = self.node.create_publisher(pose_msg, pose_topic, LATEST if pose_type == "odometry" else RELIABLE)
        self.goal_pub = self.node.create_publisher(PoseStamped, goal_topic, RELIABLE)
        self.node.create_subscription(Path, plan_topic, self._on_path, LATCHED)
        self.node.create_subscription(DiagnosticArray, status_topic, self._on_status, RELIABLE)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()

    def _on_path(self, msg: Path) -> None:
        with self._cond:
            self.paths.append((time.perf_counter(), msg))
            self._cond.notify_all()

    def _on_status(self, msg: DiagnosticArray) -> None:
        got = []
        for s in msg.status:
            if s.name == self.planner_name:
                d = {kv.key: kv.value for kv in s.values}
                d.update(level=str(s.level[0] if isinstance(s.level, bytes) else s.level), message=s.message,
                         received=repr(time.perf_counter()))
                got.append(d)
        with self._cond:
            self.statuses.extend(got)
            self._cond.notify_all()

    def wait_for(self, predicate: Callable[[], Any], timeout: float) -> Any:
        """Wait up to ``timeout`` [s] until ``predicate()`` (called under the client's lock) is truthy; its value."""
        end = time.monotonic() + timeout
        with self._cond:
            while True:
                value = predicate()
                if value or time.monotonic() >= end:
                    return value
                self._cond.wait(min(0.05, max(end - time.monotonic(), 0.0)))

    def wait_event(self, event: str, timeout: float, since: int = 0, **match: str) -> dict[str, str] | None:
        """The first status from index ``since`` on with this ``event`` and these values, or None."""
        def find() -> dict[str, str] | None:
            for s in self.statuses[since:]:
                if s.get("event") == event and all(s.get(k) == str(v) for k, v in match.items()):
                    return s
            return None
        return self.wait_for(find, timeout)

    def wait_ready(self, timeout: float = 60.0) -> bool:
        """True once the planner's goal and map subscriptions match this client's publishers."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.goal_pub.get_subscription_count() > 0 and self.map_pub.get_subscription_count() > 0 \
                    and self.pose_pub.get_subscription_count() > 0:
                return True
            time.sleep(0.05)
        return False

    def publish_map(self, msg: GridMsg) -> int:
        """Publish a map; returns the status index to wait from."""
        n = len(self.statuses)
        self.map_pub.publish(msg)
        return n

    def publish_start(self, pose: Pose | tuple[float, float, float], frame_id: str = "map",
                      twist: tuple[float, float] = (0.0, 0.0)) -> None:
        """Publish the start pose (``twist``: speed [m/s], yaw rate [rad/s] for odometry)."""
        ps = pose_stamped(pose, frame_id)
        if self.pose_type == "pose":
            msg: Any = ps
        else:
            msg = PoseWithCovarianceStamped() if self.pose_type == "initialpose" else Odometry()
            msg.header = ps.header
            msg.pose.pose = ps.pose
            if self.pose_type == "odometry":
                msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(twist[0]), float(twist[1])
        self.pose_pub.publish(msg)

    def publish_goal(self, msg: PoseStamped) -> tuple[float, int, int]:
        """Publish a goal: (``time.perf_counter()`` just before, status index, path index) to wait from."""
        with self._cond:
            n, m = len(self.statuses), len(self.paths)
        t = time.perf_counter()
        self.goal_pub.publish(msg)
        return t, n, m

    def plan(self, goal: PoseStamped, timeout: float = 30.0) -> tuple[dict[str, str] | None, Path | None, float]:
        """Publish ``goal`` and wait for the next plan status and, when it succeeded, its path: (status,
        path or None, seconds from publishing to receiving the path). Plan one goal at a time with it."""
        t, n, m = self.publish_goal(goal)
        status = self.wait_event("plan", timeout, since=n)
        if status is None or status.get("status") not in ("refined", "search_only"):
            return status, None, math.nan
        got = self.wait_for(lambda: self.paths[m:] and self.paths[m], timeout)
        if not got:
            return status, None, math.nan
        return status, got[1], got[0] - t

    def close(self) -> None:
        """Stop the executor thread, destroy the node and shut rclpy down."""
        self._executor.shutdown(timeout_sec=2.0)
        self._thread.join(2.0)
        self.node.destroy_node()
        rclpy.try_shutdown()
