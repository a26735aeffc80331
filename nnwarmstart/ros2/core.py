"""What the planner node does with its messages, without rclpy: settings, readers, the planning worker.

Everything here takes ROS-shaped objects (an rclpy message or a ``types.SimpleNamespace`` with the same
fields) and plain values, so it is tested without a ROS installation; :mod:`nnwarmstart.ros2.node` wires
it to rclpy.

* :class:`NodeSettings`: the node's parameters, checked (typed errors for bad values).
* :func:`read_map`, :func:`read_pose`, :func:`read_goal`: messages to :class:`MapState` and
  :class:`StampedPose`, through the adapters of :mod:`nnwarmstart.ros` (rotated origins, unknown cells);
  a bad message raises a typed error from :mod:`nnwarmstart.errors`.
* :class:`LatestWorker`: one thread that converts maps and plans goals, each kept in a slot of size one
  (a newer map or goal replaces one still waiting), so that the executor's callbacks never wait for a plan.
* :func:`plan_goal`: one goal to a :class:`PlanOutcome` (the poses to publish, or why there are none).
"""

from __future__ import annotations

import inspect
import math
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..errors import InputError, MapFileError, NNWarmstartError, PoseError, check_finite_scalar
from ..geometry import Pose, to_world
from ..grid import OccupancyGrid
from ..ros import ROTATED, from_ros_pose, grid_frame, grid_from_ros

#: Values of the ``isolation`` parameter: where :meth:`nnwarmstart.Planner.plan` runs.
ISOLATION = ("thread", "process")
#: Values of the ``reverse`` parameter (:attr:`nnwarmstart.planning.PlannerOptions.reverse`).
REVERSE = ("never", "auto", "prefer")
#: Values of the ``pose_type`` parameter and the ROS message each subscribes to.
POSE_TYPES = {"initialpose": "geometry_msgs/msg/PoseWithCovarianceStamped",
              "odometry": "nav_msgs/msg/Odometry",
              "pose": "geometry_msgs/msg/PoseStamped"}
#: Smallest forward speed [m/s] at which an odometry message's yaw rate gives the start curvature.
ODOMETRY_MIN_SPEED = 0.1


class NotReadyError(InputError):
    """A goal arrived before the node had a map or a start pose."""


@dataclass(frozen=True)
class NodeSettings:
    """The planner node's parameters (ROS parameter names; docs/ros.md lists them).

    Topics (``map_topic`` ``/map``, ``goal_topic`` ``/goal_pose``, ``pose_topic`` ``/initialpose`` of
    ``pose_type`` (:data:`POSE_TYPES`), ``plan_topic`` ``/plan``, ``status_topic`` ``/diagnostics``);
    ``budget_ms``: CPU-time budget of each plan [ms] (0: the planner's default); ``reverse``
    (:data:`REVERSE`); ``map_rotation``: how a map with a rotated origin is read
    (:func:`nnwarmstart.ros.grid_from_ros`'s ``rotated``); ``unknown_occupied``, ``occupied_threshold``
    (0..100): the occupancy rule; ``max_map_cells``: larger maps are refused; ``status_period_s``: period
    [s] of the summary on the status topic (0: none); ``weights``: a network checkpoint ('' = bundled);
    ``isolation`` (:data:`ISOLATION`): where the planner runs, ``thread`` (a thread of the node's process,
    the lowest latency) or ``process`` (a child process: a planner that crashes takes only the child down,
    and the node restarts it; about 0.6-1 ms more per goal, docs/ros.md).
    """

    map_topic: str = "/map"
    goal_topic: str = "/goal_pose"
    pose_topic: str = "/initialpose"
    pose_type: str = "initialpose"
    plan_topic: str = "/plan"
    status_topic: str = "/diagnostics"
    budget_ms: float = 0.0
    reverse: str = "auto"
    map_rotation: str = "resample"
    unknown_occupied: bool = True
    occupied_threshold: float = 50.0
    max_map_cells: int = 25_000_000
    status_period_s: float = 1.0
    weights: str = ""
    isolation: str = "thread"

    def __post_init__(self) -> None:
        for name in ("map_topic", "goal_topic", "pose_topic", "plan_topic", "status_topic"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise InputError(f"{name} must be a topic name, got {value!r}")
        if self.pose_type not in POSE_TYPES:
            raise InputError(f"pose_type must be one of {', '.join(POSE_TYPES)}, got {self.pose_type!r}")
        if self.reverse not in REVERSE:
            raise InputError(f"reverse must be one of {', '.join(REVERSE)}, got {self.reverse!r}")
        if self.map_rotation not in ROTATED:
            raise InputError(f"map_rotation must be one of {', '.join(ROTATED)}, got {self.map_rotation!r}")
        budget = check_finite_scalar(self.budget_ms, "budget_ms")
        if budget < 0:
            raise InputError(f"budget_ms must be >= 0 (0: the planner's default), got {self.budget_ms}")
        threshold = check_finite_scalar(self.occupied_threshold, "occupied_threshold")
        if not 0.0 <= threshold < 100.0:
            raise InputError(f"occupied_threshold must lie in [0, 100), got {threshold}")
        if isinstance(self.max_map_cells, bool) or not isinstance(self.max_map_cells, int) or self.max_map_cells < 4:
            raise InputError(f"max_map_cells must be an integer >= 4, got {self.max_map_cells!r}")
        period = check_finite_scalar(self.status_period_s, "status_period_s")
        if period < 0:
            raise InputError(f"status_period_s must be >= 0, got {self.status_period_s}")
        if not isinstance(self.unknown_occupied, bool):
            raise InputError(f"unknown_occupied must be a bool, got {self.unknown_occupied!r}")
        if self.isolation not in ISOLATION:
            raise InputError(f"isolation must be one of {', '.join(ISOLATION)}, got {self.isolation!r}")
        if not isinstance(self.weights, str):
            raise InputError(f"weights must be a path or '', got {self.weights!r}")

    @property
    def plan_budget_ms(self) -> float | None:
        """The ``budget_ms`` passed to :meth:`nnwarmstart.Planner.plan` (None: its default)."""
        return None if self.budget_ms == 0 else float(self.budget_ms)


@dataclass(frozen=True)
class MapState:
    """A map ready to plan on: ``grid`` (the frame planning happens in), ``frame_id`` (the message's
    frame), ``frame``: the pose of ``grid``'s frame in ``frame_id`` (``map_rotation="grid"``), else None;
    ``read_ms``: wall time [ms] the conversion took; ``seq``: how many maps came before it."""

    grid: OccupancyGrid
    frame_id: str
    frame: Pose | None
    read_ms: float
    seq: int


@dataclass(frozen=True)
class StampedPose:
    """A pose read from a message, in the message's frame ``frame_id`` ('' when the message left it empty)."""

    pose: Pose
    frame_id: str


@dataclass(frozen=True)
class GoalJob:
    """A goal and the start the node knew when the goal arrived; ``received``: ``time.perf_counter()`` [s]
    at the goal callback's entry; ``seq``: the goal's number; ``callback_cpu_ms``: CPU time [ms] the
    callback spent reading it."""

    goal: StampedPose
    start: StampedPose | None
    received: float
    seq: int
    callback_cpu_ms: float = 0.0


@dataclass(frozen=True)
class PlanOutcome:
    """The result of :func:`plan_goal`: ``xyt`` (M, 3) poses in ``frame_id`` to publish (None when the plan
    did not succeed), ``status`` (a PlanResult status, or ``rejected`` for a goal the planner refused),
    ``error`` (``Type: message`` for ``rejected``), ``plan_ms`` / ``plan_cpu_ms`` (wall / thread CPU time
    [ms] of ``Planner.plan``), ``details`` (key/value pairs for the status topic)."""

    xyt: np.ndarray | None
    frame_id: str
    status: str
    error: str = ""
    plan_ms: float = math.nan
    details: dict[str, str] = field(default_factory=dict)
    plan_cpu_ms: float = math.nan


def _header_frame(msg: Any) -> str:
    header = getattr(msg, "header", None)
    frame = getattr(header, "frame_id", "") if header is not None else ""
    if not isinstance(frame, str):
        raise InputError(f"header.frame_id must be a string, got {type(frame).__name__}")
    return frame


def read_map(msg: Any, settings: NodeSettings, seq: int = 0) -> MapState:
    """A ``nav_msgs/msg/OccupancyGrid``-shaped message as a :class:`MapState` (typed errors for a bad one;
    maps of more than ``settings.max_map_cells`` cells are refused before their cells are read)."""
    t0 = time.perf_counter()
    info = getattr(msg, "info", None)
    if info is None:
        raise MapFileError("map has no field 'info' (expected a nav_msgs/OccupancyGrid)")
    try:
        cells = int(getattr(info, "width")) * int(getattr(info, "height"))
    except (AttributeError, TypeError, ValueError) as exc:
        raise MapFileError(f"map.info.width and height must be integers ({exc})") from exc
    if cells > settings.max_map_cells:
        raise MapFileError(f"map of {cells} cells is larger than max_map_cells = {settings.max_map_cells}")
    frame_id = _header_frame(msg)
    grid = grid_from_ros(msg, settings.unknown_occupied, settings.occupied_threshold, settings.map_rotation)
    frame = grid_frame(msg) if settings.map_rotation == "grid" else None
    return MapState(grid, frame_id, frame, (time.perf_counter() - t0) * 1e3, seq)


def read_goal(msg: Any) -> StampedPose:
    """A ``geometry_msgs/msg/PoseStamped``-shaped goal."""
    return StampedPose(from_ros_pose(msg), _header_frame(msg))


def read_pose(msg: Any, pose_type: str, kappa_max: float) -> StampedPose:
    """The start pose from a message of ``pose_type`` (:data:`POSE_TYPES`). An odometry message moving
    forward at ``>= ODOMETRY_MIN_SPEED`` gives the start curvature ``yaw rate / speed``, clipped to
    ``+-kappa_max`` [1/m]; other messages give curvature 0."""
    if pose_type not in POSE_TYPES:
        raise InputError(f"pose_type must be one of {', '.join(POSE_TYPES)}, got {pose_type!r}")
    kappa = 0.0
    if pose_type == "odometry":
        twist = getattr(getattr(msg, "twist", None), "twist", None)
        if twist is None:
            raise InputError("odometry has no field 'twist.twist' (expected a nav_msgs/Odometry)")
        speed = check_finite_scalar(getattr(getattr(twist, "linear", None), "x", None), "odometry twist.linear.x")
        rate = check_finite_scalar(getattr(getattr(twist, "angular", None), "z", None), "odometry twist.angular.z")
        if speed >= ODOMETRY_MIN_SPEED:
            kappa = float(np.clip(rate / speed, -kappa_max, kappa_max))
    return StampedPose(from_ros_pose(msg, kappa=kappa), _header_frame(msg))


def _in_map_frame(p: StampedPose, state: MapState, what: str) -> Pose:
    if p.frame_id not in ("", state.frame_id):
        raise PoseError(f"the {what} is in frame '{p.frame_id}', the map in '{state.frame_id}'; the node does no "
                        f"TF lookups: publish the {what} in the map's frame")
    return p.pose if state.frame is None else p.pose.relative_to(state.frame)


def reverse_keywords(planner: Any, reverse: str) -> dict[str, str]:
    """The keyword that passes ``reverse`` to ``planner.plan`` where its signature has one (a planner
    without it, such as a test double, gets none and plans as it does)."""
    if reverse not in REVERSE:
        raise InputError(f"reverse must be one of {', '.join(REVERSE)}, got {reverse!r}")
    try:
        params = inspect.signature(planner.plan).parameters
    except (TypeError, ValueError):
        return {}
    return {"reverse": reverse} if "reverse" in params else {}


def plan_goal(planner: Any, state: MapState | None, job: GoalJob, settings: NodeSettings) -> PlanOutcome:
    """Plan ``job`` on ``state`` with ``planner`` (:meth:`nnwarmstart.Planner.plan`). A goal the planner
    refuses (off the map, in collision, behind the start ...) gives status ``rejected`` with its typed
    error; a plan that fails gives ``failed``; neither has poses. Raises :class:`NotReadyError` without a map
    or a start, and the typed error of a pose in another frame."""
    if state is None:
        raise NotReadyError("no map received yet: the goal is dropped")
    if job.start is None:
        raise NotReadyError("no start pose received yet: the goal is dropped")
    goal = _in_map_frame(job.goal, state, "goal")
    start = _in_map_frame(job.start, state, "start pose")
    keywords = reverse_keywords(planner, settings.reverse)
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        result = planner.plan(state.grid, start, goal, budget_ms=settings.plan_budget_ms, **keywords)
    except NNWarmstartError as exc:
        return PlanOutcome(None, state.frame_id, "rejected", f"{type(exc).__name__}: {exc}",
                           (time.perf_counter() - t0) * 1e3, plan_cpu_ms=(time.thread_time() - c0) * 1e3)
    plan_ms, plan_cpu = (time.perf_counter() - t0) * 1e3, (time.thread_time() - c0) * 1e3
    details = {"seed_source": str(result.seed_source), "planner_total_ms": f"{result.total_ms:.3f}",
               "budget_ms": f"{result.budget_ms:g}"}
    if not result.ok:
        details["reasons"] = "; ".join(result.reasons)[:500]
        return PlanOutcome(None, state.frame_id, result.status, "", plan_ms, details, plan_cpu)
    xyt = result.poses[:, :3]
    # the length of the published polyline (PlanResult.length integrates the spline: about 1 ms)
    details["length_m"] = f"{float(np.sum(np.hypot(*np.diff(xyt[:, :2], axis=0).T))):.3f}"
    if state.frame is not None:
        xyt = to_world(xyt, state.frame)
    return PlanOutcome(np.ascontiguousarray(xyt), state.frame_id, result.status, "", plan_ms, details, plan_cpu)


def disable_onnxruntime_telemetry() -> None:
    """Keep onnxruntime from reporting home: onnxruntime 1.32's Linux build looks up
    ``mobile.events.data.microsoft.com`` about 9 s after import and every few seconds after (DNS queries
    that leave the machine; seen with strace). ``ORT_DISABLE_TELEMETRY=1`` (set here unless the caller set
    it; read when onnxruntime is imported) stops it; ``disable_telemetry_events()`` is its run-time switch.
    No-op without onnxruntime."""
    os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")
    try:
        import onnxruntime
    except ImportError:
        return
    onnxruntime.disable_telemetry_events()


class LatestWorker:
    """One thread that runs ``on_map(message)`` and ``on_goal(job)``, each fed through a slot of size one.

    :meth:`put_map` / :meth:`put_goal` never block: a newer item replaces one still waiting (they return
    the replaced one, or None). A waiting map runs before a waiting goal, so a goal is planned on the
    newest map received before it was planned. An exception from a handler goes to ``on_error(kind,
    exc)`` and the thread goes on.
    """

    def __init__(self, on_map: Callable[[Any], None], on_goal: Callable[[Any], None],
                 on_error: Callable[[str, BaseException], None], name: str = "nnws-planner") -> None:
        self._on_map, self._on_goal, self._on_error = on_map, on_goal, on_error
        self._cond = threading.Condition()
        self._map: Any = None
        self._goal: Any = None
        self._stop = False
        self._busy = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put_map(self, msg: Any) -> Any:
        with self._cond:
            old, self._map = self._map, msg
            self._cond.notify()
        return old

    def put_goal(self, job: Any) -> Any:
        with self._cond:
            old, self._goal = self._goal, job
            self._cond.notify()
        return old

    @property
    def idle(self) -> bool:
        """True when nothing waits and nothing runs."""
        with self._cond:
            return self._map is None and self._goal is None and not self._busy

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._stop and self._map is None and self._goal is None:
                    self._cond.wait()
                if self._stop:
                    return
                if self._map is not None:
                    kind, item, self._map = "map", self._map, None
                else:
                    kind, item, self._goal = "goal", self._goal, None
                self._busy = True
            try:
                (self._on_map if kind == "map" else self._on_goal)(item)
            except Exception as exc:  # noqa: BLE001 - the worker must outlive every bad message
                try:
                    self._on_error(kind, exc)
                except Exception:  # noqa: BLE001 - a failing report must not end the thread either
                    pass
            finally:
                with self._cond:
                    self._busy = False

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread after the item it is handling (waiting items are dropped)."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout)
