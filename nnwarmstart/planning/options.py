"""Options of :class:`nnwarmstart.Planner`: input checks, the CPU-time budget and how the pipeline spends it."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InputError, check_finite_scalar


#: The values of ``PlannerOptions.schedule`` and ``PlannerOptions.budget_clock`` (:mod:`.schedule`).
SCHEDULES = ("anytime", "sequential")
BUDGET_CLOCKS = ("cpu", "work")

#: The values of ``PlannerOptions.reverse``.
REVERSE_MODES = ("auto", "never", "prefer")


@dataclass(frozen=True)
class PlannerOptions:
    """Checks and behaviour of :class:`~nnwarmstart.Planner`.

    Checks and output
        ``min_goal_distance`` [m]: closer goals are refused (the paper drops tasks under 5 m; the
        construction needs room to turn); ``check_endpoints``: refuse starts and goals whose footprint
        touches an obstacle or leaves the map (exact geometry); ``samples``: poses returned in
        ``PlanResult.poses`` for a spline; ``workers``: processes :meth:`~nnwarmstart.Planner.plan_batch`
        plans with; ``torch_threads``: torch's intra-op threads, set process-wide once when the planner
        is built with the torch backend (``None`` leaves them alone; one scenario is too small to split,
        so 1 is fastest, and with 1 the network's time counts in the budget below).
    The budget (CPU time of the calling thread, ``time.thread_time``: another process or thread does not
    make a plan fail; docs/design.md §12)
        ``budget_ms``: the whole :meth:`~nnwarmstart.Planner.plan` (input checks, network, refinements,
        search; not ``check=True``); ``refine_ms``: the most any one refinement may take;
        ``search_share``: the share of the budget kept for the search stage (the hypotheses are
        refined until ``(1 - search_share) budget_ms`` has passed); ``stop_margin_ms``: how long before
        a stage's end a refinement is told to stop (IPOPT finishes its iteration, then the exact
        verification runs: 6-9 ms median, up to 15 ms, ``benchmarks/bench_deadline.py``); ``min_refine_ms``: a
        refinement is not started with a shorter limit (nor one shorter than a smaller ``time_limit_ms``
        given to ``plan``; the distance field and one IPOPT iteration alone
        take about 8 ms, so a shorter one cannot succeed and only overruns the budget); ``distinct_m``: a hypothesis whose
        control points all lie within this distance [m] of a hypothesis already refined is skipped
        (a near copy fails the same way); ``search``: run the fallback search stage (``False``: the
        hypotheses alone, refined in order within the whole budget; what ``nnws eval`` calls
        ``hypotheses``); ``rank_hypotheses``: the first hypothesis (the ``network`` plan and the first
        refined) is the best-scored one whose footprints, sampled along it, are clear of the caller's cells
        (:func:`~nnwarmstart.planning.seeds.rank_seeds`; the others keep the learned score's order; a
        fraction of a millisecond, inside the budget); ``False``: the learned score's order alone.
    Reversing (docs/reversing.md)
        ``reverse``: ``"auto"`` (forward first, as above, within ``budget_ms``; only when that plan fails,
        the reversing search, :mod:`nnwarmstart.planning.reverse`, until ``reverse_budget_ms`` of CPU time
        has passed since the plan began), ``"never"`` (forward only), ``"prefer"`` (the reversing search
        alone, within ``reverse_budget_ms``: for maneuvers known to need a cusp); ``reverse_budget_ms``:
        the whole budget of a plan that reaches the reversing stage (>= ``budget_ms`` under ``auto``);
        ``reverse_first_ratio``: under ``auto``, a goal whose obstacle-free shortest forward path (Dubins) is
        longer than this many times the shortest one with reversing (Reeds-Shepp) is searched the other way
        round: the reversing search first, until ``reverse_budget_ms - budget_ms`` has passed, then the
        forward stages with the rest (None: always forward first; no problem of the test or hard splits
        comes near 1.5, docs/reversing.md); ``reverse_first_entry_m``: under ``auto``, a goal that no arc of
        constant curvature enters forward over the last this many metres (the footprint collides on each;
        :func:`~nnwarmstart.planning.pipeline.goal_entry_blocked`: a parallel gap, a bay to back into) is
        searched reversing first too (None: the ratio alone); ``refine_reverse``: refine a found maneuver into verified B-spline
        segments (:mod:`optimizer.segments`) with what is left of ``reverse_budget_ms``; off by default, as
        it costs a median of about 90 ms more per reversing plan (it builds its programs once, about 3 s,
        when the planner is made). ``reverse_network``: the reversing stage first tries the learned
        reversing seed (the best-scored maneuver of :class:`~nnwarmstart.maneuver_net.ManeuverNet`, when the
        planner has one): it gets the multi-segment refiner's exact verification as it is, and when it
        passes it is the plan; ``reverse_network_ms`` > 0 also refines it for at most that long when it does
        not (0, the default: the search at once, which is faster than that refinement, see
        docs/reversing.md). The search runs only when this gave no verified maneuver.
        ``reverse_network_min_score``: a best-scored maneuver whose score (the network's probability that
        it is feasible) is lower is not verified, the search runs at once (0: always verify; at 0.1 the
        bundled network skips the verification on about half the parking split and loses 1 of its
        verified maneuvers in 200, docs/reversing.md). ``reverse_network_max_cusps``: the learned seed's
        maneuvers with more cusps are not considered (None: all of its patterns); at 3 the bundled
        network's 4-cusp maneuvers (mostly parallel gaps, where the search needs 2) are left to the search,
        so the plans have no more cusps than the search's (docs/reversing.md).
        The defaults: on the test split every refinement of a
        network seed that solves does so within 50 ms of CPU time (99 % within 44 ms), and the search
        finds its paths in a median of 8 ms (``benchmarks/bench_search.py``).
    The schedule (:mod:`nnwarmstart.planning.schedule`)
        ``schedule``: ``"anytime"`` (every hypothesis gets a slice of ``slice_ms``, at most ``slice_share``
        of the budget but not under ``min_refine_ms`` (so 25 ms at 100 ms, 15 ms at 50 ms), taking turns with
        slices of ``search_slice_ms`` of the search, a second slice at once for one whose footprint
        ends in collision over at most ``promising_m`` [m] of arc, then the failed refinements go on from
        their iterates) or ``"sequential"`` (hypotheses to ``refine_ms`` each within ``1 - search_share`` of
        the budget, then the search; ``search_share`` applies to it alone); ``budget_clock``: ``"cpu"``
        (the calling thread's CPU time) or ``"work"`` (deterministic: ``work_ms_per_iteration`` per
        solver iteration, ``work_ms_per_expansion`` per search expansion, so plans repeat exactly).
    """

    min_goal_distance: float = 2.0
    check_endpoints: bool = True
    samples: int = 256
    workers: int = 2
    torch_threads: int | None = 1
    budget_ms: float = 100.0
    refine_ms: float = 40.0
    search_share: float = 0.4
    stop_margin_ms: float = 12.0
    min_refine_ms: float = 10.0
    distinct_m: float = 0.3
    search: bool = True
    rank_hypotheses: bool = True
    schedule: str = "anytime"
    slice_ms: float = 25.0
    slice_share: float = 0.3
    search_slice_ms: float = 40.0
    promising_m: float = 0.0
    budget_clock: str = "cpu"
    work_ms_per_iteration: float = 3.0
    work_ms_per_expansion: float = 1.0
    reverse: str = "auto"
    reverse_budget_ms: float = 300.0
    reverse_first_ratio: float | None = 1.5
    reverse_first_entry_m: float | None = 3.0
    refine_reverse: bool = False
    reverse_network: bool = True
    reverse_network_ms: float = 0.0
    reverse_network_min_score: float = 0.1
    reverse_network_max_cusps: int | None = 3

    def __post_init__(self) -> None:
        positive = ("budget_ms", "refine_ms", "slice_ms", "search_slice_ms", "work_ms_per_iteration",
                    "work_ms_per_expansion")
        for name in ("stop_margin_ms", "min_refine_ms", "distinct_m", "min_goal_distance", "promising_m",
                     "reverse_network_ms") + positive:
            v = check_finite_scalar(getattr(self, name), f"PlannerOptions.{name}")
            if v < 0 or (v == 0 and name in positive):
                raise InputError(f"PlannerOptions.{name} must be {'positive' if name in positive else '>= 0'}, got {v}")
            object.__setattr__(self, name, v)
        score = check_finite_scalar(self.reverse_network_min_score, "PlannerOptions.reverse_network_min_score")
        if not 0.0 <= score < 1.0:
            raise InputError(f"PlannerOptions.reverse_network_min_score must lie in [0, 1), got {score}")
        object.__setattr__(self, "reverse_network_min_score", score)
        cusps = self.reverse_network_max_cusps
        if cusps is not None and (isinstance(cusps, bool) or not isinstance(cusps, int) or cusps < 1):
            raise InputError(f"PlannerOptions.reverse_network_max_cusps must be None or an integer >= 1, got {cusps!r}")
        for name, allowed in (("schedule", SCHEDULES), ("budget_clock", BUDGET_CLOCKS)):
            if getattr(self, name) not in allowed:
                raise InputError(f"PlannerOptions.{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        part = check_finite_scalar(self.slice_share, "PlannerOptions.slice_share")
        if not 0.0 < part <= 1.0:
            raise InputError(f"PlannerOptions.slice_share must lie in (0, 1], got {part}")
        object.__setattr__(self, "slice_share", part)
        share = check_finite_scalar(self.search_share, "PlannerOptions.search_share")
        if not 0.0 <= share < 1.0:
            raise InputError(f"PlannerOptions.search_share must lie in [0, 1), got {share}")
        object.__setattr__(self, "search_share", share)
        for name in ("samples", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (2 if name == "samples" else 1):
                raise InputError(f"PlannerOptions.{name} must be an integer >= {2 if name == 'samples' else 1}, got {v!r}")
        if self.reverse not in REVERSE_MODES:
            raise InputError(f"PlannerOptions.reverse must be one of {', '.join(REVERSE_MODES)}, got {self.reverse!r}")
        rb = check_finite_scalar(self.reverse_budget_ms, "PlannerOptions.reverse_budget_ms")
        if rb <= 0:
            raise InputError(f"PlannerOptions.reverse_budget_ms must be positive, got {rb}")
        object.__setattr__(self, "reverse_budget_ms", rb)
        if self.reverse_first_ratio is not None:
            ratio = check_finite_scalar(self.reverse_first_ratio, "PlannerOptions.reverse_first_ratio")
            if ratio < 1.0:
                raise InputError(f"PlannerOptions.reverse_first_ratio must be >= 1 or None, got {ratio}")
            object.__setattr__(self, "reverse_first_ratio", ratio)
        if self.reverse_first_entry_m is not None:
            entry = check_finite_scalar(self.reverse_first_entry_m, "PlannerOptions.reverse_first_entry_m")
            if entry <= 0:
                raise InputError(f"PlannerOptions.reverse_first_entry_m must be positive or None, got {entry}")
            object.__setattr__(self, "reverse_first_entry_m", entry)
        for name in ("refine_reverse", "reverse_network", "rank_hypotheses"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"PlannerOptions.{name} must be a bool, got {getattr(self, name)!r}")
        if not isinstance(self.search, bool):
            raise InputError(f"PlannerOptions.search must be a bool, got {self.search!r}")
        t = self.torch_threads
        if t is not None and (isinstance(t, bool) or not isinstance(t, int) or t < 1):
            raise InputError(f"PlannerOptions.torch_threads must be None or an integer >= 1, got {t!r}")
