"""``nnws drive``: drive the simulated car along a route on a map with closed-loop replanning, and write
the trajectory, a summary, an animation and a picture of the route."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from .plan import load_network, parse_origin, read_map_and_poses


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "drive", help="drive a simulated car from start to goal on a map, replanning along a global route",
        description="Closed loop on a map: a global route (2-D search on the car's clearance), local goals "
                    "along it inside the network's window, Planner.plan at a fixed rate of simulated time from "
                    "the predicted pose (a valid plan is kept), a tracker on a kinematic bicycle with steering "
                    "angle and rate limits and a speed profile from the curvature. Forward driving by default "
                    "(start facing along the route); --reverse auto also drives maneuvers with cusps (a "
                    "three-point turn, a parking bay). Writes trajectory.csv, summary.json, drive.gif and "
                    "route.png to --out.")
    p.add_argument("--map", required=True, type=Path,
                   help="map file: ROS map_server .yaml, .png/.pgm image (dark = occupied) or .npy boolean array")
    p.add_argument("--resolution", type=float, default=None, help="cell size in metres for .png/.npy maps")
    p.add_argument("--origin", type=parse_origin, default=None,
                   help="X,Y world position in metres of the lower-left corner of a .png/.npy map")
    p.add_argument("--start", required=True, help="start pose X,Y,THETA (m, m, rad) of the rear-axle centre")
    p.add_argument("--goal", required=True, help="goal pose X,Y,THETA (m, m, rad)")
    p.add_argument("--out", required=True, type=Path,
                   help="folder for trajectory.csv, summary.json, drive.gif and route.png")
    p.add_argument("--replan-hz", type=float, default=5.0, help="replanning rate in Hz of simulated time (default 5)")
    p.add_argument("--lookahead", type=float, default=18.0,
                   help="distance in metres along the route to the local goal (default 18)")
    p.add_argument("--v-max", type=float, default=6.0, help="top speed in m/s (default 6)")
    p.add_argument("--budget-ms", type=float, default=None,
                   help="the planner's CPU budget per plan in ms (default: PlannerOptions.budget_ms, 100)")
    p.add_argument("--reverse", choices=("never", "auto"), default="never",
                   help="never (default): forward plans only; auto: plans with reversing where forward fails, "
                        "driven segment by segment with a stop at every cusp")
    p.add_argument("--obstacle", action="append", default=[], metavar="T,XMIN,XMAX,YMIN,YMAX",
                   help="a box (m) that appears on the map at simulated time T (s), e.g. a car pulling out; "
                        "repeatable")
    p.add_argument("--frames", type=int, default=80, help="frames of drive.gif (default 80; 0: no animation)")
    p.add_argument("--view", type=float, default=40.0,
                   help="side in metres of the animation's window that follows the car (default 40; 0: the whole drive)")
    p.add_argument("--weights", type=Path, default=None,
                   help="network checkpoint written by `nnws train` (default: the bundled weights)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from tqdm import tqdm

    from ..drive import CarLimits, DriveConfig, drive
    from ..drive.animate import drive_gif, route_png
    from ..errors import InputError
    from ..planner import Planner

    grid, start, goal = read_map_and_poses(args, start_kappa=False)
    if args.frames < 0:
        raise InputError("--frames must be >= 0")
    planner = Planner(network=load_network(args.weights))
    appear = []
    for text in args.obstacle:
        try:
            t, *box = (float(v) for v in text.split(","))
        except ValueError as exc:
            raise InputError(f"--obstacle must be T,XMIN,XMAX,YMIN,YMAX, got {text!r}") from exc
        if len(box) != 4 or not (box[0] < box[1] and box[2] < box[3]):
            raise InputError(f"--obstacle must be T,XMIN,XMAX,YMIN,YMAX with XMIN < XMAX and YMIN < YMAX, got {text!r}")
        appear.append((t, tuple(box)))
    if not args.v_max > 0:
        raise InputError("--v-max must be positive")
    # the trajectory is written every control period: at most 0.24 m apart at top speed
    cfg = DriveConfig(dt=min(0.04, 0.24 / args.v_max), replan_hz=args.replan_hz, lookahead=args.lookahead, budget_ms=args.budget_ms,
                      appear=tuple(appear), limits=dataclasses.replace(CarLimits(), v_max=args.v_max), reverse=args.reverse)
    with tqdm(total=100, desc="drive", unit="%", leave=False) as bar:
        def progress(s: float, length: float) -> None:
            done = int(100 * s / max(length, 1e-9))
            if done > bar.n:
                bar.update(done - bar.n)

        result = drive(planner, grid, start, goal, cfg, progress)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary(grid, planner.vehicle)
    with open(out / "trajectory.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "x", "y", "theta", "v", "steer"])
        for row in result.trajectory:
            w.writerow([f"{v:.4f}" for v in row])
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    route_png(result, grid, out / "route.png", planner.vehicle)
    if args.frames:
        drive_gif(result, grid, out / "drive.gif", planner.vehicle, frames=args.frames,
                  view=args.view if args.view > 0 else None)
    print(f"{'reached' if result.reached else 'not reached (' + result.reason + ')'}: route {summary['route_length_m']:.1f} m, "
          f"{summary['sim_s']:.1f} s simulated in {summary['wall_s']:.1f} s wall; collisions {summary['collisions']}, "
          f"min clearance {summary['min_clearance_m']:.3f} m, lateral error mean {summary['lateral_error_mean_m']:.3f} / "
          f"max {summary['lateral_error_max_m']:.3f} m; {summary['replans']} plans, p50 {summary['plan_ms_p50']:.1f} / "
          f"p99 {summary['plan_ms_p99']:.1f} ms CPU" + (f"; {summary['cusps']} cusps, {summary['reverse_m']:.1f} m in reverse"
                                                         if args.reverse != "never" else ""))
    print(f"wrote {out / 'trajectory.csv'}, {out / 'summary.json'}, {out / 'route.png'}"
          + (f", {out / 'drive.gif'}" if args.frames else ""))
    return 0 if result.reached and summary["collisions"] == 0 else 1
