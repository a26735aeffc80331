"""A ROS 2 planner node around :class:`nnwarmstart.Planner` (the ``[ros]`` extra; docs/ros.md).

* :mod:`~nnwarmstart.ros2.dds`: the process environment (library path, RMW, the shipped Fast DDS
  profiles) a node needs, set by the launcher itself; no ROS import.
* :mod:`~nnwarmstart.ros2.core`: settings, message readers and the planning worker; no ROS import.
* :mod:`~nnwarmstart.ros2.planning`: where the planner runs, a thread or a child process; no ROS import.
* :mod:`~nnwarmstart.ros2.cdr`: ``nav_msgs/Path`` written straight to CDR bytes.
* :mod:`~nnwarmstart.ros2.launch`: the command line of ``nnws ros-node`` / ``python -m nnwarmstart.ros_node``.
* :mod:`~nnwarmstart.ros2.node`: the rclpy node (imports rclpy: use it in a prepared process).
* :mod:`~nnwarmstart.ros2.client`: a small rclpy client that feeds the node maps, poses and goals and
  collects its paths and status (tests, benchmarks, scripts).

The message adapters that need no ROS at all are :mod:`nnwarmstart.ros`.
"""
