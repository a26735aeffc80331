"""Where the node's planner runs: :class:`PlannerThread` (a thread of the node's process, the default) or
:class:`PlannerProcess` (a child process, :func:`serve`); the node's ``isolation`` parameter picks one.

Both take maps and goals from the executor's callbacks without ever making them wait, keep the newest
waiting goal (a waiting map runs first, so a goal is planned on the newest map received before it), and
hand what happened to ``on_message(kind, data)``: ``("map", values)``, ``("rejected", values)``,
``("superseded", values)``, ``("plan", PlanReply)``; the process also sends ``exited``, ``restarted``
and ``down``.

Why two. In a thread the plan shares the interpreter with rclpy; with the C++ events executor (the
node's) that costs nothing measurable, and a goal reaches the planner with one thread wake-up (about
0.3 ms on this project's machines), so the thread is the default. In a process the plan has an
interpreter to itself and a planner that crashes (a native library taking its process down) leaves the
node running: the node restarts the child and resends the map. The price is a second wake-up per goal
(the reply), 0.6-1 ms in all (docs/ros.md).

The child is ``python -m nnwarmstart.ros2.planning --fd N --maps-fd M`` (no rclpy import). The
two talk over two socket pairs with :mod:`multiprocessing.connection`'s framing (pickled tuples
``(kind, data)``):

* control, node -> child: ``("settings", NodeSettings)`` (first, and on every parameter change),
  ``("goal", GoalJob)``, ``("stop", None)``; sent straight from the executor's callbacks (they are
  small and never wait);
* maps, node -> child: ``("map", payload)`` (a map message's fields with its cells as bytes,
  :func:`map_payload`), sent by a thread of the node's own, since a large map waits until the child is
  between two plans;
* control, child -> node: ``("ready", info)`` once the planner is built (``backend``, ``kappa_max``,
  ``pid``), ``("fatal", text)`` when it cannot be built, ``("map", values)``, ``("rejected", values)``,
  ``("superseded", values)`` and ``("plan", PlanReply)``.

The child is one thread (a hand-over between threads costs a wake-up, 0.1-0.5 ms on these machines):
it waits on both sockets, reads every map that waits before a goal (the newest wins, and a goal is planned
on the newest map received before it), then plans the newest of the goals that wait. Times are
``time.perf_counter()`` values, which on Linux share one clock (``CLOCK_MONOTONIC``) across processes.
"""

from __future__ import annotations

import argparse
import array
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from multiprocessing.connection import Connection, Pipe, wait
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import MapFileError, NNWarmstartError
from .core import GoalJob, LatestWorker, MapState, NodeSettings, PlanOutcome, disable_onnxruntime_telemetry, plan_goal, read_map

#: Seconds the node waits for a (re)started child to build its planner.
START_TIMEOUT_S = 180.0
#: A child that ends this many times in a row without planning a goal is not started again.
MAX_RESTARTS = 5
MODULE = "nnwarmstart.ros2.planning"


class PlannerProcessError(NNWarmstartError, RuntimeError):
    """The planner process could not be started, or is not running (a goal then cannot be planned)."""


@dataclass(frozen=True)
class PlanReply:
    """What the child sends back for one goal: ``seq`` / ``received`` (the :class:`GoalJob`'s),
    ``picked`` and ``sent`` (``time.perf_counter()`` [s] when the child took the goal and when it sent
    this reply), ``outcome`` (:class:`~nnwarmstart.ros2.core.PlanOutcome`), ``callback_cpu_ms`` (the
    node's goal callback) and ``worker_cpu_ms`` (the child's CPU time [ms] on the goal, ``Planner.plan``
    included)."""

    seq: int
    received: float
    picked: float
    sent: float
    outcome: PlanOutcome
    callback_cpu_ms: float
    worker_cpu_ms: float


def _field(obj: Any, name: str) -> Any:
    return getattr(obj, name, None)


def map_payload(msg: Any) -> SimpleNamespace:
    """The fields of a ``nav_msgs/OccupancyGrid``-shaped message that :func:`~nnwarmstart.ros2.core.read_map`
    reads, as plain values that pickle cheaply (the cells as bytes when they are int8). Nothing is checked
    here: the child does it and reports a bad map with its typed error."""
    info, header = _field(msg, "info"), _field(msg, "header")
    data = _field(msg, "data")
    if isinstance(data, array.array) and data.typecode == "b":
        data = data.tobytes()
    elif isinstance(data, np.ndarray) and data.dtype == np.int8:
        data = data.tobytes()
    out = SimpleNamespace(header=SimpleNamespace(frame_id=_field(header, "frame_id") if header is not None else ""),
                          data=data)
    if info is not None:
        origin = _field(info, "origin")
        position, orientation = _field(origin, "position"), _field(origin, "orientation")
        out.info = SimpleNamespace(
            resolution=_field(info, "resolution"), width=_field(info, "width"), height=_field(info, "height"),
            origin=None if origin is None else SimpleNamespace(
                position=None if position is None else SimpleNamespace(**{k: _field(position, k) for k in "xyz"}),
                orientation=None if orientation is None else SimpleNamespace(
                    **{k: _field(orientation, k) for k in "xyzw"})))
    return out


def check_map_size(msg: Any, settings: NodeSettings) -> None:
    """Raise :class:`~nnwarmstart.errors.MapFileError` for a map of more than ``settings.max_map_cells``
    cells (by its ``info``), before its cells are copied anywhere."""
    info = _field(msg, "info")
    try:
        cells = int(_field(info, "width")) * int(_field(info, "height"))
    except (TypeError, ValueError):
        return  # read_map reports malformed dimensions with the whole message
    if cells > settings.max_map_cells:
        raise MapFileError(f"map of {cells} cells is larger than max_map_cells = {settings.max_map_cells}")


def build_planner(weights: str) -> Any:
    """The planner the child plans with: :meth:`nnwarmstart.Planner.default`, or one on ``weights``."""
    from ..planner import Planner

    disable_onnxruntime_telemetry()
    return Planner(model=weights) if weights else Planner.default()


def error_values(kind: str, exc: BaseException) -> dict[str, str]:
    """How a message of ``kind`` that raised ``exc`` is reported (the ``rejected`` event's values; the
    traceback, for an error that is not one of the library's typed errors, under ``traceback``)."""
    typed = isinstance(exc, NNWarmstartError)
    values = {"input": kind, "error_type": type(exc).__name__, "error": str(exc)[:500], "typed": str(typed).lower()}
    if not typed:  # a bug, not a bad message: the node logs the traceback
        values["traceback"] = "".join(traceback.format_exception(exc)).rstrip()
    return values


def map_values(state: MapState) -> dict[str, Any]:
    """The ``map`` message's values for a map read into ``state``."""
    g = state.grid
    return {"width": g.width, "height": g.height, "resolution": g.resolution, "frame_id": state.frame_id,
            "read_ms": f"{state.read_ms:.3f}", "seq": state.seq}


def serve(control: Connection, maps: Connection, planner: Any = None) -> int:
    """The child's loop (module docstring): read the settings, build the planner (``planner``: one
    already built, for tests), then convert maps and plan goals until ``stop`` or until the node's end
    of the control connection closes. Every error a map or a goal raises is sent as ``rejected``."""
    kind, settings = control.recv()
    if kind != "settings" or not isinstance(settings, NodeSettings):
        control.send(("fatal", f"expected the node's settings first, got {kind!r}"))
        return 2
    if planner is None:
        try:
            planner = build_planner(settings.weights)
        except Exception as exc:  # noqa: BLE001 - reported to the node, which refuses to start
            control.send(("fatal", f"{type(exc).__name__}: {exc}"))
            return 1
    state: Any = None
    count = 0
    control.send(("ready", {"backend": str(getattr(planner, "backend", "")),
                            "kappa_max": float(planner.vehicle.kappa_max), "pid": os.getpid()}))

    def read_maps() -> None:
        """Convert the newest of the maps that wait (the others are reported superseded)."""
        nonlocal state, count
        payload = None
        while maps.poll(0):
            if payload is not None:
                control.send(("superseded", {"input": "map"}))
            payload = maps.recv()[1]
        if payload is None:
            return
        try:
            state = read_map(payload, settings, count)
        except Exception as exc:  # noqa: BLE001 - a bad map is reported, the last good one stays
            control.send(("rejected", error_values("map", exc)))
            return
        count += 1
        control.send(("map", map_values(state)))

    maps_open = True
    while True:
        ready = wait([control, maps] if maps_open else [control])
        if maps in ready:
            try:
                read_maps()
            except (EOFError, OSError):
                maps_open = False
        if control not in ready:
            continue
        job = None
        try:
            while control.poll(0):
                kind, item = control.recv()
                if kind == "stop":
                    return 0
                if kind == "settings":
                    settings = item
                elif kind == "goal":
                    if job is not None:
                        control.send(("superseded", {"input": "goal", "goal": job.seq, "by": item.seq}))
                    job = item
        except (EOFError, OSError):
            return 0
        if job is None:
            continue
        picked, cpu = time.perf_counter(), time.thread_time()
        if maps_open:  # a map that came before the goal is planned on
            try:
                read_maps()
            except (EOFError, OSError):
                maps_open = False
        try:
            out = plan_goal(planner, state, job, settings)
        except Exception as exc:  # noqa: BLE001 - the loop must outlive every bad goal
            control.send(("rejected", error_values("goal", exc)))
            continue
        worker_cpu = (time.thread_time() - cpu) * 1e3
        control.send(("plan", PlanReply(job.seq, job.received, picked, time.perf_counter(), out,
                                        job.callback_cpu_ms, worker_cpu)))


class PlannerThread:
    """The planner on a thread of the node's process (:class:`~nnwarmstart.ros2.core.LatestWorker`): the
    same surface and messages as :class:`PlannerProcess`, built (``weights``) in the constructor; a bad
    ``weights`` file raises its typed error there."""

    def __init__(self, settings: NodeSettings, on_message: Callable[[str, Any], None], planner: Any = None) -> None:
        self._on_message = on_message
        self._settings = settings
        self.planner = build_planner(settings.weights) if planner is None else planner
        self.info: dict[str, Any] = {"backend": str(getattr(self.planner, "backend", "")),
                                     "kappa_max": float(self.planner.vehicle.kappa_max), "pid": os.getpid()}
        self._state: Any = None
        self._count = 0
        self._worker = LatestWorker(self._read_map, self._plan,
                                    lambda kind, exc: on_message("rejected", error_values(kind, exc)))

    @property
    def pid(self) -> int:
        """This process's id."""
        return os.getpid()

    def put_map(self, msg: Any) -> None:
        """Hand a map to the thread (a map still waiting is replaced and reported ``superseded``)."""
        if self._worker.put_map(msg) is not None:
            self._on_message("superseded", {"input": "map"})

    def put_goal(self, job: GoalJob) -> None:
        """Hand a goal to the thread (a goal still waiting is replaced and reported ``superseded``)."""
        old = self._worker.put_goal(job)
        if old is not None:
            self._on_message("superseded", {"input": "goal", "goal": old.seq, "by": job.seq})

    def update_settings(self, settings: NodeSettings) -> None:
        """Use changed parameters from the next map or goal on."""
        self._settings = settings

    def _read_map(self, msg: Any) -> None:
        self._state = read_map(msg, self._settings, self._count)
        self._count += 1
        self._on_message("map", map_values(self._state))

    def _plan(self, job: GoalJob) -> None:
        picked, cpu = time.perf_counter(), time.thread_time()
        out = plan_goal(self.planner, self._state, job, self._settings)
        self._on_message("plan", PlanReply(job.seq, job.received, picked, time.perf_counter(), out,
                                           job.callback_cpu_ms, (time.thread_time() - cpu) * 1e3))

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread after the item it is handling."""
        self._worker.stop(timeout)


class PlannerProcess:
    """The node's end: starts the child, forwards maps (on a sender thread), goals and settings, and
    passes whatever the child sends to ``on_message(kind, data)`` on a receiver thread.

    The constructor waits until the child's planner is built (:data:`START_TIMEOUT_S`) and raises
    :class:`PlannerProcessError` when it cannot be (a bad ``weights`` file). When the child ends while the
    node runs, ``on_message`` gets ``("exited", {"code": ...})``; the child is started again and given
    the settings and the last map, then ``("restarted", info)`` follows. After :data:`MAX_RESTARTS` ends in
    a row without a plan it stays down and ``("down", {...})`` is sent once; goals are then refused.
    """

    def __init__(self, settings: NodeSettings, on_message: Callable[[str, Any], None],
                 start_timeout_s: float = START_TIMEOUT_S, python: str = sys.executable) -> None:
        self._on_message = on_message
        self._settings = settings
        self._timeout, self._python = float(start_timeout_s), python
        self._send_lock = threading.Lock()
        self._maps = threading.Condition()
        self._map_slot: Any = None
        self._last_map: Any = None
        self._stopping = False
        self._failures = 0
        self._control: Connection | None = None
        self._map_conn: Connection | None = None
        self._proc: subprocess.Popen | None = None
        self.info: dict[str, Any] = self._start()
        self._receiver = threading.Thread(target=self._receive, name="nnws-planner-replies", daemon=True)
        self._sender = threading.Thread(target=self._send_maps, name="nnws-planner-maps", daemon=True)
        self._receiver.start()
        self._sender.start()

    @property
    def pid(self) -> int | None:
        """The child's process id (None while it is down)."""
        return None if self._proc is None or self._proc.poll() is not None else self._proc.pid

    def _start(self) -> dict[str, Any]:
        control, control_child = Pipe(duplex=True)
        maps, maps_child = Pipe(duplex=True)
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
        fds = (control_child.fileno(), maps_child.fileno())
        proc = subprocess.Popen([self._python, "-m", MODULE, "--fd", str(fds[0]), "--maps-fd", str(fds[1])],
                                pass_fds=fds, stdin=subprocess.DEVNULL, env=env)
        control_child.close()
        maps_child.close()
        try:
            control.send(("settings", self._settings))
            if not control.poll(self._timeout):
                raise PlannerProcessError(f"the planner process did not start within {self._timeout:g} s")
            kind, data = control.recv()
        except (EOFError, OSError) as exc:
            proc.wait(10)
            raise PlannerProcessError(f"the planner process ended while starting (exit code {proc.returncode})") from exc
        except PlannerProcessError:
            proc.kill()
            proc.wait(10)
            raise
        if kind != "ready":
            proc.wait(10)
            raise PlannerProcessError(f"the planner could not be built: {data}")
        self._control, self._map_conn, self._proc = control, maps, proc
        return dict(data)

    def _send(self, message: tuple[str, Any]) -> bool:
        with self._send_lock:
            conn = self._control
            if conn is None:
                return False
            try:
                conn.send(message)
                return True
            except (OSError, ValueError):  # the child is gone; the receiver restarts it
                return False

    def put_map(self, msg: Any) -> None:
        """Hand a map to the sender thread (checked for its size here, read and checked in the child);
        it is kept to be resent to a restarted child. A map still waiting for the sender is replaced and
        reported ``superseded``."""
        check_map_size(msg, self._settings)
        payload = map_payload(msg)
        with self._maps:
            old, self._map_slot = self._map_slot, payload
            self._last_map = payload
            self._maps.notify()
        if old is not None:
            self._on_message("superseded", {"input": "map"})

    def put_goal(self, job: GoalJob) -> None:
        """Send a goal; raises :class:`PlannerProcessError` when the child is down."""
        if not self._send(("goal", job)):
            raise PlannerProcessError("the planner process is not running: the goal is dropped")

    def update_settings(self, settings: NodeSettings) -> None:
        """Send changed parameters."""
        self._settings = settings
        self._send(("settings", settings))

    def _send_maps(self) -> None:
        while True:
            with self._maps:
                while self._map_slot is None and not self._stopping:
                    self._maps.wait()
                if self._stopping:
                    return
                payload, self._map_slot = self._map_slot, None
            conn = self._map_conn
            try:
                if conn is not None:
                    conn.send(("map", payload))
            except (OSError, ValueError):  # the child is gone: the restart resends the last map
                pass

    def _receive(self) -> None:
        while True:
            conn = self._control
            try:
                if conn is None:
                    return
                kind, data = conn.recv()
            except (EOFError, OSError):
                if self._stopping or not self._restart():
                    return
                continue
            except Exception as exc:  # noqa: BLE001 - a reply that cannot be read is reported, not fatal
                print(f"nnws ros node: unreadable reply from the planner process: {type(exc).__name__}: {exc}",
                      file=sys.stderr)
                continue
            if kind == "plan":
                self._failures = 0
            try:
                self._on_message(kind, data)
            except Exception as exc:  # noqa: BLE001 - the receiver must outlive a failing handler
                print(f"nnws ros node: handling {kind!r} failed: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _close(self) -> None:
        with self._send_lock:
            conns, self._control, self._map_conn = (self._control, self._map_conn), None, None
        for conn in conns:
            if conn is not None:
                conn.close()

    def _restart(self) -> bool:
        self._close()
        code = self._proc.wait() if self._proc is not None else None
        self._on_message("exited", {"code": code})
        while not self._stopping:
            self._failures += 1
            if self._failures > MAX_RESTARTS:
                self._on_message("down", {"restarts": MAX_RESTARTS})
                return False
            try:
                self.info = self._start()
            except PlannerProcessError as exc:
                self._on_message("exited", {"code": self._proc.returncode if self._proc else None, "error": str(exc)})
                continue
            with self._maps:
                if self._last_map is not None and self._map_slot is None:
                    self._map_slot = self._last_map
                    self._maps.notify()
            self._on_message("restarted", self.info)
            return True
        return False

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the child (it finishes the goal it plans) and both threads."""
        self._stopping = True
        with self._maps:
            self._maps.notify()
        self._send(("stop", None))
        proc = self._proc
        if proc is not None:
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout)
        self._close()
        for thread in (self._receiver, self._sender):
            if threading.current_thread() is not thread:
                thread.join(timeout)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m nnwarmstart.ros2.planning --fd N --maps-fd M``: serve the node on the inherited
    sockets."""
    ap = argparse.ArgumentParser(prog=f"python -m {MODULE}", description="The ROS 2 node's planner process "
                                 "(started by the node itself; not a command for users).")
    ap.add_argument("--fd", type=int, required=True, help="file descriptor of the node's control socket")
    ap.add_argument("--maps-fd", type=int, required=True, help="file descriptor of the node's map socket")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the node stops us
    return serve(Connection(args.fd), Connection(args.maps_fd))


if __name__ == "__main__":
    # run the module under its own name, so that what the child pickles (PlanReply) is what the node unpickles
    from nnwarmstart.ros2.planning import main as _main

    sys.exit(_main())
