"""The world-frame table from the per-scenario rows of four `nnws eval` runs.

Run first, from the repository root:
    nnws eval --n 1000 --methods network,refined,reference --workers 2 --out results/eval
    nnws eval --frame world --resolution R --n 1000 --methods network,refined --workers 2 --out results/eval_world_R
for R = 0.2, 0.1, 0.05; then `python benchmarks/world_frame_table.py`. "Tight" is the problems whose
reference clearance in the window frame is at most 0.2 m; "ok but rejected" counts refined results that
claim `solved` while the exact checker rejects them.
"""
from __future__ import annotations

import argparse
import csv
import statistics

from nnwarmstart.machine import Recorder

RUNS = (("window 0.2 m", "results/eval"), ("world 0.2 m", "results/eval_world_0.2"),
        ("world 0.1 m", "results/eval_world_0.1"), ("world 0.05 m", "results/eval_world_0.05"))
TIGHT_CLEARANCE = 0.2  # [m] reference clearance in the window frame at or below which a problem is "tight"


def rows_of(folder: str) -> list[dict[str, str]]:
    """The per-scenario rows an `nnws eval` run wrote to ``folder``."""
    with open(f"{folder}/per_scenario.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def accuracy(rows: list[dict[str, str]], method: str, subset: set[str] | None = None) -> str:
    """Share of ``method``'s valid rows (within ``subset`` of scenario ids, if given) the checker accepted."""
    rs = [r for r in rows if r["method"] == method and r["status"] != "invalid"
          and (subset is None or r["scenario"] in subset)]
    return f"{100 * sum(r['feasible'] == 'True' for r in rs) / len(rs):.1f} % ({len(rs)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="also write the table, the command and the machine to this JSON file")
    args = ap.parse_args()
    rec = Recorder("world_frame_table", args.json)
    base = rows_of(RUNS[0][1])
    tight = {r["scenario"] for r in base if r["method"] == "reference" and float(r["min_clearance"]) <= TIGHT_CLEARANCE}
    print(f"tight subset: {len(tight)} problems (window-frame reference clearance <= {TIGHT_CLEARANCE} m)")
    print("| frame | network | refined | network, tight | refined, tight | refined median [ms] | network median [ms] "
          "| ok but rejected |")
    print("|---|---|---|---|---|---|---|---|")
    for label, folder in RUNS:
        try:
            rows = rows_of(folder)
        except FileNotFoundError:
            print(f"| {label} | (no run in {folder}) |")
            continue
        cells = [accuracy(rows, m, s) for s in (None, tight) for m in ("network", "refined")]
        cells += [f"{statistics.median(float(r['time_ms']) for r in rows if r['method'] == m):.1f}"
                  for m in ("refined", "network")]
        cells.append(str(sum(r["method"] == "refined" and r["status"] == "solved" and r["feasible"] != "True"
                             for r in rows)))
        print(f"| {label} | " + " | ".join(cells) + " |")
    rec.finish()


if __name__ == "__main__":
    main()
