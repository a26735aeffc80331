"""Plan time against map size: nothing in a plan may scan the whole map.

Each test-split problem is drawn into a 64 m world map (``frame="world"``, the car at a seeded random
pose, cells of ``--resolution``) and the same map is embedded in a larger free map (``--big`` metres
square, same cells; the 64 m map's own edges are not seen from the window, so the problems are the
same). ``Planner.plan`` runs on both, interleaved, network-only and refined; the medians must agree
within about 2 ms, and the statuses must be equal (the control points agree up to float rounding,
because the two crops' origins are computed from different map origins).

    python benchmarks/bench_map_size.py --n 100 --resolution 0.05 --big 200
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

import numpy as np  # noqa: E402

from nnwarmstart import OccupancyGrid, Planner  # noqa: E402
from nnwarmstart.scenarios import SPLITS  # noqa: E402
from nnwarmstart.scenarios.generator import generate_one  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402


def embedded(grid: OccupancyGrid, size_m: float) -> OccupancyGrid:
    """``grid`` placed in the middle of a free ``size_m`` square map with the same cells and frame."""
    r = grid.resolution
    n = int(round(size_m / r))
    h, w = grid.shape
    i0, j0 = (n - h) // 2, (n - w) // 2
    occ = np.zeros((n, n), dtype=bool)
    occ[i0:i0 + h, j0:j0 + w] = grid.occupied
    return OccupancyGrid(occ, r, (grid.origin[0] - j0 * r, grid.origin[1] - i0 * r))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100, help="test scenarios (default 100)")
    ap.add_argument("--resolution", type=float, default=0.05, help="cell size [m] (default 0.05)")
    ap.add_argument("--big", type=float, default=200.0, help="side of the large map [m] (default 200)")
    ap.add_argument("--json", default=None, help="also write what it prints, the command and the machine to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_map_size", args.json)
    seed, _ = SPLITS["test"]
    planner = Planner.default()
    times: dict[tuple[str, bool], list[float]] = {}
    same, diffs = 0, []
    for k in range(args.n):
        sc = generate_one(seed, k, frame="world", resolution=args.resolution)
        maps = {"64 m": sc.grid, f"{args.big:.0f} m": embedded(sc.grid, args.big)}
        statuses = []
        for refine in (False, True):
            for name, grid in maps.items():
                t0 = time.perf_counter()
                res = planner.plan(grid, sc.start, sc.goal, refine=refine)
                times.setdefault((name, refine), []).append((time.perf_counter() - t0) * 1e3)
                if refine:
                    statuses.append((res.status, res.poses))
        same += statuses[0][0] == statuses[1][0]
        a, b = statuses[0][1], statuses[1][1]
        diffs.append(float(np.abs(a - b).max()) if a.shape == b.shape else float("inf"))
    print(f"{args.n} problems at {args.resolution} m; each planned on the 64 m map and on a {args.big:.0f} m map")
    print("| map | cells | network-only median | refined median | refined p95 |")
    print("|---|---|---|---|---|")
    for name in maps:
        cells = maps[name].shape
        net, ref = np.array(times[(name, False)]), np.array(times[(name, True)])
        print(f"| {name} | {cells[1]} x {cells[0]} | {np.median(net):.2f} ms | {np.median(ref):.2f} ms | "
              f"{np.percentile(ref, 95):.2f} ms |")
    print(f"same refined status on both maps: {same} / {args.n}; poses differ by at most "
          f"{max(diffs):.2e} m (median {np.median(diffs):.1e} m: the crops' origins round differently)")
    rec.finish()


if __name__ == "__main__":
    main()
