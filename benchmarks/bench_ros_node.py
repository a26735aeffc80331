"""The ROS 2 planner node measured: plan latency through the node against ``Planner.plan`` alone, and bad messages.

Starts ``python -m nnwarmstart.ros_node`` (shared-memory DDS, its own domain) in a subprocess and talks
to it from this process with :class:`nnwarmstart.ros2.client.PlanClient`:

1. Fuzz: ``--fuzz`` random bad messages (seeded): maps of wrong sizes, NaN/inf/zero/negative
   resolution, wrapped (negative) dimensions, cell values out of range, huge maps, bad origins; goals
   with NaN/inf, bad quaternions, a wrong frame, off the map, behind the start; bad start poses; goals
   before any map or start. Then a good goal: the node must still answer it with a feasible path.
2. Latency: ``--goals`` goals on 0.05 m world maps (scenario generator, frame ``world``; goals along each
   scenario's reference path). Per goal, ``Planner.plan`` alone in this process and the node on the
   same problem, alternately. The node reports, per goal, goal received -> path published
   (``latency_ms``) and the wall time of its ``Planner.plan`` call; this process also times publish ->
   path received (the round trip, with DDS and rclpy deserialisation).

Prints the machine and versions, writes ``results.json`` and ``node.log`` to ``--out``. The machine may be
shared: wall times then include waits for the CPU.

    python benchmarks/bench_ros_node.py --out runs/bench_ros_node
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nnwarmstart.ros2.dds import prepare_process  # noqa: E402
from nnwarmstart.machine import write_json  # noqa: E402


def machine() -> dict[str, str]:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for pkg in ("ros-jazzy-rclpy", "ros-fastrtps", "ros-rmw-fastrtps-cpp", "numpy", "onnxruntime", "casadi"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = "missing"
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = "unknown"
    return {"cpu": cpu, "cores": str(os.cpu_count()), "python": platform.python_version(),
            "platform": platform.platform(), "commit": commit, **versions}


def stats(values: list[float]) -> dict[str, float]:
    a = np.asarray([v for v in values if math.isfinite(v)])
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "mean": float(a.mean()), "max": float(a.max())}


def problems(n_goals: int, seed: int, per_map: int):
    """(grid, start, [goals]) on 0.05 m world maps: each scenario's goal and poses along its reference."""
    from nnwarmstart.geometry import Pose
    from nnwarmstart.scenarios.generator import generate_one

    out, total, k = [], 0, 0
    while total < n_goals:
        s = generate_one(seed, k, frame="world", resolution=0.05)
        k += 1
        ref = s.reference
        d = np.hypot(ref[:, 0] - s.start.x, ref[:, 1] - s.start.y)
        far = np.flatnonzero(d > 5.5)[:-1]  # poses of the reference more than 5.5 m from the start, goal excluded
        idx = far[np.linspace(0, len(far) - 1, per_map - 1).astype(int)] if per_map > 1 and len(far) else []
        picks = [Pose(*map(float, ref[i, :3])) for i in sorted(set(int(i) for i in idx))]
        goals = (picks + [s.goal])[: min(per_map, n_goals - total)]
        out.append((s.grid, s.start, goals))
        total += len(goals)
    return out


def fuzz_messages(rng: np.random.Generator, n: int, start, goal):
    """``n`` bad messages as (kind, message, label), and where the good map and good starts go between them
    (kinds ``good_map`` and ``good_start``)."""
    from nnwarmstart.ros2.client import grid_message, pose_stamped

    small = np.zeros((40, 50), np.int8)

    def bad_map(case: int):
        if case == 0:
            return grid_message(cells=small, resolution=0.05), "size"  # then break the size below
        if case == 1:
            return grid_message(cells=small, resolution=NAN), "nan_resolution"
        if case == 2:
            return grid_message(cells=small, resolution=float(rng.choice([0.0, -0.05, INF]))), "bad_resolution"
        if case == 3:
            m = grid_message(cells=small, resolution=0.05)
            m.info.width = 2**32 - int(rng.integers(1, 100))  # a negative int32 as the uint32 on the wire
            return m, "negative_dims"
        if case == 4:
            cells = small.copy()
            cells.flat[rng.integers(0, cells.size, 5)] = rng.choice([101, 127, -2, -128], 5)
            return grid_message(cells=cells, resolution=0.05), "data_out_of_range"
        if case == 5:
            m = grid_message(cells=small, resolution=0.05)
            m.info.width, m.info.height = 100_000, 100_000
            return m, "huge_claimed"
        if case == 6:
            m = grid_message(cells=small, resolution=0.05)
            m.info.origin.position.x = NAN
            return m, "nan_origin"
        if case == 7:
            m = grid_message(cells=small, resolution=0.05)
            m.info.origin.orientation.x, m.info.origin.orientation.w = 0.5, 0.5
            return m, "tilted_origin"
        m = grid_message(cells=small[:1, :1], resolution=0.05)
        return m, "one_cell"

    huge_at = set(rng.choice(np.arange(40, n), size=min(3, max(n - 40, 0)), replace=False).tolist())
    for k in range(n):
        r = rng.random()
        if k < 30:  # before any map or start
            yield "goal", pose_stamped((goal.x, goal.y, goal.theta)), "goal_no_map"
            continue
        if k == 30:  # from here on the node has a good map and, mostly, a good start
            yield "good_map", None, None
        if rng.random() < 0.1:
            yield "good_start", None, None
        if k in huge_at:  # a real map larger than max_map_cells: 36 MB through shared memory
            yield "map", grid_message(cells=np.zeros((6000, 6000), np.int8), resolution=0.05), "huge_real"
            continue
        if r < 0.4:
            case = int(rng.integers(0, 9))
            m, label = bad_map(case)
            if label == "size":
                m.data = m.data[: int(rng.integers(0, len(m.data)))]
            yield "map", m, label
        elif r < 0.8:
            label = str(rng.choice(list(GOAL_CASES)))
            x, y, t, frame = GOAL_CASES[label](goal, start)
            msg = pose_stamped((x, y, t), frame)
            if label == "zero_quat":
                msg.pose.orientation.z, msg.pose.orientation.w = 0.0, 0.0
            yield "goal", msg, f"goal_{label}"
        else:
            label = str(rng.choice(list(START_CASES)))
            yield "start", START_CASES[label](start), f"start_{label}"


NAN, INF = float("nan"), float("inf")
#: Bad goals: (x, y, theta, frame) from the good goal and the start.
GOAL_CASES = {
    "nan_x": lambda g, s: (NAN, g.y, g.theta, "map"),
    "inf_y": lambda g, s: (g.x, INF, g.theta, "map"),
    "nan_theta": lambda g, s: (g.x, g.y, NAN, "map"),
    "wrong_frame": lambda g, s: (g.x, g.y, g.theta, "odom"),
    "off_map": lambda g, s: (g.x + 1e4, g.y - 1e4, g.theta, "map"),
    "behind": lambda g, s: (s.x - 3.0 * math.cos(s.theta), s.y - 3.0 * math.sin(s.theta), s.theta, "map"),
    "zero_quat": lambda g, s: (g.x, g.y, g.theta, "map"),
}
#: Bad start poses: (x, y, theta, frame) from the good start.
START_CASES = {
    "nan": lambda s: (NAN, s.y, s.theta, "map"),
    "wrong_frame": lambda s: (s.x, s.y, s.theta, "base_link"),
    "inf_theta": lambda s: (s.x, s.y, INF, "map"),
}


def draw(problem, paths: list[np.ndarray], vehicle, target: Path) -> None:
    """A map with the paths the node published for its goals (as received over DDS)."""
    from nnwarmstart.plotting import draw_footprint, draw_grid, draw_path, save_figure, use_agg

    plt = use_agg()
    grid, start, goals = problem
    fig, ax = plt.subplots(figsize=(7, 6))
    draw_grid(ax, grid)
    for k, xyt in enumerate(paths):
        draw_path(ax, xyt, vehicle, plt.cm.viridis(k / max(len(paths) - 1, 1)), footprint_every=None)
    if paths:
        draw_path(ax, paths[-1], vehicle, "tab:red", label="/plan (last goal)", footprint_every=2.0)
    draw_footprint(ax, start, vehicle, "black", lw=1.2)
    for g in goals:
        ax.plot(g.x, g.y, "x", color="tab:orange", ms=6)
    pts = np.concatenate(paths)[:, :2] if paths else np.array([[start.x, start.y]])
    ax.set_xlim(pts[:, 0].min() - 6, pts[:, 0].max() + 6)
    ax.set_ylim(pts[:, 1].min() - 6, pts[:, 1].max() + 6)
    ax.set_title(f"nnws ros-node: {len(paths)} goals on a {grid.resolution:g} m map, paths as received on /plan")
    ax.set_xlabel("x [m] (map frame)")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right")
    save_figure(fig, target)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--goals", type=int, default=200, help="goals of the latency measurement (default 200)")
    ap.add_argument("--per-map", type=int, default=10, help="goals per 0.05 m map (default 10)")
    ap.add_argument("--fuzz", type=int, default=1000, help="bad messages (default 1000)")
    ap.add_argument("--budget-ms", type=float, default=100.0, help="plan budget in ms for both (default 100)")
    ap.add_argument("--seed", type=int, default=27, help="scenario and fuzz seed (default 27)")
    ap.add_argument("--isolation", choices=("thread", "process"), default="thread",
                    help="the node's isolation parameter: its planner in a thread (default) or a process")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: 1 + pid % 100)")
    ap.add_argument("--out", type=Path, required=True, help="folder for results.json and node.log")
    args = ap.parse_args()
    domain = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 100
    prepare_process("shm", [str(Path(__file__).resolve()), *sys.argv[1:]], domain)
    args.out.mkdir(parents=True, exist_ok=True)
    info = machine()
    print("machine:", json.dumps(info))

    from tqdm import tqdm

    from eval.feasibility import check_feasible
    from nnwarmstart import Planner, Vehicle
    from nnwarmstart.ros2.client import PlanClient, grid_message, path_poses, pose_stamped
    from nnwarmstart.ros2.core import disable_onnxruntime_telemetry

    log = open(args.out / "node.log", "w")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    node = subprocess.Popen([sys.executable, "-m", "nnwarmstart.ros_node", "--domain-id", str(domain),
                             "--budget-ms", str(args.budget_ms), "--status-period", "0", "--isolation", args.isolation],
                            env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    vehicle = Vehicle()
    disable_onnxruntime_telemetry()
    planner = Planner.default()
    probs = problems(args.goals, args.seed, args.per_map)
    client = PlanClient()
    results: dict = {"machine": info, "args": {k: str(v) for k, v in vars(args).items()}, "domain_id": domain}
    try:
        if not client.wait_ready(120):
            raise SystemExit("the node did not come up")
        # ---------------------------------------------------------------- fuzz
        grid0, start0, goals0 = probs[0]
        rng = np.random.default_rng(args.seed)
        labels: dict[str, int] = {}
        n0 = len(client.statuses)
        for kind, msg, label in tqdm(list(fuzz_messages(rng, args.fuzz, start0, goals0[-1])), desc="fuzz"):
            if kind == "good_map":
                client.wait_event("map", 30, since=client.publish_map(grid_message(grid0)))
                continue
            if kind == "good_start":
                client.publish_start(start0)
                continue
            labels[label] = labels.get(label, 0) + 1
            if kind == "map":
                client.publish_map(msg)
            elif kind == "goal":
                client.publish_goal(msg)
            else:
                x, y, t, frame = msg
                client.publish_start((x, y, t), frame)
            time.sleep(0.004)
            if node.poll() is not None:
                break
        client.wait_for(lambda: False, 2.0)
        alive = node.poll() is None
        events: dict[str, int] = {}
        for s in client.statuses[n0:]:
            key = s.get("event", "?") + ("/" + s.get("status", "") if s.get("event") == "plan" else "")
            events[key] = events.get(key, 0) + 1
        # a good map, start and goal afterwards
        n = client.publish_map(grid_message(grid0))
        client.wait_event("map", 30, since=n)
        client.publish_start(start0)
        time.sleep(0.3)
        status, path, _ = client.plan(pose_stamped(goals0[-1]), timeout=30)
        after_ok = bool(path is not None and check_feasible(path_poses(path), grid0, vehicle, start0, goals0[-1]).ok)
        results["fuzz"] = {"messages": args.fuzz, "labels": labels, "node_alive": alive and node.poll() is None,
                           "crashes": 0 if alive and node.poll() is None else 1, "status_events": events,
                           "good_goal_after": status.get("status") if status else None, "good_goal_feasible": after_ok}
        print("fuzz:", json.dumps(results["fuzz"]))
        # ---------------------------------------------------------------- latency
        rows = []
        received: dict[int, list[np.ndarray]] = {}
        bar = tqdm(total=args.goals, desc="latency")
        for m_index, (grid, start, goals) in enumerate(probs):
            n = client.publish_map(grid_message(grid))
            if client.wait_event("map", 30, since=n) is None:
                raise SystemExit("the node did not take a map")
            client.publish_start(start)
            time.sleep(0.2)
            for goal in goals:
                t0, c0 = time.perf_counter(), time.thread_time()
                direct = planner.plan(grid, start, goal, budget_ms=args.budget_ms)
                direct_ms, direct_cpu = (time.perf_counter() - t0) * 1e3, (time.thread_time() - c0) * 1e3
                status, path, round_trip = client.plan(pose_stamped(goal), timeout=30)
                feasible = None
                if path is not None:
                    xyt = path_poses(path)
                    feasible = bool(check_feasible(xyt, grid, vehicle, start, goal).ok)
                    received.setdefault(m_index, []).append(xyt)
                rows.append({"direct_ms": direct_ms, "direct_status": direct.status,
                             "node_status": status.get("status") if status else None,
                             "latency_ms": float(status.get("latency_ms", "nan")) if status else math.nan,
                             "node_plan_ms": float(status.get("plan_ms", "nan")) if status else math.nan,
                             "overhead_ms": float(status.get("overhead_ms", "nan")) if status else math.nan,
                             "queue_ms": float(status.get("queue_ms", "nan")) if status else math.nan,
                             "publish_ms": float(status.get("publish_ms", "nan")) if status else math.nan,
                             "reply_ms": float(status.get("reply_ms", "nan")) if status else math.nan,
                             "overhead_cpu_ms": float(status.get("overhead_cpu_ms", "nan")) if status else math.nan,
                             "node_plan_cpu_ms": float(status.get("plan_cpu_ms", "nan")) if status else math.nan,
                             "direct_cpu_ms": direct_cpu,
                             "round_trip_ms": round_trip * 1e3, "feasible": feasible})
                bar.update(1)
        bar.close()
        both = [r for r in rows if r["node_status"] in ("refined", "search_only") and r["direct_status"] in ("refined", "search_only")]
        summary = {k: stats([r[k] for r in both]) for k in ("direct_ms", "latency_ms", "node_plan_ms", "overhead_ms",
                                                              "queue_ms", "reply_ms", "publish_ms", "round_trip_ms",
                                                              "direct_cpu_ms", "node_plan_cpu_ms", "overhead_cpu_ms")}
        d, lat = summary["direct_ms"], summary["latency_ms"]
        summary["median_above_direct_ms"] = lat["median"] - d["median"]
        summary["p99_above_direct_ms"] = lat["p99"] - d["p99"]
        # the same comparison in CPU time (the machine may be shared): the node's CPU per goal is its
        # Planner.plan's thread CPU plus the callback's and the worker's CPU outside it
        node_cpu = stats([r["node_plan_cpu_ms"] + r["overhead_cpu_ms"] for r in both])
        summary["node_cpu_ms"] = node_cpu
        summary["cpu_median_above_direct_ms"] = node_cpu["median"] - summary["direct_cpu_ms"]["median"]
        summary["cpu_p99_above_direct_ms"] = node_cpu["p99"] - summary["direct_cpu_ms"]["p99"]
        summary["load_average"] = list(os.getloadavg())
        summary["goals"] = len(rows)
        summary["both_solved"] = len(both)
        summary["node_solved"] = sum(r["node_status"] in ("refined", "search_only") for r in rows)
        summary["direct_solved"] = sum(r["direct_status"] in ("refined", "search_only") for r in rows)
        summary["node_paths_feasible"] = sum(bool(r["feasible"]) for r in rows)
        summary["node_paths"] = sum(r["feasible"] is not None for r in rows)
        results["latency"] = summary
        results["rows"] = rows
        if received:  # the map whose paths cover the most ground
            best = max(received, key=lambda k: sum(float(np.ptp(p[:, 0]) + np.ptp(p[:, 1])) for p in received[k]))
            draw(probs[best], received[best], vehicle, args.out / "ros_paths.png")
        print("latency:", json.dumps(summary, indent=1))
    finally:
        client.close()
        node.terminate()
        try:
            results["node_exit_code"] = node.wait(20)
        except subprocess.TimeoutExpired:
            node.kill()
            results["node_exit_code"] = "killed"
        log.close()
        text = "".join(f"{k}: {json.dumps(results[k], indent=1)}\n" for k in ("fuzz", "latency") if k in results)
        write_json(args.out / "results.json", {**results, "output": text}, "bench_ros_node")
        print("node exit code:", results.get("node_exit_code"), "->", args.out / "results.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
