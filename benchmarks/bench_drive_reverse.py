"""Closed-loop driving with reversing (``DriveConfig(reverse="auto")``): parking problems and a dead-end street.

Parking
    ``--per-family`` problems (default 2) of each of the nine families of the parking split
    (``nnwarmstart.scenarios.parking.parking_scenario``: seed ``PARKING_SEED``, scenarios 0..9k-1, each one
    solvable by the reversing search), each driven from its start to its goal by the loop
    (``nnwarmstart.drive.drive``) with ``reverse="auto"``, and once with ``reverse="never"`` (which must
    not arrive where the goal needs a cusp; ``refused`` where no forward route reaches the goal).
Dead-end street (``--street N``)
    N maps of a street 7-8 m wide and 60 m long, closed at its end: the car enters it and the goal, 40-45 m
    in, faces the way out in the other lane. No forward route turns there, so the loop takes the plain
    route, drives forward along it and turns with a maneuver the planner finds when the goal is in reach.
    The first map is written as ``dead_end.npy`` (0.1 m cells, origin 0,0) into ``--out``, with the start
    and goal in ``dead_end.json``, for ``nnws drive --reverse auto``.

Each drive is judged by ``DriveResult.summary``: completion (within 1 m and 0.3 rad, stopped, the plan
driven to its end), collisions of the driven footprints by the exact checker (python-fcl boxes, poses
0.05 m apart), minimum clearance, lateral tracking error, cusps driven, distance in reverse, planner calls
and their CPU time (``Planner.plan``'s budget: 100 ms forward, 300 ms with the reversing stage).

    python benchmarks/bench_drive_reverse.py --per-family 2 --street 3 --out results/drive_reverse

Prints the machine and writes ``bench_drive_reverse.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from bench_drive import machine  # noqa: E402
from nnwarmstart import OccupancyGrid, Planner, Pose  # noqa: E402
from nnwarmstart.drive import DriveConfig, drive  # noqa: E402
from nnwarmstart.errors import InputError  # noqa: E402
from nnwarmstart.machine import write_json  # noqa: E402
from nnwarmstart.scenarios.parking import PARKING_FAMILIES, PARKING_SEED, parking_scenario  # noqa: E402


def dead_end_street(rng: np.random.Generator, resolution: float = 0.1) -> tuple[OccupancyGrid, Pose, Pose]:
    """A 70 m x 20 m map with a street 7-8 m wide along x, closed 60 m in; the start at its mouth in the
    right lane heading in, the goal 40-45 m in, in the other lane, facing out."""
    width = rng.uniform(7.0, 8.0)
    nx, ny = int(round(70.0 / resolution)), int(round(20.0 / resolution))
    cx = (np.arange(nx) + 0.5) * resolution
    cy = (np.arange(ny) + 0.5) * resolution
    xx, yy = np.meshgrid(cx, cy)
    y0 = 10.0 - width / 2
    free = (yy > y0) & (yy < y0 + width) & (xx < 60.0)
    grid = OccupancyGrid(~free, resolution, (0.0, 0.0))
    start = Pose(3.0, y0 + 0.25 * width, 0.0)
    goal = Pose(float(rng.uniform(40.0, 45.0)), y0 + 0.75 * width, math.pi)
    return grid, start, goal


def judge(planner: Planner, grid: OccupancyGrid, start: Pose, goal: Pose, reverse: str) -> dict:
    """One drive and its summary (plus the CPU time of each plan)."""
    r = drive(planner, grid, start, goal, DriveConfig(reverse=reverse))
    s = r.summary(grid, planner.vehicle)
    s["plan_ms"] = [e.cpu_ms for e in r.events]
    return s


def aggregate(rows: list[dict]) -> dict:
    """Totals over drives."""
    if not rows:
        return {}
    ms = np.concatenate([r["plan_ms"] for r in rows if r["plan_ms"]] or [np.zeros(1)])
    return {
        "drives": len(rows),
        "reached": int(sum(r["reached"] for r in rows)),
        "collisions": int(sum(r["collisions"] for r in rows)),
        "drives_with_collisions": int(sum(r["collisions"] > 0 for r in rows)),
        "min_clearance_m": float(min(r["min_clearance_m"] for r in rows)),
        "lateral_error_mean_m": float(np.nanmean([r["lateral_error_mean_m"] for r in rows])),
        "lateral_error_max_m": float(np.nanmax([r["lateral_error_max_m"] for r in rows])),
        "cusps": int(sum(r["cusps"] for r in rows)),
        "reverse_m": float(sum(r["reverse_m"] for r in rows)),
        "plans": int(ms.size), "plan_ms_p50": float(np.percentile(ms, 50)),
        "plan_ms_p99": float(np.percentile(ms, 99)), "plan_ms_max": float(ms.max()),
        "goal_error_max_m": float(max(r["goal_error_m"] for r in rows if r["reached"]) if any(r["reached"] for r in rows)
                                  else math.nan),
        "sim_s": float(sum(r["sim_s"] for r in rows)), "cpu_s": float(sum(r["cpu_s"] for r in rows)),
    }


def line(k: int, name: str, s: dict) -> str:
    return (f"{k:3d} {name:24s} {'reached' if s['reached'] else s['reason']:10s} coll {s['collisions']}  "
            f"clear {s['min_clearance_m']:.3f}  lat {s['lateral_error_mean_m']:.3f}/{s['lateral_error_max_m']:.3f}  "
            f"cusps {s['cusps']}  rev {s['reverse_m']:4.1f} m  plans {s['replans']:3d}  p50 {s['plan_ms_p50']:5.1f} "
            f"p99 {s['plan_ms_p99']:5.1f} ms  goal err {s['goal_error_m']:.2f} m")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--per-family", type=int, default=2, help="parking problems per family (default 2)")
    ap.add_argument("--street", type=int, default=3, help="dead-end street drives (default 3; 0: none)")
    ap.add_argument("--no-never", action="store_true", help="skip the reverse='never' drives of the parking problems")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the street maps (default 2026)")
    ap.add_argument("--out", required=True, type=Path, help="folder for bench_drive_reverse.json")
    args = ap.parse_args()
    info = machine()
    print("machine:", json.dumps(info))
    planner = Planner.default()
    info["backend"] = planner.backend
    doc: dict = {"machine": info, "seed": args.seed}
    w0, c0 = time.perf_counter(), time.process_time()
    auto, never = [], []
    n = args.per_family * len(PARKING_FAMILIES)
    for i in range(n):
        sc = parking_scenario(PARKING_SEED, i, planner.vehicle)
        s = judge(planner, sc.grid, sc.start, sc.goal, "auto")
        s.update({"family": sc.category, "index": i})
        auto.append(s)
        print(line(i, sc.category, s), flush=True)
        if not args.no_never:
            try:
                s = judge(planner, sc.grid, sc.start, sc.goal, "never")
            except InputError as exc:  # no forward route to the goal: the forward loop refuses it
                never.append({"family": sc.category, "index": i, "reached": False, "reason": "refused", "error": str(exc)})
                print(f"{i:3d} {sc.category + ' never':24s} refused: {exc}", flush=True)
                continue
            s.update({"family": sc.category, "index": i})
            never.append(s)
            print(line(i, sc.category + " never", s), flush=True)
    driven = [r for r in never if r["reason"] != "refused"]
    never_agg = {"drives": len(never), "reached": int(sum(r["reached"] for r in never)),
                 "refused_no_forward_route": len(never) - len(driven),
                 "collisions": int(sum(r["collisions"] for r in driven)), "cusps": int(sum(r["cusps"] for r in driven)),
                 "reasons": {k: sum(r["reason"] == k for r in never) for k in sorted({r["reason"] for r in never})}}
    doc["parking"] = {"auto": aggregate(auto), "never": never_agg if never else {}, "rows_auto": auto, "rows_never": never}
    print("parking auto:", json.dumps(doc["parking"]["auto"], indent=1))
    if never:
        print("parking never:", json.dumps(doc["parking"]["never"], indent=1))
    street = []
    rng = np.random.default_rng(args.seed)
    for k in range(args.street):
        grid, start, goal = dead_end_street(rng)
        if k == 0:
            args.out.mkdir(parents=True, exist_ok=True)
            grid.to_npy(args.out / "dead_end.npy")
            (args.out / "dead_end.json").write_text(json.dumps({"resolution": grid.resolution, "origin": [0.0, 0.0],
                                                                "start": start.as_array()[:3].tolist(),
                                                                "goal": goal.as_array()[:3].tolist()}))
        s = judge(planner, grid, start, goal, "auto")
        s.update({"start": start.as_array()[:3].tolist(), "goal": goal.as_array()[:3].tolist()})
        street.append(s)
        print(line(k, "dead-end street", s), flush=True)
    if street:
        doc["street"] = {"auto": aggregate(street), "rows": street}
        print("street:", json.dumps(doc["street"]["auto"], indent=1))
    doc["bench_wall_s"] = time.perf_counter() - w0
    doc["bench_cpu_s"] = time.process_time() - c0
    doc["load_avg_end"] = list(os.getloadavg())
    text = "".join(f"{k}: {json.dumps(v, indent=1)}\n" for k, v in
                   (("parking auto", doc["parking"]["auto"]), ("parking never", doc["parking"]["never"]),
                    ("street", doc.get("street", {}).get("auto"))) if v)
    write_json(args.out / "bench_drive_reverse.json", {**doc, "output": text}, "bench_drive_reverse")
    print(f"wrote {args.out / 'bench_drive_reverse.json'}")


if __name__ == "__main__":
    main()
