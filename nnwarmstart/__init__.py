"""nnwarmstart: plan local car maneuvers with a neural B-spline warm start refined by CasADi/IPOPT.

The core (geometry, footprint, grid, bspline, scenarios, network, losses) depends on neither
``optimizer`` nor ``eval``; only the planning facade and the ``nnws`` command line join them.
"""

from .bspline import BSplinePath, PathSamples, basis_matrices, clamped_knots, tree_control_points, tree_path
from .errors import (
    CheckpointError,
    GoalError,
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

__version__ = "0.1.0"

__all__ = [
    "BSplinePath", "PathSamples", "basis_matrices", "clamped_knots", "tree_control_points", "tree_path",
    "CheckpointError", "GoalError", "InputError", "MapFileError", "NNWarmstartError", "NonFiniteError",
    "PoseError", "ShapeError", "Vehicle", "Pose", "to_local", "to_world", "wrap_angle",
    "LOCAL_RESOLUTION", "LOCAL_REAR", "LOCAL_SIZE", "OccupancyGrid", "__version__",
]
