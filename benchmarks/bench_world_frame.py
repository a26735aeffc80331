"""The test split's problems on world maps (issue 10): the car at a seeded random pose in a square map whose
cells are aligned with the world, at 0.2, 0.1 or 0.05 m, judged by the exact checker on that map.

How the world map is drawn (a stand-in until the generator draws world-frame splits): the scenario's
window (128 x 128 cells of 0.2 m, in the start's frame) is placed at the random start pose, and a world
cell is occupied when its *centre* falls in an occupied window cell or outside the window (beyond the
window the window frame counts everything as off the map). Centre sampling is neither conservative nor
inflating: a window cell's square is reproduced to within half a world cell on every side, so obstacles
move by at most 0.035 m at 0.05 m and 0.14 m at 0.2 m, either way, and the reference path need not stay
feasible; the ``reference`` row says how often it does. The window-frame rows of the same problems are
the baseline. ``--map-size 200`` embeds the same problems in a 200 m map to show that the plan time does
not depend on the map's size.

    python benchmarks/bench_world_frame.py --n 300 --resolution 0.05 [--map-size 64] [--methods network,refined,reference]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

import numpy as np  # noqa: E402

from eval.methods import build_methods  # noqa: E402
from eval.run import judge, markdown_table, summarize_rows  # noqa: E402
from nnwarmstart import OccupancyGrid, Pose  # noqa: E402
from nnwarmstart.footprint import Vehicle  # noqa: E402
from nnwarmstart.geometry import to_world  # noqa: E402
from nnwarmstart.scenarios import SPLITS, Scenario, generate  # noqa: E402


def world_scenario(scenario: Scenario, resolution: float, size_m: float, rng: np.random.Generator) -> Scenario:
    """``scenario`` (window frame) on a ``size_m`` square world map of ``resolution`` cells, car at a random pose."""
    frame = Pose(size_m / 2 + rng.uniform(-2.0, 2.0), size_m / 2 + rng.uniform(-2.0, 2.0), rng.uniform(-math.pi, math.pi))
    n = int(round(size_m / resolution))
    win = scenario.grid
    centres = (np.arange(n) + 0.5) * resolution
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    dx, dy = centres[None, :] - frame.x, centres[:, None] - frame.y
    lx = (c * dx + s * dy - win.origin[0]) / win.resolution
    ly = (-s * dx + c * dy - win.origin[1]) / win.resolution
    j, i = np.floor(lx).astype(np.int64), np.floor(ly).astype(np.int64)
    inside = (i >= 0) & (i < win.height) & (j >= 0) & (j < win.width)
    occ = np.ones((n, n), dtype=bool)
    occ[inside] = win.occupied[i[inside], j[inside]]
    grid = OccupancyGrid(occ, resolution, (0.0, 0.0))
    start = Pose(frame.x, frame.y, frame.theta, scenario.start.kappa)
    goal = scenario.goal.to_world(frame)
    ref = None
    if scenario.reference is not None:
        ref = np.array(scenario.reference, copy=True)
        ref[:, :3] = to_world(ref[:, :3], frame)
    return Scenario(grid, start, goal, ref, scenario.category)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=300, help="test scenarios (default 300)")
    ap.add_argument("--resolution", type=float, default=0.05, help="world cell size [m] (default 0.05)")
    ap.add_argument("--map-size", default="64", help="side of the square world map [m] (default 64); with "
                    "--time-only a comma-separated list, e.g. 64,200: the same poses in each, timed in turn")
    ap.add_argument("--methods", default="network,refined,reference", help="eval methods (default network,refined,reference)")
    ap.add_argument("--window", action="store_true", help="also run the window-frame problems (the baseline)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random start poses (default 0)")
    ap.add_argument("--time-only", action="store_true",
                    help="only time the methods (no judging): for the map-size comparison")
    ap.add_argument("--json", default=None, help="also write the summary to this JSON file")
    args = ap.parse_args()
    names = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    sizes = [float(v) for v in str(args.map_size).split(",")]
    if len(sizes) > 1 and not args.time_only:
        ap.error("several --map-size values need --time-only")
    vehicle = Vehicle()
    methods = build_methods(names, vehicle=vehicle)
    scenarios = generate(args.n, SPLITS["test"][0])
    rng = np.random.default_rng(args.seed)
    labels = [f"world{m:.0f}" if len(sizes) > 1 else "world" for m in sizes]
    frames = {label: [] for label in (["window"] if args.window else []) + labels}
    first = True
    for k, sc in enumerate(scenarios):
        state = rng.bit_generator.state
        problems = [("window", sc)]
        for label, size in zip(labels, sizes):
            rng.bit_generator.state = state  # the same pose relative to each map's centre
            problems.append((label, world_scenario(sc, args.resolution, size, rng)))
        for label, problem in problems:
            if label not in frames:
                continue
            if first:  # warm up torch and the solver outside the timings
                for m in methods.values():
                    m(problem, k)
                first = False
            for name, method in methods.items():
                got = method(problem, k)
                if args.time_only:
                    frames[label].append({"method": name, "time_ms": got.time_ms, "status": got.status})
                else:
                    frames[label].append(judge(problem, k, name, got, vehicle))
    load = os.getloadavg()[0]
    out = {"n": args.n, "resolution": args.resolution, "map_size": sizes, "load_1min": load}
    if args.time_only:
        for label, rows in frames.items():
            for name in names:
                t = np.array([r["time_ms"] for r in rows if r["method"] == name])
                out[f"{label}_{name}_ms"] = {"median": float(np.median(t)), "p95": float(np.percentile(t, 95))}
                print(f"{label} ({args.map_size} m maps), {args.resolution} m cells, {name}: "
                      f"median {np.median(t):.2f} ms, p95 {np.percentile(t, 95):.2f} ms (n = {t.size})")
        frames = {}
    for label, rows in frames.items():
        summary = summarize_rows(rows, names)
        out[label] = summary
        print(f"== {label} frame" + ("" if label == "window" else f", {args.resolution} m cells, {sizes[0]:.0f} m map"))
        print(markdown_table(summary))
        bad = sum(1 for r in rows if r["method"] == "refined" and r["status"] == "solved" and not r["feasible"])
        print(f"refined results that say solved but fail the exact checker: {bad}")
    print(f"load average (1 min) at the end: {load:.2f} on {os.cpu_count()} cores")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1, default=float)


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"{time.perf_counter() - t0:.0f} s")
