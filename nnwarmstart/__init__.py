"""nnwarmstart: plan local car maneuvers with a neural B-spline warm start refined by CasADi/IPOPT.

The core (geometry, footprint, grid, bspline, scenarios, network, losses) depends on neither
``optimizer`` nor ``eval``; only the planning facade and the ``nnws`` command line join them.
"""

import os as _os

# Nothing the project runs may send packets beyond this machine. onnxruntime's Linux build looks up a
# telemetry host some seconds after import (a DNS query off the machine, seen with strace and tcpdump)
# unless ORT_DISABLE_TELEMETRY is set before it is imported; a local Ray cluster reports usage statistics
# unless RAY_USAGE_STATS_ENABLED=0. Both are imported only through this package, so set them here; a
# caller's own setting wins.
_os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")
_os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

from .bspline import BSplinePath, PathSamples, basis_matrices, clamped_knots, tree_control_points, tree_path
from .errors import (
    CheckpointError,
    GoalError,
    GoalOutOfReachError,
    InputError,
    MapFileError,
    NNWarmstartError,
    NonFiniteError,
    PoseError,
    ShapeError,
)
from .footprint import Vehicle
from .geometry import Pose, to_local, to_world, wrap_angle
from .grid import LOCAL_RESOLUTION, LOCAL_REAR, LOCAL_SIZE, OccupancyGrid
from ._version import __version__

_FACADE = {"Planner": "planner", "PlanResult": "planner", "PlannerOptions": "planner"}


def __getattr__(name: str):
    """Import the planning facade lazily: it pulls in ``optimizer`` and ``eval``, which import this core."""
    if name in _FACADE:
        import importlib

        return getattr(importlib.import_module(f".{_FACADE[name]}", __name__), name)
    raise AttributeError(f"module 'nnwarmstart' has no attribute {name!r}")

__all__ = [
    "BSplinePath", "PathSamples", "basis_matrices", "clamped_knots", "tree_control_points", "tree_path",
    "CheckpointError", "GoalError", "GoalOutOfReachError", "InputError", "MapFileError", "NNWarmstartError", "NonFiniteError",
    "PoseError", "ShapeError", "Vehicle", "Pose", "to_local", "to_world", "wrap_angle",
    "LOCAL_RESOLUTION", "LOCAL_REAR", "LOCAL_SIZE", "OccupancyGrid", "__version__",
    "Planner", "PlanResult", "PlannerOptions",
]
