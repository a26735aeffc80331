"""What the fixed ``city`` split holds: size, cell sizes, noise share, goal distances, and how many drawn
problems were dropped because the project's search found no forward path to their goal.

``python benchmarks/city_split_stats.py [--n 1000] [--workers 2] [--json results/city_split_stats.json]``
draws every problem of the split (as ``nnws eval --split city`` does) and prints a markdown table. A
draw is dropped when :func:`nnwarmstart.search.search_path` (budget
:data:`nnwarmstart.scenarios.city_split.SEARCH_BUDGET_MS` of CPU) finds no path; the index then takes
its next draw, so the split keeps its size. "Unplaced" draws are those on which no start or goal could
be placed (a map whose centre holds no street).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
from collections import Counter

import numpy as np
from tqdm import tqdm

from nnwarmstart.machine import Recorder
from nnwarmstart.scenarios import SPLITS
from nnwarmstart.scenarios.city_split import city_problem


def _one(index: int) -> tuple[int, str, float, int, int, float, float]:
    seed = SPLITS["city"][0]
    p = city_problem(seed, index)
    sc = p.scenario
    rel = sc.goal.relative_to(sc.start)
    turn = abs(math.atan2(math.sin(rel.theta), math.cos(rel.theta)))
    return index, sc.category, sc.grid.resolution, p.dropped, p.unplaced, math.hypot(rel.x, rel.y), turn


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=SPLITS["city"][1], help="first N problems (default: the whole split)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--json", default=None, help="also write the figures and the printed text to this JSON file")
    args = ap.parse_args()
    rec = Recorder("city_split_stats", args.json)
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        rows = list(tqdm(pool.imap(_one, range(args.n), chunksize=4), total=args.n, desc="city split"))
    cats = Counter(r[1] for r in rows)
    res = Counter(r[2] for r in rows)
    dropped = sum(r[3] for r in rows)
    unplaced = sum(r[4] for r in rows)
    dist = np.array([r[5] for r in rows])
    turn = np.degrees([r[6] for r in rows])
    print(f"| problems | dropped (no search path) | unplaced draws | clean / noisy | cell sizes [m] |")
    print("|---|---|---|---|---|")
    print(f"| {len(rows)} | {dropped} ({100 * dropped / (len(rows) + dropped):.1f} % of the placed draws) | {unplaced} | "
          f"{cats.get('city', 0)} / {cats.get('city_noisy', 0)} | "
          + ", ".join(f"{r:g}: {c}" for r, c in sorted(res.items())) + " |")
    print(f"\ngoal distance [m]: median {np.median(dist):.1f} (5-95 %: {np.percentile(dist, 5):.1f}-"
          f"{np.percentile(dist, 95):.1f}); heading change [deg]: median {np.median(turn):.0f} "
          f"(95 %: {np.percentile(turn, 95):.0f})")
    rec.finish({"n": len(rows), "dropped": dropped, "unplaced": unplaced, "categories": dict(cats),
                "resolutions": {str(k): v for k, v in sorted(res.items())},
                "goal_distance_median_m": float(np.median(dist)), "turn_median_deg": float(np.median(turn))})


if __name__ == "__main__":
    main()
