"""What the network-only plans on the ``city`` split hit when they fail.

``python benchmarks/city_failures.py --out results/city_failures [--n 1000] [--workers 2] [--weights W]``
draws each problem of the fixed ``city`` split, plans it with ``plan(refine=False)`` (the planner's order of
the network's hypotheses) and judges the plan with the exact checker on the problem's own map. A failed
plan counts as a curvature failure or a collision (the checker's first reason); for a collision it
names the occupied blobs (8-connected cells of the map) under the path's footprints and sorts the plan
by the largest: ``speck`` (every blob hit at most :data:`SPECK_M2`, the speckle squares of the noisy maps
are 0.04 m^2), ``small`` (at most 1 m^2: bollards, poles, bins) or ``large`` (curbs, buildings, parked
cars). Writes ``failures.json`` (per failed problem: category, reason, blob areas hit) and prints the
counts per category, the accuracy and the median time of ``plan(refine=False)``.

``--mirror`` plans with :class:`MirroredHypotheses` instead: the network's hypotheses for the window and
for its mirror image across the car's axis (mirrored back), interleaved, so the planner's order picks
from twice as many at the cost of a second inference (the test-time form of ``training.mirror``).
"""

from __future__ import annotations

import argparse
import collections
import json
import multiprocessing
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import label
from tqdm import tqdm

from eval.feasibility import check_feasible
from nnwarmstart import Planner
from nnwarmstart.bspline import BSplinePath
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.planning.seeds import _SeedSource
from nnwarmstart.scenarios import SPLITS
from nnwarmstart.scenarios.city_split import _footprint_zone, city_problem

#: Largest blob [m^2] counted as a speck.
SPECK_M2 = 0.2
_SEED = SPLITS["city"][0]
_PLANNER: Planner | None = None


class MirroredHypotheses(_SeedSource):
    """A network stand-in (:class:`nnwarmstart.planning.seeds._SeedSource`) whose ``plan_hypotheses`` gives
    the network's K hypotheses for the window and K for its mirror image (rows flipped; goal y, heading,
    curvature and ``kappa0`` negated), the latter mirrored back, interleaved by rank; everything else is
    the wrapped network's."""

    def plan_hypotheses(self, grid: OccupancyGrid, goal: Pose, kappa0: float = 0.0) -> list[tuple[BSplinePath, float]]:
        own = self.network.plan_hypotheses(grid, goal, kappa0)
        flipped = OccupancyGrid(np.asarray(grid.occupied)[::-1].copy(), grid.resolution, grid.origin)
        other = self.network.plan_hypotheses(flipped, Pose(goal.x, -goal.y, -goal.theta, -goal.kappa), -kappa0)
        back = [(BSplinePath(p.control_points * np.array([1.0, -1.0]), p.degree, p.knots), s) for p, s in other]
        return [pair for both in zip(own, back) for pair in both]


def _init(weights: str | None, mirror: bool) -> None:
    global _PLANNER
    from nnwarmstart.network import load_model

    _PLANNER = Planner(network=load_model(weights)) if weights else Planner()
    if mirror:
        _PLANNER.network = MirroredHypotheses(_PLANNER.network)


def _job(index: int) -> dict[str, Any]:
    assert _PLANNER is not None
    sc = city_problem(_SEED, index).scenario
    t0 = time.perf_counter()
    result = _PLANNER.plan(sc.grid, sc.start, sc.goal, refine=False)
    ms = (time.perf_counter() - t0) * 1e3
    verdict = check_feasible(result.path, sc.grid, _PLANNER.vehicle, sc.start, sc.goal)
    row: dict[str, Any] = {"index": index, "category": sc.category, "ms": round(ms, 3), "ok": verdict.ok}
    if verdict.ok:
        return row
    reason = verdict.reasons[0]
    row.update(reason=reason, kind="curvature")
    if reason.startswith("collision"):
        grid = sc.grid
        samples = result.path.sample_dense(0.05)
        poses = [Pose(float(x), float(y), float(t)) for (x, y), t in zip(samples.xy, samples.heading)]
        under = _footprint_zone(grid, poses, _PLANNER.vehicle, grid.resolution / 2)
        blobs, _ = label(grid.occupied, structure=np.ones((3, 3), dtype=bool))
        cells = np.bincount(blobs.ravel())
        hit = np.unique(blobs[under & grid.occupied])
        areas = sorted(float(cells[b]) * grid.resolution ** 2 for b in hit if b)
        row["blob_m2"] = [round(a, 3) for a in areas]
        biggest = max(areas, default=0.0)
        row["kind"] = "speck" if biggest <= SPECK_M2 else "small" if biggest <= 1.0 else "large"
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="folder for failures.json")
    ap.add_argument("--n", type=int, default=1000, help="problems of the split (default 1000)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--weights", help="checkpoint to judge (default: the bundled network)")
    ap.add_argument("--mirror", action="store_true", help="plan with the hypotheses of the window and of its mirror image")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with multiprocessing.get_context("spawn").Pool(args.workers, _init, (args.weights, args.mirror)) as pool:
        every = list(tqdm(pool.imap(_job, range(args.n), chunksize=4), total=args.n))
    rows = [r for r in every if not r["ok"]]
    counts = collections.Counter((r["category"], r["kind"]) for r in rows)
    accuracy = {cat: sum(r["ok"] for r in every if r["category"] == cat) / max(sum(r["category"] == cat for r in every), 1)
                for cat in sorted({r["category"] for r in every})}
    summary = {"n": args.n, "weights": args.weights or "bundled", "mirror": args.mirror,
               "accuracy": 1.0 - len(rows) / args.n, "accuracy_by_category": accuracy,
               "median_ms": float(np.median([r["ms"] for r in every])),
               "counts": {f"{c}/{k}": v for (c, k), v in sorted(counts.items())}, "failures": rows}
    (out / "failures.json").write_text(json.dumps(summary, indent=1))
    print(f"{len(rows)} of {args.n} network-only plans fail: accuracy {summary['accuracy']:.1%} "
          + ", ".join(f"{c} {a:.1%}" for c, a in accuracy.items()) + f"; median {summary['median_ms']:.2f} ms")
    for (cat, kind), v in sorted(counts.items()):
        print(f"  {cat:11s} {kind:10s} {v}")


if __name__ == "__main__":
    main()
