"""``nnws eval --split city`` with checkpoints, and the split's drop count, in one pass.

``python benchmarks/city_eval.py --out results/eval_city [--n 1000] [--methods ...] [--workers 2] [--weights W]``
draws each problem of the fixed ``city`` split (:mod:`nnwarmstart.scenarios.city_split`), runs and
judges every method on it exactly as ``nnws eval`` does (``eval.run``: each problem planned and judged
by the exact checker on its own map), appends the rows to ``rows.jsonl`` in ``--out`` as they come
(a rerun resumes after the last finished problem) and at the end writes the same ``summary.json``,
``per_scenario.csv`` and ``table.md`` as ``nnws eval``, plus ``split.json``: per problem its cell size,
category, and how many of its draws were dropped (no forward path by the search) or could not be
placed. The figures equal those of ``nnws eval --split city`` (same problems, same methods, same judge);
this script only adds the checkpoints and the drop count, for long runs on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from eval.run import _init_worker, _run_one, markdown_table, category_table, summarize_rows, write_results
from nnwarmstart.machine import run_record
from nnwarmstart.scenarios import SPLITS
from nnwarmstart.scenarios.city_split import city_problem

_SEED = SPLITS["city"][0]


def _job(index: int) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    p = city_problem(_SEED, index)
    info = {"index": index, "category": p.scenario.category, "resolution": p.scenario.grid.resolution,
            "draw": p.draw, "dropped": p.dropped, "unplaced": p.unplaced}
    return info, _run_one((index, p.scenario))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--n", type=int, default=SPLITS["city"][1])
    ap.add_argument("--methods", default="network,network-any,refined,planner")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--weights", default=None)
    args = ap.parse_args()
    names = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "rows.jsonl"
    done: dict[int, tuple[dict, list]] = {}
    if log.is_file():
        for line in log.read_text().splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            done[rec["info"]["index"]] = (rec["info"], rec["rows"])
    todo = [k for k in range(args.n) if k not in done]
    t0 = time.perf_counter()
    ctx = multiprocessing.get_context("spawn")
    with open(log, "a") as fh, ctx.Pool(args.workers, initializer=_init_worker, initargs=(names, args.weights, 1)) as pool:
        for info, rows in tqdm(pool.imap_unordered(_job, todo, chunksize=1), total=len(todo), desc="city eval"):
            done[info["index"]] = (info, rows)
            fh.write(json.dumps({"info": info, "rows": rows}, default=float) + "\n")
            fh.flush()
    infos = [done[k][0] for k in range(args.n)]
    rows = [r for k in range(args.n) for r in done[k][1]]
    summary = summarize_rows(rows, names)
    dropped = sum(i["dropped"] for i in infos)
    meta = {"split": "city", "n": args.n, "methods": list(names), "frame": "own", "weights": args.weights or "bundled",
            "workers": args.workers, "wall_s_this_run": time.perf_counter() - t0, "dropped": dropped,
            **run_record(None)}
    write_results(args.out, rows, summary, meta)
    res: dict[str, int] = {}
    for i in infos:
        res[str(i["resolution"])] = res.get(str(i["resolution"]), 0) + 1
    stats = {"n": args.n, "dropped": dropped, "unplaced": sum(i["unplaced"] for i in infos),
             "noisy": sum(i["category"] == "city_noisy" for i in infos), "resolutions": res, "problems": infos}
    (args.out / "split.json").write_text(json.dumps(stats, indent=1))
    print(markdown_table(summary))
    print()
    print(category_table(summary))
    print(f"\n{args.n} problems; {dropped} drawn problems dropped (no search path), "
          f"{stats['unplaced']} draws unplaced; noisy {stats['noisy']}; cell sizes {res}")


if __name__ == "__main__":
    main()
