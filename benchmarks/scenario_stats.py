"""Difficulty of a scenario split per category: goal distance, heading change, curvature, exact clearance.

``python benchmarks/scenario_stats.py [--split test | --data DIR] [--feasible]`` prints a markdown table
(median and 5th-95th percentiles; max |kappa| is the reference's largest curvature, also as a fraction
of kappa_max; clearance is the exact distance between the footprint along the reference and the nearest
occupied cell, capped at 2 m; "path within 0.3 m" is the share of the reference, by arc length, whose
footprint comes within 0.3 m of an obstacle). ``--feasible`` also runs the evaluator's exact judge on
every reference. A mixed split (``--split hard``) is generated with its category mix.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict

import numpy as np
from tqdm import tqdm

from nnwarmstart import Vehicle
from nnwarmstart.scenarios import ALL_CATEGORIES, SPLITS, generate, load_split, split_categories
from nnwarmstart.scenarios.checks import dense_reference, footprint_clearance
from nnwarmstart.machine import Recorder


def _fmt(values: np.ndarray, digits: int = 1) -> str:
    p5, p50, p95 = np.percentile(values, [5, 50, 95])
    return f"{p50:.{digits}f} ({p5:.{digits}f}-{p95:.{digits}f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="test", choices=sorted(SPLITS), help="fixed split to generate (default test)")
    ap.add_argument("--data", help="read scenarios from this dataset directory instead")
    ap.add_argument("--n", type=int, help="only the first N scenarios")
    ap.add_argument("--feasible", action="store_true", help="also judge every reference with eval.feasibility")
    ap.add_argument("--json", default=None, help="also write what it prints, the command and the machine to this JSON file")
    args = ap.parse_args()
    rec = Recorder("scenario_stats", args.json)
    if args.data:
        scenarios = load_split(args.data, limit=args.n)
    else:
        seed, n = SPLITS[args.split]
        scenarios = generate(args.n or n, seed, split_categories(args.split))
    vehicle = Vehicle()
    rows: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    infeasible = 0
    judge = None
    if args.feasible:
        from eval.feasibility import check_feasible as judge
    for s in tqdm(scenarios, desc="measuring", unit="scen"):
        r = rows[s.category]
        g = s.grid
        i, j = np.nonzero(np.asarray(g.occupied))
        along = footprint_clearance(dense_reference(s.reference, 0.05), g.cell_centres(i, j), g.resolution / 2, vehicle)
        r["dist"].append(math.hypot(s.goal.x - s.start.x, s.goal.y - s.start.y))
        r["turn"].append(abs(math.degrees(s.goal.theta - s.start.theta)))
        r["kappa"].append(float(np.abs(s.reference[:, 3]).max()))
        r["clear"].append(float(along.min()))
        r["near"].append(float(np.mean(along <= 0.3)))
        r["kappa0"].append(abs(s.start.kappa))
        if judge is not None and not judge(s.reference, s.grid, vehicle, s.start, s.goal).ok:
            infeasible += 1
    print("| category | n | goal distance [m] | heading change [deg] | max abs kappa [1/m] | max abs kappa / kappa_max "
          "| min clearance [m] | clearance <= 0.3 m | path within 0.3 m |")
    print("|---|---|---|---|---|---|---|---|---|")
    allc = []
    order = [c for c in ALL_CATEGORIES if c in rows] + [c for c in rows if c not in ALL_CATEGORIES]
    for c in order:
        r = rows[c]
        clear = np.array(r["clear"])
        kappa = np.array(r["kappa"])
        allc.extend(clear)
        print(f"| {c} | {len(clear)} | {_fmt(np.array(r['dist']))} | {_fmt(np.array(r['turn']), 0)} | {_fmt(kappa, 3)} | "
              f"{_fmt(kappa / vehicle.kappa_max, 2)} | {_fmt(clear, 2)} | {100 * np.mean(clear <= 0.3):.0f} % | "
              f"{100 * np.median(r['near']):.0f} % |")
    allc = np.array(allc)
    print(f"| all | {len(allc)} | | | | | {_fmt(allc, 2)} | {100 * np.mean(allc <= 0.3):.0f} % | |")
    print(f"\nsmallest clearance {allc.min():.3f} m; |kappa0| up to "
          f"{max(max(r['kappa0']) for r in rows.values()):.3f} 1/m")
    if judge is not None:
        print(f"exact judge: {len(scenarios) - infeasible} of {len(scenarios)} references feasible")
    rec.finish()


if __name__ == "__main__":
    main()
