"""``python -m nnwarmstart.ros_node``: run the ROS 2 planner node (same options as ``nnws ros-node``).

The process sets up its own ROS 2 environment (:mod:`nnwarmstart.ros2.dds`), re-executing itself when
the library path must change, so no ROS setup file needs sourcing.
"""

from __future__ import annotations

import sys

from .ros2.launch import main

if __name__ == "__main__":
    sys.exit(main())
