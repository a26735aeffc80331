"""Hybrid A* with reversing: forward and reverse primitives, Reeds-Shepp shots, the exact footprint.

What it does
    :func:`search_maneuver` finds a maneuver (forward and reverse segments joined at cusps) for the car's
    rectangle from ``start`` to ``goal`` on the user's grid, in the grid's frame, within a CPU-time budget.
    It returns a :class:`ManeuverSearchResult` with status ``found``, ``no_path`` or ``time_limit``; a found
    maneuver's poses (M, 5) are x, y, theta, kappa, direction at most ``output_spacing`` apart in driving
    order, first row the start, last row exactly the goal.

Search
    As the forward search of :mod:`nnwarmstart.search` (same exact rectangle test on a crop of the grid,
    same check spacing that makes the continuous motion collision-free, same obstacle-aware 2-D heuristic
    and lattice refinement), with these differences: the primitives are arcs of ``n_curvatures``
    curvatures driven forward and in reverse; a reverse metre costs ``reverse_cost`` forward metres, a
    change of direction ``cusp_cost`` metres; states are told apart by cell and heading bin (as in the forward
    search; keeping the direction apart too doubled the states and solved no more draws).
    The heuristic is the larger of the obstacle-free Reeds-Shepp distance to the goal
    (:func:`~nnwarmstart.reeds_shepp.rs_distance`) and the obstacle-aware 2-D distance. The goal is reached by an
    analytic Reeds-Shepp shot (:mod:`nnwarmstart.reeds_shepp`), tried from states within ``shot_distance``
    of the goal and from every ``shot_every``-th other: its ``shot_words`` cheapest words (by the same
    costs), checked like the primitives.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass

import numpy as np

from .errors import InputError, PoseError, check_finite_scalar
from .footprint import Vehicle
from .geometry import Pose, wrap_angle
from .grid import OccupancyGrid
from .maneuver import Maneuver
from .reeds_shepp import rs_distance, rs_paths, sample_pieces
from .search import FootprintChecker, SearchConfig, _Heuristic2D, arc_poses

STATUSES = ("found", "no_path", "time_limit")
_TWO_PI = 2.0 * math.pi


#: The lattice settings of the reversing search: the forward search's, greedier, with more frequent shots.
REVERSE_LATTICE = SearchConfig(heuristic_weight=2.5, shot_distance=10.0, shot_every=6, shot_words=4)


@dataclass(frozen=True)
class ReverseSearchConfig:
    """Settings of :func:`search_maneuver`; lengths in metres.

    ``lattice``: the settings shared with the forward search (:class:`nnwarmstart.search.SearchConfig`:
    margin, cells, headings, primitives, heuristic, costs, crop, output spacing, refinements; its
    ``shot_*`` settings say when a Reeds-Shepp shot is tried and how many of its cheapest words, and
    ``shot_radii`` is not used). ``reverse_cost``: cost of a reverse metre in forward metres (>= 1);
    ``cusp_cost``: cost [m] of a change of direction; ``max_expansions``: a budget that counts work instead
    of time (None: the CPU-time budget alone), so that a result can be repeated exactly on any machine
    (status ``time_limit`` when it runs out). Defaults: heuristic weight 2.5 and cusp cost 1 m solved 21 of
    27 draws of the parking families within 300 ms against 17 of 27 with the forward search's weight 1.5
    and a 3 m cusp cost (median 48 against 77 ms, 2-core machine shared with other jobs).
    """

    lattice: SearchConfig = REVERSE_LATTICE
    reverse_cost: float = 1.5
    cusp_cost: float = 1.0
    max_expansions: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.lattice, SearchConfig):
            raise InputError(f"ReverseSearchConfig.lattice must be a SearchConfig, got {type(self.lattice).__name__}")
        for name in ("reverse_cost", "cusp_cost"):
            v = check_finite_scalar(getattr(self, name), f"ReverseSearchConfig.{name}")
            if v < (1.0 if name == "reverse_cost" else 0.0):
                raise InputError(f"ReverseSearchConfig.{name} must be >= {1 if name == 'reverse_cost' else 0}, got {v}")
            object.__setattr__(self, name, v)
        m = self.max_expansions
        if m is not None and (not isinstance(m, (int, np.integer)) or isinstance(m, bool) or m < 1):
            raise InputError(f"ReverseSearchConfig.max_expansions must be a positive integer or None, got {m!r}")


@dataclass(frozen=True, eq=False)
class ManeuverSearchResult:
    """Outcome of :func:`search_maneuver`, never raised. ``poses`` (M, 5): x, y, theta, kappa, direction in
    the grid's frame (empty (0, 5) unless found); ``status``; ``expansions``; ``time_ms``: CPU time [ms];
    ``length`` / ``reverse_length`` [m]; ``cusps``."""

    poses: np.ndarray
    status: str
    expansions: int
    time_ms: float
    length: float
    reverse_length: float
    cusps: int

    @property
    def found(self) -> bool:
        return self.status == "found"

    def maneuver(self) -> Maneuver:
        """The found maneuver as pose-array segments."""
        if not self.found:
            raise InputError(f"no maneuver: the search ended with status {self.status!r}")
        return Maneuver.from_poses(self.poses, self.poses_spacing)

    @property
    def poses_spacing(self) -> float:
        return 0.1


def search_maneuver(grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None,
                    budget_ms: float = 200.0, config: ReverseSearchConfig | None = None) -> ManeuverSearchResult:
    """Search a maneuver with reversing for ``vehicle``'s exact footprint from ``start`` to ``goal``.

    Poses and result in the grid's frame; ``budget_ms``: CPU time of the calling thread [ms]. Bad input
    raises a typed :mod:`nnwarmstart.errors` error; an unsuccessful search is a result with its status."""
    t0 = time.thread_time()
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    for name, p in (("start", start), ("goal", goal)):
        if not isinstance(p, Pose):
            raise InputError(f"{name} must be a Pose, got {type(p).__name__}")
    vehicle = Vehicle() if vehicle is None else vehicle
    if not isinstance(vehicle, Vehicle):
        raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
    cfg = ReverseSearchConfig() if config is None else config
    if not isinstance(cfg, ReverseSearchConfig):
        raise InputError(f"config must be a ReverseSearchConfig, got {type(cfg).__name__}")
    budget = check_finite_scalar(budget_ms, "budget_ms")
    if budget <= 0:
        raise InputError(f"budget_ms must be positive, got {budget}")
    return _ReverseSearch(grid, start, goal, vehicle, cfg, t0, t0 + budget / 1e3).run()


Piece = tuple[float, float, float, float, float]


class _ReverseSearch:
    def __init__(self, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, cfg: ReverseSearchConfig,
                 t0: float, deadline: float) -> None:
        self.start, self.goal, self.vehicle, self.cfg, self.lat = start, goal, vehicle, cfg, cfg.lattice
        lat = self.lat
        self.t0, self.deadline = t0, deadline
        self.kmax = vehicle.kappa_max
        self.rho = 1.0 / self.kmax
        self.checker = FootprintChecker.around(grid, vehicle, (start, goal), lat.margin, lat.crop_margin)
        self.ds = self.checker.ds
        for name, p in (("start", start), ("goal", goal)):
            if self.checker.collides(np.array([[p.x, p.y, p.theta]]))[0]:
                raise PoseError(f"the {name} footprint (inflated by {lat.margin} m) collides or leaves the map")
        step = lat.step_length
        curv = self.kmax * np.linspace(-1.0, 1.0, lat.n_curvatures)
        self.prim_k = np.concatenate([curv, curv])
        self.prim_d = np.concatenate([np.ones(curv.size), -np.ones(curv.size)])
        n_s = max(int(math.ceil(step / self.ds)), 1)
        s = step * np.arange(1, n_s + 1) / n_s
        self.rel = arc_poses(np.float64(0.0), np.float64(0.0), np.float64(0.0), self.prim_k[:, None],
                             self.prim_d[:, None] * s[None, :])
        self.step = step
        self.coarse = np.unique(np.append(np.arange(3, n_s, 4), n_s - 1))
        self.fine = np.setdiff1d(np.arange(n_s), self.coarse)
        self.goal_q = np.array([goal.x, goal.y, goal.theta])

    def out_of_time(self) -> bool:
        return time.thread_time() >= self.deadline

    def result(self, status: str, expansions: int, poses: np.ndarray | None = None) -> ManeuverSearchResult:
        ms = (time.thread_time() - self.t0) * 1e3
        if poses is None:
            return ManeuverSearchResult(np.empty((0, 5)), status, expansions, ms, 0.0, 0.0, 0)
        poses.setflags(write=False)
        step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
        d = poses[:-1, 4]
        return ManeuverSearchResult(poses, status, expansions, ms, float(step.sum()), float(step[d < 0].sum()),
                                    int(np.sum(d[1:] != d[:-1])))

    def h_local(self, q: np.ndarray) -> np.ndarray:
        """Obstacle-free part of the heuristic: the Reeds-Shepp distance to the goal."""
        return rs_distance(q, self.goal_q, self.rho)

    def shot(self, q: np.ndarray) -> list[Piece] | None:
        cfg, lat = self.cfg, self.lat
        for path in rs_paths(q, self.goal_q, self.rho, cfg.reverse_cost - 1.0, cfg.cusp_cost)[:lat.shot_words]:
            if self.out_of_time():
                return None
            pieces = path.pieces(tuple(q))
            samples = sample_pieces(pieces, self.ds)[1:, :3]
            if self.free_along(samples):
                return pieces
        return None

    def free_along(self, samples: np.ndarray, stride: int = 12) -> bool:
        coarse = np.zeros(samples.shape[0], dtype=bool)
        coarse[stride - 1::stride] = True
        coarse[-1] = True
        col = self.checker.collides
        return not (np.any(col(samples[coarse])) or np.any(col(samples[~coarse])))

    def run(self) -> ManeuverSearchResult:
        cfg, lat = self.cfg, self.lat
        clearance = min(self.vehicle.rear, self.vehicle.width / 2.0)
        h2d = _Heuristic2D(self.checker.table, self.goal, lat.heuristic_cell, clearance)
        sq = np.array([[self.start.x, self.start.y, self.start.theta]])
        if not math.isfinite(float(h2d(sq[:, 0], sq[:, 1])[0])):
            return self.result("no_path", 0)
        expansions = 0
        for level in range(lat.refinements + 1):
            found, expansions = self.astar(h2d, lat.cell_size / 2 ** level, lat.heading_bins * 2 ** level, expansions)
            if found is not None:
                return found
        return self.result("no_path", expansions)

    def astar(self, h2d: _Heuristic2D, cell: float, bins: int, expansions: int) -> tuple[ManeuverSearchResult | None, int]:
        cfg, lat = self.cfg, self.lat
        sq = np.array([self.start.x, self.start.y, self.start.theta])
        xs, ys, ths, ks, ds_, parents = [sq[0]], [sq[1]], [sq[2]], [self.start.kappa], [0.0], [-1]
        self.nodes = (xs, ys, ths, ks, ds_, parents)
        gs = [0.0]
        best: dict[tuple[int, int, int], float] = {}
        closed: set[tuple[int, int, int]] = set()
        h0 = max(float(self.h_local(sq[None])[0]), float(h2d(sq[None, 0], sq[None, 1])[0]))
        heap: list[tuple[float, int]] = [(lat.heuristic_weight * h0, 0)]

        def key(x: float, y: float, th: float) -> tuple[int, int, int]:
            return (int(math.floor(x / cell)), int(math.floor(y / cell)),
                    int(math.floor((th % _TWO_PI) / _TWO_PI * bins)) % bins)

        best[key(*sq)] = 0.0
        n_p = self.prim_k.size
        cap = math.inf if cfg.max_expansions is None else cfg.max_expansions
        while heap:
            if self.out_of_time() or expansions >= cap:
                return self.result("time_limit", expansions), expansions
            _, n = heapq.heappop(heap)
            kn = key(xs[n], ys[n], ths[n])
            if kn in closed:
                continue
            closed.add(kn)
            expansions += 1
            q = np.array([xs[n], ys[n], ths[n]])
            near = math.hypot(q[0] - self.goal_q[0], q[1] - self.goal_q[1]) <= lat.shot_distance
            if near or expansions % lat.shot_every == 1:
                hit = self.shot(q)
                if hit is not None:
                    return self.result("found", expansions, self.path(n, hit)), expansions
                if self.out_of_time():
                    return self.result("time_limit", expansions), expansions
            c, s = math.cos(q[2]), math.sin(q[2])
            rel = self.rel
            world = np.stack([q[0] + c * rel[..., 0] - s * rel[..., 1], q[1] + s * rel[..., 0] + c * rel[..., 1],
                              q[2] + rel[..., 2]], -1)
            coarse = self.coarse
            ok = np.nonzero(~self.checker.collides(world[:, coarse].reshape(-1, 3)).reshape(n_p, -1).any(1))[0]
            if ok.size and coarse.size < world.shape[1]:
                rest = world[ok][:, self.fine]
                ok = ok[~self.checker.collides(rest.reshape(-1, 3)).reshape(ok.size, -1).any(1)]
            if ok.size == 0:
                continue
            child = world[ok, -1]
            child[:, 2] = wrap_angle(child[:, 2])
            h = np.maximum(self.h_local(child), h2d(child[:, 0], child[:, 1]))
            k_parent, d_parent = ks[n], ds_[n]
            for m, p in enumerate(ok):
                if not math.isfinite(h[m]):
                    continue
                k, d = float(self.prim_k[p]), float(self.prim_d[p])
                g = gs[n] + self.step * (1.0 + lat.curvature_cost * abs(k) / self.kmax) \
                    * (cfg.reverse_cost if d < 0 else 1.0) + lat.steer_change_cost * abs(k - k_parent) / self.kmax
                if d_parent != 0.0 and d != d_parent:
                    g += cfg.cusp_cost
                kc = key(*child[m])
                if kc in closed or best.get(kc, math.inf) <= g:
                    continue
                best[kc] = g
                xs.append(float(child[m, 0]))
                ys.append(float(child[m, 1]))
                ths.append(float(child[m, 2]))
                ks.append(k)
                ds_.append(d)
                parents.append(n)
                gs.append(g)
                heapq.heappush(heap, (g + lat.heuristic_weight * float(h[m]), len(xs) - 1))
        return None, expansions

    def path(self, n: int, shot: list[Piece]) -> np.ndarray:
        """Poses (M, 5) from the start through node ``n``'s primitives and the shot to the goal."""
        xs, ys, ths, ks, ds_, parents = self.nodes
        chain = []
        while parents[n] >= 0:
            chain.append(n)
            n = parents[n]
        pieces: list[Piece] = []
        for m in reversed(chain):
            p = parents[m]
            pieces.append((xs[p], ys[p], ths[p], ks[m], ds_[m] * self.step))
        pieces += [pc for pc in shot if abs(pc[4]) > 1e-9]
        if not pieces:
            pieces = [(self.start.x, self.start.y, self.start.theta, 0.0, 0.0)]
        poses = sample_pieces(pieces, self.lat.output_spacing)
        poses[0, :3] = (self.start.x, self.start.y, self.start.theta)
        poses[-1, :3] = self.goal_q
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses
