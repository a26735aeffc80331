"""Where the refiner's seeds come from, and the exact check of a path the search returns.

Network hypotheses
    :func:`network_seeds` asks the network for its scored hypotheses (``plan_hypotheses(window,
    goal_local, kappa0) -> [(path, score), ...]``, best first; docs/design.md §12) and falls back to its
    one path (``plan_local``, score NaN) for a network without them. Seeds come back in the caller's
    frame, named ``network[k]`` in the network's order.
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
from typing import TYPE_CHECKING, Any

import numpy as np

from ..bspline import BSplinePath
from ..errors import InputError, PoseError
from ..footprint import Vehicle
from ..geometry import Pose, arc_curvature, wrap_angle
from ..search import SearchConfig, SearchResult, search_path
from .problem import Problem

if TYPE_CHECKING:
    from optimizer import RefinerConfig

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


def search_stage(problem: Problem, vehicle: Vehicle, budget_ms: float, config: SearchConfig | None = None
                 ) -> tuple[SearchResult | None, str]:
    """The fallback search on the problem's crop within ``budget_ms`` of CPU time: (its result, "") or
    (None, why it could not run: an end footprint within ``SearchConfig.margin`` of an obstacle)."""
    try:
        return search_path(problem.crop, problem.start, problem.goal, vehicle, budget_ms, config), ""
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
