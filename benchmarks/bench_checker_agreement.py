"""Agreement of the exact checker (``eval.check_feasible``) with independent judgements on random cases.

Usage: ``python benchmarks/bench_checker_agreement.py [--against shapely|sdf] [--n 5000] [--seed 0]``

``--against shapely`` (default): random maps (resolution 0.05, 0.1 or 0.2 m, random origin) with cells
placed where the car's corners pass (many near-contact cases), random paths (pose arrays on arcs
0.02-0.4 m apart, or tree splines). The checker's collision verdict is compared with two shapely
computations that share no code with it:

* ``truth``: the footprint rectangle placed every 2 mm along the true motion (the generating arcs, or the
  spline evaluated densely), its exact distance to the union of the occupied cells (``shapely.distance``);
  collision when that distance is at most ``CONTACT_TOLERANCE``. The checker must never accept a case the
  truth rejects; it may reject a case within the near-contact band (``--band``, or twice the case's largest
  sweep allowance when that is more: its swept hulls are conservative by about the allowance, under 1 mm on
  paths the car can drive, centimetres on splines whose curvature changes fast), reported apart.
* ``same rule``: shapely polygons of exactly the footprints and grown swept hulls the checker tests
  (a hull that touches a cell is re-tested as 16 shorter steps, as the checker does), against the cells;
  a check of the polygon geometry (fcl and the separating-axis test) alone.

``--against sdf``: the earlier comparison with the SDF judgement of the losses (``feasible_by_sdf``).
The machine's load average is printed: the run time is not the point here.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
import shapely

from eval import check_feasible
from eval.feasibility import substeps, trace
from nnwarmstart.bspline import BSplinePath, tree_path
from nnwarmstart.collision import CONTACT_TOLERANCE, sweep_allowance, sweep_polygons
from nnwarmstart.footprint import Vehicle
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.machine import Recorder

V = Vehicle()


def _arc_motion(rng: np.random.Generator, start: np.ndarray, n_seg: int, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses at the nodes (n_seg + 1, 3) and the true motion every <= 2 mm (F, 3): constant curvature per segment."""
    fine_step = 0.002
    nodes, fine = [start], [start[None]]
    p = start.copy()
    for _ in range(n_seg):
        k = float(rng.uniform(-1.0, 1.0) * V.kappa_max) if rng.random() < 0.8 else 0.0
        m = max(int(math.ceil(spacing / fine_step)), 1)
        u = np.arange(1, m + 1) * (spacing / m)
        half = 0.5 * k * u
        chord = u * np.sinc(half / math.pi)  # 2 sin(k u / 2) / k, stable as k -> 0
        seg = np.column_stack([p[0] + chord * np.cos(p[2] + half), p[1] + chord * np.sin(p[2] + half), p[2] + k * u])
        fine.append(seg)
        p = seg[-1].copy()
        nodes.append(p)
    return np.array(nodes), np.vstack(fine)


def random_case(seed: int, k: int) -> tuple[OccupancyGrid, object, np.ndarray, Pose, Pose]:
    """Case ``k`` of ``seed``: (grid, path, true motion (F, 3), start, goal)."""
    rng = np.random.default_rng([seed, k])
    res = float(rng.choice([0.05, 0.1, 0.2]))
    size = int(round(18.0 / res))
    origin = (float(rng.uniform(-9.5, -8.5)), float(rng.uniform(-9.5, -8.5)))
    start = np.array([rng.uniform(-3, -1), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)])
    if rng.random() < 0.5:
        spacing = float(rng.uniform(0.02, 0.4))
        nodes, fine = _arc_motion(rng, start, max(int(6.0 / spacing), 2), spacing)
        path: object = nodes
    else:
        s0 = Pose(*start)
        g = Pose(float(rng.uniform(5, 8)), float(rng.uniform(-3, 3)), float(rng.uniform(-1, 1))).to_world(s0)
        path = tree_path(s0, g, rng.uniform(-0.3, 0.3, 14))
        n = 4096
        smp = path.sample(n)
        while np.max(np.diff(smp.s)) > 0.002:
            n *= 2
            smp = path.sample(n)
        fine = smp.poses[:, :3]
    occ = np.zeros((size, size), dtype=bool)
    sub = fine[rng.choice(fine.shape[0], size=int(rng.integers(1, 3)))]
    # cells beside the car's path, from touching distance to half a metre: a mix near contact
    side = rng.choice([-1.0, 1.0], sub.shape[0]) * (0.5 * V.width + rng.uniform(-0.05, 0.8, sub.shape[0]))
    along = rng.uniform(-V.rear, V.front, sub.shape[0])
    c, s_ = np.cos(sub[:, 2]), np.sin(sub[:, 2])
    pick = np.column_stack([sub[:, 0] + along * c - side * s_, sub[:, 1] + along * s_ + side * c])
    j = np.floor((pick[:, 0] - origin[0]) / res).astype(int)
    i = np.floor((pick[:, 1] - origin[1]) / res).astype(int)
    ok = (i >= 0) & (i < size) & (j >= 0) & (j < size)
    occ[i[ok], j[ok]] = True
    grid = OccupancyGrid(occ, res, origin)
    first, last = fine[0], fine[-1]
    return grid, path, fine, Pose(*first), Pose(*last)


def _cells(grid: OccupancyGrid):
    i, j = np.nonzero(grid.occupied)
    r, (ox, oy) = grid.resolution, grid.origin
    return shapely.union_all(shapely.box(ox + j * r, oy + i * r, ox + (j + 1) * r, oy + (i + 1) * r))


def _footprints(poses: np.ndarray):
    return shapely.polygons(V.corners(poses))


def _hulls(vertices: np.ndarray):
    return shapely.convex_hull(shapely.multipoints(vertices))


def judge(seed: int, k: int) -> dict[str, object]:
    """The checker's verdict and the two shapely verdicts for case ``k``."""
    grid, path, fine, start, goal = random_case(seed, k)
    f = check_feasible(path, grid, V, start, goal)
    checker = any(r.startswith("collision") for r in f.reasons)
    cells = _cells(grid)
    shapely.prepare(cells)
    d_true = float(np.min(shapely.distance(_footprints(fine), cells)))
    tr = trace(path, 0.1, V.kappa_max)
    grow = sweep_allowance(V, np.diff(tr.foot_s), tr.step_kappa, tr.step_dkappa)
    d_foot = shapely.distance(_footprints(tr.foot), cells)
    d_hull = shapely.distance(_hulls(sweep_polygons(V, tr.foot, grow)), cells)
    d_rule = float(np.min(d_foot))
    for k in np.flatnonzero((d_hull <= CONTACT_TOLERANCE) & (d_foot[:-1] > CONTACT_TOLERANCE) & (d_foot[1:] > CONTACT_TOLERANCE)):
        sub, g = substeps(path, tr, int(k), V)  # the checker re-tests such a step as 16 shorter ones
        d_rule = min(d_rule, float(np.min(shapely.distance(_hulls(sweep_polygons(V, sub, g)), cells))))
    return {"kind": "spline" if isinstance(path, BSplinePath) else "poses", "checker": checker,
            "d_true": d_true, "d_rule": d_rule, "allowance": float(np.max(grow, initial=0.0))}


def run_shapely(n: int, seed: int, band: float) -> None:
    t0 = time.perf_counter()
    rows = [judge(seed, k) for k in range(n)]
    tol = CONTACT_TOLERANCE
    checker = np.array([r["checker"] for r in rows])
    d_true = np.array([r["d_true"] for r in rows])
    d_rule = np.array([r["d_rule"] for r in rows])
    truth = d_true <= tol
    false_accept = ~checker & truth
    allowance = np.array([r["allowance"] for r in rows])
    in_band = (d_true > tol) & (d_true <= np.maximum(band, 2.0 * allowance))
    outside = ~in_band
    agree = checker == truth
    rule_clear = (d_rule < 0.5 * tol) | (d_rule > 3 * tol)
    rule_agree = checker == (d_rule <= tol)
    print(f"{n} random cases ({sum(r['kind'] == 'spline' for r in rows)} splines, "
          f"{sum(r['kind'] == 'poses' for r in rows)} pose arrays): {truth.mean():.1%} collide, "
          f"{np.mean(d_true <= 0.01):.1%} within 1 cm of contact; {time.perf_counter() - t0:.0f} s")
    print(f"truth (footprints every 2 mm along the true motion, shapely): agreement {agree[outside].mean():.2%} "
          f"on {outside.sum()} cases outside the near-contact band; false accepts {false_accept.sum()} "
          f"(of {n}); {in_band.sum()} cases in the band, of which the checker rejects {checker[in_band].sum()}")
    print(f"same rule (shapely on the checker's footprints and grown hulls): agreement "
          f"{rule_agree[rule_clear].mean():.2%} on {rule_clear.sum()} cases ({(~rule_clear).sum()} within the "
          f"{tol:g} m rounding band)")
    for k in np.flatnonzero((~agree & outside) | false_accept | (~rule_agree & rule_clear)):
        print(f"  case {k}: {rows[k]}")


def run_sdf(n: int, seed: int, amplitude: float) -> None:
    import torch

    from nnwarmstart.bspline import n_outputs, tree_control_points, tree_degree
    from nnwarmstart.losses import feasible_by_sdf
    from nnwarmstart.scenarios import generate

    rng = np.random.default_rng(seed)
    exact, by_sdf = [], []
    for s in generate(n, seed):
        a = rng.uniform(0.0, amplitude)
        phi = rng.uniform(-a, a, n_outputs(3))
        g = np.array([s.goal.x, s.goal.y, s.goal.theta])
        ctrl = tree_control_points(g, np.float64(s.start.kappa), phi)
        exact.append(check_feasible(BSplinePath(ctrl, tree_degree(3)), s.grid, V, s.start, s.goal).ok)
        by_sdf.append(bool(feasible_by_sdf(torch.tensor(ctrl[None]), torch.tensor(np.array(s.grid.sdf)[None]), V)[0]))
    e, d = np.array(exact), np.array(by_sdf)
    print(f"{n} cases: exact feasible {e.mean():.1%}, SDF feasible {d.mean():.1%}, agreement {np.mean(e == d):.2%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", choices=("shapely", "sdf"), default="shapely", help="the independent judgement")
    ap.add_argument("--n", type=int, default=5000, help="random cases")
    ap.add_argument("--seed", type=int, default=0, help="seed of the cases")
    ap.add_argument("--band", type=float, default=0.002, help="[m] near-contact band excluded from the truth agreement")
    ap.add_argument("--amplitude", type=float, default=0.3, help="(sdf) largest a; phi uniform in [-a, a]")
    ap.add_argument("--json", default=None, help="also write what it prints, the command and the machine to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_checker_agreement", args.json)
    if args.against == "shapely":
        run_shapely(args.n, args.seed, args.band)
    else:
        run_sdf(args.n, args.seed, args.amplitude)
    print(f"load average: {os.getloadavg()}")
    rec.finish()


if __name__ == "__main__":
    main()
