"""World-frame overhead of the `refined` method: its median time on world maps over the window frame's.

The same test-split problems in the window frame and drawn into 64 m world maps (``frame="world"``, the
car at a seeded random pose, cells of each ``--resolutions``) are planned as `nnws eval`'s `refined`
method does (input checks and window, the network's first hypothesis, one refinement on the user's cells),
interleaved problem by problem in one process so that machine load hits every frame alike. Prints, per
frame, refined-and-feasible counts (the exact checker on the user's cells), results that claim success but
the checker rejects, wall and CPU-time medians and their ratios to the window frame (the target is at most
1.5 at 0.05 m). Drawing a 0.05 m world map takes about a second, so ``--n 100`` takes a few minutes.

    python benchmarks/bench_world_ratio.py --n 100 --resolutions 0.05,0.1,0.2 --repeats 2
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

import numpy as np  # noqa: E402

from eval.feasibility import check_feasible  # noqa: E402
from eval.methods import user_cells  # noqa: E402
from nnwarmstart import Planner  # noqa: E402
from nnwarmstart.planning import network_seeds, prepare  # noqa: E402
from nnwarmstart.scenarios import SPLITS  # noqa: E402
from nnwarmstart.scenarios.generator import generate_one  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100, help="test scenarios (default 100)")
    ap.add_argument("--resolutions", default="0.05", help="world cell sizes [m], comma-separated (default 0.05)")
    ap.add_argument("--repeats", type=int, default=2, help="timed passes over the scenarios (default 2)")
    ap.add_argument("--json", default=None, help="also write what it prints, the command and the machine to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_world_ratio", args.json)
    seed, _ = SPLITS["test"]
    frames: list[float | None] = [None] + [float(r) for r in args.resolutions.split(",")]
    scenarios = {f: [generate_one(seed, k) if f is None else generate_one(seed, k, frame="world", resolution=f)
                     for k in range(args.n)] for f in frames}
    planner = Planner.default()

    def refined(sc):  # eval.methods' `refined`
        t0, c0 = time.perf_counter(), time.thread_time()
        problem = prepare(sc.grid, sc.start, sc.goal, planner.vehicle, planner.options)
        seed_path = network_seeds(planner.network, problem)[0].path
        res = planner.refiner.refine(problem.crop, problem.start, problem.goal, seed_path)
        path = res.path if res.solved else seed_path
        path.sample()
        return (time.perf_counter() - t0) * 1e3, (time.thread_time() - c0) * 1e3, res.solved, path

    for f in frames:  # warm-up
        refined(scenarios[f][0])
    wall = {f: [] for f in frames}
    cpu = {f: [] for f in frames}
    good = dict.fromkeys(frames, 0)
    rejected = dict.fromkeys(frames, 0)
    for rep in range(args.repeats):
        for k in range(args.n):
            for f in frames:
                sc = scenarios[f][k]
                w, c, solved, path = refined(sc)
                wall[f].append(w)
                cpu[f].append(c)
                if rep == 0:
                    ok = check_feasible(path, user_cells(sc), planner.vehicle, sc.start, sc.goal).ok
                    good[f] += bool(solved and ok)
                    rejected[f] += bool(solved and not ok)
    base_w, base_c = np.median(wall[None]), np.median(cpu[None])
    print(f"{args.n} test problems, {args.repeats} timed passes, interleaved")
    print("| frame | refined & feasible | ok but rejected | wall median | CPU median | wall ratio | CPU ratio |")
    print("|---|---|---|---|---|---|---|")
    for f in frames:
        name = "window, 0.2 m" if f is None else f"world, {f} m"
        print(f"| {name} | {good[f]} / {args.n} | {rejected[f]} | {np.median(wall[f]):.2f} ms | "
              f"{np.median(cpu[f]):.2f} ms | {np.median(wall[f]) / base_w:.2f} | {np.median(cpu[f]) / base_c:.2f} |")
    rec.finish()


if __name__ == "__main__":
    main()
