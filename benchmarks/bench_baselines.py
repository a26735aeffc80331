"""Time the feasibility checker on generated reference paths and run the OMPL baselines on generated scenarios.

Usage: ``.venv/bin/python benchmarks/bench_baselines.py [--references 200] [--scenarios 50] [--seed 0]
[--methods bitstar-dubins rrtstar-dubins rrtconnect-dubins] [--json OUT.json]``

Every generated reference must pass the checker (a failure is a bug in the generator or the checker and
is printed with its reasons). The checker is also timed on B-spline paths (the ``phi = 0`` tree seed of
each scenario, judged whatever the verdict), the input the network and the optimizer produce.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from tqdm import tqdm

from eval import check_feasible
from eval.baselines import BASELINES, plan_ompl
from eval.collision import CollisionWorld, world_for
from eval.metrics import max_abs_kappa, summarize
from nnwarmstart.bspline import n_outputs, tree_path
from nnwarmstart.footprint import Vehicle
from nnwarmstart.scenarios import generate
from nnwarmstart.machine import Recorder


def bench_checker(n: int, seed: int, vehicle: Vehicle) -> dict:
    scenarios = generate(n, seed)
    for s in scenarios:
        world_for(s.grid)  # build (and cache) every fcl world first: its cost is timed separately below
    ref_ms, spline_ms, failures = [], [], []
    for k, s in enumerate(tqdm(scenarios, desc="checker", leave=False)):
        t = time.perf_counter()
        f = check_feasible(s.reference, s.grid, vehicle, s.start, s.goal)
        ref_ms.append((time.perf_counter() - t) * 1e3)
        if not f.ok:
            failures.append({"index": k, "category": s.category, "reasons": list(f.reasons)})
        path = tree_path(s.start, s.goal, np.zeros(n_outputs(3)))
        t = time.perf_counter()
        check_feasible(path, s.grid, vehicle, s.start, s.goal)
        spline_ms.append((time.perf_counter() - t) * 1e3)
    build_ms = []
    for s in scenarios[: min(n, 50)]:
        t = time.perf_counter()
        CollisionWorld(s.grid)
        build_ms.append((time.perf_counter() - t) * 1e3)
    stats = lambda a: {"mean": float(np.mean(a)), "median": float(np.median(a)), "p95": float(np.percentile(a, 95))}
    return {"n": n, "reference_ms": stats(ref_ms), "spline_ms": stats(spline_ms), "world_build_ms": stats(build_ms),
            "reference_failures": failures}


def bench_baselines(n: int, seed: int, methods: list[str], vehicle: Vehicle) -> dict:
    scenarios = generate(n, seed)
    out = {}
    for name in methods:
        ok, times, kappa, cats, status = [], [], [], [], {}
        for k, s in enumerate(tqdm(scenarios, desc=name, leave=False)):
            r = plan_ompl(name, s.grid, s.start, s.goal, vehicle, seed=k)
            f = check_feasible(r.poses, s.grid, vehicle, s.start, s.goal) if r.poses is not None else None
            ok.append(bool(f is not None and f.ok))
            times.append(r.time_ms)
            kappa.append(max_abs_kappa(r.poses) if r.poses is not None else None)
            cats.append(s.category)
            key = r.status if f is None or f.ok or r.status != "exact solution" else "exact but judged infeasible"
            status[key] = status.get(key, 0) + 1
        out[name] = summarize(ok, times, kappa, cats) | {"status": status}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--references", type=int, default=200, help="generated references to judge and time")
    ap.add_argument("--scenarios", type=int, default=50, help="generated scenarios per baseline")
    ap.add_argument("--seed", type=int, default=0, help="generator seed")
    ap.add_argument("--methods", nargs="+", default=list(BASELINES), choices=list(BASELINES))
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    rec = Recorder("bench_baselines", args.json)
    vehicle = Vehicle()
    result = {"load_average": os.getloadavg()}
    if args.references:
        c = bench_checker(args.references, args.seed, vehicle)
        result["checker"] = c
        print(f"checker on {c['n']} references: {c['reference_ms']['mean']:.2f} ms mean, "
              f"{c['reference_ms']['median']:.2f} median, {c['reference_ms']['p95']:.2f} p95; "
              f"on the phi = 0 splines: {c['spline_ms']['mean']:.2f} ms mean, {c['spline_ms']['median']:.2f} median, "
              f"{c['spline_ms']['p95']:.2f} p95; fcl world build {c['world_build_ms']['mean']:.2f} ms mean")
        print(f"references judged infeasible: {len(c['reference_failures'])}")
        for fail in c["reference_failures"]:
            print(f"  #{fail['index']} ({fail['category']}): {'; '.join(fail['reasons'])}")
    if args.scenarios:
        b = bench_baselines(args.scenarios, args.seed, args.methods, vehicle)
        result["baselines"] = b
        print("\n| baseline | n | accuracy | time mean +- std [ms] | median | p95 | mean max kappa | OMPL status |")
        print("|---|---|---|---|---|---|---|---|")
        for name, s in b.items():
            t = s["time_ms"]
            st = ", ".join(f"{k}: {v}" for k, v in sorted(s["status"].items()))
            print(f"| {name} | {s['n']} | {100 * s['accuracy']:.1f} % | {t['mean']:.1f} +- {t['std']:.1f} | "
                  f"{t['median']:.1f} | {t['p95']:.1f} | {s['mean_max_kappa']:.3f} | {st} |")
    print(f"\nload average at the end: {os.getloadavg()}")
    rec.finish(result)


if __name__ == "__main__":
    main()
