"""The client side of ``tests/test_ros_node.py``, run as its own process: ``python tests/ros_node_client.py CASE OUT.json``.

It talks to planner nodes started by the test through their topics only (a second ROS 2 node, in a
second process), writes what came back (paths as x, y, theta rows, status events) to ``OUT.json``, and
leaves every judgement to the test. Environment: as the test sets it (ROS_DOMAIN_ID, the Fast DDS
profile, the library path), plus ``NNWS_TEST_NS`` (the namespace both planner nodes live under).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nnwarmstart.geometry import Pose  # noqa: E402
from nnwarmstart.ros import path_message  # noqa: E402
from nnwarmstart.ros2.cdr import path_cdr  # noqa: E402
from nnwarmstart.ros2.client import PlanClient, grid_message, path_poses, pose_stamped  # noqa: E402
from nnwarmstart.scenarios.generator import generate_one  # noqa: E402

#: Scenario seed and the indices the cases plan (0.05 m world maps).
SEED = 27
BASIC, ROTATED = 1, 2
#: The rotated case's grid frame: the pose of cell (0, 0) in the message's frame (x [m], y [m], yaw [rad]).
GRID_FRAME = (3.0, -7.0, 0.6)


def cdr_roundtrip() -> bool:
    """The CDR writer gives the message :func:`path_message` describes, read back by rclpy."""
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(5)
    for frame_id in ("", "m", "map", "mapp", "odom_frame", "a" * 13):
        for m in (0, 1, 2, 5, 256):
            xyt = rng.normal(size=(m, 3)) * 10
            raw = path_cdr(xyt, frame_id, 12, 345)
            msg = deserialize_message(raw, PathMsg)
            if len(serialize_message(msg)) != len(raw) or msg.header.frame_id != frame_id or len(msg.poses) != m:
                return False
            want = path_message(xyt, frame_id, 12.000000345) if m else None
            for got, ref in zip(msg.poses, want.poses if want else ()):
                g, r = got.pose, ref.pose
                if (got.header.frame_id, got.header.stamp.sec, got.header.stamp.nanosec) != (frame_id, 12, 345):
                    return False
                if [g.position.x, g.position.y, g.position.z, g.orientation.x, g.orientation.y, g.orientation.z,
                        g.orientation.w] != [r.position.x, r.position.y, 0.0, 0.0, 0.0, r.orientation.z, r.orientation.w]:
                    return False
    return True


def plan_record(client: PlanClient, goal_msg) -> dict:
    status, path, _ = client.plan(goal_msg, timeout=60)
    return {"status": status, "path": None if path is None else path_poses(path).tolist(),
            "frame_id": None if path is None else path.header.frame_id}


def basic(ns: str) -> dict:
    """Node A (``ns/a``, default parameters but topics in its namespace): a good plan, bad messages, a good plan."""
    s = generate_one(SEED, BASIC, frame="world", resolution=0.05)
    c = PlanClient(node_name=f"{ns}/a/nnws_planner", map_topic=f"{ns}/a/map", goal_topic=f"{ns}/a/goal_pose",
                   pose_topic=f"{ns}/a/initialpose", plan_topic=f"{ns}/a/plan", status_topic=f"{ns}/a/diagnostics")
    out: dict = {"ready": c.wait_ready(90), "cdr_roundtrip": cdr_roundtrip()}
    n = c.publish_map(grid_message(s.grid))
    out["map"] = c.wait_event("map", 30, since=n)
    c.publish_start(s.start)
    time.sleep(0.3)
    out["first"] = plan_record(c, pose_stamped(s.goal))
    # bad messages: each must give a rejected status and a log line, and the node must go on
    n = len(c.statuses)
    bad_map = grid_message(s.grid)
    bad_map.info.resolution = float("nan")
    c.publish_map(bad_map)
    c.wait_event("rejected", 10, since=n, input="map")
    wrong_size = grid_message(s.grid)
    wrong_size.data = wrong_size.data[:1000]
    c.publish_map(wrong_size)
    c.wait_event("rejected", 10, since=n, error_type="MapFileError")
    c.publish_goal(pose_stamped((float("nan"), s.goal.y, s.goal.theta)))
    c.wait_event("rejected", 10, since=n, input="goal")
    c.publish_goal(pose_stamped(s.goal, "odom"))
    c.wait_event("rejected", 10, since=n, error_type="PoseError")
    c.wait_for(lambda: False, 0.5)
    out["bad"] = c.statuses[n:]
    out["second"] = plan_record(c, pose_stamped(s.goal))
    c.close()
    return out


def rotated(ns: str) -> dict:
    """Node B (``ns/b``: map_rotation grid, odometry start): a map whose origin has a yaw."""
    s = generate_one(SEED, ROTATED, frame="world", resolution=0.05)
    gx, gy, gyaw = GRID_FRAME
    frame = Pose(gx, gy, gyaw)
    ox, oy = s.grid.origin

    def to_msg_frame(p: Pose) -> Pose:  # scenario frame -> grid frame (cell (0, 0) at 0, 0) -> message frame
        return Pose(p.x - ox, p.y - oy, p.theta, p.kappa).to_world(frame)

    cells = np.where(s.grid.occupied, 100, 0).astype(np.int8)
    cells[s.grid.occupied & (np.arange(cells.size).reshape(cells.shape) % 7 == 0)] = -1  # some unknown cells
    c = PlanClient(node_name=f"{ns}/b/nnws_planner", map_topic=f"{ns}/b/map", goal_topic=f"{ns}/b/goal_pose",
                   pose_topic=f"{ns}/b/odom", pose_type="odometry", plan_topic=f"{ns}/b/plan",
                   status_topic=f"{ns}/b/diagnostics")
    out: dict = {"ready": c.wait_ready(90)}
    n = c.publish_map(grid_message(cells=cells, resolution=s.grid.resolution, origin=GRID_FRAME))
    out["map"] = c.wait_event("map", 30, since=n)
    start, goal = to_msg_frame(s.start), to_msg_frame(s.goal)
    speed = 2.0
    for _ in range(3):
        c.publish_start(start, twist=(speed, speed * s.start.kappa))
        time.sleep(0.1)
    out["plan"] = plan_record(c, pose_stamped(goal))
    out["start_kappa"] = s.start.kappa
    c.close()
    return out


def main() -> int:
    case, target = sys.argv[1], Path(sys.argv[2])
    ns = os.environ["NNWS_TEST_NS"]
    result = {"basic": basic, "rotated": rotated}[case](ns)
    target.write_text(json.dumps(result, default=lambda o: None if isinstance(o, float) and math.isnan(o) else str(o)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
