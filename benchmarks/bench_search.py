"""The fallback search (``nnwarmstart.search``) against OMPL BIT* with the same exact footprint check.

Usage: ``python benchmarks/bench_search.py [--n 200] [--budget-ms 100] [--methods hybrid-astar bitstar]
[--refine] [--json OUT.json]``

Both methods get the same CPU-time budget per problem (``time.thread_time`` for the search;
``time.process_time`` as BIT*'s termination condition, the process being single-threaded), the same
crop of the grid and the same collision test (``FootprintChecker``: the car's rectangle grown by
``SearchConfig.margin`` = 0.03 m, checked every 0.042 m, which keeps whole motions collision-free). BIT* runs on OMPL's Dubins space with
turning radius 1 / kappa_max, stops at its first solution and is seeded (deterministic). Every path a
method returns is judged by the evaluator's exact checker (``eval.check_feasible``).

Reported on the test split (``SPLITS['test']``, the first ``--n`` scenarios) and on hand-made problems
(``tests/search_problems.py``: a wall with one opening 0.2 / 0.15 m wider than the car on each side at
0.2, 0.1 and 0.05 m cells; a 0.05 m world with a 37 deg start heading; a closed room; a room whose
door is narrower than the car; one whose door is wide enough; and 12 variants of the 0.2 m/side wall
with the wall and the opening moved). ``--refine`` also fits each found search
path with ``optimizer.search_seed.search_seed`` and refines it with the default ``Refiner``.
The machine is shared with other jobs: CPU times are less affected by load than wall times, but not
immune (caches, frequency).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from eval import check_feasible  # noqa: E402
from eval.baselines import _interpolate, plan_ompl  # noqa: E402
from nnwarmstart.footprint import Vehicle  # noqa: E402
from nnwarmstart.geometry import Pose, wrap_angle  # noqa: E402
from nnwarmstart.grid import OccupancyGrid  # noqa: E402
from nnwarmstart.scenarios import SPLITS, generate  # noqa: E402
from nnwarmstart.search import FootprintChecker, SearchConfig, search_path  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402
from search_problems import narrow_opening, rotated_world, walled_off  # noqa: E402


def bitstar(grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, budget_ms: float, seed: int = 0,
            margin: float = 0.03) -> tuple[np.ndarray | None, str, float]:
    """OMPL BIT* on a Dubins space with the search's exact rectangle test; (poses or None, status, CPU ms)."""
    from ompl import base as ob, geometric as og, util as ou

    t0 = time.process_time()
    checker = FootprintChecker.around(grid, vehicle, (start, goal), margin)
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(seed + 1)
    space = ob.DubinsStateSpace(vehicle.min_turning_radius)
    bounds = ob.RealVectorBounds(2)
    tab = checker.table
    bounds.setLow(0, tab.origin[0])
    bounds.setHigh(0, tab.origin[0] + tab.width * tab.resolution)
    bounds.setLow(1, tab.origin[1])
    bounds.setHigh(1, tab.origin[1] + tab.height * tab.resolution)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)

    def valid(state: Any) -> bool:
        return bool(space.satisfiesBounds(state)) and not bool(
            checker.collides(np.array([[state.getX(), state.getY(), state.getYaw()]]))[0])

    setup.setStateValidityChecker(valid)
    si = setup.getSpaceInformation()
    si.setStateValidityCheckingResolution(checker.ds / space.getMaximumExtent())
    s, g = si.allocState(), si.allocState()
    for st, p in ((s, start), (g, goal)):
        st.setXY(p.x, p.y)
        st.setYaw(wrap_angle(p.theta))
    setup.setStartAndGoalStates(s, g)
    planner = og.BITstar(si)
    planner.setStopOnSolnImprovement(True)
    setup.setPlanner(planner)
    setup.setup()
    deadline = t0 + budget_ms / 1e3
    ptc = ob.plannerOrTerminationCondition(ob.PlannerTerminationCondition(lambda: time.process_time() >= deadline),
                                           ob.exactSolnPlannerTerminationCondition(setup.getProblemDefinition()))
    status = setup.solve(ptc).asString().lower()
    poses = None
    if status == "exact solution" and setup.haveSolutionPath():
        path = setup.getSolutionPath()
        states = [path.getState(i) for i in range(path.getStateCount())]
        poses = _interpolate(space, si, states, vehicle.kappa_max, 0.1)
    return poses, ("found" if poses is not None else "time_limit"), (time.process_time() - t0) * 1e3


def run_method(name: str, grid: OccupancyGrid, start: Pose, goal: Pose, vehicle: Vehicle, budget_ms: float,
               config: SearchConfig) -> dict:
    extra: dict = {}
    if name == "hybrid-astar":
        r = search_path(grid, start, goal, vehicle, budget_ms, config)
        poses, status, ms, extra = (r.poses if r.found else None), r.status, r.time_ms, {"expansions": r.expansions}
    elif name == "bitstar":
        poses, status, ms = bitstar(grid, start, goal, vehicle, budget_ms, margin=config.margin)
    else:  # the evaluator's baseline: fcl validity on the whole map, uninflated, wall-clock limit
        b = plan_ompl("bitstar-dubins", grid, start, goal, vehicle, time_limit_s=budget_ms / 1e3)
        poses, status, ms = (b.poses if b.exact else None), ("found" if b.exact else b.status), b.time_ms
    out = {"status": status, "ms": ms, **extra}
    if poses is not None:
        f = check_feasible(poses, grid, vehicle, start, goal)
        out.update(feasible=f.ok, length=f.length, max_kappa=float(np.max(np.abs(poses[:, 3]))),
                   mean_abs_kappa=float(np.mean(np.abs(poses[:, 3]))), poses=poses)
    return out


def stats(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {}
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "mean": float(a.mean()),
            "max": float(a.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200, help="test-split scenarios (the first n of SPLITS['test'])")
    ap.add_argument("--budget-ms", type=float, default=100.0, help="CPU-time budget per problem [ms]")
    ap.add_argument("--hand-budgets", type=float, nargs="+", default=[100.0, 300.0, 1000.0],
                    help="budgets [ms] for the hand-made problems")
    ap.add_argument("--methods", nargs="+", default=["hybrid-astar", "bitstar"], choices=["hybrid-astar", "bitstar", "bitstar-fcl"],
                    help="methods to compare (bitstar-fcl: the evaluator's BIT* baseline, python-fcl validity on the "
                         "whole map, no inflation, wall-clock limit, for reference)")
    ap.add_argument("--refine", action="store_true", help="also refine the search's seeds with the default Refiner")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_search", args.json)
    vehicle, config = Vehicle(), SearchConfig()
    seed, _ = SPLITS["test"]
    scenarios = generate(args.n, seed)
    report: dict = {"n": args.n, "budget_ms": args.budget_ms, "split": {}, "hand": {}}
    found_paths = []
    for name in args.methods:
        rows = []
        for k, s in enumerate(scenarios):
            r = run_method(name, s.grid, s.start, s.goal, vehicle, args.budget_ms, config)
            r["category"] = s.category
            rows.append(r)
            if name == "hybrid-astar" and "poses" in r:
                found_paths.append((k, r))
        found = [r for r in rows if r["status"] == "found"]
        summary = {
            "found": len(found) / len(rows),
            "feasible_of_found": float(np.mean([r["feasible"] for r in found])) if found else math.nan,
            "statuses": dict(Counter(r["status"] for r in rows)),
            "time_ms_all": stats([r["ms"] for r in rows]),
            "time_ms_found": stats([r["ms"] for r in found]),
            "mean_length_m": float(np.mean([r["length"] for r in found])) if found else math.nan,
            "mean_abs_kappa": float(np.mean([r["mean_abs_kappa"] for r in found])) if found else math.nan,
            "failed_by_category": dict(Counter(r["category"] for r in rows if r["status"] != "found")),
        }
        if name == "hybrid-astar":
            summary["expansions"] = stats([r["expansions"] for r in rows])
        report["split"][name] = summary
        t_all, t_f = summary["time_ms_all"], summary["time_ms_found"]
        print(f"[split] {name:13s} found {100 * summary['found']:5.1f} %  exact-feasible of found "
              f"{100 * summary['feasible_of_found']:5.1f} %  time all median {t_all['median']:6.1f} p95 {t_all['p95']:6.1f}"
              f"  found median {t_f.get('median', math.nan):6.1f} p95 {t_f.get('p95', math.nan):6.1f} ms"
              f"  mean |kappa| {summary['mean_abs_kappa']:.3f}  failed {summary['failed_by_category']}", flush=True)
    hand = {"wall 0.20 m/side @0.10": narrow_opening(0.2, 0.1), "wall 0.20 m/side @0.05": narrow_opening(0.2, 0.05),
            "wall 0.20 m/side @0.20": narrow_opening(0.2, 0.2), "wall 0.15 m/side @0.10": narrow_opening(0.15, 0.1),
            "world @0.05, 37 deg start": rotated_world(0.05, 37.0), "closed room": walled_off(0.0),
            "room, 1.2 m door": walled_off(1.2), "room, 2.6 m door": walled_off(2.6)}
    for label, (grid, start, goal) in hand.items():
        for budget in args.hand_budgets:
            cells = []
            for name in args.methods:
                r = run_method(name, grid, start, goal, vehicle, budget, config)
                ok = "" if "feasible" not in r else (" ok" if r["feasible"] else " INFEASIBLE")
                cells.append(f"{name} {r['status']}{ok} {r['ms']:.0f} ms")
                report["hand"].setdefault(label, {}).setdefault(name, {})[str(budget)] = {
                    k: v for k, v in r.items() if k != "poses"}
            print(f"[hand] {label:26s} budget {budget:6.0f} ms: " + " | ".join(cells), flush=True)
    variants = [narrow_opening(0.2, 0.1, wall_x=wx, opening_y=oy) for oy in (7.0, 9.0, 11.0, 13.0)
                for wx in (12.0, 14.0, 16.0)]
    for budget in args.hand_budgets:
        for name in args.methods:
            runs = [run_method(name, g, s0, g0, vehicle, budget, config) for g, s0, g0 in variants]
            ok = [r for r in runs if r["status"] == "found"]
            bad = sum(1 for r in ok if not r["feasible"])
            report["hand"].setdefault("12 wall variants", {}).setdefault(name, {})[str(budget)] = {
                "found": len(ok), "infeasible": bad, "time_ms_found": stats([r["ms"] for r in ok])}
            print(f"[hand] 12 wall variants (0.20 m/side @0.10, wall x 12/14/16 m, opening y 7-13 m) budget {budget:6.0f} ms:"
                  f" {name} found {len(ok)}/12 (infeasible {bad}), median time of found "
                  f"{np.median([r['ms'] for r in ok]) if ok else math.nan:.0f} ms", flush=True)
    if args.refine and found_paths:
        from optimizer import Refiner
        from optimizer.search_seed import search_seed

        refiner = Refiner(vehicle)
        solved, feasible, ms = 0, 0, []
        for k, r in found_paths:
            s = scenarios[k]
            from nnwarmstart.search import SearchResult
            res = SearchResult(r["poses"], "found", r["expansions"], r["ms"], True, r["length"])
            seed_path = search_seed(res, s.start, s.goal, n_control=refiner.config.n_control)
            out = refiner.refine(s.grid, s.start, s.goal, seed_path)
            ms.append(out.total_ms)
            if out.solved:
                solved += 1
                feasible += int(check_feasible(out.path, s.grid, vehicle, s.start, s.goal).ok)
        report["refine"] = {"seeds": len(found_paths), "solved": solved, "solved_and_exact_feasible": feasible,
                            "refine_ms": stats(ms)}
        print(f"[refine] search seeds {len(found_paths)}: solved {solved}, solved and exact-feasible {feasible}; "
              f"refine wall ms median {np.median(ms):.1f} p95 {np.percentile(ms, 95):.1f}", flush=True)
    rec.finish(report)


if __name__ == "__main__":
    main()
