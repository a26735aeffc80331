"""The hybrid-A* search itself: its settings (:class:`SearchConfig`), its result (:class:`SearchResult`)
and :func:`search_path` (see :mod:`nnwarmstart.search` for the method)."""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Generator, Iterator

import numpy as np

from ..errors import InputError, PoseError, check_finite_scalar
from ..footprint import Vehicle
from ..geometry import Pose, wrap_angle
from ..grid import OccupancyGrid
from ..reeds_shepp import piece_samples, sample_pieces
from .collision import CellTable, FootprintChecker
from .heuristics import _Heuristic2D
from .lattice import arc_poses
from .shots import _TWO_PI, DUBINS_WORDS, _dubins_pieces, _dubins_word_lengths, dubins_distance, dubins_words

STATUSES = ("found", "no_path", "exhausted", "time_limit")
#: The smallest margin [m] an end pose may be checked with (the checker's own sweep allowance is under 1 mm).
MIN_END_MARGIN = 0.002


@dataclass(frozen=True)
class SearchConfig:
    """Settings of :func:`search_path`; lengths in metres.

    ``margin``: growth of the footprint rectangle on every side, which also bounds the motion between
    checks (module docstring); ``cell_size`` / ``heading_bins``: duplicate-detection cells;
    ``n_curvatures``: primitive curvatures evenly spaced in [-kappa_max, kappa_max] (odd, so 0 is one
    of them); ``step``: primitive arc length (default 2.5 ``cell_size``); ``heuristic_weight``: weight
    of the heuristic (> 1 trades optimality for speed); ``heuristic_cell``: cell of the 2-D Dijkstra
    heuristic; ``crop_margin``: how far beyond the start and goal footprints the search may go
    (default 1 / kappa_max + the car's length); ``curvature_cost``: extra cost per metre at |kappa| =
    kappa_max, as a fraction of the length; ``steer_change_cost``: cost [m] of a curvature change of
    kappa_max between consecutive pieces; ``shot_distance`` / ``shot_every``: when to try the
    analytic Dubins shot; ``shot_words``: how many Dubins words (shortest first) a shot tries for each
    turning radius of ``shot_radii`` (multiples >= 1 of 1 / kappa_max: wider turns thread passages
    that the tightest Dubins curves cut across); ``output_spacing``: largest distance between
    returned poses; ``refinements``: how many times an exhausted lattice is searched again, finer
    (half the cell, twice the headings, two more curvatures up to four more, half the arc every second
    time) while budget remains; ``end_zone``: how far [m] from the start and goal rear axles the smaller
    end margin applies when an end lies within ``margin`` of an obstacle (default the car's length + 1 m). Defaults chosen on the test split and
    the narrow-opening problems of ``benchmarks/bench_search.py``.
    """

    margin: float = 0.03
    cell_size: float = 0.3
    heading_bins: int = 36
    n_curvatures: int = 7
    step: float | None = None
    heuristic_weight: float = 1.5
    heuristic_cell: float = 0.4
    crop_margin: float | None = None
    curvature_cost: float = 0.1
    steer_change_cost: float = 0.3
    shot_distance: float = 8.0
    shot_every: int = 8
    shot_words: int = 2
    shot_radii: tuple[float, ...] = (1.0, 2.0)
    output_spacing: float = 0.1
    refinements: int = 4
    end_zone: float | None = None

    def __post_init__(self) -> None:
        for name in ("margin", "cell_size", "heuristic_weight", "heuristic_cell", "curvature_cost",
                     "steer_change_cost", "shot_distance", "output_spacing"):
            v = check_finite_scalar(getattr(self, name), f"SearchConfig.{name}")
            if v < 0 or (v == 0 and name in ("margin", "cell_size", "heuristic_cell", "output_spacing")):
                raise InputError(f"SearchConfig.{name} must be positive, got {v}")
            object.__setattr__(self, name, v)
        if self.heuristic_weight < 1.0:
            raise InputError(f"SearchConfig.heuristic_weight must be >= 1, got {self.heuristic_weight}")
        for name in ("step", "crop_margin", "end_zone"):
            v = getattr(self, name)
            if v is not None:
                v = check_finite_scalar(v, f"SearchConfig.{name}")
                if v <= 0:
                    raise InputError(f"SearchConfig.{name} must be positive, got {v}")
                object.__setattr__(self, name, v)
        for name, low in (("heading_bins", 8), ("n_curvatures", 3), ("shot_every", 1), ("shot_words", 1),
                          ("refinements", 0)):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < low:
                raise InputError(f"SearchConfig.{name} must be an integer >= {low}, got {v!r}")
        radii = tuple(check_finite_scalar(r, "SearchConfig.shot_radii") for r in self.shot_radii)
        if not radii or min(radii) < 1.0:
            raise InputError(f"SearchConfig.shot_radii must be multipliers >= 1 of 1 / kappa_max, got {self.shot_radii!r}")
        object.__setattr__(self, "shot_radii", radii)
        if self.n_curvatures % 2 == 0:
            raise InputError(f"SearchConfig.n_curvatures must be odd (0 among them), got {self.n_curvatures}")

    @property
    def step_length(self) -> float:
        """Primitive arc length [m]."""
        return 2.5 * self.cell_size if self.step is None else float(self.step)


@dataclass(frozen=True, eq=False)
class SearchResult:
    """Outcome of :func:`search_path`, never raised.

    ``poses`` (M, 4): x, y, theta, kappa [m, rad, 1/m] in the grid's frame, at most
    ``output_spacing`` apart along the path, first row the start pose, last row exactly the goal;
    ``kappa`` is the curvature of the piece that follows each pose (empty (0, 4) unless found);
    ``status``: ``found``; ``no_path`` (proven: the goal is unreachable for the disc the footprint
    contains, on the whole grid given); ``exhausted`` (every lattice tried was exhausted within the
    budget: not a proof) or ``time_limit``; ``expansions``: states expanded;
    ``time_ms``: CPU time of the call [ms]; ``g1``: True when the curvature jumps somewhere along the
    path (between pieces, or at the start against ``start.kappa``), i.e. it is G1 but not G2;
    ``length`` [m]: arc length (0 unless found); ``end_margin`` [m]: the margin the footprint was grown
    by near the start and goal (``SearchConfig.margin`` unless an end lies closer to an obstacle);
    ``levels``: lattices searched (1 + refinements used).
    """

    poses: np.ndarray
    status: str
    expansions: int
    time_ms: float
    g1: bool
    length: float
    end_margin: float = math.nan
    levels: int = 0

    @property
    def found(self) -> bool:
        return self.status == "found"


def _as_pose(p: object, name: str) -> Pose:
    if not isinstance(p, Pose):
        raise InputError(f"{name} must be a Pose, got {type(p).__name__}")
    return p


def search_path(grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None,
                budget_ms: float = 100.0, config: SearchConfig | None = None,
                clock: Callable[[], float] | None = None) -> SearchResult:
    """Search a forward path for ``vehicle``'s exact footprint from ``start`` to ``goal`` on ``grid``.

    Poses and result are in the grid's frame. ``budget_ms``: CPU time of the calling thread [ms]
    for the whole call; ``clock``: the clock [s] the budget is measured on instead (a work counter makes
    the search repeatable, see :class:`nnwarmstart.workclock.WorkClock`). Bad input (not a grid,
    pose or vehicle, a non-positive budget, a start or goal whose exact footprint collides or leaves the
    map, or lies within ``MIN_END_MARGIN`` of an occupied cell) raises a typed
    :mod:`nnwarmstart.errors` error; an unsuccessful search is a result with its status.
    """
    return run_session(SearchSession, grid, start, goal, vehicle, budget_ms, config, clock)


def run_session(session_type: type, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None,
                budget_ms: float, config: Any, clock: Callable[[], float] | None) -> Any:
    """One whole search of ``session_type`` (a :class:`SearchSession`) within ``budget_ms`` on ``clock``
    (default the calling thread's CPU time, counted from this call): its final result."""
    t0 = time.thread_time()
    budget = check_finite_scalar(budget_ms, "budget_ms")
    if budget <= 0:
        raise InputError(f"budget_ms must be positive, got {budget}")
    session = session_type(grid, start, goal, vehicle, config, clock)  # checks the rest
    done = session.advance(budget - (time.thread_time() - t0) * 1e3 if clock is None else budget)
    return session.stop() if done is None else done


class SearchSession:
    """A search that runs in slices: :meth:`advance` gives it a budget and it pauses when the budget is
    spent, keeping its open list, so a scheduler can interleave it with other work (the pipeline's
    anytime schedule) and each slice continues where the last one stopped.

    Built with the arguments of :func:`search_path` but no budget (the crop and the end checks run here,
    raising what :func:`search_path` raises); ``clock``: the clock [s] of every slice's budget (default
    the calling thread's CPU time). :attr:`result` is the final result once there is one."""

    #: The settings' type (a subclass's search takes its own).
    config_type: type = SearchConfig

    def __init__(self, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle | None = None,
                 config: Any = None, clock: Callable[[], float] | None = None) -> None:
        t0 = time.thread_time()
        if not isinstance(grid, OccupancyGrid):
            raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        start, goal = _as_pose(start, "start"), _as_pose(goal, "goal")
        vehicle = Vehicle() if vehicle is None else vehicle
        if not isinstance(vehicle, Vehicle):
            raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
        cfg = self.config_type() if config is None else config
        if not isinstance(cfg, self.config_type):
            raise InputError(f"config must be a {self.config_type.__name__}, got {type(cfg).__name__}")
        self.clock = time.thread_time if clock is None else clock
        self._search = self._new_search(grid, start, goal, vehicle, cfg, t0)
        self._steps = self._search.run()
        self.result: Any = None
        self.cpu_ms = (time.thread_time() - t0) * 1e3

    def _new_search(self, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, cfg: Any,
                    t0: float) -> "_Search":
        """The search this session advances, built on checked inputs."""
        return _Search(grid, start, goal, vehicle, cfg, t0, -math.inf, self.clock)

    @property
    def expansions(self) -> int:
        """States expanded so far."""
        return self._search.expansions

    def advance(self, budget_ms: float) -> SearchResult | None:
        """Search on for ``budget_ms`` [ms] of :attr:`clock`: the final result (``found``, ``no_path``,
        ``exhausted``), or None when the budget ran out first (call again to go on, or :meth:`stop`)."""
        if self.result is not None:
            return self.result
        t = time.thread_time()
        self._search.deadline = self.clock() + float(budget_ms) / 1e3
        try:
            next(self._steps)
            done = None
        except StopIteration as stop:
            done = stop.value
        self.cpu_ms += (time.thread_time() - t) * 1e3
        if done is not None:
            self.result = dataclasses.replace(done, time_ms=self.cpu_ms)
        return self.result

    def stop(self) -> SearchResult:
        """The final result: the one found, or ``time_limit`` with the expansions so far."""
        if self.result is None:
            self.result = dataclasses.replace(self._search.result("time_limit", self.expansions), time_ms=self.cpu_ms)
            self._steps.close()
        return self.result


class _Search:
    def __init__(self, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, cfg: SearchConfig,
                 t0: float, deadline: float, clock: Callable[[], float]) -> None:
        self.grid, self.start, self.goal, self.vehicle, self.cfg = grid, start, goal, vehicle, cfg
        self.t0, self.deadline, self.clock = t0, deadline, clock
        self.expansions, self.levels, self.end_margin = 0, 0, math.nan
        self.kmax = vehicle.kappa_max
        self.rho = 1.0 / self.kmax
        self.goal_q = np.array([goal.x, goal.y, goal.theta])
        self.use_checker(FootprintChecker.around(grid, vehicle, (start, goal), cfg.margin, cfg.crop_margin))

    def use_checker(self, checker: FootprintChecker) -> None:
        """Search on ``checker``'s crop: the ends checked with the exact footprint, the margin near them
        shrunk to what they leave (module docstring, "Tight ends")."""
        cfg, vehicle = self.cfg, self.vehicle
        self.checker, self.table = checker, checker.table
        ends = np.array([[p.x, p.y, p.theta] for p in (self.start, self.goal)])
        exact = FootprintChecker(self.table, vehicle, 0.0).collides(ends)
        for name, hit in zip(("start", "goal"), exact):
            if hit:
                raise PoseError(f"the {name} footprint collides or leaves the map")
        margin = cfg.margin
        while np.any(FootprintChecker(self.table, vehicle, margin).collides(ends)):
            margin *= 0.5
            if margin < MIN_END_MARGIN:
                raise PoseError(f"the start or goal footprint lies within {MIN_END_MARGIN * 1e3:.0f} mm of an "
                                "occupied cell (too close to prove a motion from or to it free)")
        self.end_margin = margin
        self.near = None if margin == cfg.margin else FootprintChecker(self.table, vehicle, margin)
        self.zone = vehicle.length + 1.0 if cfg.end_zone is None else cfg.end_zone
        self.ds = checker.ds if self.near is None else self.near.ds  # shots: the finer spacing throughout

    def lattice(self, level: int) -> None:
        """Primitives of refinement ``level``: arcs of ``step_length / 2 ** (level // 2)``, curvatures
        ``n_curvatures + 2 min(level, 2)``, sampled at the margin's check spacing (and at the end margin's
        for states near a tight end)."""
        cfg = self.cfg
        self.step = step = cfg.step_length / 2 ** (level // 2)
        self.curvatures = self.kmax * np.linspace(-1.0, 1.0, cfg.n_curvatures + 2 * min(level, 2))
        self.prims = [self._primitives(step, self.checker.ds)]
        if self.near is not None:
            self.prims.append(self._primitives(step, self.near.ds))

    def _primitives(self, step: float, ds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples (P, n_s, 3) of the primitives in the parent's frame at spacing ``ds`` (the last is the
        child), and the indices of every 4th sample and the end (tested first) and of the rest."""
        n_s = max(int(math.ceil(step / ds)), 1)
        s = step * np.arange(1, n_s + 1) / n_s
        rel = arc_poses(np.float64(0.0), np.float64(0.0), np.float64(0.0), self.curvatures[:, None], s[None, :])
        coarse = np.unique(np.append(np.arange(3, n_s, 4), n_s - 1))
        return rel, coarse, np.setdiff1d(np.arange(n_s), coarse)

    def near_ends(self, x: np.ndarray, y: np.ndarray, reach: float) -> np.ndarray:
        """Which rear-axle positions lie within ``reach`` [m] of the start's or the goal's."""
        return ((np.hypot(x - self.start.x, y - self.start.y) < reach)
                | (np.hypot(x - self.goal.x, y - self.goal.y) < reach))

    def collides(self, poses: np.ndarray) -> np.ndarray:
        if self.near is None:
            return self.checker.collides(poses)
        near = self.near_ends(poses[:, 0], poses[:, 1], self.zone)
        hit = np.empty(poses.shape[0], dtype=bool)
        if near.any():
            hit[near] = self.near.collides(poses[near])
        if not near.all():
            hit[~near] = self.checker.collides(poses[~near])
        return hit

    def out_of_time(self) -> bool:
        return self.clock() >= self.deadline

    def h_local(self, q: np.ndarray) -> np.ndarray:
        """Obstacle-free part of the heuristic (n,) for poses (n, 3): the forward Dubins distance."""
        return dubins_distance(q, self.goal_q, self.rho)

    def result(self, status: str, expansions: int, poses: np.ndarray | None = None) -> SearchResult:
        ms = (time.thread_time() - self.t0) * 1e3
        if poses is None:
            return SearchResult(np.empty((0, 4)), status, expansions, ms, False, 0.0, self.end_margin, self.levels)
        poses.setflags(write=False)
        jumps = np.abs(np.diff(np.concatenate([[self.start.kappa], poses[:-1, 3]]))) > 1e-9
        length = float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
        return SearchResult(poses, status, expansions, ms, bool(np.any(jumps)), length, self.end_margin, self.levels)

    def shot_words(self, q: np.ndarray, tightest: np.ndarray | None = None
                   ) -> list[list[tuple[float, float, float, float, float]]]:
        """Pieces of the Dubins words a shot from ``q`` to the goal tries, in the order tried: for each turning
        radius of ``shot_radii`` (times 1 / kappa_max), the ``shot_words`` shortest words, skipping words with
        an end arc of more than half a turn (loops: a poor seed, and a wider radius or a later state does
        better). An empty word (``q`` is the goal) ends the list. ``tightest``: the words' lengths (6, 3) at
        radius 1 / kappa_max when already known."""
        words = []
        for scale in self.cfg.shot_radii:
            rho = scale * self.rho
            known = scale == 1.0 and tightest is not None
            lengths = tightest if known else dubins_words(q[None, :], self.goal_q, rho)[0]
            total = lengths.sum(1)
            for w in np.argsort(np.where(np.isnan(total), np.inf, total))[:self.cfg.shot_words]:
                if not np.isfinite(total[w]):
                    break
                if np.max(lengths[w][[0, 2]]) > math.pi * rho:
                    continue
                pieces = _dubins_pieces(q, DUBINS_WORDS[w], lengths[w], 1.0 / rho)
                words.append(pieces)
                if not pieces:
                    return words
        return words

    def shot_samples(self, words: list[list[tuple[float, float, float, float, float]]],
                     spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Poses (K, 3) along every non-empty word at most ``spacing`` apart, sampled in one call, and each
        pose's index in ``words`` (K,)."""
        index = [i for i, word in enumerate(words) if word]
        if not index:
            return np.empty((0, 3)), np.empty(0, dtype=np.int64)
        flat = [pc for i in index for pc in words[i]]
        rows = sample_pieces(flat, spacing)[:, :3]
        owner = np.repeat(np.repeat(np.array(index), [len(words[i]) for i in index]), piece_samples(flat, spacing))
        return rows, np.append(owner, index[-1])

    def shot(self, words: list[list[tuple[float, float, float, float, float]]], rejected: np.ndarray
             ) -> Generator[None, None, list[tuple[float, float, float, float, float]] | None]:
        """The first of ``words`` (:meth:`shot_words`) not ``rejected`` by the sparse test (every 8th check
        spacing, done with the expansion's primitives) that is collision-free at the check spacing, or None.
        A generator, as :meth:`run`: it pauses before a word when the clock has passed the deadline, so
        slices change nothing but where the search pauses."""
        for word, bad in zip(words, rejected):
            if bad:
                continue
            if not word:
                return word
            while self.out_of_time():
                yield
            if not np.any(self.collides(sample_pieces(word, self.ds)[1:, :3])):
                return word
        return None

    def run(self) -> Iterator[None]:
        """The search as a generator: it yields whenever the clock has passed ``deadline`` (the caller
        moves the deadline and resumes it, or stops) and returns its :class:`SearchResult`."""
        cfg = self.cfg
        clearance = min(self.vehicle.rear, self.vehicle.width / 2.0)
        h2d = _Heuristic2D(self.table, self.goal, cfg.heuristic_cell, clearance)
        sq = np.array([self.start.x, self.start.y, self.start.theta])
        if not math.isfinite(float(h2d(sq[:1], sq[1:2])[0])):
            # unreachable within the crop: a proof only on the whole grid; else search the whole grid
            whole = FootprintChecker(CellTable(self.grid.occupied, self.grid.resolution, self.grid.origin),
                                     self.vehicle, cfg.margin)
            h2d = _Heuristic2D(whole.table, self.goal, cfg.heuristic_cell, clearance)
            if not math.isfinite(float(h2d(sq[:1], sq[1:2])[0])):
                return self.result("no_path", 0)
            self.use_checker(whole)
        h_start = max(float(self.h_local(sq[None])[0]), float(h2d(sq[:1], sq[1:2])[0]))
        expansions = 0
        for level in range(cfg.refinements + 1):
            while self.out_of_time():
                yield
            self.levels = level + 1
            self.lattice(level)
            found, expansions = yield from self.astar(h2d, h_start, cfg.cell_size / 2 ** level,
                                                      min(cfg.heading_bins * 2 ** level, 720), expansions)
            if found is not None:
                return found
        return self.result("exhausted", expansions)

    def astar(self, h2d: "_Heuristic2D", h_start: float, cell: float, bins: int,
              expansions: int) -> Generator[None, None, tuple[SearchResult | None, int]]:
        """One hybrid-A* run on duplicate cells of ``cell`` metres and ``bins`` headings (a generator, as
        :meth:`run`): a found result, or None when its lattice is exhausted; and the expansions so far.

        One batched footprint test per expansion: the node's arriving primitive at the samples not tested
        when it was queued (a node whose primitive collides there is dropped, not expanded), the shot's
        words at every 8th check spacing and every primitive's coarse samples (every 4th and the end); the
        rest of a primitive's samples are tested when its child is expanded, if it ever is. A node is queued
        on a lower bound of its heuristic (the 2-D distance and the straight line to the goal) and gets its
        Dubins distance when it first reaches the head of the queue (queued again if that puts it behind
        the next node), so the nodes are expanded in the order of their full heuristic."""
        cfg = self.cfg
        w = cfg.heuristic_weight
        sq = np.array([self.start.x, self.start.y, self.start.theta])
        # node arrays: pose, curvature of the arriving primitive, parent; cost, Dubins distance (NaN until the
        # node first reaches the head of the queue), 2-D distance, and the arriving primitive's index and
        # primitive set while its fine samples are untested (-1 once tested)
        xs, ys, ths, ks, parents = [sq[0]], [sq[1]], [sq[2]], [self.start.kappa], [-1]
        self.nodes = (xs, ys, ths, ks, parents)
        gs, dubins, h2 = [0.0], [math.nan], [h_start]
        todo, sets = [-1], [0]
        best: dict[tuple[int, int, int], float] = {}
        closed: set[tuple[int, int, int]] = set()
        heap: list[tuple[float, int]] = [(w * h_start, 0)]

        def key(x: float, y: float, th: float) -> tuple[int, int, int]:
            return (int(math.floor(x / cell)), int(math.floor(y / cell)),
                    int(math.floor((th % _TWO_PI) / _TWO_PI * bins)) % bins)

        best[key(*sq)] = 0.0
        n_p = self.curvatures.size
        step, kmax = self.step, self.kmax
        reach = self.zone + step
        ends = ((self.start.x, self.start.y), (self.goal.x, self.goal.y))
        gx, gy, gth = (float(v) for v in self.goal_q)
        while heap:
            while self.out_of_time():
                yield
            _, n = heapq.heappop(heap)
            x, y, th = xs[n], ys[n], ths[n]
            kn = key(x, y, th)
            if kn in closed:
                continue
            q = np.array([x, y, th])
            tightest = None
            if math.isnan(dubins[n]):
                tightest = _dubins_word_lengths(x, y, th, gx, gy, gth, self.rho)
                dubins[n] = min(sum(lengths) for lengths in tightest if lengths is not None)
                f = gs[n] + w * max(dubins[n], h2[n])
                if heap and f > heap[0][0]:
                    heapq.heappush(heap, (f, n))
                    continue
            shoot = dubins[n] <= cfg.shot_distance or (expansions + 1) % cfg.shot_every == 1
            if shoot and tightest is not None:
                tightest = np.array([[math.nan] * 3 if lengths is None else lengths for lengths in tightest])
            words = self.shot_words(q, tightest) if shoot else []
            c, s = math.cos(th), math.sin(th)
            tight = self.near is not None and any(math.hypot(x - ex, y - ey) < reach for ex, ey in ends)
            rel, coarse, fine = self.prims[1 if tight else 0]
            world = np.stack([x + c * rel[..., 0] - s * rel[..., 1], y + s * rel[..., 0] + c * rel[..., 1],
                              th + rel[..., 2]], -1)
            blocks = [world[:, coarse].reshape(-1, 3)]
            n_c = blocks[0].shape[0]
            if todo[n] >= 0:
                blocks.append(self.arrival(n, todo[n], sets[n]))
            n_a = blocks[1].shape[0] if todo[n] >= 0 else 0
            if words:
                rows, owner = self.shot_samples(words, 8.0 * self.ds)  # most shots collide: sparse first
                blocks.append(rows)
            hit = self.collides(np.concatenate(blocks))
            if n_a and hit[n_c:n_c + n_a].any():
                if best.get(kn) == gs[n]:
                    del best[kn]  # the cell is free again for another node
                continue
            todo[n] = -1
            closed.add(kn)
            expansions += 1
            self.expansions = expansions
            if words:
                rejected = np.zeros(len(words), dtype=bool)
                rejected[owner[hit[n_c + n_a:]]] = True
                found = yield from self.shot(words, rejected)
                if found is not None:
                    return self.result("found", expansions, self.path(n, found)), expansions
            ok = np.nonzero(~hit[:n_c].reshape(n_p, -1).any(1))[0]
            if ok.size == 0:
                continue
            child = world[ok, -1]
            child[:, 2] = wrap_angle(child[:, 2])
            h = h2d(child[:, 0], child[:, 1])
            low = np.maximum(h, np.hypot(child[:, 0] - gx, child[:, 1] - gy))  # both at most the Dubins distance
            k_parent, g_n = ks[n], gs[n]
            for m, p in enumerate(ok.tolist()):
                hm = float(h[m])
                if not math.isfinite(hm):
                    continue
                k = float(self.curvatures[p])
                g = g_n + step * (1.0 + cfg.curvature_cost * abs(k) / kmax) \
                    + cfg.steer_change_cost * abs(k - k_parent) / kmax
                cx, cy, cth = (float(v) for v in child[m])
                kc = key(cx, cy, cth)
                if kc in closed or best.get(kc, math.inf) <= g:
                    continue
                best[kc] = g
                xs.append(cx)
                ys.append(cy)
                ths.append(cth)
                ks.append(k)
                parents.append(n)
                gs.append(g)
                dubins.append(math.nan)
                h2.append(hm)
                todo.append(p if fine.size else -1)
                sets.append(1 if tight else 0)
                heapq.heappush(heap, (g + w * float(low[m]), len(xs) - 1))
        return None, expansions

    def arrival(self, n: int, p: int, which: int) -> np.ndarray:
        """Poses (K, 3) of node ``n``'s arriving primitive ``p`` (of primitive set ``which``) not tested
        when the node was queued."""
        xs, ys, ths = self.nodes[:3]
        m = self.nodes[-1][n]
        rel, _, fine = self.prims[which]
        r = rel[p, fine]
        c, s = math.cos(ths[m]), math.sin(ths[m])
        return np.column_stack([xs[m] + c * r[:, 0] - s * r[:, 1], ys[m] + s * r[:, 0] + c * r[:, 1], ths[m] + r[:, 2]])

    def path(self, n: int, shot: list[tuple[float, float, float, float, float]]) -> np.ndarray:
        """Poses (M, 4) from the start through node ``n``'s primitives and the Dubins shot to the goal."""
        xs, ys, ths, ks, parents = self.nodes
        chain = []
        while parents[n] >= 0:
            chain.append(n)
            n = parents[n]
        pieces: list[tuple[float, float, float, float, float]] = []
        for m in reversed(chain):
            p = parents[m]
            pieces.append((xs[p], ys[p], ths[p], ks[m], self.step))
        pieces += shot
        if not pieces:
            pieces = [(self.start.x, self.start.y, self.start.theta, 0.0, 0.0)]
        poses = sample_pieces(pieces, self.cfg.output_spacing)[:, :4]  # one vectorised call
        poses[0, :3] = (self.start.x, self.start.y, self.start.theta)
        poses[-1, :3] = self.goal_q
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses
