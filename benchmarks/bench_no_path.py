"""``no_path`` is a proof: the fallback search never says it on a problem that has a feasible path.

Usage: ``python benchmarks/bench_no_path.py [--splits hard test] [--budget-ms 100] [--search-only]
[--n N] [--workers 2] [--json OUT.json]``

Every generated problem of the fixed splits has a feasible reference path (the generator draws the path
first), so a ``no_path`` on any of them would be a false proof. For every problem of each split (all 600
of ``hard``, all 1,000 of ``test``) this runs the search (:func:`nnwarmstart.search.search_path`, on the
crop of the caller's cells the planner gives it, ``--budget-ms`` of CPU time) and, unless
``--search-only``, the whole planner with the network's seeds replaced by the naive ``phi = 0`` seed
(so that the search stage runs on most problems), and counts the statuses. Exit status 1 if any
``no_path`` occurs. The machine may be shared: CPU-time budgets keep the statuses fair, and ``no_path``
does not depend on time at all (it is decided before the first expansion).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
from collections import Counter
from pathlib import Path

_STATE: dict = {}


def _init(budget_ms: float, planner: bool) -> None:
    import torch

    torch.set_num_threads(1)
    from nnwarmstart.footprint import Vehicle

    _STATE.update(budget=budget_ms, vehicle=Vehicle(), planner=None)
    if planner:
        from nnwarmstart import Planner
        from nnwarmstart.planning.seeds import seed_network

        p = Planner()
        p.network = seed_network(p.network, "naive")
        _STATE["planner"] = p


def _one(job: tuple[str, int]) -> dict:
    from nnwarmstart.errors import PoseError
    from nnwarmstart.planning import PlannerOptions, prepare
    from nnwarmstart.scenarios import CATEGORIES, SPLITS, GeneratedScenario, split_categories
    from nnwarmstart.search import search_path

    split, k = job
    seed, _ = SPLITS[split]
    cats = split_categories(split)
    sc = GeneratedScenario(seed, k, "window", None, None if cats == CATEGORIES else cats).load()
    problem = prepare(sc.grid, sc.start, sc.goal, _STATE["vehicle"], PlannerOptions())
    try:
        status = search_path(problem.crop, problem.start, problem.goal, _STATE["vehicle"], _STATE["budget"]).status
    except PoseError:
        status = "blocked"
    row = {"split": split, "scenario": k, "category": sc.category, "search": status}
    if _STATE["planner"] is not None:
        r = _STATE["planner"].plan(sc.grid, sc.start, sc.goal, budget_ms=_STATE["budget"])
        row.update(plan=r.status, plan_search=r.search_status)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--splits", nargs="+", default=["hard", "test"])
    ap.add_argument("--budget-ms", type=float, default=100.0)
    ap.add_argument("--search-only", action="store_true", help="the search alone, not the naive-seed planner too")
    ap.add_argument("--n", type=int, default=None, help="the first N problems of each split (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    from tqdm import tqdm

    from nnwarmstart.scenarios import SPLITS

    jobs = [(s, k) for s in args.splits for k in range(min(SPLITS[s][1], args.n or SPLITS[s][1]))]
    rows = []
    with multiprocessing.get_context("spawn").Pool(args.workers, _init, (args.budget_ms, not args.search_only)) as pool:
        for row in tqdm(pool.imap_unordered(_one, jobs, chunksize=8), total=len(jobs)):
            rows.append(row)
    summary = {}
    for split in args.splits:
        mine = [r for r in rows if r["split"] == split]
        summary[split] = {"n": len(mine), "search": dict(Counter(r["search"] for r in mine))}
        if not args.search_only:
            summary[split]["planner_naive"] = dict(Counter(r["plan"] for r in mine))
            summary[split]["planner_naive_search"] = dict(Counter(r["plan_search"] for r in mine))
    false = [r for r in rows if r["search"] == "no_path" or r.get("plan_search") == "no_path"]
    summary["no_path_on_feasible_problems"] = len(false)
    print(json.dumps(summary, indent=1))
    if args.json is not None:
        from nnwarmstart.machine import write_json

        write_json(args.json, {"summary": summary, "budget_ms": args.budget_ms, "rows": rows,
                               "output": json.dumps(summary, indent=1) + "\n"}, "bench_no_path")
    return 1 if false else 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
