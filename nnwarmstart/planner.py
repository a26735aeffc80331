"""The public planning facade: network warm start + CasADi refinement + optional exact check.

This thin layer is the only place (besides the ``nnws`` command line) that joins the core,
``optimizer`` and ``eval``. ``Planner.plan(grid, start, goal)`` takes any map in any frame. Two frames
of work (docs/design.md §11): the network sees the start's 25.6 m window, resampled conservatively; the
refinement, its exact verification and ``check=True`` work on the caller's own cells (a crop of the
grid under the window, same frame, same resolution, nothing rotated), so a result that says
``refined`` has been verified on the user's grid.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from .bspline import BSplinePath, local_goal
from .errors import GoalError, InputError, PoseError
from .footprint import Vehicle, require_same_vehicle
from .geometry import Pose, as_pose
from .grid import LOCAL_EXTENT, OccupancyGrid, footprint_in_window, is_local_window
from .raster import crop_grid, window_crop

if TYPE_CHECKING:
    from optimizer import Refiner

    from .network import PlannerNet
    from .onnx_backend import OnnxNetwork

#: Statuses of a :class:`PlanResult` (the refiner's own are ``optimizer.REFINE_STATUSES``).
PLAN_STATUSES = ("refined", "refine_failed", "network")


@dataclass(frozen=True)
class PlannerOptions:
    """Checks and behaviour of :class:`Planner`.

    ``min_goal_distance`` [m]: closer goals are refused (the paper drops tasks under 5 m; the
    construction needs room to turn); ``check_endpoints``: refuse starts and goals whose footprint
    touches an obstacle or leaves the map (exact geometry); ``samples``: poses returned in
    ``PlanResult.poses``; ``workers``: processes :meth:`Planner.plan_batch` refines with;
    ``torch_threads``: torch's intra-op threads, set process-wide once when the :class:`Planner` is
    built with the torch backend (``None`` leaves them alone; one scenario is too small to split, so 1 is
    fastest).
    """

    min_goal_distance: float = 2.0
    check_endpoints: bool = True
    samples: int = 256
    workers: int = 2
    torch_threads: int | None = 1


@dataclass(frozen=True, eq=False)
class PlanResult:
    """One plan, in the caller's frame.

    ``path``: the refined path when ``status == "refined"``, else the network's path;
    ``poses``: ``path`` sampled, (M, 4) rows x [m], y [m], theta [rad], kappa [1/m];
    ``network_path``: the network's seed; ``status``: ``refined``, ``refine_failed`` (the optimizer
    did not solve; ``path`` is the network's) or ``network`` (``refine=False``);
    ``refine_status``: the optimizer's own status (``None`` without refinement); ``iterations``:
    IPOPT iterations; ``feasible``/``reasons``: the exact checker's verdict on ``path`` when
    ``check=True`` (``None`` otherwise); timings in milliseconds of wall time: ``network_ms``
    (window resampling, inference and spline construction), ``refine_ms``, ``total_ms``.
    """

    path: BSplinePath
    poses: np.ndarray
    network_path: BSplinePath
    status: str
    refine_status: str | None
    iterations: int
    feasible: bool | None
    reasons: tuple[str, ...]
    network_ms: float
    refine_ms: float
    total_ms: float
    refined_path: BSplinePath | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        """True when the path was refined and verified on the caller's grid (exact footprint rectangle
        against its own cells, curvature; see ``optimizer.refine``), and, if checked, judged feasible.
        Never True for an unverified path (``status="network"`` or ``"refine_failed"``)."""
        return self.status == "refined" and self.feasible is not False

    def to_ros_path(self, frame_id: str, stamp: Any = 0.0, frame: Pose | None = None) -> Any:
        """``poses`` as a ``nav_msgs/msg/Path``-shaped structure (:func:`nnwarmstart.ros.to_ros_path`)."""
        from .ros import to_ros_path

        return to_ros_path(self, frame_id, stamp, frame)


@dataclass(frozen=True)
class _Prepared:
    grid: OccupancyGrid
    start: Pose
    goal: Pose
    local: OccupancyGrid
    goal_local: Pose
    prep_ms: float
    crop: OccupancyGrid


class Planner:
    """Neural warm start + refinement for one vehicle. Build once, call :meth:`plan` many times.

    Thread-safe: :meth:`plan` and :meth:`plan_batch` may run on several threads at once (the network
    is shared under ``torch.inference_mode``; the refiner checks out one IPOPT instance per call).
    :meth:`plan_batch` starts persistent worker processes on first use: :meth:`close` them, or use the
    planner as a context manager (``with Planner.default() as planner: ...``).
    """

    def __init__(self, vehicle: Vehicle | None = None, network: "PlannerNet | OnnxNetwork | None" = None,
                 refiner: "Refiner | None" = None, options: PlannerOptions | None = None,
                 backend: str = "torch", model: "str | os.PathLike[str] | None" = None) -> None:
        """``backend="torch"`` runs a :class:`PlannerNet` (``network``, else the checkpoint ``model``, else
        the bundled weights); ``backend="onnxruntime"`` runs the graph ``nnws export`` wrote to ``model``
        (or an :class:`~nnwarmstart.onnx_backend.OnnxNetwork` given as ``network``) and imports no torch."""
        from optimizer import Refiner

        self.vehicle = Vehicle() if vehicle is None else vehicle
        if not isinstance(self.vehicle, Vehicle):
            raise InputError(f"vehicle must be a Vehicle, got {type(self.vehicle).__name__}")
        self.network = _network_backend(backend, network, model, self.vehicle)
        self.network.eval()
        self.refiner = Refiner(self.vehicle) if refiner is None else refiner
        if not isinstance(self.refiner, Refiner):
            raise InputError(f"refiner must be an optimizer.Refiner, got {type(self.refiner).__name__}")
        # one vehicle throughout: a network trained, or a refiner built, for another car is refused (the
        # exact checker of check=True is always called with self.vehicle)
        require_same_vehicle(self.vehicle, self.refiner.vehicle, "the refiner")
        self.options = PlannerOptions() if options is None else options
        if self.options.torch_threads is not None and backend == "torch":
            import torch

            torch.set_num_threads(int(self.options.torch_threads))
        from .workers import RefinePools

        self._pools = RefinePools(self.vehicle, self.refiner.config, self.options)

    def close(self) -> None:
        """Stop :meth:`plan_batch`'s worker processes; :meth:`plan` keeps working, ``plan_batch`` with
        more than one worker then raises :class:`~nnwarmstart.errors.InputError`."""
        self._pools.close()

    def __enter__(self) -> "Planner":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @classmethod
    def default(cls, options: PlannerOptions | None = None) -> "Planner":
        """The paper's car, the bundled network weights and the default refiner."""
        return cls(options=options)

    # ------------------------------------------------------------------ checks
    def _prepare(self, grid: Any, start: Any, goal: Any) -> _Prepared:
        t0 = time.perf_counter()
        if not isinstance(grid, OccupancyGrid):
            raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        start = as_pose(start, "start")
        goal = as_pose(goal, "goal")
        for name, pose in (("start", start), ("goal", goal)):
            if not grid.contains([pose.xy])[0]:
                xmin, xmax, ymin, ymax = grid.extent
                raise PoseError(f"{name} ({pose.x:.2f}, {pose.y:.2f}) is off the map "
                                f"[{xmin:.2f}, {xmax:.2f}] x [{ymin:.2f}, {ymax:.2f}]")
        g = local_goal(start, goal)
        dist = math.hypot(g.x, g.y)
        if dist < self.options.min_goal_distance:
            raise GoalError(f"goal is {dist:.2f} m from the start; at least {self.options.min_goal_distance} m is needed")
        if not footprint_in_window(self.vehicle.corners(np.array([g.x, g.y, g.theta]))):
            x0, x1, y0, y1 = LOCAL_EXTENT
            raise GoalError(f"goal footprint leaves the local window (x in [{x0}, {x1}] m, y in [{y0}, {y1}] m "
                            f"in the start's frame); goal is at ({g.x:.2f}, {g.y:.2f})")
        # the user's cells under the window: both end footprints lie inside it (the goal's was checked above,
        # the start's lies within 1.4 m behind and 12.8 m beside the start), so checks on the crop are checks
        # on ``grid``, and nothing here scans the whole map
        crop = window_crop(grid, start)
        if self.options.check_endpoints:
            for name, pose in (("start", start), ("goal", goal)):
                corners = self.vehicle.corners(np.array([pose.x, pose.y, pose.theta]))
                if crop.rectangle_collides(corners):
                    where = "leaves the map" if not grid.contains(corners).all() else "is in collision with an obstacle"
                    raise PoseError(f"{name} footprint {where}")
        at_origin = start.x == 0.0 and start.y == 0.0 and start.theta == 0.0
        local = grid if at_origin and is_local_window(grid) else grid.local(start)
        return _Prepared(grid, start, goal, local, g, (time.perf_counter() - t0) * 1e3, crop)

    # ------------------------------------------------------------------ planning
    def plan(self, grid: OccupancyGrid, start: Pose, goal: Pose, refine: bool = True,
             time_limit_ms: float | None = None, check: bool = False) -> PlanResult:
        """Plan from ``start`` to ``goal`` on ``grid`` (all in the same frame).

        ``refine=False`` returns the network's path alone; ``time_limit_ms`` bounds the refinement
        (default: the refiner's configured limit); ``check=True`` also judges the returned path with the
        independent exact checker (``eval``) on ``grid``'s own cells around the path. The network sees the
        start's conservative window; the refinement and its exact verification use ``grid`` itself (its
        cells under the window, in its frame). Bad input raises a typed error; a failed refinement does not.
        """
        t0 = time.perf_counter()
        prep = self._prepare(grid, start, goal)
        t1 = time.perf_counter()
        seed_local = self.network.plan_local(prep.local, prep.goal_local, prep.start.kappa)
        network_ms = prep.prep_ms + (time.perf_counter() - t1) * 1e3
        refined = self._refine(prep, seed_local, time_limit_ms) if refine else None
        return self._finish(prep, seed_local, refined, network_ms, check, t0)

    def plan_batch(self, problems: Sequence[tuple[OccupancyGrid, Pose, Pose]], refine: bool = True,
                   time_limit_ms: float | None = None, check: bool = False,
                   workers: int | None = None) -> list[PlanResult]:
        """Plan many ``(grid, start, goal)`` problems: the network in this process, refinement on ``workers``
        persistent processes (default ``PlannerOptions.workers``; 1 refines here).

        Results equal those of :meth:`plan` called one by one (timings aside). The workers start on the
        first call with that many workers (seconds: each builds the refiner once) and stay until
        :meth:`close`; each job carries the local window, start, goal and seed, not the whole grid.
        """
        problems = list(problems)
        for k, prob in enumerate(problems):
            if not isinstance(prob, (tuple, list)) or len(prob) != 3:
                raise InputError(f"problem {k} must be a (grid, start, goal) tuple")
        if not problems:
            return []
        preps = [self._prepare(*prob) for prob in problems]
        seeds, net_ms = [], []
        for p in preps:
            t1 = time.perf_counter()
            seeds.append(self.network.plan_local(p.local, p.goal_local, p.start.kappa))
            net_ms.append(p.prep_ms + (time.perf_counter() - t1) * 1e3)
        refined: list[Any] = [None] * len(preps)
        if refine:
            n = max(1, min(int(self.options.workers if workers is None else workers), os.cpu_count() or 1))
            jobs = list(zip(preps, seeds))
            if n == 1 or len(jobs) == 1:
                refined = [self._refine(p, s, time_limit_ms) for p, s in jobs]
            else:
                refined = self._pools.refine(jobs, time_limit_ms, n)
        return [self._finish(p, s, r, ms, check, None) for p, s, r, ms in zip(preps, seeds, refined, net_ms)]

    def _refine(self, prep: _Prepared, seed_local: BSplinePath, time_limit_ms: float | None) -> Any:
        """Refine the network's seed on the caller's own cells (``prep.crop``), in the caller's frame."""
        return self.refiner.refine(prep.crop, prep.start, prep.goal, seed_local.transformed(prep.start),
                                   **({} if time_limit_ms is None else {"time_limit_ms": time_limit_ms}))

    def _finish(self, prep: _Prepared, seed_local: BSplinePath, refined: Any, network_ms: float,
                check: bool, t0: float | None) -> PlanResult:
        seed_world = seed_local.transformed(prep.start)
        refined_world = None
        if refined is None:
            status, path, refine_status, iters, refine_ms = "network", seed_world, None, 0, 0.0
        else:
            refined_world = refined.path
            refine_status, iters, refine_ms = refined.status, int(refined.iterations), float(refined.total_ms)
            status, path = ("refined", refined_world) if refined.solved else ("refine_failed", seed_world)
        poses = path.sample(self.options.samples).poses
        feasible, reasons = None, ()
        total_ms = network_ms + refine_ms if t0 is None else (time.perf_counter() - t0) * 1e3
        if check:
            from eval.feasibility import check_feasible

            xy = poses[:, :2]
            reach = self.vehicle.length + 1.0  # every footprint lies within this of its pose
            around = crop_grid(prep.grid, (xy[:, 0].min() - reach, xy[:, 0].max() + reach,
                                           xy[:, 1].min() - reach, xy[:, 1].max() + reach))
            verdict = check_feasible(path, around, self.vehicle, prep.start, prep.goal)
            feasible, reasons = verdict.ok, verdict.reasons
        return PlanResult(path, poses, seed_world, status, refine_status, iters, feasible, reasons,
                          network_ms, refine_ms, total_ms, refined_world)


def _network_backend(backend: str, network: Any, model: Any, vehicle: Vehicle) -> Any:
    """The network object the planner calls (``plan_local``, ``paths``, ``config``) for ``backend``; one
    trained for another vehicle than ``vehicle`` raises :class:`~nnwarmstart.errors.VehicleMismatchError`."""
    if backend == "onnxruntime":
        from .onnx_backend import OnnxNetwork

        if (network is None) == (model is None):
            raise InputError('backend="onnxruntime" needs exactly one of model (an .onnx file) or network (an OnnxNetwork)')
        net = OnnxNetwork(model) if network is None else network
        if not isinstance(net, OnnxNetwork):
            raise InputError(f"network must be an OnnxNetwork for the onnxruntime backend, got {type(net).__name__}")
        require_same_vehicle(vehicle, net.vehicle, f"the ONNX model {net.path}")
        return net
    if backend != "torch":
        raise InputError(f'backend must be "torch" or "onnxruntime", got {backend!r}')
    from .network import PlannerNet

    if network is not None and model is not None:
        raise InputError("give network or model (a checkpoint), not both")
    if model is not None:
        from .checkpoint import load_model

        net = load_model(model)
        require_same_vehicle(vehicle, net.vehicle, f"the network of {model}")
        return net
    net = PlannerNet.default() if network is None else network
    if not isinstance(net, PlannerNet):
        raise InputError(f"network must be a PlannerNet, got {type(net).__name__}")
    require_same_vehicle(vehicle, net.vehicle, "the bundled network" if network is None else "the network")
    return net


