"""Soak test: many plans in one process, no memory growth, repeatable results.

Plans ``--n`` problems (default 10,000) with one ``Planner`` in one process, cycling through
``--scenarios`` generated test scenarios, and samples the resident set size (``VmRSS``) every
``--every`` plans. Pass criteria: RSS after the warm-up (``--warmup`` plans) grows by at most
``--max-growth-mb`` (20 MB) to the end, and the first 100 plans, planned again at the end, repeat bit
for bit (status, seed source, iterations, poses). The refinement's time limit and the plan's budget
are generous by default (``--time-limit-ms``, ``--budget-ms``), so that solves end on convergence or
the iteration cap, not on a clock. Prints the figures with the machine load; exit status 1 on a failure.

    .venv/bin/python benchmarks/soak.py [--n 10000] [--scenarios 200] [--check] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

from nnwarmstart import Planner  # noqa: E402
from nnwarmstart.scenarios import SPLITS, generate  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402


def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux ``/proc``; peak RSS elsewhere)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


def key(result) -> tuple:
    """What must repeat bit for bit."""
    return (result.status, result.seed_source, result.refine_status, result.iterations, result.poses.tobytes(),
            result.feasible)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10_000, help="plans in total (default 10000)")
    ap.add_argument("--scenarios", type=int, default=200, help="distinct test scenarios cycled through (default 200)")
    ap.add_argument("--warmup", type=int, default=500, help="plans before the RSS baseline (default 500)")
    ap.add_argument("--every", type=int, default=500, help="plans between RSS samples (default 500)")
    ap.add_argument("--max-growth-mb", type=float, default=20.0, help="allowed RSS growth after warm-up (default 20)")
    ap.add_argument("--time-limit-ms", type=float, default=20_000.0, help="refinement time limit (default 20000)")
    ap.add_argument("--budget-ms", type=float, default=100_000.0, help="CPU-time budget per plan (default 100000)")
    ap.add_argument("--check", action="store_true", help="also judge every plan with the exact checker")
    ap.add_argument("--seed", type=int, default=SPLITS["test"][0], help="scenario seed (default: the test split's)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    rec = Recorder("soak", args.json)
    if args.n < max(args.warmup, 100) or args.scenarios < 1 or args.every < 1:
        ap.error("--n must be at least --warmup and 100; --scenarios and --every positive")
    scenarios = generate(args.scenarios, args.seed)
    problems = [(s.grid, s.start, s.goal) for s in scenarios]
    planner = Planner.default()
    t0 = time.perf_counter()
    first: list[tuple] = []
    samples: list[tuple[int, float]] = []
    statuses: dict[str, int] = {}
    baseline = None
    for i in range(args.n):
        r = planner.plan(*problems[i % len(problems)], time_limit_ms=args.time_limit_ms, budget_ms=args.budget_ms,
                         check=args.check)
        statuses[r.status] = statuses.get(r.status, 0) + 1
        if i < 100:
            first.append(key(r))
        done = i + 1
        if done == args.warmup:
            baseline = rss_mb()
            samples.append((done, baseline))
        elif done % args.every == 0 or done == args.n:
            samples.append((done, rss_mb()))
            print(f"{done:>7} plans  {time.perf_counter() - t0:8.1f} s  RSS {samples[-1][1]:7.1f} MB  "
                  f"load {os.getloadavg()[0]:.2f}", flush=True)
    wall = time.perf_counter() - t0
    again = [key(planner.plan(*problems[i % len(problems)], time_limit_ms=args.time_limit_ms, budget_ms=args.budget_ms,
                         check=args.check))
             for i in range(100)]
    repeat = sum(a == b for a, b in zip(first, again))
    growth = samples[-1][1] - baseline
    out = {
        "n": args.n, "scenarios": args.scenarios, "wall_s": wall, "plans_per_s": args.n / wall,
        "rss_after_warmup_mb": baseline, "rss_end_mb": samples[-1][1], "rss_growth_mb": growth,
        "rss_samples": samples, "first_100_repeat": repeat, "statuses": statuses,
        "load": os.getloadavg()[0], "ok": bool(growth <= args.max_growth_mb and repeat == 100),
    }
    for k in ("n", "wall_s", "plans_per_s", "rss_after_warmup_mb", "rss_end_mb", "rss_growth_mb",
              "first_100_repeat", "statuses", "load", "ok"):
        v = out[k]
        print(f"{k:>20}: {v:.2f}" if isinstance(v, float) else f"{k:>20}: {v}")
    rec.finish(out)
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
