"""Several sets of weights judged network-only on the same city problems, drawn once.

``python benchmarks/city_same_problems.py --n 300 --cache runs/city300 --weights bundled runs/x/best.pt
--outs results/city_bundled results/city_x`` draws the first ``--n`` problems of the fixed ``city`` split
(:func:`nnwarmstart.scenarios.city_split.city_problem`, seed 8008) once into ``--cache`` (one pickle per
problem; a rerun reuses them), then runs and judges ``--methods`` for each of ``--weights`` (``bundled``:
the bundled weights) exactly as ``nnws eval --split city`` does (``eval.run``: each problem planned and
judged by the exact checker on its own map) and writes ``summary.json``, ``per_scenario.csv`` and
``table.md`` into the matching ``--outs`` folder. Drawing a problem runs the admitting search (up to 2,000
expansions) and drops draws it cannot solve; drawing once saves those searches for every further set of
weights.
"""

from __future__ import annotations

import argparse
import pickle
import time
from pathlib import Path

from eval.run import _init_worker, _run_one, category_table, markdown_table, summarize_rows, write_results
from nnwarmstart.errors import InputError
from nnwarmstart.machine import run_record
from nnwarmstart.scenarios import SPLITS, Scenario
from nnwarmstart.scenarios.city_split import city_problem

_SEED = SPLITS["city"][0]


def cached_problems(n: int, cache: Path) -> list[Scenario]:
    """The first ``n`` problems of the city split, drawn once into ``cache`` and read back from it."""
    cache.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    problems = []
    for k in range(n):
        path = cache / f"{k:05d}.pkl"
        if not path.is_file():
            path.write_bytes(pickle.dumps(city_problem(_SEED, k).scenario))
        problems.append(pickle.loads(path.read_bytes()))
        if k % 25 == 0:
            print(f"problem {k} ready, {time.perf_counter() - t0:.0f} s", flush=True)
    return problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--cache", type=Path, required=True, help="folder of the drawn problems")
    ap.add_argument("--weights", nargs="*", default=[], help="checkpoints; 'bundled' = the bundled weights")
    ap.add_argument("--outs", nargs="*", default=[], help="one results folder per --weights")
    ap.add_argument("--methods", default="network,network-any")
    args = ap.parse_args()
    if len(args.weights) != len(args.outs):
        raise InputError(f"{len(args.weights)} --weights but {len(args.outs)} --outs")
    names = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    problems = cached_problems(args.n, args.cache)
    for weights, out in zip(args.weights, args.outs):
        _init_worker(names, None if weights == "bundled" else weights, 1)
        rows = [row for k, scenario in enumerate(problems) for row in _run_one((k, scenario))]
        summary = summarize_rows(rows, names)
        meta = {"split": "city", "n": args.n, "methods": list(names), "frame": "own", "weights": weights,
                "workers": 1, "problems": f"city_problem({_SEED}, k) for k < {args.n}, drawn once",
                **run_record(None)}
        write_results(out, rows, summary, meta)
        print(weights)
        print(markdown_table(summary))
        print(category_table(summary), flush=True)


if __name__ == "__main__":
    main()
