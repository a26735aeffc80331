"""The refiner's exact verification on a user's fine map: the rectangle scanline against the polygon one.

Usage: ``python benchmarks/bench_verify.py [--n 60] [--resolutions 0.05,0.1,0.2] [--out DIR]``

Plans the first ``--n`` problems of the ``test`` split in world maps of each resolution (the car at the
generator's world pose), of the ``parking`` split in the start's frame and of the parking split redrawn
into rotated 0.05 m world maps (``bench_parking_world.py``'s problems), records every path the
refiner verifies (``Refiner._verify``: footprint rectangles at poses 0.05 m apart against the caller's
cells), then times the collision test of those rectangles both ways on the same inputs: the general
convex-polygon scanline (:func:`nnwarmstart.collision.polygons_overlap`) and the rectangle scanline it
uses for rectangles (``rectangles=True``), and checks that the verdicts are the same. Also times the
whole verification as the refiner runs it. Writes ``DIR/bench_verify.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def _recorded(planner, problems) -> list[tuple[np.ndarray, object, object]]:
    """The (control points, grid, cover) of every verification while ``planner`` plans ``problems``."""
    import optimizer.verify as verify
    from nnwarmstart.errors import PoseError

    calls: list[tuple[np.ndarray, object, object]] = []
    original = verify._Verify._verify

    def record(self, ctrl, grid, cover=None):
        calls.append((np.array(ctrl, copy=True), grid, cover))
        return original(self, ctrl, grid, cover)

    verify._Verify._verify = record
    try:
        for grid, start, goal in problems:
            try:
                planner.plan(grid, start, goal)
            except PoseError:  # an end footprint the resampling put in collision
                continue
    finally:
        verify._Verify._verify = original
    return calls


def _rectangles(refiner, ctrl: np.ndarray) -> np.ndarray:
    """The grown footprint rectangles (K, 4, 2) the verification tests for control points ``ctrl``."""
    from nnwarmstart.collision import grown_corners

    xy, d1 = refiner._fine_np[0] @ ctrl, refiner._fine_np[1] @ ctrl
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    keep = np.unique(np.searchsorted(s, np.arange(0.0, s[-1], refiner.config.verify_spacing)))
    poses = np.column_stack([xy[keep], np.arctan2(d1[keep, 1], d1[keep, 0])])
    return grown_corners(refiner.vehicle, poses, refiner.verify_grow(refiner.config.verify_spacing))


def _time(fn, repeats: int = 3) -> float:
    t0 = time.thread_time()
    for _ in range(repeats):
        fn()
    return (time.thread_time() - t0) * 1e3 / repeats


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=60, help="problems per map kind (default 60)")
    p.add_argument("--resolutions", default="0.05,0.1,0.2", help="world-map cell sizes [m] (default 0.05,0.1,0.2)")
    p.add_argument("--out", type=Path, required=True, help="folder for bench_verify.json")
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from nnwarmstart import Planner
    from nnwarmstart.collision import polygons_overlap
    from nnwarmstart.machine import run_record
    from nnwarmstart.scenarios import SPLITS, GeneratedScenario
    from nnwarmstart.scenarios.parking import PARKING_SEED, parking_scenario

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_parking_world import world_problems

    planner = Planner()
    refiner = planner.pipeline.refiner
    kinds: dict[str, list] = {}
    for res in (float(r) for r in args.resolutions.split(",")):
        scenes = [GeneratedScenario(SPLITS["test"][0], k, "world", res).load() for k in range(args.n)]
        kinds[f"test, world {res:g} m"] = [(s.grid, s.start, s.goal) for s in scenes]
    parking = [parking_scenario(PARKING_SEED, k) for k in range(args.n)]
    kinds["parking, 0.1 m"] = [(s.grid, s.start, s.goal) for s in parking]
    kinds["parking, world 0.05 m"] = [(g, s, t) for _, g, s, t in world_problems(args.n, 0.05, 7)
                                      if not planner.pipeline.refiner.unverifiable_ends(g, s, t)]

    rows, lines = [], []
    for name, problems in kinds.items():
        calls = _recorded(planner, problems)
        polygon_ms = rect_ms = verify_ms = 0.0
        same = True
        for ctrl, grid, cover in calls:
            corners = _rectangles(refiner, ctrl)
            a = polygons_overlap(grid, corners)
            b = polygons_overlap(grid, corners, rectangles=True)
            same &= bool(np.array_equal(a, b))
            polygon_ms += _time(lambda: polygons_overlap(grid, corners))
            rect_ms += _time(lambda: polygons_overlap(grid, corners, rectangles=True))
            verify_ms += _time(lambda: refiner._verify(ctrl, grid, cover))
        n = max(len(calls), 1)
        rows.append({"maps": name, "verifications": len(calls), "polygon_scan_ms": polygon_ms / n,
                     "rectangle_scan_ms": rect_ms / n, "verify_ms": verify_ms / n, "same_verdicts": same})
        lines.append(f"{name:22s} {len(calls):4d} verifications: all rectangles, polygon scan {polygon_ms / n:6.2f} ms, "
                     f"rectangle scan {rect_ms / n:6.2f} ms; whole verification {verify_ms / n:6.2f} ms; "
                     f"same verdicts: {same}")
        print(lines[-1])
    args.out.mkdir(parents=True, exist_ok=True)
    record = {"benchmark": "verify", "n": args.n, "rows": rows, "output": "\n".join(lines),
              **run_record(" ".join(["python", "benchmarks/bench_verify.py", *(argv or sys.argv[1:])]))}
    (args.out / "bench_verify.json").write_text(json.dumps(record, indent=1, default=float))
    return 0 if all(r["same_verdicts"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
