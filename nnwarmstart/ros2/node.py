"""The rclpy planner node: subscriptions, publishers, parameters and status around :mod:`nnwarmstart.ros2.core`.

Callbacks run on rclpy's events executor (its loop is C++, so it holds Python's interpreter lock only
inside a callback) and only read messages and hand work over: maps and goals go to the planner's thread
or process (:mod:`nnwarmstart.ros2.planning`), which converts maps and runs
:meth:`nnwarmstart.Planner.plan`, so a slow plan blocks no callback. Its replies publish the path as
serialized CDR (:mod:`nnwarmstart.ros2.cdr`). Every event (ready, map, plan,
superseded goal, rejected message, a restarted planner process) is one ``diagnostic_msgs/DiagnosticArray``
on the status topic and one log line; nothing a message holds stops the node.

Import this module only in a process prepared by :func:`nnwarmstart.ros2.dds.prepare_process` (the
launcher does it): rclpy's libraries must be on the library path when the process starts.
"""

from __future__ import annotations

import dataclasses
import functools
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ..errors import NNWarmstartError
from .cdr import path_cdr
from .core import GoalJob, NodeSettings, read_goal, read_pose
from .planning import PlannerProcess, PlannerThread, PlanReply, error_values

#: Parameters that pick topics or the network: fixed once the node runs.
READ_ONLY = ("map_topic", "goal_topic", "pose_topic", "pose_type", "plan_topic", "status_topic", "weights",
             "isolation")
#: QoS of the map (as nav2's map_server publishes it) and of the plan (late subscribers get the last one).
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: Odometry arrives fast and often best-effort: keep the newest (a best-effort reader matches both kinds).
LATEST = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
_POSE_MESSAGES = {"initialpose": PoseWithCovarianceStamped, "odometry": Odometry, "pose": PoseStamped}
_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


def _guarded(what: str, method: Callable[..., None]) -> Callable[..., None]:
    """``method`` that reports, instead of raising, whatever escapes it (an exception leaving a callback
    would end ``executor.spin``)."""
    @functools.wraps(method)
    def call(self: "PlannerNode", *args: Any) -> None:
        try:
            method(self, *args)
        except Exception as exc:  # noqa: BLE001
            self._reject(what, exc)
    return call


def _as_setting(name: str, value: Any) -> Any:
    """A ROS parameter value in the type :class:`NodeSettings` holds (integers given for floats and back)."""
    kind = {f.name: f.type for f in dataclasses.fields(NodeSettings)}[name]
    if kind in ("float", float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind in ("int", int) and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


class PlannerNode(Node):
    """The planner node (module docstring). ``overrides``: parameter values (:class:`NodeSettings` names)
    that win over the defaults and over ``--ros-args -p``. The planner (the ``weights`` parameter) is built,
    where ``isolation`` says (:mod:`nnwarmstart.ros2.planning`), before the node subscribes; a bad
    ``weights`` file raises a typed error."""

    def __init__(self, overrides: dict[str, Any] | None = None, name: str = "nnws_planner", namespace: str = "") -> None:
        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        super().__init__(name, namespace=namespace, parameter_overrides=params)
        defaults = NodeSettings()
        for f in dataclasses.fields(NodeSettings):
            self.declare_parameter(f.name, getattr(defaults, f.name),
                                   ParameterDescriptor(read_only=f.name in READ_ONLY, dynamic_typing=True))
        self.settings = NodeSettings(**{f.name: _as_setting(f.name, self.get_parameter(f.name).value)
                                        for f in dataclasses.fields(NodeSettings)})
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.counts = {"maps": 0, "goals": 0, "plans": 0, "failed": 0, "rejected": 0, "superseded": 0, "restarts": 0}
        self.last_status = "waiting for a map"
        self._start: Any = None
        self._status_lock = threading.Lock()
        s = self.settings
        self._status_pub = self.create_publisher(DiagnosticArray, s.status_topic, RELIABLE)
        self._plan_pub = self.create_publisher(Path, s.plan_topic, LATCHED)
        self.process = (PlannerProcess if s.isolation == "process" else PlannerThread)(s, self._on_process)
        self.create_subscription(OccupancyGrid, s.map_topic, self._on_map, LATCHED)
        pose_qos = LATEST if s.pose_type == "odometry" else RELIABLE
        self.create_subscription(_POSE_MESSAGES[s.pose_type], s.pose_topic, self._on_pose, pose_qos)
        self.create_subscription(PoseStamped, s.goal_topic, self._on_goal, RELIABLE)
        if s.status_period_s > 0:
            self.create_timer(s.status_period_s, self._summary)
        info = self.process.info
        self.report("ok", "ready", "ready", backend=info.get("backend", ""), planner_pid=info.get("pid", ""),
                    isolation=s.isolation,
                    map_topic=self.resolve_topic_name(s.map_topic), goal_topic=self.resolve_topic_name(s.goal_topic),
                    pose_topic=self.resolve_topic_name(s.pose_topic), plan_topic=self.resolve_topic_name(s.plan_topic))

    # ------------------------------------------------------------------ status
    def report(self, level: str, event: str, message: str, **values: Any) -> None:
        """One status (``event`` and ``values`` as key/value pairs) on the status topic and the log; never raises."""
        try:
            status = DiagnosticStatus(level=_LEVELS[level], name=self.get_fully_qualified_name(),
                                      message=message[:1000], hardware_id="nnwarmstart")
            status.values = [KeyValue(key="event", value=event)] + [KeyValue(key=k, value=str(v)) for k, v in values.items()]
            array = DiagnosticArray(status=[status])
            array.header.stamp = self.get_clock().now().to_msg()
            with self._status_lock:
                self._status_pub.publish(array)
            if event == "summary":
                return
            # rclpy's logger binds one severity to each calling line: one line per severity
            logger, text = self.get_logger(), f"{event}: {message}"
            if level == "ok":
                logger.info(text)
            elif level == "warn":
                logger.warning(text)
            else:
                logger.error(text)
        except Exception as exc:  # noqa: BLE001 - reporting must not take the node down
            print(f"nnws ros node: could not report {event!r}: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _reject(self, what: str, exc: BaseException) -> None:
        self._rejected(error_values(what, exc))

    def _rejected(self, values: dict[str, str]) -> None:
        self.counts["rejected"] += 1
        trace = values.pop("traceback", None)
        if trace:
            self.get_logger().error(trace)
        self.report("error", "rejected", f"bad {values['input']}: {values['error_type']}: {values['error']}", **values)

    @functools.partial(_guarded, "summary")
    def _summary(self) -> None:
        self.report("ok", "summary", self.last_status, **self.counts)

    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        try:
            changes = {p.name: _as_setting(p.name, p.value) for p in params if p.name in self.settings.__dataclass_fields__}
            self.settings = dataclasses.replace(self.settings, **changes)
        except (NNWarmstartError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        process = getattr(self, "process", None)
        if process is not None:
            process.update_settings(self.settings)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ callbacks (executor thread)
    @functools.partial(_guarded, "map")
    def _on_map(self, msg: OccupancyGrid) -> None:
        self.process.put_map(msg)

    @functools.partial(_guarded, "start pose")
    def _on_pose(self, msg: Any) -> None:
        self._start = read_pose(msg, self.settings.pose_type, self.process.info["kappa_max"])

    @functools.partial(_guarded, "goal")
    def _on_goal(self, msg: PoseStamped) -> None:
        received, cpu = time.perf_counter(), time.thread_time()
        self.counts["goals"] += 1
        goal = read_goal(msg)
        self.process.put_goal(GoalJob(goal, self._start, received, self.counts["goals"],
                                      (time.thread_time() - cpu) * 1e3))

    # ------------------------------------------------------------------ the planner's thread or process
    def _on_process(self, kind: str, data: Any) -> None:
        if kind == "plan":
            self._publish(data)
        elif kind == "map":
            self.counts["maps"] += 1
            self.last_status = "map ready"
            self.report("ok", "map", f"map {data['width']} x {data['height']} at {data['resolution']:g} m in "
                        f"'{data['frame_id']}'", **data)
        elif kind == "rejected":
            self._rejected(dict(data))
        elif kind == "superseded":
            if data.get("input") == "goal":
                self.counts["superseded"] += 1
                self.report("warn", "superseded", f"goal {data['goal']} replaced by goal {data['by']} before it was "
                            "planned", **data)
            else:
                self.report("warn", "superseded", "a newer map replaced one still waiting", **data)
        elif kind == "exited":
            self.report("error", "planner_exited", f"the planner process ended (exit code {data.get('code')}); "
                        "starting it again", **data)
        elif kind == "restarted":
            self.counts["restarts"] += 1
            self.report("ok", "restarted", "the planner process runs again; the last map was sent to it",
                        backend=data.get("backend", ""), planner_pid=data.get("pid", ""))
        elif kind == "down":
            self.last_status = "planner process down"
            self.report("error", "planner_down", f"the planner process ended {data['restarts']} times in a row; "
                        "goals are refused", **data)

    def _publish(self, reply: PlanReply) -> None:
        got, cpu = time.perf_counter(), time.thread_time()
        out = reply.outcome
        published = None
        if out.xyt is not None:
            sec, nanosec = self.get_clock().now().seconds_nanoseconds()
            self._plan_pub.publish(path_cdr(out.xyt, out.frame_id, sec, nanosec))
            published = time.perf_counter()
        ok = out.xyt is not None
        self.counts["plans" if ok else ("failed" if out.status == "failed" else "rejected")] += 1
        self.last_status = f"goal {reply.seq}: {out.status}"
        timing = {"queue_ms": f"{(reply.picked - reply.received) * 1e3:.3f}", "plan_ms": f"{out.plan_ms:.3f}"}
        if published is not None:
            latency = (published - reply.received) * 1e3
            timing["latency_ms"] = f"{latency:.3f}"
            timing["overhead_ms"] = f"{latency - out.plan_ms:.3f}"
            timing["reply_ms"] = f"{(got - reply.sent) * 1e3:.3f}"
            timing["publish_ms"] = f"{(published - got) * 1e3:.3f}"
            # CPU time spent on the goal outside Planner.plan: the goal callback, the planner process's
            # share around the plan and this thread's publication
            outside = reply.callback_cpu_ms + reply.worker_cpu_ms - out.plan_cpu_ms + (time.thread_time() - cpu) * 1e3
            timing["overhead_cpu_ms"] = f"{outside:.3f}"
            timing["plan_cpu_ms"] = f"{out.plan_cpu_ms:.3f}"
            timing["poses"] = str(len(out.xyt))
        text = f"goal {reply.seq}: {out.status}" + (f" ({out.error})" if out.error else "")
        self.report("ok" if ok else ("warn" if out.status == "failed" else "error"), "plan", text, goal=reply.seq,
                    status=out.status, error=out.error, **timing, **out.details)

    def destroy_node(self) -> None:
        self.process.stop()
        super().destroy_node()


#: Longest wait [s] of the executor between checks for SIGINT / SIGTERM.
SIGNAL_POLL_S = 0.2


def run_node(overrides: dict[str, Any], name: str, namespace: str, ros_args: Sequence[str]) -> int:
    """Start rclpy, run one :class:`PlannerNode` until SIGINT or SIGTERM, clean up; exit status 0.

    The signals are handled in Python (a flag the executor loop checks at least every
    :data:`SIGNAL_POLL_S`) rather than by rclpy's own handler, which was seen to miss a SIGTERM."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=["nnws-ros-node", "--ros-args", *ros_args] if ros_args else None,
               signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = PlannerNode(overrides, name, namespace)
        # the events executor's loop is C++: a Python executor's bookkeeping after each callback held the
        # interpreter lock while the planner started (plans 0.7-1.5 ms slower, measured in docs/ros.md)
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SIGNAL_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
