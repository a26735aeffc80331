"""``nnws plan``: plan one maneuver on a user's map and write a picture, CSV and JSON of the path."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from typing import TYPE_CHECKING

from ..errors import InputError
from ..geometry import Pose

if TYPE_CHECKING:
    from ..grid import OccupancyGrid
    from ..network import PlannerNet


def parse_pose(text: str, name: str, allow_kappa: bool = True) -> Pose:
    """``"X,Y,THETA[,KAPPA]"`` -> :class:`Pose` (metres, radians, 1/m)."""
    parts = [p for p in text.replace(" ", "").split(",") if p]
    sizes = (3, 4) if allow_kappa else (3,)
    if len(parts) not in sizes:
        want = "X,Y,THETA[,KAPPA]" if allow_kappa else "X,Y,THETA"
        raise InputError(f"--{name} must be {want}, got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError as exc:
        raise InputError(f"--{name} must hold numbers, got {text!r}") from exc
    return Pose(*values)


def parse_origin(text: str) -> tuple[float, float]:
    """``"X,Y"`` -> origin of the map's cell (0, 0) [m]."""
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError as exc:
        raise InputError(f"--origin must be X,Y, got {text!r}") from exc
    return x, y


def load_network(weights: str | Path | None) -> "PlannerNet | None":
    """The network of ``--weights`` (a checkpoint from ``nnws train``, read safely), or None for the bundled one."""
    if weights is None:
        return None
    from ..checkpoint import load_model

    return load_model(weights)


def read_map_and_poses(args: argparse.Namespace, start_kappa: bool = True) -> "tuple[OccupancyGrid, Pose, Pose]":
    """The map (``--map``, ``--resolution``, ``--origin``), ``--start`` (with a curvature when
    ``start_kappa``) and ``--goal`` of a command, each checked with a typed error."""
    from ..grid import OccupancyGrid

    grid = OccupancyGrid.load(args.map, args.resolution, args.origin)
    return grid, parse_pose(args.start, "start", allow_kappa=start_kappa), parse_pose(args.goal, "goal", allow_kappa=False)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan", help="plan one maneuver on a map file and write PNG, CSV and JSON",
        description="Plan a forward, curvature-limited path for the car on a map (ROS YAML, PNG or .npy): "
                    "the network's hypotheses in the start's 25.6 m local window refined by CasADi/IPOPT, a "
                    "fallback search if none is solved, all within a CPU-time budget, judged by the exact "
                    "checker. Prints the status (refined, search_only, failed; network with --no-refine) and "
                    "writes plan.png, path.csv and path.json to --out.")
    p.add_argument("--map", required=True, type=Path,
                   help="map file: ROS map_server .yaml (carries resolution and origin), .png/.pgm image "
                        "(dark = occupied) or .npy boolean array (row 0 = lowest y)")
    p.add_argument("--resolution", type=float, default=None,
                   help="cell size in metres for .png/.npy maps (default 0.2)")
    p.add_argument("--origin", type=parse_origin, default=None,
                   help="X,Y world position in metres of the lower-left corner of the map, for .png/.npy "
                        "(default -1.4,-12.8: the map is a local window with the car at the origin)")
    p.add_argument("--start", required=True, help="start pose X,Y,THETA[,KAPPA] (m, m, rad, 1/m) of the rear-axle centre")
    p.add_argument("--goal", required=True, help="goal pose X,Y,THETA (m, m, rad)")
    p.add_argument("--out", required=True, type=Path, help="folder for plan.png, path.csv and path.json")
    p.add_argument("--no-refine", action="store_true", help="return the network's path without refinement")
    p.add_argument("--weights", type=Path, default=None,
                   help="network checkpoint written by `nnws train` (default: the bundled weights)")
    p.add_argument("--samples", type=int, default=256,
                   help="poses written to path.csv for a spline plan (default 256; a search plan keeps its own poses)")
    p.add_argument("--budget-ms", type=float, default=None,
                   help="CPU-time budget of the whole plan in ms (default: PlannerOptions.budget_ms, 100)")
    p.add_argument("--reverse", choices=["auto", "never", "prefer"], default="auto",
                   help="reversing maneuvers (cusps): auto (default) tries forward first and searches a maneuver "
                        "with reversing only when that fails; never: forward only; prefer: the reversing search "
                        "alone. path.csv/path.json then carry each pose's direction (+1 forward, -1 reverse)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..planner import Planner, PlannerOptions

    grid, start, goal = read_map_and_poses(args)
    if args.samples < 2:
        raise InputError("--samples must be at least 2")
    planner = Planner(network=load_network(args.weights), options=PlannerOptions(samples=args.samples, reverse=args.reverse))
    result = planner.plan(grid, start, goal, refine=not args.no_refine, check=True, budget_ms=args.budget_ms)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_plan(result, grid, planner.vehicle, start, goal, out)
    source = f" from {result.seed_source}" if result.status in ("refined", "search_only") else ""
    print(f"status: {result.status}{source}" + (" (G1: curvature jumps)" if result.g1 else "")
          + (f" (optimizer: {result.refine_status}, {result.iterations} iterations)" if result.refine_status else ""))
    print(f"feasible (exact check): {result.feasible}" + ("" if result.feasible else f" - {'; '.join(result.reasons)}"))
    stages = ", ".join(f"{k} {v:.1f}" for k, v in result.stage_ms.items() if k != "total" and v > 0)
    print(f"time: total {result.total_ms:.1f} ms wall; CPU {result.stage_ms['total']:.1f} of {result.budget_ms:.0f} ms "
          f"budget ({stages})")
    if result.cusps:
        print(f"maneuver: {len(result.directions)} segments ({', '.join('forward' if d > 0 else 'reverse' for d in result.directions)}), "
              f"{result.cusps} cusps")
    print(f"length {result.length:.2f} m; wrote {out / 'plan.png'}, {out / 'path.csv'}, {out / 'path.json'}")
    return 0 if result.feasible else 1


def write_plan(result, grid, vehicle, start, goal, out: Path) -> None:  # noqa: ANN001
    """Write ``plan.png`` (map, network and refined paths with footprints), ``path.csv`` and ``path.json``."""
    import numpy as np

    from ..plotting import draw_footprint, draw_grid, draw_path, save_figure, use_agg

    poses = result.poses
    direction = result.pose_directions if result.pose_directions is not None else np.ones(poses.shape[0])
    s = [0.0]
    for a, b in zip(poses[:-1], poses[1:]):
        s.append(s[-1] + float(((b[:2] - a[:2]) ** 2).sum() ** 0.5))
    with open(out / "path.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["s_m", "x_m", "y_m", "theta_rad", "kappa_per_m", "direction"])
        for si, row, d in zip(s, poses, direction):
            w.writerow([f"{si:.6f}"] + [f"{v:.6f}" for v in row] + [str(int(d))])

    def spline(path):  # noqa: ANN001, ANN202
        return None if path is None else {"degree": path.degree, "knots": path.knots.tolist(),
                                          "control_points": path.control_points.tolist()}

    doc = {
        "status": result.status, "seed_source": result.seed_source, "g1": result.g1,
        "refine_status": result.refine_status, "iterations": result.iterations, "search_status": result.search_status,
        "feasible": result.feasible, "reasons": list(result.reasons),
        "timings_ms": {"network": result.network_ms, "refine": result.refine_ms, "total": result.total_ms},
        "budget_ms": result.budget_ms, "stage_cpu_ms": dict(result.stage_ms),
        "attempts": [{"source": a.source, "status": a.status, "iterations": a.iterations, "cpu_ms": a.cpu_ms}
                     for a in result.attempts],
        "start": start.as_array().tolist(), "goal": goal.as_array()[:3].tolist(),
        "length_m": result.length, "path": spline(result.path),
        "network_path": spline(result.network_path), "refined_path": spline(result.refined_path),
        "hypotheses": [spline(h) for h in result.hypotheses], "scores": [None if v != v else v for v in result.scores],
        "cusps": result.cusps, "directions": list(result.directions),
        "poses": {"columns": ["x", "y", "theta", "kappa", "direction"],
                  "rows": [list(r) + [int(d)] for r, d in zip(poses.tolist(), direction)]},
    }
    (out / "path.json").write_text(json.dumps(doc, indent=1))

    plt = use_agg()
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_grid(ax, grid)
    for k, h in enumerate(result.hypotheses):
        draw_path(ax, h.sample(256).poses, vehicle, "tab:blue", "network" if k == 0 else None,
                  footprint_every=None, lw=1.0 if k == 0 else 0.6)
    refined_maneuver = result.status == "refined" and result.maneuver is not None
    if result.status == "search_only" or refined_maneuver:
        label = "refined maneuver (the plan)" if refined_maneuver else "search (the plan)"
        draw_path(ax, poses, vehicle, "tab:orange", label, footprint_every=2.0)
    if result.refined_path is not None and not refined_maneuver:
        label = f"refined from {result.seed_source}" if result.status == "refined" else f"refinement ({result.refine_status})"
        draw_path(ax, result.refined_path.sample(256).poses, vehicle, "tab:red", label,
                  footprint_every=2.0 if result.status != "search_only" else None)
    draw_footprint(ax, start, vehicle, "tab:green", lw=1.5)
    draw_footprint(ax, goal, vehicle, "tab:orange", lw=1.5)
    pad = 4.0
    xs = poses[:, 0]
    ys = poses[:, 1]
    ax.set_xlim(max(grid.extent[0], xs.min() - pad - 8), min(grid.extent[1], xs.max() + pad + 8))
    ax.set_ylim(max(grid.extent[2], ys.min() - pad - 8), min(grid.extent[3], ys.max() + pad + 8))
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{result.status}, feasible={result.feasible}, {result.total_ms:.1f} ms", fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    save_figure(fig, out / "plan.png")
