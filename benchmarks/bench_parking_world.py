"""Reversing maneuvers as a user meets them: the parking split redrawn into rotated world maps at 0.05 m.

Usage: ``python benchmarks/bench_parking_world.py [--n 45] [--resolution 0.05] [--seed 7] [--out DIR]``

The ``parking`` split's maps are 0.1 m grids in the start's frame. Here each of the first ``--n`` scenarios
is drawn into a 40 m x 40 m world map of ``--resolution`` cells with the car at a random pose (any heading;
:meth:`nnwarmstart.grid.OccupancyGrid.local` resamples it conservatively: a world cell is occupied when
its square overlaps an occupied cell of the scenario, or leaves its map), and planned there by
``Planner.plan`` (the defaults: forward first, the learned reversing seed, then the reversing search) and by
the maneuver network alone (its best-scored maneuver). Both are judged by the exact checker on the world
map. A scenario whose start or goal footprint touches an obstacle after the resampling (tight parking
gaps lose up to a cell of room) is counted ``invalid`` and left out. Writes ``DIR/bench_parking_world.json``
(the results page's benchmark form) and prints a table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

WORLD_M = 40.0


def world_problems(n: int, resolution: float, seed: int):
    """The first ``n`` parking scenarios redrawn into world maps of ``resolution`` [m] cells, the car at a
    random pose of ``seed``: (family, grid, start, goal) each."""
    from nnwarmstart.geometry import Pose
    from nnwarmstart.grid import OccupancyGrid
    from nnwarmstart.scenarios.parking import PARKING_SEED, parking_scenario

    rng = np.random.default_rng(seed)
    size = int(round(WORLD_M / resolution))
    for k in range(n):
        sc = parking_scenario(PARKING_SEED, k)
        car = Pose(WORLD_M / 2 + rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-math.pi, math.pi))
        # the world frame's origin in the scenario's frame: the scenario resampled into the world's axes
        world = sc.grid.local(Pose(0.0, 0.0, 0.0).relative_to(car), size=size, resolution=resolution, rear=0.0)
        grid = OccupancyGrid(world.occupied, resolution, (0.0, -WORLD_M / 2))
        yield sc.category, grid, sc.start.to_world(car), sc.goal.to_world(car)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=45, help="parking scenarios (default 45: 5 of each family)")
    p.add_argument("--resolution", type=float, default=0.05, help="cell size of the world maps [m] (default 0.05)")
    p.add_argument("--seed", type=int, default=7, help="seed of the car's poses in the world maps (default 7)")
    p.add_argument("--out", type=Path, required=True, help="folder for bench_parking_world.json")
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from eval.feasibility import check_feasible
    from nnwarmstart import Planner
    from nnwarmstart.errors import PoseError
    from nnwarmstart.machine import run_record

    planner = Planner()
    net = planner.maneuver_network
    rows = []
    for k, (family, grid, start, goal) in enumerate(world_problems(args.n, args.resolution, args.seed)):
        row = {"scenario": k, "family": family}
        try:
            t0 = time.perf_counter()
            r = planner.plan(grid, start, goal)
            row["planner_ms"] = (time.perf_counter() - t0) * 1e3
        except PoseError as exc:
            row["invalid"] = str(exc)
            rows.append(row)
            continue
        row["planner_cpu_ms"] = r.stage_ms["total"]
        row["status"], row["seed_source"], row["cusps"] = r.status, r.seed_source, r.cusps
        row["planner_ok"] = r.status != "failed" and check_feasible(r.plan, grid, planner.vehicle, start, goal).ok
        row["false_success"] = r.status != "failed" and not row["planner_ok"]
        if net is not None:
            t0 = time.perf_counter()
            proposals = net.propose(grid, start, goal)
            row["network_ms"] = (time.perf_counter() - t0) * 1e3
            row["network_ok"] = bool(proposals) and check_feasible(proposals[0][0], grid, planner.vehicle, start,
                                                                    goal).ok
        rows.append(row)
    valid = [r for r in rows if "invalid" not in r]

    def share(key: str, of: list[dict]) -> float:
        return float(np.mean([r.get(key, False) for r in of])) if of else math.nan

    families = sorted({r["family"] for r in valid})
    summary = {
        "benchmark": "parking_world", "n": len(rows), "valid": len(valid), "resolution": args.resolution,
        "planner_accuracy": share("planner_ok", valid), "network_accuracy": share("network_ok", valid),
        "false_successes": sum(r.get("false_success", False) for r in valid),
        "planner_cpu_ms_median": float(np.median([r["planner_cpu_ms"] for r in valid])) if valid else math.nan,
        "planner_ms_median": float(np.median([r["planner_ms"] for r in valid])) if valid else math.nan,
        "seed_sources": dict(Counter(str(r["seed_source"]) for r in valid)),
        "median_cusps": float(np.median([r["cusps"] for r in valid if r["planner_ok"]])) if valid else math.nan,
        "by_family": {f: {"planner": share("planner_ok", [r for r in valid if r["family"] == f]),
                          "network": share("network_ok", [r for r in valid if r["family"] == f])} for f in families},
        "rows": rows, **run_record(" ".join(["python", "benchmarks/bench_parking_world.py", *(argv or sys.argv[1:])])),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_parking_world.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"{len(valid)} of {len(rows)} valid at {args.resolution} m: planner {100 * summary['planner_accuracy']:.1f} % "
          f"(CPU median {summary['planner_cpu_ms_median']:.1f} ms, median cusps {summary['median_cusps']}), "
          f"network alone {100 * summary['network_accuracy']:.1f} %, false successes {summary['false_successes']}")
    for f, v in summary["by_family"].items():
        print(f"  {f:16s} planner {100 * v['planner']:5.1f} %  network {100 * v['network']:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
