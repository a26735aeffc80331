"""Agreement of the exact checker (``eval.check_feasible``) with the SDF-based judgement of the losses.

Usage: ``.venv/bin/python benchmarks/bench_checker_agreement.py [--n 300] [--seed 0] [--amplitude 0.5]``

Random cases: for each generated scenario, a tree path from random outputs ``phi`` uniform in
``[-a, a]`` with ``a`` itself uniform in ``[0, amplitude]`` (a mix of feasible and infeasible paths). Prints the agreement rate and
every disagreement with the exact checker's reasons and the SDF judge's smallest outline clearance.
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import torch
from tqdm import tqdm

from eval import check_feasible
from nnwarmstart.bspline import BSplinePath, n_outputs, tree_control_points, tree_degree
from nnwarmstart.footprint import Vehicle
from nnwarmstart.losses import feasible_by_sdf, outline_clearance, path_samples
from nnwarmstart.scenarios import generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=300, help="random cases (one per generated scenario)")
    ap.add_argument("--seed", type=int, default=0, help="generator and phi seed")
    ap.add_argument("--amplitude", type=float, default=0.3, help="largest a; phi uniform in [-a, a]")
    args = ap.parse_args()
    vehicle = Vehicle()
    rng = np.random.default_rng(args.seed)
    scenarios = generate(args.n, args.seed)
    exact, by_sdf, rows = [], [], []
    for s in tqdm(scenarios, desc="cases", leave=False):
        a = rng.uniform(0.0, args.amplitude)
        phi = rng.uniform(-a, a, n_outputs(3))
        g = np.array([s.goal.x, s.goal.y, s.goal.theta])
        ctrl = tree_control_points(g, np.float64(s.start.kappa), phi)
        f = check_feasible(BSplinePath(ctrl, tree_degree(3)), s.grid, vehicle, s.start, s.goal)
        c = torch.tensor(ctrl[None])
        sdf = torch.tensor(np.array(s.grid.sdf)[None])
        ok_sdf = bool(feasible_by_sdf(c, sdf, vehicle)[0])
        exact.append(f.ok)
        by_sdf.append(ok_sdf)
        if f.ok != ok_sdf:
            poses, _, _ = path_samples(c)
            clear = float(outline_clearance(vehicle, poses, sdf).amin())
            rows.append((s.category, f.ok, ok_sdf, f.reasons, clear))
    exact_a, sdf_a = np.array(exact), np.array(by_sdf)
    print(f"{args.n} cases: exact feasible {exact_a.mean():.1%}, SDF feasible {sdf_a.mean():.1%}, "
          f"agreement {np.mean(exact_a == sdf_a):.2%} ({len(rows)} disagreements)")
    for cat, e, sd, reasons, clear in rows:
        print(f"  {cat}: exact {'ok' if e else 'infeasible'}, SDF {'ok' if sd else 'infeasible'}; "
              f"min outline SDF {clear:+.3f} m; {'; '.join(reasons) or 'no exact failure'}")
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
