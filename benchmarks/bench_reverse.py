"""Reversing search on the parking split: solved share and CPU time against the budget.

    python benchmarks/bench_reverse.py --n 45 --budgets 200,500,1000 --out results/bench_reverse

For each of the first ``--n`` parking scenarios and each budget [ms of CPU time], runs
:func:`nnwarmstart.search.reverse.search_maneuver`, judges a found maneuver with the exact checker, and writes
``bench_reverse.json`` (per budget: solved share, checker-feasible share, median / p95 CPU ms, median cusps;
per family: solved share) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eval.feasibility import check_feasible
from nnwarmstart.footprint import Vehicle
from nnwarmstart.machine import run_record
from nnwarmstart.search.reverse import search_maneuver
from nnwarmstart.scenarios.parking import PARKING_SEED, parking_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=45, help="first N scenarios of the parking split (default 45)")
    ap.add_argument("--budgets", default="200,500,1000", help="comma-separated CPU budgets [ms]")
    ap.add_argument("--out", type=Path, required=True, help="folder for bench_reverse.json")
    args = ap.parse_args()
    budgets = [float(b) for b in args.budgets.split(",")]
    vehicle = Vehicle()
    rows: dict[float, list[dict]] = defaultdict(list)
    for k in tqdm(range(args.n), desc="scenarios"):
        sc = parking_scenario(PARKING_SEED, k)
        for b in budgets:
            r = search_maneuver(sc.grid, sc.start, sc.goal, vehicle, b)
            ok = bool(r.found and check_feasible(r.poses, sc.grid, vehicle, sc.start, sc.goal).ok)
            rows[b].append({"family": sc.category, "found": r.found, "feasible": ok, "cpu_ms": r.time_ms,
                            "cusps": r.cusps if r.found else None})
    out: dict = {"benchmark": "bench_reverse", **run_record(None), "n": args.n, "budgets": {}}
    for b, rs in rows.items():
        fam: dict[str, list[bool]] = defaultdict(list)
        for r in rs:
            fam[r["family"]].append(r["found"])
        cusps = [r["cusps"] for r in rs if r["found"]]
        out["budgets"][str(int(b))] = {
            "solved": float(np.mean([r["found"] for r in rs])), "feasible": float(np.mean([r["feasible"] for r in rs])),
            "cpu_ms_median": float(np.median([r["cpu_ms"] for r in rs])),
            "cpu_ms_p95": float(np.percentile([r["cpu_ms"] for r in rs], 95)),
            "median_cusps": float(np.median(cusps)) if cusps else None,
            "by_family": {f: float(np.mean(v)) for f, v in sorted(fam.items())}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_reverse.json").write_text(json.dumps(out, indent=1))
    for b, v in out["budgets"].items():
        print(f"{b} ms: solved {100 * v['solved']:.1f} %, checker-feasible {100 * v['feasible']:.1f} %, "
              f"CPU median {v['cpu_ms_median']:.0f} ms, p95 {v['cpu_ms_p95']:.0f} ms, median cusps {v['median_cusps']}")


if __name__ == "__main__":
    main()
