"""``nnws plan``: plan one maneuver on a user's map and write a picture, CSV and JSON of the path."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from ..errors import InputError
from ..geometry import Pose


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


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan", help="plan one maneuver on a map file and write PNG, CSV and JSON",
        description="Plan a forward, curvature-limited path for the car on a map (ROS YAML, PNG or .npy): "
                    "network warm start in the start's 25.6 m local window, refined by CasADi/IPOPT, judged "
                    "by the exact checker. Writes plan.png, path.csv and path.json to --out.")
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
    p.add_argument("--samples", type=int, default=256, help="poses written to path.csv (default 256)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..grid import OccupancyGrid
    from ..planner import Planner, PlannerOptions

    grid = OccupancyGrid.load(args.map, args.resolution, args.origin)
    start = parse_pose(args.start, "start")
    goal = parse_pose(args.goal, "goal", allow_kappa=False)
    if args.samples < 2:
        raise InputError("--samples must be at least 2")
    network = None
    if args.weights is not None:
        from ..checkpoint import load_model

        network = load_model(args.weights)
    planner = Planner(network=network, options=PlannerOptions(samples=args.samples))
    result = planner.plan(grid, start, goal, refine=not args.no_refine, check=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_plan(result, grid, planner.vehicle, start, goal, out)
    print(f"status: {result.status}" + (f" (optimizer: {result.refine_status}, {result.iterations} iterations)"
                                        if result.refine_status else ""))
    print(f"feasible (exact check): {result.feasible}" + ("" if result.feasible else f" - {'; '.join(result.reasons)}"))
    print(f"time: network {result.network_ms:.1f} ms, refine {result.refine_ms:.1f} ms, total {result.total_ms:.1f} ms")
    print(f"length {result.path.length:.2f} m; wrote {out / 'plan.png'}, {out / 'path.csv'}, {out / 'path.json'}")
    return 0 if result.feasible else 1


def write_plan(result, grid, vehicle, start, goal, out: Path) -> None:  # noqa: ANN001
    """Write ``plan.png`` (map, network and refined paths with footprints), ``path.csv`` and ``path.json``."""
    from ..plotting import draw_footprint, draw_grid, draw_path, save_figure, use_agg

    poses = result.poses
    s = [0.0]
    for a, b in zip(poses[:-1], poses[1:]):
        s.append(s[-1] + float(((b[:2] - a[:2]) ** 2).sum() ** 0.5))
    with open(out / "path.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["s_m", "x_m", "y_m", "theta_rad", "kappa_per_m"])
        for si, row in zip(s, poses):
            w.writerow([f"{si:.6f}"] + [f"{v:.6f}" for v in row])

    def spline(path):  # noqa: ANN001, ANN202
        return None if path is None else {"degree": path.degree, "knots": path.knots.tolist(),
                                          "control_points": path.control_points.tolist()}

    doc = {
        "status": result.status, "refine_status": result.refine_status, "iterations": result.iterations,
        "feasible": result.feasible, "reasons": list(result.reasons),
        "timings_ms": {"network": result.network_ms, "refine": result.refine_ms, "total": result.total_ms},
        "start": start.as_array().tolist(), "goal": goal.as_array()[:3].tolist(),
        "length_m": result.path.length, "path": spline(result.path),
        "network_path": spline(result.network_path), "refined_path": spline(result.refined_path),
        "poses": {"columns": ["x", "y", "theta", "kappa"], "rows": poses.tolist()},
    }
    (out / "path.json").write_text(json.dumps(doc, indent=1))

    plt = use_agg()
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_grid(ax, grid)
    draw_path(ax, result.network_path.sample(256).poses, vehicle, "tab:blue", "network", footprint_every=None, lw=1.0)
    if result.refined_path is not None:
        draw_path(ax, result.refined_path.sample(256).poses, vehicle, "tab:red",
                  f"refined ({result.refine_status})", footprint_every=2.0)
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
