"""The public planning facade: ``Planner.plan`` / ``plan_batch`` and ``PlanResult`` (the small public surface).

This thin layer is the only place (besides the ``nnws`` command line) that joins the core,
``optimizer`` and ``eval`` (lazily, inside functions). A plan runs the stages of
:mod:`nnwarmstart.planning` top-down: input checks and the two frames of work
(:func:`~nnwarmstart.planning.prepare`: the network's window, the crop of the caller's cells), the
network's hypotheses (:func:`~nnwarmstart.planning.planner_seeds`: the best-scored one whose sampled
footprints are clear first, then the others by the learned score), then
:class:`~nnwarmstart.planning.Pipeline`: hypotheses refined in that order, a search seed if none is
solved, all within one CPU-time budget, and the decision ``refined`` / ``search_only`` / ``failed``
(docs/design.md §11, §12). A result that is not ``failed`` (or ``network``) is feasible by the exact rule
on the caller's own cells; ``check=True`` also asks the independent checker.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterator, Sequence

import numpy as np

from .bspline import BSplinePath
from .errors import InputError, check_finite_scalar
from .footprint import Vehicle, require_same_vehicle, same_vehicle
from .geometry import Pose
from .grid import OccupancyGrid
from .maneuver import Maneuver, Segment
from .planning import PLAN_STATUSES, Attempt, Outcome, Pipeline, PlannerOptions, Problem, Seed, planner_seeds, prepare
from .planning.options import REVERSE_MODES
from .raster import crop_grid

if TYPE_CHECKING:
    from optimizer import Refiner

    from .maneuver_net import ManeuverNet
    from .network import PlannerNet
    from .onnx_backend import OnnxNetwork

__all__ = ["PLAN_STATUSES", "PlanResult", "Planner", "PlannerOptions"]


@dataclass(frozen=True, eq=False, kw_only=True)
class PlanResult:
    """One plan, in the caller's frame (built by keyword: its fields are many).

    Status (``status``, one of :data:`PLAN_STATUSES`)
        ``refined``: a refined spline verified on the caller's cells (``seed_source``: ``network[k]``, the
        k-th hypothesis, or ``search``), or a maneuver of refined spline segments (``reverse_search``,
        ``path`` None, ``maneuver`` the plan); ``search_only``: the fallback search's path, which refinement
        could not improve (``path`` is None, ``poses`` is the plan, ``g1`` True where its curvature
        jumps); ``failed``: nothing feasible within the budget (``path``: the best attempt,
        ``feasible=False``, ``reasons`` say why); ``network``: ``refine=False``, the first hypothesis
        (in the planner's order, ``PlannerOptions.rank_hypotheses``), unverified.
    The plan
        ``path``: the spline the status refers to (see above); ``poses`` (M, 4): x [m], y [m], theta [rad],
        kappa [1/m] along the plan (``PlannerOptions.samples`` samples of ``path``, or the search's poses
        at most 0.1 m apart); :attr:`plan`: what to drive or judge (``path``, else ``poses``);
        ``network_path``: the first hypothesis; ``hypotheses`` / ``scores``: every hypothesis of the
        network (caller's frame, the planner's order) and its score (NaN for a network without scores);
        ``refined_path``: the refiner's output of the attempt the status comes from (the solved one, or the best failed one;
        None without refinement); ``refine_status``: that attempt's optimizer status; ``iterations``:
        IPOPT iterations over all attempts; ``attempts``: every refinement
        (:class:`~nnwarmstart.planning.Attempt`); ``search_status``: the search's (``not_run`` when a
        hypothesis was solved).
    The verdict
        ``feasible``/``reasons``: the independent exact checker's verdict on the plan with ``check=True``
        (for ``failed``, the pipeline's reasons follow the checker's; the checker may accept a failed
        plan's best attempt that the pipeline could not verify, ``ok`` stays False); without it
        ``feasible`` is None, except for ``failed`` (False, with the pipeline's reasons).
    Time
        ``budget_ms``: the CPU-time budget the plan ran under; ``stage_ms``: CPU time [ms] of the calling
        thread (the budget's clock; for ``plan_batch`` the worker's from ``refine_network`` on) per stage:
        ``prepare``, ``network``, ``refine_network``, ``search``, ``refine_search``, ``total``; wall times
        [ms]: ``network_ms`` (input checks, window, inference), ``refine_ms`` (the pipeline after the
        network: refinements and search; 0 with ``refine=False``), ``total_ms`` (the whole call, ``check``
        included; for ``plan_batch`` the sum of the two).
    """

    path: BSplinePath | None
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
    seed_source: str | None = None
    g1: bool = False
    hypotheses: tuple[BSplinePath, ...] = field(default=(), repr=False)
    scores: tuple[float, ...] = ()
    attempts: tuple[Attempt, ...] = field(default=(), repr=False)
    search_status: str = "not_run"
    stage_ms: dict[str, float] = field(default_factory=dict)
    budget_ms: float = math.nan
    maneuver: Maneuver | None = field(default=None, repr=False)
    segments: tuple[Segment, ...] = field(default=(), repr=False)
    directions: tuple[int, ...] = (1,)
    cusps: int = 0
    pose_directions: np.ndarray | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        """True for a plan the pipeline guarantees feasible by the exact rule on the caller's cells
        (``refined``, ``search_only``) that the checker, if asked, did not reject; never for ``failed``
        or an unverified ``network`` path."""
        return self.status in ("refined", "search_only") and self.feasible is not False

    @property
    def plan(self) -> BSplinePath | np.ndarray:
        """The plan in the form the exact checker judges: ``path``, the maneuver, or the search's poses."""
        if self.maneuver is not None:
            return self.maneuver
        return self.poses if self.path is None else self.path

    @property
    def length(self) -> float:
        """Arc length of the plan [m]."""
        if self.path is not None:
            return float(self.path.length)
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))

    def to_ros_path(self, frame_id: str, stamp: Any = 0.0, frame: Pose | None = None) -> Any:
        """``poses`` as a ``nav_msgs/msg/Path``-shaped structure (:func:`nnwarmstart.ros.to_ros_path`)."""
        from .ros import to_ros_path

        return to_ros_path(self, frame_id, stamp, frame)


class Planner:
    """Neural warm start + refinement + fallback search for one vehicle. Build once, call :meth:`plan` often.

    Thread-safe: :meth:`plan` and :meth:`plan_batch` may run on several threads at once (the network
    is shared: a PlannerNet under ``torch.inference_mode``, or one onnxruntime session, whose ``run`` is
    thread-safe; the refiner checks out one IPOPT instance per call; the search holds no shared state).
    :meth:`plan_batch` starts persistent worker processes on first use: :meth:`close` them, or use the
    planner as a context manager (``with Planner.default() as planner: ...``).
    """

    def __init__(self, vehicle: Vehicle | None = None, network: "PlannerNet | OnnxNetwork | None" = None,
                 refiner: "Refiner | None" = None, options: PlannerOptions | None = None,
                 backend: str = "auto", model: "str | os.PathLike[str] | None" = None,
                 maneuver_network: "ManeuverNet | str | os.PathLike[str] | None" = "default") -> None:
        """``backend="torch"`` runs a :class:`PlannerNet` (``network``, else the checkpoint ``model``, else
        the bundled weights); ``backend="onnxruntime"`` runs the graph ``nnws export`` wrote to ``model``
        (or an :class:`~nnwarmstart.onnx_backend.OnnxNetwork` given as ``network``) and imports no torch;
        ``backend="auto"`` (the default) runs an ONNX model or OnnxNetwork under onnxruntime, and a
        PlannerNet (given, a checkpoint or the bundled one) under onnxruntime too where onnx and
        onnxruntime are installed: its export is written once per weights to the cache
        (:func:`~nnwarmstart.onnx_backend.cached_export`) and must give the PlannerNet's hypotheses (to
        float32 rounding) on a probe input, else the PlannerNet runs under torch. The network's weights are
        then those of construction time (a PlannerNet trained further needs a new planner).
        :attr:`backend` says which runtime was chosen, :attr:`network` is the object that runs.

        ``maneuver_network``: the learned reversing seed (:class:`~nnwarmstart.maneuver_net.ManeuverNet`, a
        checkpoint path, or ``"default"``: the bundled weights where they are installed, were trained for the
        planner's vehicle and torch is in use, so not under ``backend="onnxruntime"``, which imports no torch;
        ``None``: the reversing stage searches at once). It runs under torch in the process that plans;
        :meth:`plan_batch`'s worker processes search at once. Unused with ``PlannerOptions(reverse="never")``
        or ``reverse_network=False``."""
        from optimizer import Refiner

        self.vehicle = Vehicle() if vehicle is None else vehicle
        if not isinstance(self.vehicle, Vehicle):
            raise InputError(f"vehicle must be a Vehicle, got {type(self.vehicle).__name__}")
        if backend not in BACKENDS:
            raise InputError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
        self.network, self.backend = _network_backend(backend, network, model, self.vehicle)
        self.network.eval()
        self.refiner = Refiner(self.vehicle) if refiner is None else refiner
        if not isinstance(self.refiner, Refiner):
            raise InputError(f"refiner must be an optimizer.Refiner, got {type(self.refiner).__name__}")
        # one vehicle throughout: a network trained, or a refiner built, for another car is refused (the
        # exact checker of check=True is always called with self.vehicle)
        require_same_vehicle(self.vehicle, self.refiner.vehicle, "the refiner")
        self.options = PlannerOptions() if options is None else options
        self.maneuver_network = _maneuver_network(maneuver_network, backend, self.vehicle, self.options)
        if self.options.torch_threads is not None and (self.backend == "torch" or self.maneuver_network is not None):
            import torch

            torch.set_num_threads(int(self.options.torch_threads))
        self.pipeline = Pipeline(self.refiner, self.vehicle, self.options, maneuver_network=self.maneuver_network)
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

    # ------------------------------------------------------------------ planning
    def _front(self, grid: Any, start: Any, goal: Any) -> tuple[Problem, tuple[Seed, ...], float, float]:
        """Input checks, window, network: (problem, seeds, their CPU ms, their wall ms)."""
        t0, c0 = time.perf_counter(), time.thread_time()
        problem = prepare(grid, start, goal, self.vehicle, self.options)
        seeds = planner_seeds(self.network, problem, self.vehicle, self.options.rank_hypotheses)
        return problem, seeds, (time.thread_time() - c0) * 1e3, (time.perf_counter() - t0) * 1e3

    def plan(self, grid: OccupancyGrid, start: Pose, goal: Pose, refine: bool = True,
             time_limit_ms: float | None = None, check: bool = False,
             budget_ms: float | None = None, reverse: str | None = None) -> PlanResult:
        """Plan from ``start`` to ``goal`` on ``grid`` (all in the same frame).

        ``budget_ms``: CPU time of the calling thread for the whole plan (default
        ``PlannerOptions.budget_ms``); ``time_limit_ms`` caps each refinement (default
        ``PlannerOptions.refine_ms``); ``refine=False`` returns the network's first hypothesis alone
        (status ``network``); ``check=True`` also judges the plan with the independent exact checker
        (``eval``) on ``grid``'s own cells around it (outside the budget); ``reverse`` (``auto``, ``never``,
        ``prefer``) overrides ``PlannerOptions.reverse`` for this call. The network sees the start's
        conservative window; refinement, its verification and the search use ``grid``'s own cells under
        the window, in its frame. Bad input raises a typed error; a plan that fails does not.
        """
        t0 = time.perf_counter()
        budget = self._budget(budget_ms)
        if reverse is not None and reverse not in REVERSE_MODES:
            raise InputError(f"reverse must be one of {', '.join(REVERSE_MODES)}, got {reverse!r}")
        problem, seeds, front_cpu, front_ms = self._front(grid, start, goal)
        outcome = None
        if refine:
            outcome = self.pipeline.run(problem, seeds, front_cpu, budget, self._limit(time_limit_ms), reverse)
        return self._finish(problem, seeds, outcome, front_cpu, front_ms, budget, check, t0)

    def plan_batch(self, problems: Sequence[tuple[OccupancyGrid, Pose, Pose]], refine: bool = True,
                   time_limit_ms: float | None = None, check: bool = False,
                   workers: int | None = None, budget_ms: float | None = None) -> list[PlanResult]:
        """Plan many ``(grid, start, goal)`` problems: input checks and the network in this process, the rest
        of the pipeline on ``workers`` persistent processes (default ``PlannerOptions.workers``; 1 runs it
        here). The problems go to the workers in chunks of up to :data:`BATCH_CHUNK` as soon as their
        network has run, so the workers refine while this process runs the network on the next ones.

        Results have the statuses of :meth:`plan` called one by one, each under its own budget (its
        input checks and network as measured here, the rest in the worker). The workers start on the
        first call with that many workers (seconds: each builds the refiner once) and stay until
        :meth:`close`; each job carries the crop of the caller's cells, the poses and the hypotheses,
        not the whole grid.
        """
        problems = list(problems)
        for k, prob in enumerate(problems):
            if not isinstance(prob, (tuple, list)) or len(prob) != 3:
                raise InputError(f"problem {k} must be a (grid, start, goal) tuple")
        if not problems:
            return []
        budget, limit = self._budget(budget_ms), self._limit(time_limit_ms)
        n = max(1, min(int(self.options.workers if workers is None else workers), os.cpu_count() or 1))
        fronts: list[tuple[Problem, tuple[Seed, ...], float, float]] = []
        if not refine or n == 1 or len(problems) == 1:
            fronts = [self._front(*prob) for prob in problems]
            outcomes: list[Outcome | None] = [None] * len(fronts)
            if refine:
                outcomes = [self.pipeline.run(p, s, cpu, budget, limit) for p, s, cpu, _ in fronts]
        else:
            def jobs() -> Iterator[tuple[Problem, tuple[Seed, ...], float]]:  # the network runs here meanwhile
                for prob in problems:
                    front = self._front(*prob)
                    fronts.append(front)
                    yield front[:3]

            # small chunks start the workers early and balance them; each task costs about 0.1 ms to send
            chunk = max(1, min(BATCH_CHUNK, len(problems) // (4 * n)))
            # the first next() runs every front and sends every chunk; each result is finished here as soon
            # as it is back, while the workers refine the later ones
            results = []
            for k, outcome in enumerate(self._pools.run(jobs(), budget, limit, n, chunk)):
                p, s, cpu, ms = fronts[k]
                results.append(self._finish(p, s, outcome, cpu, ms, budget, check, None))
            return results
        return [self._finish(p, s, o, cpu, ms, budget, check, None) for (p, s, cpu, ms), o in zip(fronts, outcomes)]

    def _budget(self, budget_ms: float | None) -> float:
        if budget_ms is None:
            return self.options.budget_ms
        b = check_finite_scalar(budget_ms, "budget_ms")
        if b <= 0:
            raise InputError(f"budget_ms must be positive, got {budget_ms}")
        return b

    @staticmethod
    def _limit(time_limit_ms: float | None) -> float | None:
        if time_limit_ms is None:
            return None
        v = check_finite_scalar(time_limit_ms, "time_limit_ms")
        if v <= 0:
            raise InputError(f"time_limit_ms must be positive, got {time_limit_ms}")
        return v

    def _finish(self, problem: Problem, seeds: tuple[Seed, ...], outcome: Outcome | None, front_cpu: float,
                front_ms: float, budget: float, check: bool, t0: float | None) -> PlanResult:
        first = seeds[0].path
        stage = {"prepare": problem.prepare_ms, "network": front_cpu - problem.prepare_ms}
        if outcome is None:
            status, path, poses, source, g1 = "network", first, None, seeds[0].source, False
            attempts: tuple[Attempt, ...] = ()
            search_status, reasons = "not_run", ()
            stage["total"] = front_cpu
        else:
            status, path, poses, source, g1 = (outcome.status, outcome.path, outcome.search_poses,
                                               outcome.seed_source, outcome.g1)
            attempts, search_status, reasons = outcome.attempts, outcome.search_status, outcome.reasons
            stage.update(outcome.stage_ms)
            stage["total"] = outcome.cpu_ms
        if path is None and poses is None:
            path = first  # a failed reversing-only plan: the network's first hypothesis, as the forward stages do
        if path is not None:
            poses = path.sample(self.options.samples).poses
        maneuver = None if outcome is None else outcome.maneuver
        if maneuver is not None:
            rev = dict(maneuver=maneuver, segments=maneuver.segments, directions=maneuver.directions,
                       cusps=maneuver.cusps, pose_directions=np.array(maneuver.poses[:, 4]))
        else:
            rev = dict(pose_directions=np.ones(poses.shape[0]))
        # the attempt the status comes from: the solved one, else the closest to feasible
        solved = [a for a in attempts if a.solved]
        chosen = solved[0] if solved else min(attempts, key=lambda a: (a.clearance_violation, a.curvature_violation),
                                              default=None)
        rest_ms = 0.0 if outcome is None else outcome.wall_ms
        total_ms = front_ms + rest_ms if t0 is None else (time.perf_counter() - t0) * 1e3
        feasible: bool | None = False if status == "failed" else None
        if check:
            from eval.feasibility import check_feasible

            xy = poses[:, :2]
            reach = self.vehicle.length + 1.0  # every footprint lies within this of its pose
            around = crop_grid(problem.grid, (xy[:, 0].min() - reach, xy[:, 0].max() + reach,
                                              xy[:, 1].min() - reach, xy[:, 1].max() + reach))
            plan = maneuver if maneuver is not None else (poses if path is None else path)
            verdict = check_feasible(plan, around, self.vehicle, problem.start, problem.goal)
            # a failed plan keeps the pipeline's reasons after the checker's
            feasible, reasons = verdict.ok, tuple(verdict.reasons) + (tuple(reasons) if status == "failed" else ())
        return PlanResult(path=path, poses=poses, network_path=first, status=status,
                          refine_status=None if chosen is None else chosen.status,
                          iterations=sum(a.iterations for a in attempts), feasible=feasible, reasons=tuple(reasons),
                          network_ms=front_ms, refine_ms=rest_ms, total_ms=total_ms,
                          refined_path=None if chosen is None else chosen.path, seed_source=source, g1=g1,
                          hypotheses=tuple(s.path for s in seeds), scores=tuple(s.score for s in seeds),
                          attempts=attempts, search_status=search_status, stage_ms=stage, budget_ms=budget, **rev)


#: Most problems :meth:`Planner.plan_batch` sends to a worker at once.
BATCH_CHUNK = 8

#: The backends :class:`Planner` accepts.
BACKENDS = ("auto", "torch", "onnxruntime")


def _network_backend(backend: str, network: Any, model: Any, vehicle: Vehicle) -> tuple[Any, str]:
    """The network object the planner calls (``plan_local``, ``paths``, ``config``) for ``backend``, and
    the backend it runs on (``torch`` or ``onnxruntime``); one trained for another vehicle than ``vehicle``
    raises :class:`~nnwarmstart.errors.VehicleMismatchError`."""
    if backend == "auto":
        from .onnx_backend import OnnxNetwork

        if isinstance(network, OnnxNetwork) or (network is None and model is not None
                                                and str(model).lower().endswith(".onnx")):
            return _network_backend("onnxruntime", network, model, vehicle)
        net, _ = _network_backend("torch", network, model, vehicle)
        net.eval()  # as the torch backend leaves it
        fast = _onnx_twin(net)
        return (net, "torch") if fast is None else (fast, "onnxruntime")
    if backend == "onnxruntime":
        from .onnx_backend import OnnxNetwork

        if (network is None) == (model is None):
            raise InputError('backend="onnxruntime" needs exactly one of model (an .onnx file) or network (an OnnxNetwork)')
        net = OnnxNetwork(model) if network is None else network
        if not isinstance(net, OnnxNetwork):
            raise InputError(f"network must be an OnnxNetwork for the onnxruntime backend, got {type(net).__name__}")
        require_same_vehicle(vehicle, net.vehicle, f"the ONNX model {net.path}")
        return net, "onnxruntime"
    if backend != "torch":
        raise InputError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    from .network import PlannerNet

    if network is not None and model is not None:
        raise InputError("give network or model (a checkpoint), not both")
    if model is not None:
        from .checkpoint import load_model

        net = load_model(model)
        require_same_vehicle(vehicle, net.vehicle, f"the network of {model}")
        return net, "torch"
    net = PlannerNet.default() if network is None else network
    if not isinstance(net, PlannerNet):
        raise InputError(f"network must be a PlannerNet, got {type(net).__name__}")
    require_same_vehicle(vehicle, net.vehicle, "the bundled network" if network is None else "the network")
    return net, "torch"


#: Largest difference [m] between the control points of a PlannerNet and of its ONNX twin on the probe
#: input that ``backend="auto"`` accepts (float32 rounding gives about 1e-6).
TWIN_TOLERANCE = 1e-4


def _maneuver_network(value: Any, backend: str, vehicle: Vehicle, options: PlannerOptions) -> "ManeuverNet | None":
    """The planner's learned reversing seed for ``value`` (see :class:`Planner`), or None."""
    if value is None or options.reverse == "never" or not options.reverse_network:
        return None
    if isinstance(value, str) and value == "default":
        # torch only where the planner has it already: an onnxruntime planner imports no torch
        if backend == "onnxruntime" or "torch" not in sys.modules:
            return None
        from .maneuver_net import DEFAULT_MANEUVER_WEIGHTS, ManeuverNet

        if not DEFAULT_MANEUVER_WEIGHTS.is_file():
            return None
        net = ManeuverNet.default()
        if not same_vehicle(vehicle, net.vehicle):
            return None  # the bundled weights are the default car's: another car's reversing stage searches
    elif isinstance(value, (str, os.PathLike)):
        from .maneuver_net import load_maneuver_model

        net = load_maneuver_model(value)
    else:
        from .maneuver_net import ManeuverNet

        if not isinstance(value, ManeuverNet):
            raise InputError(f"maneuver_network must be a ManeuverNet, a checkpoint path, 'default' or None, "
                             f"got {type(value).__name__}")
        net = value
    require_same_vehicle(vehicle, net.vehicle, "the maneuver network")
    return net.eval()


def _onnx_twin(net: "PlannerNet") -> "OnnxNetwork | None":
    """``net`` under onnxruntime (:func:`~nnwarmstart.onnx_backend.cached_export`: exported once per weights
    and kept on disk), or None where that is not possible (onnx or onnxruntime missing, the cache not
    writable, the export failing) or the twin's hypotheses differ from ``net``'s on a probe input by more
    than :data:`TWIN_TOLERANCE`: then the planner runs ``net`` under torch."""
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError:
        return None
    from .errors import CheckpointError
    from .onnx_backend import OnnxNetwork, cached_export

    try:
        twin = OnnxNetwork(cached_export(net))
    except (CheckpointError, OSError):
        return None
    probe = OccupancyGrid.empty().with_box(6.0, 8.0, -4.0, -1.0)
    goal = Pose(14.0, 2.5, 0.3)
    mine = net.plan_hypotheses(probe, goal, 0.05)
    theirs = twin.plan_hypotheses(probe, goal, 0.05)
    if len(mine) != len(theirs) or any(np.max(np.abs(a.control_points - b.control_points)) > TWIN_TOLERANCE
                                       for (a, _), (b, _) in zip(mine, theirs)):
        return None
    return twin


