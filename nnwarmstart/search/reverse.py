"""Hybrid A* with reversing: forward and reverse primitives, Reeds-Shepp shots, the exact footprint.

What it does
    :func:`search_maneuver` finds a maneuver (forward and reverse segments joined at cusps) for the car's
    rectangle from ``start`` to ``goal`` on the user's grid, in the grid's frame, within a CPU-time budget.
    It returns a :class:`ManeuverSearchResult` with status ``found``, ``no_path`` (proven, as the forward
    search proves it), ``exhausted`` (every lattice tried, no proof) or ``time_limit``; a found maneuver's
    poses (M, 5) are x, y, theta, kappa, direction at most ``output_spacing`` apart in driving order, first
    row the start, last row exactly the goal. :class:`ManeuverSession` runs it in slices, as
    :class:`~nnwarmstart.search.SearchSession` runs the forward search.

Search
    The forward search of :mod:`nnwarmstart.search` (:class:`~nnwarmstart.search.hybrid_astar._Search`: the
    same crop, exact rectangle test and tight ends, the same check spacing that makes the continuous motion
    collision-free, the same obstacle-aware 2-D heuristic with its proof of unreachability and its
    whole-grid retry, the same lattice refinements), with these differences: every primitive arc is driven
    forward and in reverse (all tested in one batched call per expansion); a reverse metre costs
    ``reverse_cost`` forward metres, a change of direction ``cusp_cost`` metres; states are told apart by
    cell and heading bin (keeping the direction apart too doubled the states and solved no more draws).
    The heuristic is the larger of the obstacle-free Reeds-Shepp distance to the goal
    (:class:`~nnwarmstart.reeds_shepp.RSQuery`) and the obstacle-aware 2-D distance, evaluated lazily: a
    child is queued on the 2-D distance alone, and the Reeds-Shepp distance (pure Python, about 0.1 ms) is
    computed when it first reaches the head of the queue; if that raises its priority above the next
    state's it is queued again. The expansion order is that of computing both for every child (the 2-D
    distance is a lower bound of the maximum), at a fraction of the Reeds-Shepp evaluations. The goal is
    reached by an analytic Reeds-Shepp shot, tried from states whose Reeds-Shepp distance is within
    ``shot_distance`` of the goal and from every ``shot_every``-th other: its ``shot_words`` cheapest
    words (by the same costs), all tested together at a metre's spacing, then at four check spacings, then
    the cheapest survivors one by one at the check spacing.

Shortcut
    The greedy lattice (weight 6) finds maneuvers fast, not short: it turns where the queue happened to
    lead and often adds small back-and-forth moves at a cusp. With ``shortcut`` (the default) a found
    maneuver is shortened before it is returned. Its states are the starts of its pieces (the lattice's
    arcs and the shot's pieces, cut to at most ``_SHORTCUT_SPACING``) and the goal; greedily from the
    start, for state i the Reeds-Shepp words (the ``shot_words`` cheapest, by the search's costs) to every
    later state j such that a cusp lies between them (or at them) are ranked by the cusps and then the cost
    of the whole maneuver with that stretch replaced; those that save a cusp, or cost at the same cusps,
    are tested as a shot's words are (all in one call at a metre's spacing, then at four check spacings,
    then one by one at the check spacing: the same exact footprint test), and the first collision-free one
    is spliced in; then state i + 1. So the cusps never increase, and every stretch that is kept or spliced
    in has passed the search's own test. It runs on the search's clock and budget (on the parking split
    11-13 ms of CPU per maneuver at the median: a Reeds-Shepp query per pair of states with a cusp between
    them and a few batched tests per state); a session stopped during it (:meth:`ManeuverSession.stop`) returns the best maneuver so far.
    The parking split's reference search turns it off (its references stay those of the plain search).

Work per expansion
    One Reeds-Shepp query and one batched footprint test (:meth:`_ReverseSearch.astar`): the expanded
    node's arriving arc (only its samples not tested when it was queued), the shot's words at a metre's
    spacing and every ``_COARSE``-th sample and the end of all children's arcs. A child's other samples are
    tested when it is expanded, if it ever is (most are not); if they collide it is dropped and its cell is
    open to another node. Against testing every sample of every child and the Reeds-Shepp distance of
    every child, about 4 times less CPU per expansion on the parking split (docs/reversing.md).
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass
from typing import Callable, Generator

import numpy as np

from ..errors import InputError, check_finite_scalar
from ..footprint import Vehicle
from ..geometry import Pose, wrap_angle
from ..grid import OccupancyGrid
from ..maneuver import Maneuver
from ..reeds_shepp import RSPath, RSQuery, _drive, piece_samples, sample_pieces
from .heuristics import _Heuristic2D
from .hybrid_astar import SearchConfig, SearchSession, _Search, run_session
from .lattice import arc_poses
from .shots import _TWO_PI

MANEUVER_STATUSES = ("found", "no_path", "exhausted", "time_limit")

#: The lattice settings of the reversing search: the forward search's with arcs of 1.5 m (twice its), half
#: its heading bins (20 degrees), a greedier heuristic, and shots from every state within 5 m (Reeds-Shepp)
#: of the goal and every 6th other, four words each. Chosen with the search alone at 200 ms of CPU on the
#: first 90 parking scenarios drawn before and after this search was tuned (docs/reversing.md): 0.75 m arcs,
#: 36 bins, weight 2.5 and shots within 10 m solved 69 % of the first; 18 bins and weight 6 90 % (three- and
#: five-point turns and dead ends in a median of 50-70 expansions instead of 430); shots within 5 m (the far
#: ones nearly always collide) 98 %; 1.5 m arcs 100 % of both (median 20 ms, p95 75 ms).
REVERSE_LATTICE = SearchConfig(step=1.5, heading_bins=18, heuristic_weight=6.0, shot_distance=5.0, shot_every=6,
                               shot_words=4)

Piece = tuple[float, float, float, float, float]
#: A shot's words are tested at these multiples of the check spacing (all words in one call each) before
#: the survivors are tested at the check spacing itself, cheapest first: most shots collide, and most of
#: those are found at a metre's spacing.
_SHOT_SPACINGS = (24.0, 4.0)
#: A primitive's samples tested when its child is queued: every ``_COARSE``-th and the end (the rest when
#: the child is expanded).
_COARSE = 8
#: The shortcut's states lie at most this far apart [m] along the found maneuver (the lattice's arcs are
#: 1.5 m; a shot's longer pieces are cut).
_SHORTCUT_SPACING = 1.5
#: The least cost [m] a shortcut must save to be taken without saving a cusp.
_SHORTCUT_GAIN = 1e-3


@dataclass(frozen=True)
class ReverseSearchConfig:
    """Settings of :func:`search_maneuver`; lengths in metres.

    ``lattice``: the settings shared with the forward search (:class:`nnwarmstart.search.SearchConfig`:
    margin, cells, headings, primitives, heuristic, costs, crop, output spacing, refinements, end zone; its
    ``shot_*`` settings say when a Reeds-Shepp shot is tried and how many of its cheapest words, and
    ``shot_radii`` is not used). ``reverse_cost``: cost of a reverse metre in forward metres (>= 1);
    ``cusp_cost``: cost [m] of a change of direction; ``max_expansions``: a budget that counts work instead
    of time (None: the CPU-time budget alone), so that a result can be repeated exactly on any machine
    (status ``time_limit`` when it runs out); ``shortcut``: shorten a found maneuver with Reeds-Shepp words
    between its states where that saves cusps or cost (module docstring, "Shortcut").
    """

    lattice: SearchConfig = REVERSE_LATTICE
    reverse_cost: float = 1.5
    cusp_cost: float = 1.0
    max_expansions: int | None = None
    shortcut: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.lattice, SearchConfig):
            raise InputError(f"ReverseSearchConfig.lattice must be a SearchConfig, got {type(self.lattice).__name__}")
        for name in ("reverse_cost", "cusp_cost"):
            v = check_finite_scalar(getattr(self, name), f"ReverseSearchConfig.{name}")
            if v < (1.0 if name == "reverse_cost" else 0.0):
                raise InputError(f"ReverseSearchConfig.{name} must be >= {1 if name == 'reverse_cost' else 0}, got {v}")
            object.__setattr__(self, name, v)
        if not isinstance(self.shortcut, bool):
            raise InputError(f"ReverseSearchConfig.shortcut must be a bool, got {self.shortcut!r}")
        m = self.max_expansions
        if m is not None and (not isinstance(m, (int, np.integer)) or isinstance(m, bool) or m < 1):
            raise InputError(f"ReverseSearchConfig.max_expansions must be a positive integer or None, got {m!r}")


@dataclass(frozen=True, eq=False)
class ManeuverSearchResult:
    """Outcome of :func:`search_maneuver`, never raised. ``poses`` (M, 5): x, y, theta, kappa, direction in
    the grid's frame (empty (0, 5) unless found); ``status``; ``expansions``; ``time_ms``: CPU time [ms];
    ``length`` / ``reverse_length`` [m]; ``cusps``; ``end_margin`` [m]: the margin the footprint was grown
    by near the start and goal (``SearchConfig.margin`` unless an end lies closer to an obstacle);
    ``levels``: lattices searched."""

    poses: np.ndarray
    status: str
    expansions: int
    time_ms: float
    length: float
    reverse_length: float
    cusps: int
    end_margin: float = math.nan
    levels: int = 0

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
                    budget_ms: float = 200.0, config: ReverseSearchConfig | None = None,
                    clock: Callable[[], float] | None = None) -> ManeuverSearchResult:
    """Search a maneuver with reversing for ``vehicle``'s exact footprint from ``start`` to ``goal``.

    Poses and result in the grid's frame; ``budget_ms``: CPU time of the calling thread [ms] for the whole
    call (``clock``: the clock [s] it is measured on instead). Bad input (as :func:`~nnwarmstart.search.search_path`
    refuses it) raises a typed :mod:`nnwarmstart.errors` error; an unsuccessful search is a result with its
    status."""
    return run_session(ManeuverSession, grid, start, goal, vehicle, budget_ms, config, clock)


class ManeuverSession(SearchSession):
    """The reversing search in slices (:meth:`advance`, :meth:`stop`, :attr:`result`, as
    :class:`~nnwarmstart.search.SearchSession`), built with the arguments of :func:`search_maneuver` but
    no budget; its results are :class:`ManeuverSearchResult`."""

    config_type = ReverseSearchConfig

    def _new_search(self, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, cfg: ReverseSearchConfig,
                    t0: float) -> "_ReverseSearch":
        return _ReverseSearch(grid, start, goal, vehicle, cfg, t0, self.clock)

    def stop(self) -> ManeuverSearchResult:
        """The final result: the one found (shortcut as far as the budget let it be), or ``time_limit``
        with the expansions so far."""
        search = self._search
        if self.result is None and search.found_pieces is not None:
            found = search.result("found", self.expansions, search.poses(search.found_pieces))
            self.result = dataclasses.replace(found, time_ms=self.cpu_ms)
            self._steps.close()
        return super().stop()


class _ReverseSearch(_Search):
    """The forward search's machinery with forward and reverse primitives, cusp costs, the lazy Reeds-Shepp
    heuristic and Reeds-Shepp shots (module docstring)."""

    def __init__(self, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, cfg: ReverseSearchConfig,
                 t0: float, clock: Callable[[], float]) -> None:
        self.rcfg = cfg
        self.found_pieces: list[Piece] | None = None
        super().__init__(grid, start, goal, vehicle, cfg.lattice, t0, -math.inf, clock)

    def _primitives(self, step: float, ds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The forward search's primitives (its curvatures), each driven forward and then in reverse:
        samples (2 P, n_s, 3) in the parent's frame, and the coarse and fine sample indices."""
        n_s = max(int(math.ceil(step / ds)), 1)
        s = step * np.arange(1, n_s + 1) / n_s
        k = np.concatenate([self.curvatures, self.curvatures])
        d = np.concatenate([np.ones(self.curvatures.size), -np.ones(self.curvatures.size)])
        self.prim_k, self.prim_d = k, d
        rel = arc_poses(np.float64(0.0), np.float64(0.0), np.float64(0.0), k[:, None], d[:, None] * s[None, :])
        coarse = np.unique(np.append(np.arange(_COARSE - 1, n_s, _COARSE), n_s - 1))
        return rel, coarse, np.setdiff1d(np.arange(n_s), coarse)

    def h_local(self, q: np.ndarray) -> np.ndarray:
        """Obstacle-free part of the heuristic: the Reeds-Shepp distance to the goal."""
        goal = tuple(self.goal_q.tolist())
        return np.array([RSQuery(tuple(p), goal, self.rho).distance for p in q[:, :3].tolist()])

    def result(self, status: str, expansions: int, poses: np.ndarray | None = None) -> ManeuverSearchResult:
        ms = (time.thread_time() - self.t0) * 1e3
        if poses is None:
            return ManeuverSearchResult(np.empty((0, 5)), status, expansions, ms, 0.0, 0.0, 0, self.end_margin,
                                        self.levels)
        poses.setflags(write=False)
        step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
        d = poses[:-1, 4]
        return ManeuverSearchResult(poses, status, expansions, ms, float(step.sum()), float(step[d < 0].sum()),
                                    int(np.sum(d[1:] != d[:-1])), self.end_margin, self.levels)

    def shot_words(self, query: RSQuery) -> list[list[Piece]]:
        """Pieces of the ``shot_words`` cheapest Reeds-Shepp words from the query's start to the goal."""
        cfg = self.rcfg
        return [p.pieces(query.q0) for p in query.paths(cfg.reverse_cost - 1.0, cfg.cusp_cost, self.cfg.shot_words)]

    def word_samples(self, words: list[list[Piece]], spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Poses (K, 3) along every word at most ``spacing`` apart (their common start included), sampled
        in one call, and each pose's word index (K,)."""
        flat = [pc for word in words for pc in word]
        rows = sample_pieces(flat, spacing)[:, :3]
        owner = np.repeat(np.repeat(np.arange(len(words)), [len(word) for word in words]), piece_samples(flat, spacing))
        return rows, np.append(owner, len(words) - 1)

    def rs_shot(self, words: list[list[Piece]], first: int = 0) -> Generator[None, None, list[Piece] | None]:
        """The cheapest of ``words`` (pieces, cheapest first) that is collision-free, or None: the words
        are tested at each spacing of ``_SHOT_SPACINGS[first:]`` (each level in one call, the survivors
        going on), then at the check spacing one by one. A generator, as :meth:`run`."""
        for spacing in _SHOT_SPACINGS[first:]:
            if not words:
                return None
            while self.out_of_time():
                yield
            rows, owner = self.word_samples(words, spacing * self.ds)
            bad = np.zeros(len(words), dtype=bool)
            bad[owner[self.collides(rows)]] = True
            words = [word for word, b in zip(words, bad) if not b]
        for word in words:
            while self.out_of_time():
                yield
            if not np.any(self.collides(sample_pieces(word, self.ds)[1:, :3])):
                return word
        return None

    def astar(self, h2d: _Heuristic2D, h_start: float, cell: float, bins: int,
              expansions: int) -> Generator[None, None, tuple[ManeuverSearchResult | None, int]]:
        """One hybrid-A* run on duplicate cells of ``cell`` metres and ``bins`` headings (a generator, as
        :meth:`run`): a found or ``time_limit`` result (``max_expansions`` spent), or None when its lattice
        is exhausted; and the expansions so far.

        Work per expansion: one Reeds-Shepp query (the heuristic, when the node first reaches the head of
        the queue; a shot's words), and one batched footprint test of the node's arriving primitive (the
        samples not tested when it was queued), the shot's words at ``_SHOT_SPACINGS[0]`` and all
        primitives' coarse samples (every ``_COARSE``-th and the end); the rest of a primitive's samples are tested
        when its child is expanded, if it ever is."""
        cfg, lat = self.rcfg, self.cfg
        w = lat.heuristic_weight
        sq = np.array([self.start.x, self.start.y, self.start.theta])
        goal = tuple(self.goal_q.tolist())
        gx, gy, gth = goal
        # node arrays: pose, curvature and direction of the arriving primitive, parent, cost, Reeds-Shepp
        # distance (NaN until the node first reaches the head of the queue), 2-D distance, and the arriving
        # primitive's index and primitive set while its fine samples are untested (-1 once tested)
        xs, ys, ths, ks, ds_, parents = [sq[0]], [sq[1]], [sq[2]], [self.start.kappa], [0.0], [-1]
        self.nodes = (xs, ys, ths, ks, ds_, parents)
        gs, rs, h2 = [0.0], [math.nan], [float(h2d(sq[:1], sq[1:2])[0])]
        todo, sets = [-1], [0]
        best: dict[tuple[int, int, int], float] = {}
        closed: set[tuple[int, int, int]] = set()
        heap: list[tuple[float, int]] = [(w * h_start, 0)]

        def key(x: float, y: float, th: float) -> tuple[int, int, int]:
            return (int(math.floor(x / cell)), int(math.floor(y / cell)),
                    int(math.floor((th % _TWO_PI) / _TWO_PI * bins)) % bins)

        best[key(*sq)] = 0.0
        cap = math.inf if cfg.max_expansions is None else cfg.max_expansions
        step, kmax, rho = self.step, self.kmax, self.rho
        while heap:
            while self.out_of_time():
                yield
            if expansions >= cap:
                return self.result("time_limit", expansions), expansions
            _, n = heapq.heappop(heap)
            x, y, th = xs[n], ys[n], ths[n]
            kn = key(x, y, th)
            if kn in closed or gs[n] > best.get(kn, math.inf):
                continue  # expanded already, or a cheaper node of the same cell is queued
            query = None
            if math.isnan(rs[n]):
                query = RSQuery((x, y, th), goal, rho)
                rs[n] = query.distance
                f = gs[n] + w * max(rs[n], h2[n])
                if heap and f > heap[0][0]:
                    heapq.heappush(heap, (f, n))
                    continue
            shoot = rs[n] <= lat.shot_distance or (expansions + 1) % lat.shot_every == 1
            words = self.shot_words(RSQuery((x, y, th), goal, rho) if query is None else query) if shoot else []
            c, s = math.cos(th), math.sin(th)
            tight = self.near is not None and bool(self.near_ends(np.array([x]), np.array([y]), self.zone + step)[0])
            rel, coarse, fine = self.prims[1 if tight else 0]
            n_p = rel.shape[0]
            world = np.stack([x + c * rel[..., 0] - s * rel[..., 1], y + s * rel[..., 0] + c * rel[..., 1],
                              th + rel[..., 2]], -1)
            blocks = [world[:, coarse].reshape(-1, 3)]
            if todo[n] >= 0:
                blocks.append(self.arrival(n, todo[n], sets[n]))
            if words:
                rows, owner = self.word_samples(words, _SHOT_SPACINGS[0] * self.ds)
                blocks.append(rows)
            hit = self.collides(np.concatenate(blocks))
            n_c = n_p * coarse.size
            n_a = blocks[1].shape[0] if todo[n] >= 0 else 0
            if n_a and hit[n_c:n_c + n_a].any():
                if best.get(kn) == gs[n]:
                    del best[kn]  # the cell is free again for another node
                continue
            todo[n] = -1
            closed.add(kn)
            expansions += 1
            self.expansions = expansions
            if words:
                bad = np.zeros(len(words), dtype=bool)
                bad[owner[hit[n_c + n_a:]]] = True
                found = yield from self.rs_shot([word for word, b in zip(words, bad) if not b], first=1)
                if found is not None:
                    pieces = self.pieces(n, found)
                    if cfg.shortcut:
                        pieces = yield from self.shortcut(pieces)
                    return self.result("found", expansions, self.poses(pieces)), expansions
            ok = np.nonzero(~hit[:n_c].reshape(n_p, -1).any(1))[0]
            if ok.size == 0:
                continue
            child = world[ok, -1]
            child[:, 2] = wrap_angle(child[:, 2])
            # queued on a lower bound of the heuristic: the 2-D distance, the straight-line distance and the
            # turn to the goal heading at the tightest radius (both below the Reeds-Shepp distance)
            h = h2d(child[:, 0], child[:, 1])
            low = np.maximum(np.maximum(h, np.hypot(child[:, 0] - gx, child[:, 1] - gy)),
                             rho * np.abs(wrap_angle(child[:, 2] - gth)))
            k_parent, d_parent, g_n = ks[n], ds_[n], gs[n]
            for m, p in enumerate(ok.tolist()):
                hm = float(h[m])
                if not math.isfinite(hm):
                    continue
                k, d = float(self.prim_k[p]), float(self.prim_d[p])
                g = g_n + step * (1.0 + lat.curvature_cost * abs(k) / kmax) * (cfg.reverse_cost if d < 0 else 1.0) \
                    + lat.steer_change_cost * abs(k - k_parent) / kmax
                if d_parent != 0.0 and d != d_parent:
                    g += cfg.cusp_cost
                cx, cy, cth = (float(v) for v in child[m])
                kc = key(cx, cy, cth)
                if kc in closed or best.get(kc, math.inf) <= g:
                    continue
                best[kc] = g
                xs.append(cx)
                ys.append(cy)
                ths.append(cth)
                ks.append(k)
                ds_.append(d)
                parents.append(n)
                gs.append(g)
                rs.append(math.nan)
                h2.append(hm)
                todo.append(p if fine.size else -1)
                sets.append(1 if tight else 0)
                heapq.heappush(heap, (g + w * float(low[m]), len(xs) - 1))
        return None, expansions

    def arrival(self, n: int, p: int, which: int) -> np.ndarray:
        """Poses (K, 3) of node ``n``'s arriving primitive ``p`` (of primitive set ``which``) not tested
        when the node was queued."""
        xs, ys, ths, _, _, parents = self.nodes
        m = parents[n]
        rel, _, fine = self.prims[which]
        r = rel[p, fine]
        c, s = math.cos(ths[m]), math.sin(ths[m])
        return np.column_stack([xs[m] + c * r[:, 0] - s * r[:, 1], ys[m] + s * r[:, 0] + c * r[:, 1], ths[m] + r[:, 2]])

    def pieces(self, n: int, shot: list[Piece]) -> list[Piece]:
        """Pieces from the start through node ``n``'s primitives and the shot to the goal, in driving order
        (zero-length pieces left out)."""
        xs, ys, ths, ks, ds_, parents = self.nodes
        chain = []
        while parents[n] >= 0:
            chain.append(n)
            n = parents[n]
        pieces: list[Piece] = []
        for m in reversed(chain):
            p = parents[m]
            pieces.append((xs[p], ys[p], ths[p], ks[m], ds_[m] * self.step))
        return pieces + [pc for pc in shot if abs(pc[4]) > 1e-9]

    def poses(self, pieces: list[Piece]) -> np.ndarray:
        """Poses (M, 5) of ``pieces`` at the output spacing, first row exactly the start, last the goal."""
        if not pieces:
            pieces = [(self.start.x, self.start.y, self.start.theta, 0.0, 0.0)]
        poses = sample_pieces(pieces, self.cfg.output_spacing)
        poses[0, :3] = (self.start.x, self.start.y, self.start.theta)
        poses[-1, :3] = self.goal_q
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses

    def shortcut(self, pieces: list[Piece]) -> Generator[None, None, list[Piece]]:
        """``pieces`` with stretches replaced by collision-free Reeds-Shepp words between their states where
        that saves a cusp, or cost at the same cusps (module docstring, "Shortcut"). A generator, as
        :meth:`run`; :attr:`found_pieces` holds the best pieces so far, which the session returns when it
        is stopped."""
        cfg = self.rcfg
        extra, cusp = cfg.reverse_cost - 1.0, cfg.cusp_cost
        pieces = _split(pieces, _SHORTCUT_SPACING)
        self.found_pieces = pieces
        goal = tuple(self.goal_q.tolist())
        i = 0
        while i < len(pieces) - 1:
            n = len(pieces)
            back = [pc[4] < 0 for pc in pieces]
            # prefix sums over pieces[:k]: cost of the metres (a reverse metre at reverse_cost) and cusps
            metres, cusps = [0.0], [0, 0]
            for k, pc in enumerate(pieces):
                metres.append(metres[-1] + abs(pc[4]) * (cfg.reverse_cost if back[k] else 1.0))
                if k:
                    cusps.append(cusps[-1] + (back[k] != back[k - 1]))
            here = (cusps[n], metres[n] + cusp * cusps[n])
            origin = tuple(float(v) for v in pieces[i][:3])
            better: list[tuple[tuple[int, float], int, RSPath]] = []
            for j in range(n, i + 1, -1):
                target = goal if j == n else tuple(float(v) for v in pieces[j][:3])
                # the cusps and the cost of the metres of the pieces kept before state i and from state j on
                kept_cusps = cusps[i] + cusps[n] - cusps[min(j + 1, n)]
                if kept_cusps >= here[0]:
                    continue  # no cusp between states i and j: nothing to save there
                kept = metres[i] + metres[n] - metres[j]
                while self.out_of_time():
                    yield
                for path in RSQuery(origin, target, self.rho).paths(extra, cusp, self.cfg.shot_words):
                    lengths = [v for v in path.lengths if abs(v) > 1e-9]
                    if not lengths:
                        continue
                    c = kept_cusps + path.cusps + (i > 0 and back[i - 1] != (lengths[0] < 0)) \
                        + (j < n and back[j] != (lengths[-1] < 0))
                    total = kept + path.length + extra * path.reverse_length + cusp * c
                    if c < here[0] or (c == here[0] and total < here[1] - _SHORTCUT_GAIN):
                        better.append(((c, total), j, path))
            if better:
                better.sort(key=lambda b: (b[0], -b[1]))
                words = [[pc for pc in b[2].pieces(origin) if abs(pc[4]) > 1e-9] for b in better]
                found = yield from self.rs_shot(words)
                if found is not None:
                    j = better[next(m for m, w in enumerate(words) if w is found)][1]
                    pieces = pieces[:i] + found + pieces[j:]
                    self.found_pieces = pieces
            i += 1
        return pieces


def _split(pieces: list[Piece], longest: float) -> list[Piece]:
    """The same motion as ``pieces``, each piece cut into equal pieces of at most ``longest`` [m]."""
    out: list[Piece] = []
    for x, y, th, k, length in pieces:
        m = max(int(math.ceil(abs(length) / longest - 1e-9)), 1)
        for _ in range(m):
            out.append((x, y, th, k, length / m))
            x, y, th = _drive(x, y, th, k, length / m)
    return out

