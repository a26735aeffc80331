"""The refiner's per-call deadline (``optimizer.build._Deadline``): what it costs and how closely it holds.

Usage: ``python benchmarks/bench_deadline.py [--n 100] [--json OUT.json]``

1. Cost: one invocation of the callback as IPOPT makes it (C++ calling the Python ``eval_buffer``),
   timed 20,000 times, times the invocations per call on the network seeds of the first ``--n`` test
   scenarios (IPOPT calls it once per iteration, plus once for the starting point). A paired A/B of
   two refiners (with and without the callback) is not precise enough for this: two identical
   refiners already differ by about 1 ms per call here (memory layout, caches).
2. Precision: naive ``phi = 0`` seeds (many iterations, often no convergence) with limits of 5, 10, 20 and
   40 ms: how far past the limit the call returns (CPU time of the whole call minus the limit), and
   how that splits into the iteration running when the limit passes and the work after the solve
   (IPOPT's finish and the exact verification).
3. What the deadline replaces: the time to build one more IPOPT instance (one per distinct limit before).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from nnwarmstart.bspline import tree_path
from nnwarmstart.network import PlannerNet
from nnwarmstart.scenarios import SPLITS, generate
from optimizer import Refiner
from optimizer.build import _Deadline
from nnwarmstart.machine import Recorder


def callback_us(refiner: Refiner, n: int = 20000) -> float:
    """CPU time [us] of one deadline check as IPOPT makes it: a buffer call into the Python callback."""
    cb = _Deadline(refiner.n_w, refiner._lbg.size, refiner.n_params + refiner.field_shape[0] * refiner.field_shape[1],
                   time.thread_time)
    cb.deadline = math.inf
    buf, evaluate = cb.buffer()
    inputs = [np.zeros(cb.nnz_in(i)) for i in range(cb.n_in())]
    for i, a in enumerate(inputs):
        buf.set_arg(i, memoryview(a))
    out = np.zeros(1)
    buf.set_res(0, memoryview(out))
    for _ in range(1000):
        evaluate()
    t = time.thread_time()
    for _ in range(n):
        evaluate()
    return (time.thread_time() - t) / n * 1e6


def cpu_ms(fn) -> tuple[float, object]:  # noqa: ANN001
    t = time.thread_time()
    out = fn()
    return (time.thread_time() - t) * 1e3, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100, help="test scenarios (default 100)")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_deadline", args.json)
    import torch

    torch.set_num_threads(1)
    seed, _ = SPLITS["test"]
    scenarios = generate(args.n, seed)
    net = PlannerNet.default()
    seeds = [net.plan_local(s.grid, s.goal, s.start.kappa) for s in scenarios]
    refiner = Refiner()
    calls, per_call = [], []
    for s, sd in zip(scenarios, seeds):
        ms, r = cpu_ms(lambda: refiner.refine(s.grid, s.start, s.goal, sd))
        calls.append(r.iterations + 1)
        per_call.append(ms)
    us = callback_us(refiner)
    report = {"overhead": {"callback_us": us, "callbacks_per_call_mean": float(np.mean(calls)),
                           "overhead_per_call_ms": us * float(np.mean(calls)) / 1e3,
                           "refine_cpu_ms_median": float(np.median(per_call))}}
    print(f"[overhead] one deadline check {us:.1f} us; {np.mean(calls):.1f} checks per call on {len(calls)} network seeds: "
          f"{us * np.mean(calls) / 1e3:.3f} ms per call (the refinement itself: median {np.median(per_call):.1f} ms CPU)")
    naive = [tree_path(s.start, s.goal, np.zeros(14), depth=3) for s in scenarios]
    report["precision"] = {}
    fired: list[float] = []
    check = _Deadline.eval_buffer

    def recording(self, arg, res):  # noqa: ANN001, ANN202
        out = check(self, arg, res)
        if res[0].cast("d")[0]:
            fired.append(self.clock() - self.deadline)
        return out

    _Deadline.eval_buffer = recording  # note when the deadline fires, to split the overshoot
    try:
        for limit in (5.0, 10.0, 20.0, 40.0):
            over, late = [], []
            for s, sd in zip(scenarios, naive):
                fired.clear()
                ms, r = cpu_ms(lambda: refiner.refine(s.grid, s.start, s.goal, sd, time_limit_ms=limit))
                if r.status == "time_limit" and fired:
                    over.append(ms - limit)
                    late.append(fired[-1] * 1e3)
            o, f = (np.array(v) if v else np.array([np.nan]) for v in (over, late))
            report["precision"][str(limit)] = {
                "time_limited": len(over), "overshoot_median_ms": float(np.median(o)),
                "overshoot_p95_ms": float(np.percentile(o, 95)), "overshoot_max_ms": float(o.max()),
                "iteration_past_limit_median_ms": float(np.median(f)), "after_stop_median_ms": float(np.median(o - f))}
            print(f"[precision] limit {limit:4.0f} ms: {len(over)}/{len(naive)} calls cut by the deadline; they returned "
                  f"{np.median(o):.2f} ms (median), {np.percentile(o, 95):.2f} ms (p95), {o.max():.2f} ms (max) past it: "
                  f"the iteration running at the limit {np.median(f):.2f} ms, then IPOPT's finish and the "
                  f"verification {np.median(o - f):.2f} ms (medians)")
    finally:
        _Deadline.eval_buffer = check
    builds = []
    for _ in range(5):
        ms, _ = cpu_ms(refiner._new_solver)
        builds.append(ms)
    report["instance_build_ms_median"] = float(np.median(builds))
    print(f"[build] one more IPOPT instance: {np.median(builds):.1f} ms (median of 5)")
    rec.finish(report)


if __name__ == "__main__":
    main()
