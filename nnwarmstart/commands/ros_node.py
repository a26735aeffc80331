"""``nnws ros-node``: run the ROS 2 planner node (:mod:`nnwarmstart.ros2`; options in docs/ros.md)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from ..ros2.launch import DESCRIPTION, add_arguments

    p = sub.add_parser("ros-node", help="run a ROS 2 planner node (map + start + goal in, nav_msgs/Path out)",
                       description=DESCRIPTION)
    add_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..ros2.launch import launch

    return launch(args)
