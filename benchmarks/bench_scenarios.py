"""Scenario generation speed, single process: ``python benchmarks/bench_scenarios.py [--n 600]``."""

from __future__ import annotations

import argparse
import os
import time

from nnwarmstart.scenarios import CATEGORIES, generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=600, help="scenarios to generate (default 600)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    generate(len(CATEGORIES), args.seed + 1)  # warm up imports and caches
    t0 = time.perf_counter()
    generate(args.n, args.seed)
    dt = time.perf_counter() - t0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.n} scenarios in {dt:.2f} s: {args.n / dt:.1f} scenarios/s on one core "
          f"({1e3 * dt / args.n:.2f} ms each; load average {load:.2f})")


if __name__ == "__main__":
    main()
