"""The multi-segment refinement in the planner's reversing stage, on the parking split.

    python benchmarks/bench_segments.py --n 45 --out results/bench_segments

Plans each of the first ``--n`` parking scenarios with the default planner (``check=True``), once with the
reversing stage's refinement and once without it (``--modes``), and writes ``bench_segments.json`` to
``--out``: per mode the accuracy (plans that claim success and pass the exact checker), the reversing plans
(``seed_source == "reverse_search"``), how many of them are ``refined``, the refinement's CPU time (median and
p95 over the plans where it ran, and over the refined ones), false successes (a claimed success the checker
rejects) and the plans' CPU time; per scenario the status, cusps and stage times.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from nnwarmstart import Planner
from nnwarmstart.machine import run_record
from nnwarmstart.planning import reverse as reverse_stage
from nnwarmstart.scenarios.parking import PARKING_SEED, parking_scenario


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "p95": None, "n": 0}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95)), "n": len(values)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=45, help="first N scenarios of the parking split (default 45)")
    ap.add_argument("--modes", default="refine,search", help="comma-separated: refine (the hook), search (without it)")
    ap.add_argument("--out", type=Path, required=True, help="folder for bench_segments.json")
    args = ap.parse_args()
    modes = args.modes.split(",")
    scenarios = [parking_scenario(PARKING_SEED, k) for k in tqdm(range(args.n), desc="scenarios")]
    planner = Planner()
    result: dict[str, object] = {"run": run_record(), "n": args.n}
    min_ms = reverse_stage.MIN_REFINE_MS
    for mode in modes:
        reverse_stage.MIN_REFINE_MS = min_ms if mode == "refine" else math.inf
        rows = []
        for k, sc in enumerate(tqdm(scenarios, desc=mode)):
            r = planner.plan(sc.grid, sc.start, sc.goal, check=True)
            rows.append({"scenario": k, "family": sc.category, "status": r.status, "seed_source": r.seed_source,
                         "ok": bool(r.ok), "feasible": r.feasible, "cusps": r.cusps,
                         "cpu_ms": r.stage_ms.get("total"), "reverse_ms": r.stage_ms.get("reverse"),
                         "refine_reverse_ms": r.stage_ms.get("refine_reverse")})
        rev = [x for x in rows if x["seed_source"] == "reverse_search"]
        ran = [x["refine_reverse_ms"] for x in rev if x["refine_reverse_ms"] is not None]
        done = [x["refine_reverse_ms"] for x in rev if x["status"] == "refined"]
        result[mode] = {
            "accuracy": sum(1 for x in rows if x["ok"]) / len(rows),
            "reversing_plans": len(rev),
            "refined": sum(1 for x in rev if x["status"] == "refined"),
            "refine_cpu_ms_ran": _stats(ran),
            "refine_cpu_ms_refined": _stats(done),
            "false_success": sum(1 for x in rows if x["status"] in ("refined", "search_only") and not x["feasible"]),
            "plan_cpu_ms": _stats([x["cpu_ms"] for x in rows]),
            "rows": rows,
        }
        summary = {key: v for key, v in result[mode].items() if key != "rows"}  # type: ignore[union-attr]
        print(mode, json.dumps(summary))
    reverse_stage.MIN_REFINE_MS = min_ms
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_segments.json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
