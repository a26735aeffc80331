"""``nnws reachable``: the paper's reachable-set picture (its Fig. 5) for a map."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .plan import load_network, parse_origin, parse_pose


def register(sub: argparse._SubParsersAction) -> None:
    from ..distributed import add_ray_arguments

    p = sub.add_parser(
        "reachable", help="heatmap of the goals the planner reaches on a map (network-only and refined)",
        description="Sweep goal positions (every --stride-th cell of the 25.6 m local window) and --headings "
                    "goal headings; for each admissible goal, plan network-only and refined and judge the path "
                    "exactly. Writes reachable.png (share of headings reached per position), reachable.npz "
                    "and summary.json to --out.")
    p.add_argument("--map", required=True, type=Path, help="map file (.yaml, .png/.pgm or .npy), as for `nnws plan`")
    p.add_argument("--resolution", type=float, default=None, help="cell size [m] for .png/.npy maps (default 0.2)")
    p.add_argument("--origin", type=parse_origin, default=None,
                   help="X,Y of the map's lower-left corner [m] for .png/.npy (default -1.4,-12.8: a local window)")
    p.add_argument("--start", default=None,
                   help="start pose X,Y,THETA[,KAPPA]; the sweep covers its local window (default: the map is "
                        "already a local window with the car at the origin)")
    p.add_argument("--stride", type=int, default=4,
                   help="goal positions every STRIDE cells (default 4: 32 x 32 positions; 1 gives 128 x 128)")
    p.add_argument("--headings", type=int, default=46, help="goal headings per position over [-pi, pi) (default 46)")
    p.add_argument("--methods", default="network,refined", help="network, refined or both (default: both)")
    p.add_argument("--workers", type=int, default=2, help="processes for judging and refinement (default 2)")
    p.add_argument("--weights", type=Path, default=None, help="network checkpoint (default: the bundled weights)")
    p.add_argument("--out", required=True, type=Path, help="folder for the outputs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_ray_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from eval.reachable import plot_reachable, reachable_set

    from ..geometry import Pose
    from ..grid import OccupancyGrid
    from ..planner import Planner, PlannerOptions

    grid = OccupancyGrid.load(args.map, args.resolution, args.origin)
    start = parse_pose(args.start, "start") if args.start else Pose(0.0, 0.0, 0.0)
    local = grid.local(start)
    planner = Planner(network=load_network(args.weights), options=PlannerOptions(torch_threads=None), backend="torch")  # batches use every thread
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if args.ray:
        from ..distributed import ray_session

        with ray_session(args.ray, args.ray_cpus) as cpus:
            rs = reachable_set(planner, local, start.kappa, args.stride, args.headings, methods, args.workers,
                               progress=not args.quiet, user_grid=grid, frame=start, ray_actors=cpus)
    else:
        rs = reachable_set(planner, local, start.kappa, args.stride, args.headings, methods, args.workers,
                           progress=not args.quiet, user_grid=grid, frame=start)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot_reachable(rs, out / "reachable.png")
    np.savez_compressed(out / "reachable.npz", xs=rs.xs, ys=rs.ys, thetas=rs.thetas, valid=rs.valid,
                        **{f"feasible_{m}": f for m, f in rs.feasible.items()})
    from ..machine import run_record

    summary = {"kind": "reachable", "admissible_goals": int(rs.valid.sum()), "positions": [len(rs.ys), len(rs.xs)],
               "headings": len(rs.thetas), "seconds": rs.seconds,
               "reached": {m: float(f.sum() / max(rs.valid.sum(), 1)) for m, f in rs.feasible.items()},
               **run_record(getattr(args, "command_line", None))}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    for m, share in summary["reached"].items():
        print(f"{m}: {100 * share:.1f}% of {summary['admissible_goals']} admissible goals reached")
    print(f"time: {rs.seconds['network_inference']:.1f} s network, {rs.seconds['judge_and_refine']:.1f} s judging/refining; "
          f"wrote {out}/reachable.png, reachable.npz, summary.json")
    return 0
