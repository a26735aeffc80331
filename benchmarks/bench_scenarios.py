"""Scenario generation speed, single process: ``python benchmarks/bench_scenarios.py [--n 600] [--split hard]
[--per-category]``.

Default: the six original categories, evenly. ``--split NAME`` uses that split's category mix;
``--categories a,b`` names them; ``--per-category`` also times each category on its own.
"""

from __future__ import annotations

import argparse
import os
import time

from nnwarmstart.scenarios import CATEGORIES, generate, split_categories
from nnwarmstart.scenarios.generator import _check_categories
from nnwarmstart.machine import Recorder


def _rate(n: int, seed: int, cats: tuple[str, ...]) -> float:
    t0 = time.perf_counter()
    generate(n, seed, cats)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=600, help="scenarios to generate (default 600)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", default=None, help="use this fixed split's category mix (e.g. hard, train-mix)")
    ap.add_argument("--categories", default=None, help="comma-separated categories (default: the six originals)")
    ap.add_argument("--per-category", action="store_true", help="also time each category alone (n / 4 each)")
    ap.add_argument("--json", default=None, help="also write what it prints, the command and the machine to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_scenarios", args.json)
    if args.split:
        cats = split_categories(args.split)
    elif args.categories:
        cats = _check_categories([c.strip() for c in args.categories.split(",") if c.strip()])
    else:
        cats = CATEGORIES
    generate(len(set(cats)), args.seed + 1, tuple(dict.fromkeys(cats)))  # warm up imports and caches
    t0 = time.perf_counter()
    generate(args.n, args.seed, cats)
    dt = time.perf_counter() - t0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.n} scenarios in {dt:.2f} s: {args.n / dt:.1f} scenarios/s on one core "
          f"({1e3 * dt / args.n:.2f} ms each; load average {load:.2f})")
    if args.per_category:
        for c in dict.fromkeys(cats):
            print(f"  {c}: {_rate(max(args.n // 4, 1), args.seed, (c,)):.1f} scenarios/s")
    rec.finish()


if __name__ == "__main__":
    main()
