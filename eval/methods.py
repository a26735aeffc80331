"""The planning methods the evaluation compares, behind one call: ``method(scenario) -> Outcome``.

Every method is timed the same way: wall time of the whole call, including input checks, spline
construction and sampling or conversion. Its output is judged afterwards by the same exact checker.
Every method plans on the scenario's own grid, in its frame and resolution (docs/design.md §11): the network
alone sees the start's resampled window; refinement and the OMPL baselines work on the user's cells
under that window (:func:`user_cells`), a crop that keeps a large map from being scanned whole.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from nnwarmstart.bspline import BSplinePath, tree_path
from nnwarmstart.errors import InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.raster import window_crop
from nnwarmstart.scenarios import Scenario

from .baselines import BASELINES, plan_ompl

#: Methods built on the network and/or the optimizer, then the OMPL baselines. ``planner`` is the whole
#: pipeline of ``Planner.plan`` (hypotheses, fallback search, budget; docs/design.md §12); ``refined`` is the
#: single-seed refinement it grew from (the network's first hypothesis, refined once), kept for comparison;
#: ``hypotheses`` is the pipeline without its search stage (every hypothesis refined in the planner's order
#: within the budget); ``network`` is ``plan(refine=False)``, the planner's first hypothesis
#: (``PlannerOptions.rank_hypotheses``); ``network-any`` is an oracle for the network's hypotheses: the first of them, in score
#: order, that the exact checker accepts (else the best-scored), timed as one inference.
LEARNED = ("network", "network-any", "refined", "hypotheses", "planner", "refined-naive", "reference")
#: The reversing search alone (:func:`nnwarmstart.search.reverse.search_maneuver`, 200 ms), the plain,
#: obstacle-blind shortest Reeds-Shepp path (a sanity row), and the planner with its reversing stage off
#: (``PlannerOptions.reverse="never"``) beside ``planner`` (``"auto"``) for a same-run comparison.
REVERSING = ("reverse-search", "reeds-shepp", "planner-forward", "planner-refine-reverse", "planner-search-reverse",
             "network-reverse", "network-reverse-any", "refine-reverse-network", "refine-reverse-search")
#: Methods that need the maneuver network (the learned reversing seed).
MANEUVER_NETWORK = ("network-reverse", "network-reverse-any", "refine-reverse-network")
#: CPU time limit [ms] of the refinements that ``refine-reverse-network`` and ``refine-reverse-search`` compare.
REVERSE_REFINE_MS = 300.0
ALL_METHODS = LEARNED + REVERSING + tuple(BASELINES)
DEFAULT_METHODS = ("network", "refined", "planner", "refined-naive", "reference", "bitstar-dubins")


@dataclass(frozen=True, eq=False)
class Outcome:
    """What a method returned for one scenario: ``path`` (a BSplinePath, poses (M, 4) or None),
    its own ``status``, ``time_ms`` (wall time of the whole call), solver ``iterations`` (0 if none),
    and for the learned methods the network's seed path (``seed``) for pictures."""

    path: BSplinePath | np.ndarray | None
    status: str
    time_ms: float
    iterations: int = 0
    seed: BSplinePath | None = None
    cpu_ms: float = math.nan
    seed_source: str | None = None
    search_status: str | None = None


Method = Callable[[Scenario, int], Outcome]


def build_methods(names: tuple[str, ...], weights: str | None = None, vehicle: Vehicle | None = None,
                  refiner_config: Any = None, planner: dict[str, Any] | None = None) -> dict[str, Method]:
    """Callables for ``names`` (see :data:`ALL_METHODS`); the network and refiner are built once and shared.
    ``planner``: ``{"options": {...}}`` (``PlannerOptions`` fields, e.g. ``budget_ms``, ``schedule``) and
    ``{"seeds": "network" | "naive" | "shuffled"}`` (:func:`nnwarmstart.planning.seeds.seed_network`) for the
    planner behind the learned methods, and ``{"maneuver_weights": PATH}`` for its maneuver network (default:
    the bundled one)."""
    unknown = [n for n in names if n not in ALL_METHODS]
    if unknown:
        raise InputError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(ALL_METHODS)}")
    vehicle = Vehicle() if vehicle is None else vehicle
    methods: dict[str, Method] = {}
    spec = planner or {}
    planner = refiner = None
    if any(n in ("network", "network-any", "refined", "hypotheses", "planner", "planner-forward",
                 "planner-refine-reverse", "planner-search-reverse", "refine-reverse-search") + MANEUVER_NETWORK
           for n in names):
        from nnwarmstart.network import PlannerNet
        from nnwarmstart.planner import Planner
        from optimizer import Refiner

        if weights is None:
            network = PlannerNet.default()
        else:
            from nnwarmstart.checkpoint import load_model

            network = load_model(weights)
        from nnwarmstart.planning import PlannerOptions
        from nnwarmstart.planning.seeds import seed_network

        refiner = Refiner(vehicle, refiner_config)
        options = PlannerOptions(**spec.get("options", {}))
        seeds = seed_network(network, spec.get("seeds", "network"))

        def variant(**changes: Any) -> Any:
            """A planner on the shared network and refiner with ``changes`` to the options, its seeds
            those of ``spec`` (set after construction, which takes a network)."""
            import dataclasses

            out = Planner(vehicle, network, refiner, dataclasses.replace(options, **changes),
                          maneuver_network=spec.get("maneuver_weights", "default"))
            out.network = seeds
            return out

        planner = variant()
    if "refined-naive" in names and refiner is None:
        from optimizer import Refiner

        refiner = Refiner(vehicle, refiner_config)

    for name in names:
        if name == "network":
            methods[name] = _network_method(planner)
        elif name == "refined":
            methods[name] = _refined_method(planner)
        elif name == "network-any":
            methods[name] = _any_hypothesis_method(planner)
        elif name == "hypotheses":
            methods[name] = _pipeline_method(variant(search=False))
        elif name == "planner":
            methods[name] = _pipeline_method(planner)
        elif name == "planner-forward":
            methods[name] = _pipeline_method(variant(reverse="never"))
        elif name == "planner-refine-reverse":
            methods[name] = _pipeline_method(variant(refine_reverse=True))
        elif name == "planner-search-reverse":
            methods[name] = _pipeline_method(variant(reverse_network=False))
        elif name in ("network-reverse", "network-reverse-any"):
            methods[name] = _maneuver_network_method(_require_maneuver_network(planner), vehicle,
                                                     oracle=name.endswith("-any"))
        elif name == "refine-reverse-network":
            methods[name] = _reverse_refine_method(planner, _require_maneuver_network(planner))
        elif name == "refine-reverse-search":
            methods[name] = _reverse_refine_method(planner, None)
        elif name == "refined-naive":
            methods[name] = _naive_method(refiner)
        elif name == "reference":
            methods[name] = _reference
        elif name == "reverse-search":
            methods[name] = _reverse_search_method(vehicle)
        elif name == "reeds-shepp":
            methods[name] = _reeds_shepp_method(vehicle)
        else:
            methods[name] = _ompl_method(name, vehicle)
    return methods


def _network_method(planner: Any) -> Method:
    def run(scenario: Scenario, index: int) -> Outcome:
        t0 = time.perf_counter()
        r = planner.plan(scenario.grid, scenario.start, scenario.goal, refine=False)
        r.path.sample()  # the caller receives sampled poses too; count their cost
        return Outcome(r.path, r.status, (time.perf_counter() - t0) * 1e3, 0, r.network_path)
    return run


def _any_hypothesis_method(planner: Any) -> Method:
    """Oracle over the network's hypotheses: the first, in score order, that the exact checker accepts on the
    scenario's cells (the best-scored one if none is); time: input checks and one inference (judging the
    hypotheses is the oracle's, not the planner's, cost)."""
    from eval.feasibility import check_feasible
    from nnwarmstart.planning import network_seeds, prepare

    def run(scenario: Scenario, index: int) -> Outcome:
        t0 = time.perf_counter()
        problem = prepare(scenario.grid, scenario.start, scenario.goal, planner.vehicle, planner.options)
        seeds = network_seeds(planner.network, problem)
        ms = (time.perf_counter() - t0) * 1e3
        cells = user_cells(scenario)
        for k, seed in enumerate(seeds):
            if check_feasible(seed.path, cells, planner.vehicle, scenario.start, scenario.goal).ok:
                return Outcome(seed.path, f"hypothesis[{k}]", ms, 0, seeds[0].path)
        return Outcome(seeds[0].path, "none_feasible", ms, 0, seeds[0].path)
    return run


def _refined_method(planner: Any) -> Method:
    """The planner's first hypothesis (``PlannerOptions.rank_hypotheses``) refined once on the user's cells
    (the refiner's own time limit): the returned path is the refined one when solved, else the network's;
    the status is the refiner's."""
    from nnwarmstart.planning import planner_seeds, prepare

    def run(scenario: Scenario, index: int) -> Outcome:
        t0 = time.perf_counter()
        problem = prepare(scenario.grid, scenario.start, scenario.goal, planner.vehicle, planner.options)
        seed = planner_seeds(planner.network, problem, planner.vehicle, planner.options.rank_hypotheses)[0].path
        res = planner.refiner.refine(problem.crop, problem.start, problem.goal, seed)
        path = res.path if res.solved else seed
        path.sample()
        return Outcome(path, res.status, (time.perf_counter() - t0) * 1e3, int(res.iterations), seed)
    return run


def _pipeline_method(planner: Any) -> Method:
    """``Planner.plan`` as a user calls it; the status is the plan's (``refined``, ``search_only``, ``failed``)
    and the path its plan (a spline, or the search's poses; none for ``failed``, which counts as not
    feasible)."""
    def run(scenario: Scenario, index: int) -> Outcome:
        t0 = time.perf_counter()
        r = planner.plan(scenario.grid, scenario.start, scenario.goal)
        if r.path is not None:
            r.path.sample()
        ms = (time.perf_counter() - t0) * 1e3
        # a plan that says failed gives the caller nothing to drive: no path is judged, whatever its best attempt
        return Outcome(None if r.status == "failed" else r.plan, r.status, ms, r.iterations, r.network_path,
                       r.stage_ms.get("total", math.nan), r.seed_source, r.search_status)
    return run


def user_cells(scenario: Scenario) -> OccupancyGrid:
    """The scenario's own cells under the start's window (its bounding box in the grid's axes; the whole
    grid for a window-frame scenario)."""
    return window_crop(scenario.grid, scenario.start)


def _naive_method(refiner: Any) -> Method:
    def run(scenario: Scenario, index: int) -> Outcome:
        t0 = time.perf_counter()
        seed = tree_path(scenario.start, scenario.goal, np.zeros(2 * (refiner.config.n_control - 5)),
                         depth=int(np.log2(refiner.config.n_control - 4)))
        cells = user_cells(scenario)
        # the straight seed is far from the answer: give the optimizer the whole window's area
        res = refiner.refine(cells, scenario.start, scenario.goal, seed, region=cells.extent)
        path = res.path if res.solved else seed
        path.sample()
        return Outcome(path, res.status, (time.perf_counter() - t0) * 1e3, int(res.iterations), seed)
    return run


def _reference(scenario: Scenario, index: int) -> Outcome:
    return Outcome(scenario.reference, "reference", 0.0)


def _ompl_method(name: str, vehicle: Vehicle) -> Method:
    # a reversing planner may need room behind the start, outside the network's window: the whole grid
    cells = (lambda s: s.grid) if BASELINES[name].space == "reeds-shepp" else user_cells

    def run(scenario: Scenario, index: int) -> Outcome:
        r = plan_ompl(name, cells(scenario), scenario.start, scenario.goal, vehicle, seed=index)
        return Outcome(r.poses, r.status, r.time_ms)
    return run


def _reverse_search_method(vehicle: Vehicle, budget_ms: float = 200.0) -> Method:
    from nnwarmstart.errors import PoseError
    from nnwarmstart.search.reverse import search_maneuver

    def run(scenario: Scenario, index: int) -> Outcome:
        t0 = time.perf_counter()
        try:
            r = search_maneuver(scenario.grid, scenario.start, scenario.goal, vehicle, budget_ms)
        except PoseError:
            return Outcome(None, "invalid", (time.perf_counter() - t0) * 1e3)
        return Outcome(r.poses if r.found else None, r.status, (time.perf_counter() - t0) * 1e3, r.expansions)
    return run


def _reeds_shepp_method(vehicle: Vehicle) -> Method:
    from .baselines import plan_reeds_shepp

    def run(scenario: Scenario, index: int) -> Outcome:
        r = plan_reeds_shepp(scenario.grid, scenario.start, scenario.goal, vehicle)
        return Outcome(r.poses, r.status, r.time_ms)
    return run


def _require_maneuver_network(planner: Any) -> Any:
    if planner.maneuver_network is None:
        raise InputError("this method needs the maneuver network (nnwarmstart/data/maneuver_default.pt, written by "
                         "`nnws train-maneuver`); it is not installed")
    return planner.maneuver_network


def _maneuver_network_method(network: Any, vehicle: Vehicle, oracle: bool = False) -> Method:
    """The learned reversing seed alone: the maneuver network's best-scored maneuver (``oracle``: the first in
    score order that the exact checker accepts on the scenario's cells, as ``network-any`` for the forward
    network); time: one inference and building the maneuvers."""
    from eval.feasibility import check_feasible

    def run(scenario: Scenario, index: int) -> Outcome:
        t0 = time.perf_counter()
        proposals = network.propose(scenario.grid, scenario.start, scenario.goal)
        ms = (time.perf_counter() - t0) * 1e3
        if not proposals:
            return Outcome(None, "outside_window", ms)
        if oracle:
            for k, (m, _) in enumerate(proposals):
                if check_feasible(m, scenario.grid, vehicle, scenario.start, scenario.goal).ok:
                    return Outcome(m, f"hypothesis[{k}]", ms)
            return Outcome(proposals[0][0], "none_feasible", ms)
        return Outcome(proposals[0][0], f"{proposals[0][0].cusps}_cusps", ms)
    return run


def _reverse_refine_method(planner: Any, network: Any) -> Method:
    """The multi-segment refiner on one seed with :data:`REVERSE_REFINE_MS` of CPU time: the maneuver network's
    best-scored maneuver (``network`` given) or the reversing search's maneuver (200 ms; a scenario where it finds
    none is ``no_seed``). The path is the refined maneuver when solved, else none (not feasible); the time is the
    refinement's alone (wall), so the two seeds compare on what the refiner makes of them."""
    from nnwarmstart.search.reverse import search_maneuver
    from optimizer.segments import segment_refiner

    refiner = segment_refiner(planner.refiner)
    refiner.warm(4)

    def run(scenario: Scenario, index: int) -> Outcome:
        if network is not None:
            proposals = network.propose(scenario.grid, scenario.start, scenario.goal)
            seed = proposals[0][0] if proposals else None
        else:
            found = search_maneuver(scenario.grid, scenario.start, scenario.goal, planner.vehicle, 200.0)
            seed = found.maneuver() if found.found else None
        if seed is None:
            return Outcome(None, "no_seed", math.nan)
        t0, c0 = time.perf_counter(), time.thread_time()
        out = refiner.refine(scenario.grid, scenario.start, scenario.goal, seed, REVERSE_REFINE_MS)
        ms, cpu = (time.perf_counter() - t0) * 1e3, (time.thread_time() - c0) * 1e3
        return Outcome(out.maneuver if out.solved else None, out.status, ms, out.iterations, None, cpu)
    return run
