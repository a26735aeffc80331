"""Where the refiner's seeds come from, and the exact check of a path the search returns.

Network hypotheses
    :func:`network_seeds` asks the network for its scored hypotheses (``plan_hypotheses(window,
    goal_local, kappa0) -> [(path, score), ...]``, best first; docs/design.md §12) and falls back to its
    one path (``plan_local``, score NaN) for a network without them. Seeds come back in the caller's
    frame, named ``network[k]`` in the network's order.
Their order
    :func:`rank_seeds` puts the best-scored hypothesis that passes a cheap footprint test on the caller's
    cells first; the others keep their score order. The learned score is good on the families the
    network was trained on and poor beyond them (on families it never saw, the best-scored hypothesis is
    feasible for 53 % of the problems while one of the four is for 65 %; first by this test, 63.5 %:
    docs/generalization.md), and the test does not depend on what the network learned. It samples a path
    at :data:`RANK_POSES` parameters and tests the footprint rectangles there
    (:func:`nnwarmstart.collision.polygons_overlap` on the crop) and the curvature against ``kappa_max``,
    one hypothesis after another until one passes: about 0.15 ms when the first does. It does not sweep
    between the samples, so it orders and never certifies; ``network`` plans and the refinements go in
    this order.
The search seed
    :func:`search_stage` runs the fallback search (:func:`nnwarmstart.search.search_path`: exact
    rectangle, ``kappa_max``, CPU-time budget) on the problem's crop of the caller's cells, so a worker
    process that holds only the crop runs the same search. :func:`fit_search_seed` turns a found path
    into the refiner's B-spline (``optimizer.search_seed``, imported lazily: the core may not import
    ``optimizer`` at module level).
A search path that is reported as the plan (``search_only``)
    must be feasible by the exact rule (docs/design.md §7) without paying the full checker: the search
    has already tested the car's rectangle grown by ``SearchConfig.margin`` (0.03 m, more than the
    checker's sweep allowance of under 1 mm) exactly against the cells at poses close enough that the
    whole motion is free (``nnwarmstart.search``, "Between checks"). What is left to check is the pose
    sequence itself, which :func:`search_path_reasons` does in well under a millisecond: the ends,
    the spacing, forward motion, headings that fit the circular arc between consecutive poses (the
    motion the judge assumes) and the curvature of every arc and of the ``kappa`` column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from ..bspline import BSplinePath, n_outputs, tree_path
from ..collision import CONTACT_TOLERANCE, grown_corners, polygons_overlap
from ..errors import InputError, PoseError
from ..footprint import Vehicle
from ..geometry import Pose, arc_curvature, wrap_angle
from ..search import SearchConfig, SearchResult, SearchSession, search_path
from .problem import Problem

if TYPE_CHECKING:
    from optimizer import RefinerConfig

    from ..grid import OccupancyGrid

#: Largest gap [m] between consecutive poses of a pose path that the exact judge accepts (eval.feasibility).
MAX_POSE_GAP = 0.4
#: How far [m, rad] the first and last pose may lie from the start and goal (the judge allows 1e-3).
END_TOLERANCE = 1e-6
#: How far [rad] a pose's heading may lie from the tangent of the arc to its neighbour (the judge: 0.05).
MOTION_TOLERANCE = 1e-3


@dataclass(frozen=True, eq=False)
class Seed:
    """A refiner seed in the caller's frame: ``source`` (``network[k]`` or ``search``), ``path`` and its
    ``score`` (the network's; NaN for a network without scores and for the search)."""

    source: str
    path: BSplinePath
    score: float


def network_seeds(network: Any, problem: Problem) -> tuple[Seed, ...]:
    """The network's hypotheses for ``problem`` in the caller's frame, best score first."""
    kappa0 = problem.start.kappa
    make = getattr(network, "plan_hypotheses", None)
    if make is None:
        pairs = [(network.plan_local(problem.local, problem.goal_local, kappa0), math.nan)]
    else:
        pairs = list(make(problem.local, problem.goal_local, kappa0))
    if not pairs:
        raise InputError("the network returned no hypotheses")
    seeds = []
    for k, pair in enumerate(pairs):
        path, score = pair
        if not isinstance(path, BSplinePath):
            raise InputError(f"hypothesis {k} is a {type(path).__name__}, not a BSplinePath")
        seeds.append(Seed(f"network[{k}]", path.transformed(problem.start), float(score)))
    return tuple(seeds)


#: Parameters at which :func:`rank_seeds` tests each hypothesis's footprint.
RANK_POSES = 48


def seeds_clear(seeds: Sequence[Seed], grid: "OccupancyGrid", vehicle: Vehicle, poses: int = RANK_POSES) -> np.ndarray:
    """Boolean (len(seeds),): whether each seed's footprint rectangles at ``poses`` uniform parameters stay
    clear of ``grid``'s occupied cells and inside it, and ``|kappa| <= kappa_max`` there (the grid and the
    paths in the same frame). A cheap necessary test, not the exact rule: nothing between the samples."""
    if not seeds:
        return np.zeros(0, dtype=bool)
    samples = [s.path.sample(poses) for s in seeds]
    bent = np.array([np.max(np.abs(smp.kappa)) > vehicle.kappa_max for smp in samples])
    rows = np.concatenate([np.column_stack([smp.xy, smp.heading]) for smp in samples])
    hit = polygons_overlap(grid, grown_corners(vehicle, rows, CONTACT_TOLERANCE), outside=True, rectangles=True)
    return ~bent & ~hit.reshape(len(seeds), poses).any(axis=1)


def rank_seeds(seeds: Sequence[Seed], problem: Problem, vehicle: Vehicle) -> tuple[Seed, ...]:
    """``seeds`` with the first (best-scored) one that passes :func:`seeds_clear` on ``problem.crop`` moved to
    the front, the others in their given (score) order; unchanged when the first passes or none does. The
    seeds are tested one by one until one passes, so a first seed that passes costs one test."""
    for k, seed in enumerate(seeds):
        if seeds_clear((seed,), problem.crop, vehicle)[0]:
            return (seed, *seeds[:k], *seeds[k + 1:])
    return tuple(seeds)


def planner_seeds(network: Any, problem: Problem, vehicle: Vehicle, rank: bool = True) -> tuple[Seed, ...]:
    """The seeds a planner refines, in its order: :func:`network_seeds`, then (``rank``) :func:`rank_seeds`."""
    seeds = network_seeds(network, problem)
    return rank_seeds(seeds, problem, vehicle) if rank else seeds


#: Where :func:`seed_network` takes the seeds from.
SEED_KINDS = ("network", "naive", "shuffled")


class _SeedSource:
    """A network stand-in that changes only where the seeds come from; everything else (``depth``,
    ``vehicle``, ...) is the wrapped network's."""

    def __init__(self, network: Any) -> None:
        self.network = network

    def __getattr__(self, name: str) -> Any:
        return getattr(self.network, name)

    def plan_local(self, grid: Any, goal: Pose, kappa0: float = 0.0) -> BSplinePath:
        return self.plan_hypotheses(grid, goal, kappa0)[0][0]


class NaiveSeeds(_SeedSource):
    """One hypothesis, the naive ``phi = 0`` tree from the origin to the goal (start frame): the pipeline
    without the network's help (score NaN)."""

    def plan_hypotheses(self, grid: Any, goal: Pose, kappa0: float = 0.0) -> list[tuple[BSplinePath, float]]:
        depth = int(self.network.depth)
        return [(tree_path(Pose(0.0, 0.0, 0.0, float(kappa0)), goal, np.zeros(n_outputs(depth)), depth), math.nan)]


class ShuffledSeeds(_SeedSource):
    """The network's hypotheses in a random order, scores and all: a network whose scores carry no
    information. The order depends only on ``seed`` and the goal (start frame), so it repeats."""

    def __init__(self, network: Any, seed: int = 0) -> None:
        super().__init__(network)
        self.seed = int(seed)

    def plan_hypotheses(self, grid: Any, goal: Pose, kappa0: float = 0.0) -> list[tuple[BSplinePath, float]]:
        make = getattr(self.network, "plan_hypotheses", None)
        pairs = [(self.network.plan_local(grid, goal, kappa0), math.nan)] if make is None else list(make(grid, goal, kappa0))
        key = [self.seed, *np.round(np.array([goal.x, goal.y, goal.theta]) * 1e4).astype(np.int64).tolist()]
        order = np.random.default_rng([abs(k) for k in key]).permutation(len(pairs))
        return [pairs[i] for i in order]


def seed_network(network: Any, kind: str = "network", seed: int = 0) -> Any:
    """``network`` itself (``"network"``), or a stand-in that gives the naive ``phi = 0`` seed alone
    (``"naive"``, :class:`NaiveSeeds`) or the network's hypotheses shuffled (``"shuffled"``,
    :class:`ShuffledSeeds`, ``seed``): set it as ``Planner.network`` to test the pipeline with bad seeds."""
    if kind not in SEED_KINDS:
        raise InputError(f"seed kind must be one of {', '.join(SEED_KINDS)}, got {kind!r}")
    if kind == "naive":
        return NaiveSeeds(network)
    if kind == "shuffled":
        return ShuffledSeeds(network, seed)
    return network


def search_stage(problem: Problem, vehicle: Vehicle, budget_ms: float, config: SearchConfig | None = None
                 ) -> tuple[SearchResult | None, str]:
    """The fallback search on the problem's crop within ``budget_ms`` of CPU time: (its result, "") or
    (None, why it could not run: an end footprint that collides or lies within
    ``nnwarmstart.search.MIN_END_MARGIN`` of an obstacle)."""
    try:
        return search_path(problem.crop, problem.start, problem.goal, vehicle, budget_ms, config), ""
    except PoseError as exc:
        return None, str(exc)


def search_session(problem: Problem, vehicle: Vehicle, config: SearchConfig | None = None,
                   clock: Callable[[], float] | None = None) -> tuple[SearchSession | None, str]:
    """The fallback search on the problem's crop as a :class:`~nnwarmstart.search.SearchSession` that a
    schedule advances in slices (``clock``: the clock of its slices), or (None, why it cannot run)."""
    try:
        return SearchSession(problem.crop, problem.start, problem.goal, vehicle, config, clock), ""
    except PoseError as exc:
        return None, str(exc)


def fit_search_seed(result: SearchResult, problem: Problem, config: "RefinerConfig") -> BSplinePath:
    """The refiner's seed (``config.n_control`` points of ``config.degree``) fitted to a found search path."""
    from optimizer.search_seed import search_seed

    return search_seed(result, problem.start, problem.goal, n_control=config.n_control, degree=config.degree)


def search_path_reasons(poses: np.ndarray, start: Pose, goal: Pose, vehicle: Vehicle) -> tuple[str, ...]:
    """Why the pose path ``poses`` (M, 4: x, y, theta, kappa) from the search is not a valid plan from
    ``start`` to ``goal`` apart from collisions (the search checked those exactly): empty when it is."""
    reasons: list[str] = []
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[0] < 2 or p.shape[1] != 4 or not np.all(np.isfinite(p)):
        return ("not a finite (M >= 2, 4) pose array",)
    for name, pose, row in (("start", start, p[0]), ("goal", goal, p[-1])):
        if math.hypot(row[0] - pose.x, row[1] - pose.y) > END_TOLERANCE or abs(wrap_angle(row[2] - pose.theta)) > END_TOLERANCE:
            reasons.append(f"the path does not {'start' if name == 'start' else 'end'} at the {name} pose")
    disp = np.diff(p[:, :2], axis=0)
    chord = np.hypot(disp[:, 0], disp[:, 1])
    if chord.max() > MAX_POSE_GAP:
        reasons.append(f"poses {chord.max():.3f} m apart (at most {MAX_POSE_GAP} m)")
    if np.any(chord <= 0.0):
        reasons.append("two consecutive poses coincide")
        return tuple(reasons)
    phi = np.arctan2(disp[:, 1], disp[:, 0])
    depart = wrap_angle(phi - p[:-1, 2])
    arrive = wrap_angle(p[1:, 2] - phi)
    if np.any(np.abs(depart) >= math.pi / 2) or np.any(np.abs(arrive) >= math.pi / 2):
        reasons.append("a step does not go forward")
    if np.any(np.abs(depart - arrive) > MOTION_TOLERANCE):
        reasons.append("headings do not fit the arcs between consecutive poses")
    kmax = vehicle.kappa_max
    arc_k, _ = arc_curvature(depart + arrive, chord)  # the exact checker's arc rule between poses
    if np.any(arc_k > kmax * (1.0 + 1e-9)) or np.any(np.abs(p[:, 3]) > kmax * (1.0 + 1e-9)):
        reasons.append(f"curvature exceeds kappa_max = {kmax} 1/m")
    return tuple(reasons)
