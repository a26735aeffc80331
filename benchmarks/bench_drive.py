"""Closed-loop driving on city maps (nnwarmstart.drive), and goals beyond the network's window.

Drives
    ``--routes`` routes of 100-300 m: on city maps of the generator (``nnwarmstart.scenarios.city``, seeds
    from ``--seed``, both styles, 0.1 / 0.2 / 0.25 m cells, 160 m square) and on the shipped example map
    ``examples/city.yaml`` (a quarter of the routes). Start and goal are drivable poses (on a road, heading
    along it, footprint 0.3 m clear) joined by a route of that length; of the two headings along the road
    at each end, the pair with the shortest route (the car starts and arrives facing the way it goes: the
    planner cannot reverse). Each drive is judged by
    ``DriveResult.summary``: completion (within 1 m and 0.3 rad, stopped), collisions of the driven
    footprints by the exact checker (python-fcl boxes, poses 0.05 m apart), minimum clearance, lateral
    tracking error, replanning latency (CPU ms per ``Planner.plan`` call; the planner's budget is 100 ms of
    CPU), simulated time over wall and over CPU time (the machine may be shared).
Goals in reach (``--reach N``)
    N problems on city maps at 0.25 m (the car at a drivable pose, the goal 6-20 m ahead along the route to
    a random destination, heading along it): how many the input checks refuse with the rule that a goal's
    footprint must lie inside the window (the former rule) and with the current one (the goal pose must),
    and the share that ``Planner.plan`` solves and the exact checker accepts, over all and over those the
    former rule refused.

    python benchmarks/bench_drive.py --routes 24 --reach 300 --out results/bench_drive

``--reverse auto`` drives the same routes with ``DriveConfig(reverse="auto")`` (plans with cusps allowed).

Prints the machine (CPU model, cores, load, versions) and writes ``bench_drive.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

import numpy as np  # noqa: E402

from nnwarmstart import OccupancyGrid, Planner, Pose, Vehicle  # noqa: E402
from nnwarmstart.drive import DriveConfig, drive, plan_route  # noqa: E402
from nnwarmstart.errors import GoalError, GoalOutOfReachError, InputError, PoseError  # noqa: E402
from nnwarmstart.machine import write_json  # noqa: E402
from nnwarmstart.grid import footprint_in_window  # noqa: E402
from nnwarmstart.scenarios.city import CityMap, city, drivable_poses  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "city.yaml"


def machine() -> dict:
    """CPU model, cores, load and versions."""
    import casadi
    import scipy

    model = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": model, "cores": os.cpu_count(), "load_avg": list(os.getloadavg()), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "casadi": casadi.__version__}
    try:
        import onnxruntime

        info["onnxruntime"] = onnxruntime.__version__
    except ImportError:
        pass
    return info


def example_map() -> CityMap:
    """The shipped example map with the layout it was generated from (``examples/make_city.py``)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_city", ROOT / "examples" / "make_city.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    cm = city(mod.SEED, mod.SIZE_M, mod.RESOLUTION, style="grid")
    shipped = OccupancyGrid.load(EXAMPLE)
    if not np.array_equal(shipped.occupied, cm.grid.occupied):
        raise SystemExit(f"{EXAMPLE} differs from its generator: run examples/make_city.py")
    return CityMap(shipped, cm.drivable, cm.layout)


def routes_on(cm: CityMap, count: int, seed: int, vehicle: Vehicle, lo: float = 100.0, hi: float = 300.0):
    """``count`` (start, goal, route length) on ``cm`` with route lengths in [lo, hi] m."""
    poses = drivable_poses(cm, 40, seed, vehicle)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(400):
        if len(out) >= count:
            break
        a, b = rng.choice(len(poses), 2, replace=False)
        start, goal = poses[a], poses[b]
        # the car starts and arrives facing the way it goes (it cannot reverse): of the two headings along
        # the road at each end, the one with the shorter route
        best = None
        for s_flip in (0.0, math.pi):
            for g_flip in (0.0, math.pi):
                st = Pose(start.x, start.y, start.theta + s_flip)
                go = Pose(goal.x, goal.y, goal.theta + g_flip)
                if cm.grid.rectangle_collides(vehicle.corners(st.as_array())) or \
                        cm.grid.rectangle_collides(vehicle.corners(go.as_array())):
                    continue
                try:
                    route = plan_route(cm.grid, st, go, vehicle)
                except InputError:
                    continue
                if best is None or route.length < best[2]:
                    best = (st, go, route.length)
        if best is not None and lo <= best[2] <= hi:
            out.append(best)
    return out


def run_drives(planner: Planner, n_routes: int, seed: int, reverse: str = "never") -> list[dict]:
    maps = []
    n_example = max(1, n_routes // 4)
    maps.append(("examples/city.yaml", example_map(), n_example))
    rest = n_routes - n_example
    per = 3
    k = 0
    while rest > 0:
        res = (0.1, 0.2, 0.25)[k % 3]
        style = ("grid", "irregular")[k % 2]
        maps.append((f"city seed {seed + k} {style} {res} m", city(seed + k, 160.0, res, style), min(per, rest)))
        rest -= per
        k += 1
    rows = []
    for name, cm, count in maps:
        for start, goal, length in routes_on(cm, count, seed + len(rows), planner.vehicle):
            r = drive(planner, cm.grid, start, goal, DriveConfig(reverse=reverse))
            s = r.summary(cm.grid, planner.vehicle)
            s.update({"map": name, "resolution": cm.grid.resolution, "start": start.as_array()[:3].tolist(),
                      "goal": goal.as_array()[:3].tolist(), "plan_ms": [e.cpu_ms for e in r.events]})
            rows.append(s)
            print(f"{len(rows):3d} {name:32s} route {s['route_length_m']:6.1f} m  {'reached' if s['reached'] else s['reason']:9s} "
                  f"coll {s['collisions']}  clear {s['min_clearance_m']:.3f}  lat {s['lateral_error_mean_m']:.3f}/"
                  f"{s['lateral_error_max_m']:.3f}  plans {s['replans']:3d}  p99 {s['plan_ms_p99']:5.1f} ms  "
                  f"sim/wall {s['realtime_factor_wall']:5.1f}x  sim/cpu {s['realtime_factor_cpu']:5.1f}x", flush=True)
    return rows


def _former_refusal(start: Pose, goal: Pose, vehicle: Vehicle, min_distance: float) -> str | None:
    """Why the former input checks refused a goal (behind the start, too close, or its footprint leaving the
    network's window), or None."""
    g = goal.relative_to(start)
    if g.x <= 0.0:
        return "behind"
    if math.hypot(g.x, g.y) < min_distance:
        return "too_close"
    if not footprint_in_window(vehicle.corners(np.array([g.x, g.y, g.theta]))):
        return "footprint_leaves_window"
    return None


def run_reach(planner: Planner, n: int, seed: int) -> dict:
    """Goals 6-20 m ahead along routes on city maps at 0.25 m: refusals before and after, and plans solved."""
    from eval.feasibility import check_feasible

    vehicle = planner.vehicle
    rng = np.random.default_rng(seed + 99)
    before: dict[str, int] = {}
    after: dict[str, int] = {}
    counts = {"problems": 0, "planned": 0, "solved_checked": 0, "formerly_refused_planned": 0,
              "formerly_refused_solved_checked": 0, "claimed_ok_rejected_by_checker": 0}
    k = 0
    while counts["problems"] < n:
        cm = city(seed + 1000 + k, 160.0, 0.25)
        k += 1
        poses = drivable_poses(cm, 30, seed + k, vehicle)
        for a in range(len(poses)):
            if counts["problems"] >= n:
                break
            b = int(rng.integers(len(poses)))
            if b == a:
                continue
            try:
                route = plan_route(cm.grid, poses[a], poses[b], vehicle)
            except InputError:
                continue
            if route.length < 22.0:
                continue
            goal = route.pose_at(float(rng.uniform(6.0, 20.0)))
            if cm.grid.rectangle_collides(vehicle.corners(goal.as_array())):
                continue
            start = poses[a]
            counts["problems"] += 1
            why = _former_refusal(start, goal, vehicle, planner.options.min_goal_distance)
            before[why or "accepted"] = before.get(why or "accepted", 0) + 1
            try:
                result = planner.plan(cm.grid, start, goal)
            except GoalOutOfReachError:
                after["goal_pose_outside_window"] = after.get("goal_pose_outside_window", 0) + 1
                continue
            except (GoalError, PoseError) as exc:
                key = "behind" if "behind" in str(exc) else "too_close" if "at least" in str(exc) else "other"
                after[key] = after.get(key, 0) + 1
                continue
            after["accepted"] = after.get("accepted", 0) + 1
            counts["planned"] += 1
            counts["formerly_refused_planned"] += int(why is not None)
            if result.ok:
                ok = check_feasible(result.plan, cm.grid, vehicle, start, goal).ok
                counts["solved_checked"] += int(ok)
                counts["claimed_ok_rejected_by_checker"] += int(not ok)
                counts["formerly_refused_solved_checked"] += int(ok and why is not None)
    counts["refused_before"] = counts["problems"] - before.get("accepted", 0)
    counts["refused_after"] = counts["problems"] - after.get("accepted", 0)
    counts["before"], counts["after"] = before, after
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--routes", type=int, default=24, help="drives (default 24; at least 20 for the targets)")
    ap.add_argument("--reach", type=int, default=0, help="problems of the goals-in-reach count (default 0: skip)")
    ap.add_argument("--seed", type=int, default=2026, help="seed of maps and poses (default 2026)")
    ap.add_argument("--reverse", choices=("never", "auto"), default="never",
                    help="DriveConfig.reverse of the drives (default never; auto: plans with cusps allowed)")
    ap.add_argument("--out", required=True, type=Path, help="folder for bench_drive.json")
    args = ap.parse_args()
    info = machine()
    print("machine:", json.dumps(info))
    planner = Planner.default()
    info["backend"] = planner.backend
    doc: dict = {"machine": info, "seed": args.seed, "reverse": args.reverse}
    w0, c0 = time.perf_counter(), time.process_time()
    if args.routes:
        rows = run_drives(planner, args.routes, args.seed, args.reverse)
        ms = np.concatenate([r["plan_ms"] for r in rows]) if rows else np.zeros(1)
        sim = sum(r["sim_s"] for r in rows)
        agg = {
            "routes": len(rows),
            "completion": sum(r["reached"] for r in rows) / max(len(rows), 1),
            "collisions": int(sum(r["collisions"] for r in rows)),
            "routes_with_collisions": int(sum(r["collisions"] > 0 for r in rows)),
            "min_clearance_m": float(min(r["min_clearance_m"] for r in rows)),
            "lateral_error_mean_m": float(np.mean([r["lateral_error_mean_m"] for r in rows])),
            "lateral_error_max_m": float(max(r["lateral_error_max_m"] for r in rows)),
            "cusps": int(sum(r["cusps"] for r in rows)),
            "plans": int(ms.size), "plan_ms_p50": float(np.percentile(ms, 50)),
            "plan_ms_p99": float(np.percentile(ms, 99)), "plan_ms_max": float(ms.max()),
            "route_m_total": float(sum(r["route_length_m"] for r in rows)),
            "sim_s": sim, "wall_s": float(sum(r["wall_s"] for r in rows)), "cpu_s": float(sum(r["cpu_s"] for r in rows)),
        }
        agg["realtime_factor_wall"] = sim / max(agg["wall_s"], 1e-9)
        agg["realtime_factor_cpu"] = sim / max(agg["cpu_s"], 1e-9)
        doc["drives"] = agg
        doc["routes"] = rows
        print("drives:", json.dumps(agg, indent=1))
    if args.reach:
        doc["reach"] = run_reach(planner, args.reach, args.seed)
        print("reach:", json.dumps(doc["reach"], indent=1))
    doc["bench_wall_s"] = time.perf_counter() - w0
    doc["bench_cpu_s"] = time.process_time() - c0
    doc["load_avg_end"] = list(os.getloadavg())
    text = "".join(f"{k}: {json.dumps(doc[k], indent=1)}\n" for k in ("drives", "reach") if k in doc)
    write_json(args.out / "bench_drive.json", {**doc, "output": text}, "bench_drive")
    print(f"wrote {args.out / 'bench_drive.json'}")


if __name__ == "__main__":
    main()
