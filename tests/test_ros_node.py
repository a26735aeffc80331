"""The ROS 2 planner node: settings, readers, the planner process, the DDS environment and profiles (no ROS needed), and
two real planner nodes under rclpy in subprocesses, driven by a client node in a third process
(``tests/ros_node_client.py``): paths judged by the exact checker, bad messages logged without a crash.

The rclpy tests need the ``[ros]`` extra (``[dev]`` includes it): in CI (``CI`` set) its absence fails
them; elsewhere they skip saying so.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

from nnwarmstart import InputError, OccupancyGrid, Planner, Pose, PoseError, Vehicle
from nnwarmstart.errors import MapFileError, NonFiniteError
from nnwarmstart.ros2 import dds
from nnwarmstart.ros2.core import (GoalJob, LatestWorker, MapState, NodeSettings, NotReadyError, StampedPose,
                                   disable_onnxruntime_telemetry, plan_goal, read_goal, read_map, read_pose, reverse_keywords)

ROOT = Path(__file__).resolve().parents[1]
CLIENT = ROOT / "tests" / "ros_node_client.py"
NS_XML = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def ros_pose(x, y, yaw, frame="map"):
    pose = NS(position=NS(x=x, y=y, z=0.0), orientation=NS(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
    return NS(header=NS(frame_id=frame), pose=pose)


def ros_map(cells, res, x=0.0, y=0.0, yaw=0.0, frame="map"):
    cells = np.asarray(cells, dtype=np.int8)
    origin = ros_pose(x, y, yaw).pose
    info = NS(resolution=res, width=cells.shape[1], height=cells.shape[0], origin=origin)
    return NS(header=NS(frame_id=frame), info=info, data=cells.ravel().tobytes())


# ---------------------------------------------------------------------- no ROS needed
def test_profiles_carry_shared_memory_only_and_loopback_udp():
    shm = ET.parse(dds.profile_path("shm")).getroot()
    kinds = [t.findtext(f"{NS_XML}type") for t in shm.iter(f"{NS_XML}transport_descriptor")]
    assert kinds == ["SHM"]
    assert [e.text for e in shm.iter(f"{NS_XML}useBuiltinTransports")] == ["false"]
    local = ET.parse(dds.profile_path("localhost")).getroot()
    udp = [t for t in local.iter(f"{NS_XML}transport_descriptor") if t.findtext(f"{NS_XML}type") == "UDPv4"]
    assert len(udp) == 1 and [a.text for a in udp[0].iter(f"{NS_XML}address")] == ["127.0.0.1"]
    assert [e.text for e in local.iter(f"{NS_XML}useBuiltinTransports")] == ["false"]
    with pytest.raises(InputError):
        dds.profile_path("system")


def test_environment_sets_the_profile_and_clears_what_would_add_udp():
    user = {"ROS_STATIC_PEERS": "10.0.0.7", "ROS_LOCALHOST_ONLY": "1", "ROS_DISCOVERY_SERVER": "x:1",
            "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", "LD_LIBRARY_PATH": "/opt/mine", "HOME": "/root"}
    env = dds.ros_environment("shm", user, domain_id=17)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(dds.profile_path("shm"))
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["ROS_DOMAIN_ID"] == "17" and env["HOME"] == "/root" and env["ORT_DISABLE_TELEMETRY"] == "1"
    assert not {"ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "ROS_DISCOVERY_SERVER"} & set(env)
    parts = env["LD_LIBRARY_PATH"].split(os.pathsep)
    assert parts[0] == os.path.join(sys.prefix, "lib") and parts[-1] == "/opt/mine"
    local = dds.ros_environment("localhost", user)
    assert local["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert local["FASTDDS_DEFAULT_PROFILES_FILE"] == str(dds.profile_path("localhost"))
    mine = dds.ros_environment("system", user)  # the user's own middleware settings stay
    assert mine["RMW_IMPLEMENTATION"] == "rmw_cyclonedds_cpp" and mine["ROS_STATIC_PEERS"] == "10.0.0.7"
    assert "FASTDDS_DEFAULT_PROFILES_FILE" not in mine
    assert user["RMW_IMPLEMENTATION"] == "rmw_cyclonedds_cpp"  # the input is not changed
    for bad in ({"mode": "udp"}, {"domain_id": 300}, {"domain_id": True}):
        with pytest.raises(InputError):
            dds.ros_environment(**{"mode": "shm", **bad})


def test_settings_are_checked():
    s = NodeSettings()
    assert (s.map_topic, s.goal_topic, s.pose_topic, s.plan_topic) == ("/map", "/goal_pose", "/initialpose", "/plan")
    assert s.plan_budget_ms is None and NodeSettings(budget_ms=250).plan_budget_ms == 250.0
    for bad in ({"reverse": "always"}, {"budget_ms": -1.0}, {"budget_ms": float("nan")}, {"pose_type": "tf"},
                {"map_rotation": "rotate"}, {"occupied_threshold": 100.0}, {"max_map_cells": 2}, {"map_topic": ""},
                {"unknown_occupied": "yes"}, {"isolation": "container"}):
        with pytest.raises(InputError):
            NodeSettings(**bad)


def test_command_line_options_become_parameters_and_survive_the_re_exec():
    from nnwarmstart.cli import build_parser
    from nnwarmstart.ros2.launch import build_parser as module_parser
    from nnwarmstart.ros2.launch import parameter_overrides, to_argv

    args = build_parser().parse_args(["ros-node", "--budget-ms", "50", "--reverse", "auto", "--unknown-free",
                                      "--map-topic", "local_map", "--dds", "localhost", "--domain-id", "3",
                                      "--ros-args", "-p", "occupied_threshold:=60"])
    assert parameter_overrides(args) == {"budget_ms": 50.0, "reverse": "auto", "map_topic": "local_map",
                                         "unknown_occupied": False}
    again = module_parser().parse_args(to_argv(args))  # what the re-executed `python -m` process parses
    assert parameter_overrides(again) == parameter_overrides(args)
    assert (again.dds, again.domain_id, again.ros_args) == ("localhost", 3, ["-p", "occupied_threshold:=60"])
    help_text = build_parser()._subparsers._group_actions[0].choices["ros-node"].format_help()
    for flag in ("--map-topic", "--goal-topic", "--pose-topic", "--plan-topic", "--budget-ms", "--reverse", "--dds"):
        assert flag in help_text


def test_readers_rotated_map_frames_and_odometry():
    cells = np.zeros((30, 40), np.int8)
    cells[5, 7], cells[6, 8] = 100, -1
    msg = ros_map(cells, 0.1, x=2.0, y=-1.0, yaw=0.4, frame="world")
    exact = read_map(msg, NodeSettings(map_rotation="grid"))
    assert exact.frame_id == "world" and exact.grid.origin == (0.0, 0.0) and exact.grid.occupied[5, 7]
    assert exact.grid.occupied[6, 8]  # unknown is occupied by default
    assert math.isclose(exact.frame.theta, 0.4) and (exact.frame.x, exact.frame.y) == (2.0, -1.0)
    assert not read_map(msg, NodeSettings(map_rotation="grid", unknown_occupied=False)).grid.occupied[6, 8]
    resampled = read_map(msg, NodeSettings())
    assert resampled.frame is None and resampled.grid.resolution == 0.1
    huge = ros_map(cells, 0.1)
    huge.info.width = huge.info.height = 100_000  # refused before the cells are read
    with pytest.raises(MapFileError, match="max_map_cells"):
        read_map(huge, NodeSettings())
    bad = ros_map(cells, float("nan"))
    with pytest.raises(NonFiniteError):
        read_map(bad, NodeSettings())
    goal = read_goal(ros_pose(3.0, 4.0, 0.5, "world"))
    assert goal.frame_id == "world" and math.isclose(goal.pose.theta, 0.5)
    with pytest.raises(NonFiniteError):
        read_goal(ros_pose(float("nan"), 0.0, 0.0))
    odom = ros_pose(1.0, 2.0, 0.3)
    odom.pose = NS(pose=odom.pose)
    odom.twist = NS(twist=NS(linear=NS(x=2.0), angular=NS(z=0.2)))
    assert math.isclose(read_pose(odom, "odometry", 0.227).pose.kappa, 0.1)
    odom.twist.twist.angular.z = 5.0
    assert read_pose(odom, "odometry", 0.227).pose.kappa == 0.227  # clipped to kappa_max
    odom.twist.twist.linear.x = 0.0
    assert read_pose(odom, "odometry", 0.227).pose.kappa == 0.0  # standing still: no curvature
    assert read_pose(odom, "initialpose", 0.227).pose.kappa == 0.0


class _Planner:
    """Records what Planner.plan is called with; answers like the real one on an empty grid."""

    def __init__(self):
        disable_onnxruntime_telemetry()
        self.real = Planner.default()
        self.vehicle = self.real.vehicle
        self.calls = []

    def plan(self, grid, start, goal, budget_ms=None):
        self.calls.append((start, goal))
        return self.real.plan(grid, start, goal, budget_ms=budget_ms)


def test_plan_goal_frames_errors_and_the_grid_frame_round_trip():
    planner = _Planner()
    assert reverse_keywords(planner, "auto") == {}  # a forward-only planner: nothing to pass
    with pytest.raises(InputError):
        reverse_keywords(planner, "sometimes")
    frame = Pose(5.0, -3.0, 0.7)
    grid = OccupancyGrid.empty((200, 400), 0.1, (0.0, 0.0))
    state = MapState(grid, "map", frame, 0.0, 0)
    start_local, goal_local = Pose(6.0, 10.0, 0.0), Pose(20.0, 11.0, 0.1)
    job = GoalJob(StampedPose(goal_local.to_world(frame), ""), StampedPose(start_local.to_world(frame), "map"), 0.0, 1)
    out = plan_goal(planner, state, job, NodeSettings(budget_ms=300))
    start_seen, goal_seen = planner.calls[-1]
    assert math.isclose(start_seen.x, 6.0, abs_tol=1e-9) and math.isclose(goal_seen.theta, 0.1, abs_tol=1e-9)
    assert out.status in ("refined", "search_only") and out.frame_id == "map"
    end = out.xyt[-1]
    want = goal_local.to_world(frame)
    assert np.allclose(end[:2], [want.x, want.y], atol=1e-3)  # published in the message's frame
    with pytest.raises(PoseError, match="TF"):
        plan_goal(planner, state, GoalJob(StampedPose(goal_local, "odom"), job.start, 0.0, 2), NodeSettings())
    with pytest.raises(NotReadyError):
        plan_goal(planner, None, job, NodeSettings())
    with pytest.raises(NotReadyError):
        plan_goal(planner, state, GoalJob(job.goal, None, 0.0, 3), NodeSettings())
    behind = GoalJob(StampedPose(Pose(1.0, 10.0, 0.0).to_world(frame), "map"), job.start, 0.0, 4)
    refused = plan_goal(planner, state, behind, NodeSettings())
    assert refused.status == "rejected" and refused.xyt is None and "Error" in refused.error


def test_a_reversing_plan_is_published_with_the_cars_heading():
    from nnwarmstart.scenarios.parking import PARKING_SEED, parking_scenario

    planner = Planner.default()
    assert reverse_keywords(planner, "prefer") == {"reverse": "prefer"}
    sc = parking_scenario(PARKING_SEED, 1)  # parallel parking: a maneuver with a cusp
    state = MapState(sc.grid, "map", None, 0.0, 0)
    job = GoalJob(StampedPose(sc.goal, "map"), StampedPose(sc.start, "map"), 0.0, 1)
    out = plan_goal(planner, state, job, NodeSettings(reverse="prefer"))
    assert out.status in ("refined", "search_only"), out.details
    step = np.diff(out.xyt[:, :2], axis=0)
    along = step[:, 0] * np.cos(out.xyt[:-1, 2]) + step[:, 1] * np.sin(out.xyt[:-1, 2])
    # nav2's convention: the orientation is the car's heading, so it points against the motion when reversing
    assert np.any(along < -1e-4) and np.any(along > 1e-4)
    assert np.allclose(out.xyt[-1, :2], [sc.goal.x, sc.goal.y], atol=1e-3)


def test_worker_newest_goal_wins_and_survives_errors():
    release, started = threading.Event(), threading.Event()
    seen, errors = [], []

    def on_goal(job):
        seen.append(job)
        if job == 1:
            started.set()
            release.wait(5)
        if job == 4:
            raise RuntimeError("boom")

    worker = LatestWorker(lambda m: seen.append(("map", m)), on_goal, lambda kind, exc: errors.append((kind, exc)))
    try:
        worker.put_goal(1)
        assert started.wait(5)
        assert worker.put_goal(2) is None
        assert worker.put_goal(3) == 2  # 2 waited and is replaced
        worker.put_map("m1")
        release.set()
        deadline = time.monotonic() + 5
        while not worker.idle and time.monotonic() < deadline:
            time.sleep(0.01)
        assert seen == [1, ("map", "m1"), 3]  # the waiting map before the waiting goal
        worker.put_goal(4)
        deadline = time.monotonic() + 5
        while not errors and time.monotonic() < deadline:
            time.sleep(0.01)
        worker.put_goal(5)
        while (5 not in seen or not worker.idle) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert errors and errors[0][0] == "goal" and isinstance(errors[0][1], RuntimeError)
        assert seen[-1] == 5  # the thread went on after the error
    finally:
        worker.stop()


class _FakePlanner:
    """A planner double for the planner process's loop: goal x = 1 blocks until released, x = 4 raises."""

    vehicle, backend = Vehicle(), "fake"

    def __init__(self):
        self.started, self.release, self.calls = threading.Event(), threading.Event(), []

    def plan(self, grid, start, goal, budget_ms=None):
        self.calls.append((grid.width, goal.x))
        if goal.x == 1:
            self.started.set()
            self.release.wait(10)
        if goal.x == 4:
            raise RuntimeError("boom")
        return NS(ok=False, status="failed", reasons=["fake"], seed_source="", total_ms=0.0, budget_ms=0.0)


def _job(x, seq):
    return GoalJob(StampedPose(Pose(float(x), 0.0, 0.0), "map"), StampedPose(Pose(0.0, 0.0, 0.0), "map"),
                   time.perf_counter(), seq)


def test_planner_process_loop_newest_goal_wins_maps_first_and_survives_errors():
    from multiprocessing.connection import Pipe

    from nnwarmstart.ros2.planning import PlanReply, serve

    control, control_child = Pipe()
    maps, maps_child = Pipe()
    fake = _FakePlanner()
    done = []
    thread = threading.Thread(target=lambda: done.append(serve(control_child, maps_child, planner=fake)), daemon=True)
    thread.start()

    def next_message(kind=None):
        assert control.poll(10), "the loop sent nothing"
        got = control.recv()
        assert kind is None or got[0] == kind, got
        return got[1]

    control.send(("settings", NodeSettings()))
    assert next_message("ready")["backend"] == "fake"
    maps.send(("map", ros_map(np.zeros((40, 50)), 0.5)))
    assert next_message("map")["width"] == 50
    control.send(("goal", _job(1, 1)))
    assert fake.started.wait(10)
    control.send(("goal", _job(2, 2)))
    control.send(("goal", _job(3, 3)))
    maps.send(("map", ros_map(np.zeros((40, 60)), 0.5)))
    time.sleep(0.2)
    fake.release.set()
    first = next_message("plan")
    assert isinstance(first, PlanReply) and first.seq == 1 and first.outcome.status == "failed"
    assert first.received <= first.picked <= first.sent
    assert next_message("map")["width"] == 60  # the map that waited, read before the goal planned on it ...
    assert next_message("superseded") == {"input": "goal", "goal": 2, "by": 3}
    assert next_message("plan").seq == 3
    assert fake.calls[-1] == (60, 3.0)  # ... and goal 2, replaced while it waited, never planned
    control.send(("goal", _job(4, 4)))
    bad = next_message("rejected")
    assert bad["input"] == "goal" and bad["error_type"] == "RuntimeError" and "boom" in bad["traceback"]
    maps.send(("map", ros_map(np.zeros((40, 50)), float("nan"))))
    bad = next_message("rejected")
    assert bad["input"] == "map" and bad["error_type"] == "NonFiniteError" and bad["typed"] == "true"
    control.send(("goal", _job(5, 5)))
    assert next_message("plan").seq == 5 and fake.calls[-1] == (60, 5.0)  # the last good map stayed
    control.send(("stop", None))
    thread.join(10)
    assert done == [0]


def test_planner_thread_sends_what_the_process_sends():
    from nnwarmstart.ros2.planning import PlannerThread, PlanReply

    fake = _FakePlanner()
    got, cond = [], threading.Condition()

    def on_message(kind, data):
        with cond:
            got.append((kind, data))
            cond.notify_all()

    def wait_count(n):
        with cond:
            assert cond.wait_for(lambda: len(got) >= n, 10), got

    worker = PlannerThread(NodeSettings(), on_message, planner=fake)
    try:
        assert worker.info["backend"] == "fake" and worker.info["kappa_max"] == Vehicle().kappa_max
        worker.put_map(ros_map(np.zeros((40, 50)), 0.5))
        wait_count(1)
        worker.put_goal(_job(1, 1))
        assert fake.started.wait(10)
        worker.put_goal(_job(2, 2))
        worker.put_goal(_job(3, 3))
        fake.release.set()
        wait_count(4)
        kinds = [k for k, _ in got]
        assert kinds == ["map", "superseded", "plan", "plan"], kinds
        assert got[1][1] == {"input": "goal", "goal": 2, "by": 3}
        assert isinstance(got[3][1], PlanReply) and got[3][1].seq == 3
        worker.put_map(ros_map(np.zeros((40, 50)), float("nan")))
        wait_count(5)
        assert got[4][0] == "rejected" and got[4][1]["error_type"] == "NonFiniteError"
    finally:
        worker.stop()


def test_planner_process_restarts_after_a_crash_and_resends_the_map():
    """A real child process (the bundled planner): a goal planned, the child killed with SIGKILL, the node's
    end restarts it, resends the map, and the next goal gives a path the exact checker accepts."""
    import signal

    from eval.feasibility import check_feasible
    from nnwarmstart.ros2.client import grid_message
    from nnwarmstart.ros2.planning import PlannerProcess
    from nnwarmstart.scenarios.generator import generate_one

    s = generate_one(27, 0, frame="world", resolution=0.05)
    got, cond = [], threading.Condition()

    def on_message(kind, data):
        with cond:
            got.append((kind, data))
            cond.notify_all()

    def wait_for(kind, count=1):
        with cond:
            assert cond.wait_for(lambda: sum(k == kind for k, _ in got) >= count, 120), got
            return [d for k, d in got if k == kind][count - 1]

    proc = PlannerProcess(NodeSettings(budget_ms=400.0), on_message)
    try:
        first_pid = proc.pid
        assert proc.info["kappa_max"] == pytest.approx(Vehicle().kappa_max)
        proc.put_map(grid_message(s.grid))
        assert wait_for("map")["width"] == s.grid.width
        proc.put_goal(GoalJob(StampedPose(s.goal, "map"), StampedPose(s.start, "map"), time.perf_counter(), 1))
        assert wait_for("plan").outcome.status in ("refined", "search_only")
        os.kill(first_pid, signal.SIGKILL)
        assert wait_for("exited")["code"] == -signal.SIGKILL
        assert wait_for("restarted")["pid"] != first_pid
        assert wait_for("map", 2)["width"] == s.grid.width  # resent without a new map message
        proc.put_goal(GoalJob(StampedPose(s.goal, "map"), StampedPose(s.start, "map"), time.perf_counter(), 2))
        reply = wait_for("plan", 2)
        assert reply.seq == 2 and reply.outcome.xyt is not None
        verdict = check_feasible(reply.outcome.xyt, s.grid, Vehicle(), s.start, s.goal)
        assert verdict.ok, verdict.reasons
    finally:
        proc.stop()
    assert proc.pid is None


def test_planner_process_refuses_bad_weights_and_oversized_maps(tmp_path):
    from nnwarmstart.ros2.planning import PlannerProcess, PlannerProcessError, check_map_size

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(PlannerProcessError, match="could not be built"):
        PlannerProcess(NodeSettings(weights=str(bad)), lambda kind, data: None)
    with pytest.raises(MapFileError, match="max_map_cells"):
        check_map_size(ros_map(np.zeros((40, 50)), 0.5), NodeSettings(max_map_cells=100))
    check_map_size(ros_map(np.zeros((40, 50)), 0.5), NodeSettings(max_map_cells=2000))


# ---------------------------------------------------------------------- real rclpy, in subprocesses
def _require_rclpy() -> None:
    if importlib.util.find_spec("rclpy") is None:
        if os.environ.get("CI"):
            pytest.fail("rclpy is missing: CI installs the [ros] extra through [dev]", pytrace=False)
        pytest.skip("the [ros] extra (rclpy) is not installed: pip install -e '.[ros]'")


@pytest.fixture(scope="module")
def nodes(tmp_path_factory):
    """Two planner nodes (``NS/a``: defaults; ``NS/b``: exact cells of rotated maps, odometry start, the planner
    in a process of its own) started by
    the launcher from an environment without the ROS library path, as a user's shell would be."""
    _require_rclpy()
    folder = tmp_path_factory.mktemp("ros")
    domain = 1 + os.getpid() % 100
    ns = f"/nnws_test_{os.getpid()}"
    base = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "RMW_IMPLEMENTATION")
            and not k.startswith(("FASTRTPS_", "FASTDDS_", "ROS_"))}
    base["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] = "1"  # the launcher must set the library path itself
    base["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    common = ["--domain-id", str(domain), "--budget-ms", "400", "--status-period", "0", "--map-topic", "map",
              "--goal-topic", "goal_pose", "--plan-topic", "plan", "--status-topic", "diagnostics"]
    procs = {}
    for name, extra in (("a", ["--pose-topic", "initialpose"]),
                        ("b", ["--pose-topic", "odom", "--pose-type", "odometry", "--map-rotation", "grid",
                               "--reverse", "auto", "--isolation", "process"])):
        log = open(folder / f"node_{name}.log", "w")
        procs[name] = (subprocess.Popen([sys.executable, "-m", "nnwarmstart.ros_node", "--namespace", f"{ns}/{name}",
                                         *common, *extra], env=base, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT), log)
    client_env = dds.ros_environment("shm", base, domain_id=domain)
    client_env["NNWS_TEST_NS"] = ns
    yield SimpleNamespaceNodes(procs, folder, client_env)
    for proc, log in procs.values():
        if proc.poll() is None:
            proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


class SimpleNamespaceNodes:
    def __init__(self, procs, folder, env):
        self.procs, self.folder, self.env = procs, folder, env

    def run_client(self, case: str) -> dict:
        out = self.folder / f"{case}.json"
        done = subprocess.run([sys.executable, str(CLIENT), case, str(out)], env=self.env, cwd=ROOT,
                              capture_output=True, text=True, timeout=240)
        assert done.returncode == 0, done.stderr[-3000:]
        return json.loads(out.read_text())

    def log(self, name: str) -> str:
        return (self.folder / f"node_{name}.log").read_text()


def _judge(path, grid, start, goal):
    from eval.feasibility import check_feasible

    return check_feasible(np.asarray(path), grid, Vehicle(), start, goal)


def test_node_plans_a_feasible_path_and_survives_bad_messages(nodes):
    from nnwarmstart.scenarios.generator import generate_one

    sys.path.insert(0, str(ROOT / "tests"))
    from ros_node_client import BASIC, SEED

    got = nodes.run_client("basic")
    assert got["ready"] and got["cdr_roundtrip"]
    assert got["map"]["width"] == "1280" and got["map"]["frame_id"] == "map"
    s = generate_one(SEED, BASIC, frame="world", resolution=0.05)
    for key in ("first", "second"):  # before and after the bad messages
        rec = got[key]
        assert rec["status"]["status"] in ("refined", "search_only"), rec["status"]
        assert rec["frame_id"] == "map" and float(rec["status"]["latency_ms"]) > 0
        verdict = _judge(rec["path"], s.grid, s.start, s.goal)
        assert verdict.ok, verdict.reasons
    bad = got["bad"]
    rejected = [b for b in bad if b.get("event") == "rejected"]
    assert {b["input"] for b in rejected} >= {"map", "goal"}
    assert any(b["error_type"] == "NonFiniteError" and b["input"] == "map" for b in rejected)
    assert any(b["error_type"] == "MapFileError" for b in rejected)
    assert any(b["error_type"] == "NonFiniteError" and b["input"] == "goal" for b in rejected)
    assert any(b["error_type"] == "PoseError" and "TF" in b["error"] for b in rejected)  # the goal in 'odom'
    log = nodes.log("a")
    assert "bad map: NonFiniteError: map.info.resolution must be finite" in log
    assert "bad goal: NonFiniteError: pose.position.x must be finite" in log
    assert "Traceback" not in log
    assert nodes.procs["a"][0].poll() is None  # still running


def test_second_node_reads_rotated_maps_exactly_with_an_odometry_start(nodes):
    from nnwarmstart.scenarios.generator import generate_one

    sys.path.insert(0, str(ROOT / "tests"))
    from ros_node_client import GRID_FRAME, ROTATED, SEED

    got = nodes.run_client("rotated")
    assert got["ready"] and got["map"]["width"] == "1280"
    rec = got["plan"]
    assert rec["status"]["status"] in ("refined", "search_only"), rec["status"]
    s = generate_one(SEED, ROTATED, frame="world", resolution=0.05)
    frame = Pose(*GRID_FRAME)
    ox, oy = s.grid.origin
    local = np.array([Pose(*p).relative_to(frame).as_array()[:3] for p in rec["path"]])
    local[:, 0] += ox
    local[:, 1] += oy
    verdict = _judge(local, s.grid, s.start, s.goal)
    assert verdict.ok, verdict.reasons
    # the odometry's yaw rate over speed gave the start curvature
    heading = np.unwrap(local[:, 2])
    arc = np.hypot(*np.diff(local[:3, :2], axis=0).T).sum()
    assert math.isclose((heading[2] - heading[0]) / arc, got["start_kappa"], abs_tol=0.02)


def test_nodes_shut_down_cleanly(nodes):
    for name, (proc, _) in nodes.procs.items():
        assert proc.poll() is None, nodes.log(name)[-2000:]
        proc.terminate()
        assert proc.wait(30) == 0, nodes.log(name)[-2000:]
