"""The planner node's command line (``nnws ros-node``, ``python -m nnwarmstart.ros_node``), importable without rclpy.

:func:`add_arguments` defines the options once for both entry points; :func:`launch` prepares the
process environment (:func:`nnwarmstart.ros2.dds.prepare_process`: library path, RMW, Fast DDS profile,
re-executing itself when the dynamic loader needs it) and only then imports rclpy and runs the node.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import fields
from typing import Any, Sequence

from ..errors import InputError
from .dds import DDS_MODES, ros_environment

#: The module ``python -m`` runs (the re-executed process starts there).
MODULE = "nnwarmstart.ros_node"
#: Default node name.
NODE_NAME = "nnws_planner"

# option -> (parameter, type, help); parameters keep NodeSettings' defaults unless the option is given
_PARAMETER_OPTIONS: dict[str, tuple[str, Any, str]] = {
    "--map-topic": ("map_topic", str, "nav_msgs/OccupancyGrid topic, read with transient-local QoS (default /map)"),
    "--goal-topic": ("goal_topic", str, "geometry_msgs/PoseStamped goals; each new goal is planned (default /goal_pose)"),
    "--pose-topic": ("pose_topic", str, "start pose topic of --pose-type (default /initialpose)"),
    "--pose-type": ("pose_type", str, "message on --pose-topic: initialpose (PoseWithCovarianceStamped, default), "
                                      "odometry (nav_msgs/Odometry; its yaw rate over speed gives the start "
                                      "curvature) or pose (PoseStamped)"),
    "--plan-topic": ("plan_topic", str, "nav_msgs/Path output in the map's frame, transient-local (default /plan)"),
    "--status-topic": ("status_topic", str, "diagnostic_msgs/DiagnosticArray status (default /diagnostics)"),
    "--budget-ms": ("budget_ms", float, "CPU-time budget of each plan in ms (default 0: the planner's default, 100)"),
    "--reverse": ("reverse", str, "auto (default: forward first, a maneuver with cusps when no forward plan is "
                                  "found), never (forward only) or prefer (the reversing search alone)"),
    "--map-rotation": ("map_rotation", str, "a map whose origin has a yaw: resample (default; conservative "
                                            "resampling into the message's frame) or grid (its exact cells)"),
    "--occupied-threshold": ("occupied_threshold", float, "cells above this value (0..100) are occupied (default 50)"),
    "--max-map-cells": ("max_map_cells", int, "refuse larger maps (default 25000000)"),
    "--status-period": ("status_period_s", float, "seconds between summaries on the status topic (default 1; 0: none)"),
    "--weights": ("weights", str, "network checkpoint from `nnws train` (default: the bundled weights)"),
    "--isolation": ("isolation", str, "where the planner runs: thread (default; the lowest latency) or process "
                    "(a child process the node restarts should it crash; about 1 ms more per goal)"),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The node's options (every ROS parameter, the DDS mode, the node's name); see docs/ros.md."""
    for flag, (_, kind, text) in _PARAMETER_OPTIONS.items():
        p.add_argument(flag, type=kind, default=None, help=text)
    p.add_argument("--unknown-free", action="store_true",
                   help="read unknown cells (-1) as free (default: occupied)")
    p.add_argument("--name", default=NODE_NAME, help=f"node name (default {NODE_NAME})")
    p.add_argument("--namespace", default="", help="node namespace; relative topic names resolve in it (default none)")
    p.add_argument("--dds", choices=DDS_MODES, default="shm",
                   help="shm (default): Fast DDS over shared memory only, no IP traffic, peers must use the same "
                        "profile (--print-env); localhost: shared memory plus UDP on 127.0.0.1 only, to work beside "
                        "a stock ROS 2 system on this machine; system: your own ROS 2 middleware settings")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: the environment's, else 0)")
    p.add_argument("--print-env", action="store_true",
                   help="print the environment of --dds as shell exports (for other ROS 2 processes that must see "
                        "this node: eval \"$(nnws ros-node --print-env)\") and exit")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, default=[], dest="ros_args",
                   help="everything after it goes to ROS (e.g. --ros-args -p budget_ms:=200.0 -r __ns:=/car1)")


def parameter_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The parameters the options set explicitly."""
    out = {param: getattr(args, param_dest(flag)) for flag, (param, _, _) in _PARAMETER_OPTIONS.items()
           if getattr(args, param_dest(flag)) is not None}
    if args.unknown_free:
        out["unknown_occupied"] = False
    return out


def param_dest(flag: str) -> str:
    return flag.lstrip("-").replace("-", "_")


def to_argv(args: argparse.Namespace) -> list[str]:
    """Options that reproduce ``args`` for ``python -m nnwarmstart.ros_node``."""
    argv: list[str] = []
    for flag in _PARAMETER_OPTIONS:
        value = getattr(args, param_dest(flag))
        if value is not None:
            argv += [flag, str(value)]
    if args.unknown_free:
        argv.append("--unknown-free")
    argv += ["--name", args.name, "--namespace", args.namespace, "--dds", args.dds]
    if args.domain_id is not None:
        argv += ["--domain-id", str(args.domain_id)]
    if args.ros_args:
        argv += ["--ros-args", *args.ros_args]
    return argv


def launch(args: argparse.Namespace) -> int:
    """Run the node until it is shut down (Ctrl-C, SIGTERM); returns the exit status."""
    from .core import NodeSettings

    if args.print_env:
        env = ros_environment(args.dds, env={}, domain_id=args.domain_id)
        for key in sorted(env):
            print(f"export {key}={shlex.quote(env[key])}")
        return 0
    names = {f.name for f in fields(NodeSettings)}
    overrides = parameter_overrides(args)
    NodeSettings(**{k: v for k, v in overrides.items() if k in names})  # bad values fail here, before ROS starts
    from .dds import prepare_process

    prepare_process(args.dds, ["-m", MODULE, *to_argv(args)], args.domain_id)
    try:
        from .node import run_node
    except ImportError as exc:
        raise InputError(f"the ROS 2 node needs rclpy and its messages: pip install 'nnwarmstart[ros]' ({exc})") from exc
    return run_node(overrides, args.name, args.namespace, args.ros_args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m nnwarmstart.ros_node", description=DESCRIPTION)
    add_arguments(p)
    return p


#: What the node does, for both entry points' --help.
DESCRIPTION = ("A ROS 2 planner node: subscribes to a nav_msgs/OccupancyGrid map (transient local), a start pose and "
               "geometry_msgs/PoseStamped goals; plans each new goal off the executor thread (the newest waiting goal "
               "wins) and publishes a nav_msgs/Path in the map's frame, each pose's orientation the car's heading (nav2's "
               "convention: in a reversing segment it points against the motion); reports every event on a diagnostic_msgs/DiagnosticArray topic and logs bad messages "
               "without stopping. Sets up its own library path and DDS (shared memory only by default).")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m nnwarmstart.ros_node``: errors the library raises on purpose print one line, exit 2."""
    from ..errors import NNWarmstartError

    args = build_parser().parse_args(argv)
    try:
        return launch(args)
    except NNWarmstartError as exc:
        print(f"nnwarmstart.ros_node: error: {exc}", file=sys.stderr)
        return 2
