"""CasADi/IPOPT refinement: build time, per-call time, iterations, statuses and exact feasibility.

``python benchmarks/bench_refine.py [--n 200] [--interpreted] [--json out.json]``

Scenarios are the first ``n`` of a fixed split (``SPLITS``; default ``test``). Seeds, each refined once:
``naive`` (``tree_path(..., phi=0)``), ``fit`` (least-squares fit of the tree spline to the scenario's
feasible reference: a stand-in for a good network output) and ``fit+<sigma>`` (the fit with Gaussian
noise of sigma metres on its inner control points: a worse network), and ``network`` (the trained
network's output: ``--weights`` or the bundled weights). Per seed kind it reports the
median / p95 wall and CPU (this thread's) time of ``Refiner.refine`` (the whole call, including the map's spline
field; the grid's SDF is computed beforehand, once per map, and timed apart), the solver calls alone, each step's share (field build, NLP solve, verification, Python overhead:
:class:`StepTimer`), iterations, status counts, and how many ``solved`` paths pass the exact checker
(``eval.feasibility.check_feasible``, docs/design.md §7). The machine's load average is printed: timings on a
shared machine are noisy, CPU time less so.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eval.feasibility import check_feasible
from nnwarmstart.bspline import n_outputs, tree_path
from nnwarmstart.footprint import Vehicle
from nnwarmstart.scenarios import SPLITS, generate
from optimizer import Refiner, RefinerConfig
from optimizer.fit import fit_reference, perturb
from nnwarmstart.machine import Recorder


class StepTimer:
    """Wall and CPU (this thread's) time of the refiner's steps, by wrapping its methods on the instance:
    ``field`` (pooled grid, SDF and spline coefficients, for the SQP and, on a fallback, for IPOPT), ``verify`` (the exact check of a result); the NLP
    solve is ``RefineResult.solve_ms``; the rest of ``total_ms`` is Python overhead (input checks, seeds,
    bounds, end allowances, result)."""

    def __init__(self, refiner: Refiner) -> None:
        import optimizer.refine as module

        self.wall = {"field": 0.0, "verify": 0.0}
        self.cpu = {"field": 0.0, "verify": 0.0}
        self._module = module
        self._originals = (module.pooled_grid, module.spline_field)
        refiner._verify = self._timed("verify", refiner._verify)
        refiner._near_field = self._timed("field", refiner._near_field)
        module.pooled_grid = self._timed("field", module.pooled_grid)
        module.spline_field = self._timed("field", module.spline_field)

    def _timed(self, step: str, fn):
        def wrapper(*args, **kwargs):
            w0, c0 = time.perf_counter(), time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall[step] += (time.perf_counter() - w0) * 1e3
                self.cpu[step] += (time.thread_time() - c0) * 1e3
        return wrapper

    def take(self) -> dict[str, float]:
        """Wall and CPU milliseconds per step since the last call, then reset."""
        out = {f"{k}_ms": v for k, v in self.wall.items()} | {f"{k}_cpu_ms": v for k, v in self.cpu.items()}
        for d in (self.wall, self.cpu):
            for k in d:
                d[k] = 0.0
        return out

    def close(self) -> None:
        self._module.pooled_grid, self._module.spline_field = self._originals


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "mean": float(np.mean(a))}


def seeds_for(kind: str, scenarios: list, rng: np.random.Generator, n_control: int, weights: Path | None = None) -> list:
    """Seed paths of one kind (``naive``, ``fit``, ``fit+<sigma>`` or ``network``) for every scenario."""
    depth = int(np.log2(n_control - 4))
    if kind == "network":
        from nnwarmstart.network import PlannerNet

        if weights is None:
            net = PlannerNet.default()
        else:
            from nnwarmstart.checkpoint import load_model

            net = load_model(weights)
        return [net.plan_local(sc.grid, sc.goal, sc.start.kappa) for sc in scenarios]
    out = []
    for sc in scenarios:
        if kind == "naive":
            out.append(tree_path(sc.start, sc.goal, np.zeros(n_outputs(depth)), depth))
            continue
        seed = fit_reference(sc.start, sc.goal, sc.reference, n_control)
        if kind.startswith("fit+"):
            seed = perturb(seed, float(kind[4:]), rng)
        elif kind != "fit":
            raise ValueError(f"unknown seed kind {kind!r}")
        out.append(seed)
    return out


def run(n: int, kinds: list[str], config: RefinerConfig, seed: int = 0, progress: bool = True,
        split: str = "test", weights: Path | None = None) -> dict:
    """Refine every scenario from every seed kind; returns the figures as a JSON-ready dict."""
    vehicle = Vehicle()
    split_seed, _ = SPLITS[split]
    scenarios = generate(n, split_seed)
    sdf_ms = []
    for sc in scenarios:  # computed once per map (the network's input needs it too), timed apart
        t0 = time.perf_counter()
        sc.grid.sdf
        sdf_ms.append((time.perf_counter() - t0) * 1e3)
    t0 = time.perf_counter()
    refiner = Refiner(vehicle, config)
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    result: dict = {"n": n, "split": split, "config": {k: v for k, v in vars(config).items()}, "build_s": build_s,
                    "sdf_ms": _stats(sdf_ms), "kinds": {}}
    for kind in kinds:
        seeds = seeds_for(kind, scenarios, rng, config.n_control, weights)
        rows = []
        timer = StepTimer(refiner)
        for sc, s in tqdm(list(zip(scenarios, seeds)), desc=kind, disable=not progress, leave=False):
            timer.take()
            c0 = time.thread_time()
            res = refiner.refine(sc.grid, sc.start, sc.goal, s)
            cpu_ms = (time.thread_time() - c0) * 1e3
            steps = timer.take()
            seed_ok = check_feasible(s, sc.grid, vehicle, sc.start, sc.goal).ok
            exact_ok = check_feasible(res.path, sc.grid, vehicle, sc.start, sc.goal).ok if res.solved else None
            max_k = float(np.abs(res.path.sample(512).kappa).max())
            seed_k = float(np.abs(s.sample(512).kappa).max())
            rows.append({"category": sc.category, "status": res.status, "iterations": res.iterations,
                         "max_kappa": max_k, "seed_max_kappa": seed_k,
                         "total_ms": res.total_ms, "solve_ms": res.solve_ms, "cpu_ms": cpu_ms, **steps,
                         "other_ms": res.total_ms - res.solve_ms - steps["field_ms"] - steps["verify_ms"],
                         "seed_feasible": seed_ok, "solved_feasible": exact_ok})
        timer.close()
        solved = [r for r in rows if r["status"] == "solved"]
        passed = sum(1 for r in solved if r["solved_feasible"])
        by_cat: dict[str, list[int]] = {}
        for r in rows:
            c = by_cat.setdefault(r["category"], [0, 0])
            c[0] += r["status"] == "solved" and bool(r["solved_feasible"])
            c[1] += 1
        result["kinds"][kind] = {
            "total_ms": _stats([r["total_ms"] for r in rows]),
            "solve_ms": _stats([r["solve_ms"] for r in rows]),
            "cpu_ms": _stats([r["cpu_ms"] for r in rows]),
            "steps": {step: _stats([r[step] for r in rows]) for step in
                      ("field_ms", "field_cpu_ms", "verify_ms", "verify_cpu_ms", "other_ms")},
            "iterations": _stats([r["iterations"] for r in rows]),
            "status": dict(Counter(r["status"] for r in rows)),
            "seed_feasible": sum(r["seed_feasible"] for r in rows),
            "solved": len(solved),
            "solved_pass_exact": passed,
            "solved_pass_rate": passed / len(solved) if solved else float("nan"),
            "feasible_after_refine": passed,
            "by_category_feasible": {k: f"{v[0]}/{v[1]}" for k, v in sorted(by_cat.items())},
            "solved_mean_max_kappa": float(np.mean([r["max_kappa"] for r in solved])) if solved else float("nan"),
            "seed_mean_max_kappa": float(np.mean([r["seed_max_kappa"] for r in rows])),
            "rows": rows,
        }
    result["load_average"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return result


def report(result: dict) -> str:
    lines = [f"Refiner build {result['build_s']:.2f} s; {result['n']} {result['split']} scenarios; load average "
             f"{result['load_average']:.2f} (2 cores); grid SDF (once per map, not in the refine times) "
             f"median {result['sdf_ms']['median']:.2f} ms"]
    for kind, k in result["kinds"].items():
        t, s, c, it = k["total_ms"], k["solve_ms"], k["cpu_ms"], k["iterations"]
        lines.append(
            f"  {kind:>9}: refine wall median {t['median']:.1f} ms, p95 {t['p95']:.1f} ms (solver calls {s['median']:.2f} / "
            f"{s['p95']:.1f}); CPU median {c['median']:.1f} ms, p95 {c['p95']:.1f}; iterations median {it['median']:.0f}, "
            f"p95 {it['p95']:.0f}; status {k['status']}; seeds feasible {k['seed_feasible']}/{result['n']}; "
            f"solved passing the exact checker {k['solved_pass_exact']}/{k['solved']} "
            f"({100 * k['solved_pass_rate']:.1f} %); mean max |kappa| solved {k['solved_mean_max_kappa']:.3f} "
            f"(seeds {k['seed_mean_max_kappa']:.3f}); feasible after refinement by category {k['by_category_feasible']}")
        st, total = k["steps"], t["mean"]
        share = {"field": st["field_ms"]["mean"], "NLP solve": s["mean"], "verification": st["verify_ms"]["mean"],
                 "python overhead": st["other_ms"]["mean"]}
        lines.append("             steps (mean wall ms, share of the mean call): " + ", ".join(
            f"{name} {v:.2f} ({100 * v / total:.0f} %)" for name, v in share.items())
            + f"; CPU medians: field {st['field_cpu_ms']['median']:.2f}, verification {st['verify_cpu_ms']['median']:.2f}, "
              f"whole call {c['median']:.2f}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200, help="scenarios (default 200)")
    ap.add_argument("--split", default="test", choices=sorted(SPLITS), help="scenario split (default test)")
    ap.add_argument("--kinds", default="naive,fit,fit+0.2", help="seed kinds, comma separated (default naive,fit,fit+0.2)")
    ap.add_argument("--interpreted", action="store_true",
                    help="RefinerConfig(compile=False): CasADi's virtual machine instead of gcc-compiled functions")
    ap.add_argument("--time-limit", type=float, default=None, help="IPOPT time limit per call [s] (default: config's)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a RefinerConfig field (repeatable), e.g. --set n_discs=6 --set margin=0.08")
    ap.add_argument("--optimise", action="store_true",
                    help="IPOPT's own acceptable-stop tolerances instead of stopping at the first feasible iterate")
    ap.add_argument("--seed", type=int, default=0, help="seed of the perturbation noise")
    ap.add_argument("--weights", type=Path, default=None,
                    help="network checkpoint for the 'network' seed kind (default: the bundled weights)")
    ap.add_argument("--json", type=Path, default=None, help="write all figures (and per-call rows) to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_refine", args.json)
    changes: dict = {"compile": not args.interpreted}
    if args.time_limit is not None:
        changes["time_limit"] = args.time_limit
    if args.optimise:
        changes.update(acceptable_iter=15, acceptable_tol=1e-6, acceptable_compl_inf_tol=1e-2)
    for item in args.set:
        name, _, value = item.partition("=")
        if name not in RefinerConfig.__dataclass_fields__:
            ap.error(f"--set: RefinerConfig has no field {name!r}")
        default = getattr(RefinerConfig(), name)
        changes[name] = type(default)(value) if not isinstance(default, bool) else value.lower() in ("1", "true", "yes")
    cfg = RefinerConfig(**changes)
    result = run(args.n, [k.strip() for k in args.kinds.split(",") if k.strip()], cfg, args.seed, split=args.split,
                 weights=args.weights)
    print(report(result))
    rec.finish(result)


if __name__ == "__main__":
    main()
