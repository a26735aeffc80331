"""Classical fallback search: an exact-footprint, forward-only hybrid-A* lattice search (docs/design.md §12).

What it does
    :func:`search_path` finds a forward path for the car's rectangle from ``start`` to ``goal`` on the
    user's grid, in the grid's own frame and resolution, within a CPU-time budget. It returns a
    :class:`SearchResult` with status ``found``, ``no_path``, ``exhausted`` or ``time_limit``.
    ``no_path`` is a proof: the goal is unreachable on the whole grid given for the disc that the
    footprint contains around the rear axle (the 2-D reachability below; when it fails only on the
    search's crop, the search goes on over the whole grid). ``exhausted``: every lattice tried
    (``refinements``) was exhausted before the budget ran out, which proves nothing, as hybrid A*
    is only resolution-complete. A found path is a chain of
    circular arcs and straights sampled at most ``output_spacing`` (0.1 m) apart, first row the
    start, last row exactly the goal; its curvature jumps where pieces meet, so it is G1 and
    ``g1`` says so. :func:`optimizer.search_seed.search_seed` turns it into a B-spline seed for
    the refiner.

Search
    Hybrid A* over (x, y, theta): states keep continuous poses; duplicates are detected on cells of
    ``cell_size`` metres and ``heading_bins`` headings. Motion primitives are forward arcs of
    ``n_curvatures`` curvatures evenly spaced in [-kappa_max, kappa_max] (0 included), of arc length
    ``step`` (default 2.5 x ``cell_size``, so each leaves its cell). Cost: length, plus a small
    penalty on |kappa| and on curvature changes (smoother seeds; the start's curvature counts).
    Heuristic: the larger of the obstacle-free forward Dubins distance (radius 1 / kappa_max) and an
    obstacle-aware 2-D Dijkstra distance from the goal on cells of ``heuristic_cell`` metres, weighted
    by ``heuristic_weight``. A cell is blocked for the 2-D search only if no rear-axle position in it
    can be valid (an occupied cell lies within ``min(rear_overhang, width/2)`` of every point of it),
    so 2-D unreachability is a sound proof, and states it declares unreachable are pruned. The goal
    is reached by an analytic Dubins shot, tried from every expanded state within ``shot_distance``
    of the goal and from every ``shot_every``-th other: the ``shot_words`` shortest Dubins words for
    each turning radius of ``shot_radii``, skipping loops, checked like primitives. An exhausted
    lattice is searched again finer while budget remains (``refinements`` times): half the cell,
    twice the headings, more curvatures, and every second time half the arc length. Each expansion makes
    one batched footprint test: the node's arriving primitive at the samples not tested when it was
    queued (a node whose primitive collides there is dropped), the shot's words sparsely (every 8th
    check spacing; the survivors then at the check spacing) and every primitive's every 4th sample and
    end. A node is queued on a lower bound of its heuristic (the 2-D distance and the straight line)
    and gets its Dubins distance when it first reaches the head of the queue.

Tight ends
    The start and goal are checked with the exact footprint. Where an end lies closer than ``margin``
    to an occupied cell, the margin is halved until that end's grown rectangle is free (down to
    ``MIN_END_MARGIN``, 2 mm), and within ``end_zone`` of the ends (rear axle to rear axle) poses are
    tested with that smaller margin, and motions sampled at its denser spacing (below), so the whole
    motion stays free; away from the ends the full margin holds. A tight but legal goal is searched,
    not ``blocked``.

Collision test (exact rectangle, not a disc cover)
    The car's rectangle grown by ``margin`` on every side is tested exactly against the cells
    (touching the grown rectangle counts as collision, so touching the real one does too; leaving
    the map counts as collision). It works on a crop of the grid around start and goal
    (``crop_margin`` metres beyond both footprints, by default 1 / kappa_max + the car's length,
    clipped to the map): nothing scans the whole map, and the crop's border counts as the map's
    edge. A summed-area table of the crop's occupancy (and per-row prefix sums) answers, for a batch
    of rectangles, cheapest first and each step exact: off the crop (collision); no occupied cell in
    the bounding box (free); otherwise row by row, where the rectangle's extent in each row of cells
    is an interval (from its leftmost and rightmost corners and their edges,
    :func:`nnwarmstart.collision.scan_rectangles`) and the row's occupied count over it is two look-ups. The verdicts equal
    ``OccupancyGrid.rectangle_collides`` (separating axes; tested on 3,000 random poses), at 4-8 us
    per rectangle in batches against 35-57 us per call (measured here under load); the search makes
    about 10^5 such tests per second of budget. A signed distance field is not used: on a 0.05 m
    crop of 600 x 600 cells ``OccupancyGrid.sdf`` alone costs 58 ms, more than half a 100 ms budget,
    while the tables cost about 2 ms.

Between checks
    Motions are checked at arc-length spacing ``ds = 2 margin / f``, where ``f = max over the body's
    corners and |kappa| <= kappa_max of sqrt((1 - kappa y)^2 + (kappa x)^2)`` (1.42 for the paper's
    car) bounds how far any point of the body moves per metre of rear-axle travel. Every point of
    the body between two checks is within ``f ds / 2 = margin`` of where it is at one of them, so
    the swept area of the real rectangle lies in the union of the grown rectangles that were
    checked: the continuous motion is collision-free, not just the samples (default margin 0.03 m,
    ds = 0.042 m; the returned poses, 0.1 m apart, deviate from the arcs by less than 0.3 mm when
    interpolated linearly, as the evaluator does).

Budget
    ``budget_ms`` of CPU time of the calling thread (``time.thread_time``: other threads and
    processes do not count), checked at every expansion and before every Dubins word tested at the
    check spacing; the crop and the heuristic's set-up (a few ms) count too but are not interrupted.

Why hybrid A* and not OMPL BIT* (``python benchmarks/bench_search.py --n 200 --methods hybrid-astar
bitstar bitstar-fcl --refine``; 2-core machine shared with other jobs, load average 10-13, so the
figures are under load; CPU-time budgets)
    Same problems, same crop, same exact rectangle test (BIT* calls it from a Python validity
    callback; OMPL's Dubins space with radius 1 / kappa_max, first solution, fixed seed). First 200
    scenarios of the test split, 100 ms: this search finds 100 % (all exact-feasible by
    ``eval.check_feasible``), median 7.9 ms, p95 28 ms; BIT* 60 % (median of all 76 ms); the
    evaluator's BIT* baseline (python-fcl, whole map, no growth, wall-clock limit) 75 % under this
    load. A wall with one opening 0.2 m per side wider than the car, at 0.2 / 0.1 / 0.05 m cells:
    found in 80-90 ms (BIT*: 0.9 s, fcl BIT*: 0.45 s); 12 variants of that wall (wall and opening
    moved): 4 / 9 / 10 of 12 within 100 / 300 / 1000 ms (BIT* 0 / 1 / 5, fcl BIT* 1 / 3 / 9). A
    0.05 m world with a 37 deg start heading: 16 ms (BIT*: 240 ms). A closed room: ``no_path`` in
    2-3 ms (BIT* can only time out). BIT*'s paths use only +-kappa_max arcs; the lattice's
    intermediate curvatures and its curvature penalty give gentler seeds. Fitted by
    ``optimizer.search_seed.search_seed`` and refined by the default ``Refiner``, 199 of the 200
    search paths were solved, 198 exact-feasible. Weak spot: in front of a narrow opening the
    states fill a heuristic valley (the 2-D heuristic ignores heading); that is what the 80 ms
    there are spent on.
"""

from .collision import CellTable, FootprintChecker, check_spacing, inflated_body, motion_factor
from .heuristics import _Heuristic2D
from .hybrid_astar import MIN_END_MARGIN, STATUSES, SearchConfig, SearchResult, SearchSession, search_path
from .lattice import _pieces_poses, arc_poses
from .reverse import (MANEUVER_STATUSES, REVERSE_LATTICE, ManeuverSearchResult, ManeuverSession, ReverseSearchConfig,
                      search_maneuver)
from .shots import DUBINS_WORDS, _dubins_pieces, dubins_distance, dubins_words

__all__ = ["CellTable", "DUBINS_WORDS", "FootprintChecker", "MANEUVER_STATUSES", "MIN_END_MARGIN", "REVERSE_LATTICE",
           "STATUSES", "ManeuverSearchResult", "ManeuverSession", "ReverseSearchConfig", "SearchConfig", "SearchResult",
           "SearchSession", "arc_poses", "check_spacing", "dubins_distance", "dubins_words", "inflated_body",
           "motion_factor", "search_maneuver", "search_path"]
