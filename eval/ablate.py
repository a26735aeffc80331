"""Ablations: what the warm start, the tree depth, the optimizer's sample count, knot insertion, the
number of hypotheses per inference, each stage of the planning pipeline and its schedule buy.

Each study returns rows (one per setting) with the same columns: success and accuracy (exact
checker), time and iterations; :func:`write_ablation` writes every table and a plot per study.
:func:`pipeline_stages` is the exception in kind: one row per stage that ends a plan (the first
hypothesis, a later one, the search seed, the search path alone, nothing), with the share of problems
it ends and what every stage cost on them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from nnwarmstart.bspline import n_outputs, tree_path
from nnwarmstart.errors import InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.scenarios import Scenario

from .feasibility import check_feasible
from .metrics import time_stats


def _seed_paths(network: Any, scenarios: Sequence[Scenario]) -> tuple[list[Any], float]:
    """Network seeds for all scenarios (one batch) and the median per-scenario inference time [ms]."""
    times, paths = [], []
    for sc in scenarios:
        t0 = time.perf_counter()
        paths.append(network.plan_local(sc.grid, sc.goal, sc.start.kappa))
        times.append((time.perf_counter() - t0) * 1e3)
    return paths, float(np.median(times))


def _refine_rows(refiner: Any, scenarios: Sequence[Scenario], seeds: Sequence[Any], vehicle: Vehicle,
                 progress: Callable[[Any], Any]) -> dict[str, Any]:
    solved, feasible, ms, iters = [], [], [], []
    for sc, seed in progress(list(zip(scenarios, seeds))):
        r = refiner.refine(sc.grid, sc.start, sc.goal, seed)
        solved.append(r.solved)
        path = r.path if r.solved else seed
        feasible.append(check_feasible(path, sc.grid, vehicle, sc.start, sc.goal).ok)
        ms.append(r.total_ms)
        iters.append(r.iterations)
    t = time_stats(ms)
    return {"n": len(scenarios), "solved": float(np.mean(solved)), "accuracy": float(np.mean(feasible)),
            "time_ms_median": t["median"], "time_ms_p95": t["p95"], "iterations_median": float(np.median(iters)),
            "iterations_mean": float(np.mean(iters))}


def warm_start(network: Any, refiner: Any, scenarios: Sequence[Scenario], vehicle: Vehicle,
               progress: Callable[[Any], Any] = iter) -> list[dict[str, Any]]:
    """(1) the refiner from network seeds against the naive ``phi = 0`` tree seed."""
    seeds, _ = _seed_paths(network, scenarios)
    depth = network.depth
    naive = [tree_path(sc.start, sc.goal, np.zeros(n_outputs(depth)), depth) for sc in scenarios]
    return [{"setting": "network seed", **_refine_rows(refiner, scenarios, seeds, vehicle, progress)},
            {"setting": "naive seed (phi = 0)", **_refine_rows(refiner, scenarios, naive, vehicle, progress)}]


def refiner_variants(network: Any, refiner: Any, scenarios: Sequence[Scenario], vehicle: Vehicle, field: str,
                     values: Sequence[int], progress: Callable[[Any], Any] = iter) -> list[dict[str, Any]]:
    """(3)/(4) the refiner from network seeds with one config field (``n_samples``, ``extra_knots``) varied."""
    from optimizer import Refiner

    seeds, _ = _seed_paths(network, scenarios)
    rows = []
    for v in values:
        cfg = dataclasses.replace(refiner.config, **{field: v})
        variant = Refiner(vehicle, cfg)
        rows.append({"setting": f"{field} = {v}", "build_s": variant.build_s,
                     **_refine_rows(variant, scenarios, seeds, vehicle, progress)})
    return rows


def depth_study(models: dict[int, Any], refiner_for: Callable[[int], Any], scenarios: Sequence[Scenario],
                vehicle: Vehicle, progress: Callable[[Any], Any] = iter) -> list[dict[str, Any]]:
    """(2) one small model per tree depth: network-only accuracy and inference time, and refined accuracy."""
    rows = []
    for depth, model in sorted(models.items()):
        seeds, infer_ms = _seed_paths(model, scenarios)
        net_ok = [check_feasible(p, sc.grid, vehicle, sc.start, sc.goal).ok for sc, p in zip(scenarios, seeds)]
        ref = _refine_rows(refiner_for(depth), scenarios, seeds, vehicle, progress)
        rows.append({"setting": f"D = {depth}", "n": len(scenarios), "network_accuracy": float(np.mean(net_ok)),
                     "inference_ms_median": infer_ms, "parameters": int(model.n_parameters),
                     **{f"refined_{k}": v for k, v in ref.items() if k != "n"}})
    return rows


def hypotheses_study(network: Any, refiner: Any, scenarios: Sequence[Scenario], vehicle: Vehicle,
                     ks: Sequence[int], progress: Callable[[Any], Any] = iter) -> list[dict[str, Any]]:
    """(5) K hypotheses: one network with K_max hypotheses, truncated to its top-k scored ones per k.

    Per scenario, every hypothesis of ``network.plan_hypotheses`` is judged by the exact checker once
    and the refiner runs on them in score order until one is refined and judged feasible (each result
    is reused for every k). Per k: ``network_accuracy`` (some of the top k is feasible),
    ``network_best_accuracy`` (the best-scored one is: the same for every k, truncation keeps it),
    ``refined_accuracy`` (one of the top k, refined in score order, is), ``refined_time_ms_median``
    (refinement time summed over the tries until the first success, or over all k), ``refined_tries_mean``,
    and ``inference_ms_median``: single-scenario ``plan_hypotheses`` of a k-hypothesis network of the
    same architecture (seeded weights: the time does not depend on them). k above K_max is skipped."""
    from nnwarmstart.network import PlannerNet

    k_max = int(getattr(network, "hypotheses", 1))
    ks = sorted({int(k) for k in ks if 1 <= int(k) <= k_max})
    if not ks:
        return []
    hyps, feasible = [], []
    for sc in scenarios:
        ranked = network.plan_hypotheses(sc.grid, sc.goal, sc.start.kappa)
        hyps.append([p for p, _ in ranked])
        feasible.append([check_feasible(p, sc.grid, vehicle, sc.start, sc.goal).ok for p, _ in ranked])
    tries: list[list[tuple[bool, float]]] = []  # per scenario: (refined and feasible, ms) in score order
    for sc, paths in progress(list(zip(scenarios, hyps))):
        done = []
        for path in paths[:max(ks)]:
            r = refiner.refine(sc.grid, sc.start, sc.goal, path)
            ok = bool(r.solved and check_feasible(r.path, sc.grid, vehicle, sc.start, sc.goal).ok)
            done.append((ok, float(r.total_ms)))
            if ok:
                break
        tries.append(done)
    rows = []
    for k in ks:
        if isinstance(network, PlannerNet) and k != k_max:
            import torch

            torch.manual_seed(k)
            timed = PlannerNet.from_config(dataclasses.replace(network.config, hypotheses=k), network.vehicle).eval()
        else:
            timed = network
        times = []
        for sc in scenarios:
            t0 = time.perf_counter()
            timed.plan_hypotheses(sc.grid, sc.goal, sc.start.kappa)
            times.append((time.perf_counter() - t0) * 1e3)
        ok, ms, n_tries = [], [], []
        for done in tries:
            first = done[:k]
            ok.append(any(o for o, _ in first))
            ms.append(sum(t for _, t in first))
            n_tries.append(len(first))
        rows.append({"setting": f"K = {k}" + (f" (top {k} of {k_max})" if k != k_max else ""), "n": len(scenarios),
                     "network_accuracy": float(np.mean([any(f[:k]) for f in feasible])),
                     "network_best_accuracy": float(np.mean([f[0] for f in feasible])),
                     "refined_accuracy": float(np.mean(ok)), "refined_time_ms_median": float(np.median(ms)),
                     "refined_tries_mean": float(np.mean(n_tries)), "inference_ms_median": float(np.median(times))})
    return rows


#: The rows of :func:`pipeline_stages`: (label, test on a plan's status and seed source).
PIPELINE_ROWS: tuple[tuple[str, Callable[[str, str | None], bool]], ...] = (
    ("solved by hypothesis 1", lambda st, src: st == "refined" and src == "network[0]"),
    ("solved by a later hypothesis", lambda st, src: st == "refined" and bool(src) and src.startswith("network[")
     and src != "network[0]"),
    ("solved from the search seed", lambda st, src: st == "refined" and src == "search"),
    ("search path only (search_only)", lambda st, src: st == "search_only"),
    ("failed", lambda st, src: st == "failed"),
    ("all", lambda st, src: True),
)


def pipeline_stages(planner: Any, scenarios: Sequence[Scenario], vehicle: Vehicle,
                    progress: Callable[[Any], Any] = iter, budget_ms: float | None = None) -> list[dict[str, Any]]:
    """(6) the contribution of each pipeline stage: ``Planner.plan`` on every scenario (``budget_ms``, default
    the planner's), grouped by the stage that ended the plan. Per row: ``share`` of all problems,
    ``accuracy`` (exact checker) and the CPU time of the whole plan (the budget's clock) of the plans
    in it, and the mean CPU time [ms] each stage cost them (``network_ms``: input checks and inference;
    ``refine_network_ms``: every hypothesis refined; ``search_ms``; ``refine_search_ms``), with the
    mean number of hypotheses refined."""
    plans = []
    for sc in progress(list(scenarios)):
        r = planner.plan(sc.grid, sc.start, sc.goal, budget_ms=budget_ms)
        ok = check_feasible(r.plan, sc.grid, vehicle, sc.start, sc.goal).ok
        plans.append((r, ok))
    rows = []
    for label, test in PIPELINE_ROWS:
        mine = [(r, ok) for r, ok in plans if test(r.status, r.seed_source)]
        t = time_stats([r.stage_ms["total"] for r, _ in mine])

        def mean(key: str) -> float:
            return float(np.mean([r.stage_ms.get(key, 0.0) for r, _ in mine])) if mine else float("nan")

        rows.append({"setting": label, "n": len(mine), "share": len(mine) / len(plans),
                     "accuracy": float(np.mean([ok for _, ok in mine])) if mine else float("nan"),
                     "time_ms_median": t["median"],
                     "time_ms_p95": t["p95"], "network_ms": mean("prepare") + mean("network"),
                     "refine_network_ms": mean("refine_network"), "search_ms": mean("search"),
                     "refine_search_ms": mean("refine_search"),
                     "hypotheses_refined": float(np.mean([sum(a.source != "search" for a in r.attempts)
                                                          for r, _ in mine])) if mine else float("nan")})
    return rows


#: The rows of :func:`pipeline_schedules`: (label, ``PlannerOptions`` fields changed, seed source).
SCHEDULE_ROWS: tuple[tuple[str, dict[str, Any], str], ...] = (
    ("sequential (hypotheses to 40 ms each, then the search)", {"schedule": "sequential"}, "network"),
    ("anytime (25 ms slices, search slices 40 ms)", {"schedule": "anytime"}, "network"),
    ("anytime, search slices 20 ms", {"schedule": "anytime", "search_slice_ms": 20.0}, "network"),
    ("anytime, 15 ms slices, search slices 60 ms", {"schedule": "anytime", "slice_ms": 15.0, "search_slice_ms": 60.0},
     "network"),
    ("anytime, 40 ms slices", {"schedule": "anytime", "slice_ms": 40.0}, "network"),
    ("anytime, a second slice at once when nearly feasible", {"schedule": "anytime", "promising_m": 0.3}, "network"),
    ("anytime, hypotheses shuffled", {"schedule": "anytime"}, "shuffled"),
    ("sequential, hypotheses shuffled", {"schedule": "sequential"}, "shuffled"),
    ("anytime, naive phi = 0 seed only", {"schedule": "anytime"}, "naive"),
    ("sequential, naive phi = 0 seed only", {"schedule": "sequential"}, "naive"),
)


def pipeline_schedules(planner: Any, scenarios: Sequence[Scenario], vehicle: Vehicle,
                       progress: Callable[[Any], Any] = iter, budget_ms: float | None = None,
                       settings: Sequence[tuple[str, dict[str, Any], str]] = SCHEDULE_ROWS) -> list[dict[str, Any]]:
    """(7) how the budget is spent: ``Planner.plan`` on every scenario for each schedule and seed source of
    ``settings`` (:data:`SCHEDULE_ROWS`: the sequential schedule beside the anytime one and its slice
    lengths, and the pipeline with bad seeds: the network's hypotheses shuffled, the naive ``phi = 0``
    seed alone). Per row: accuracy (exact checker), how the plans ended, results that claim success and
    fail the checker, the plans' CPU time (median, p95, max) and the largest overrun of the budget [ms],
    how often the search ended ``no_path`` (a proof; every generated problem has a feasible path) and
    the share of plans with a found search path whose refinement succeeded."""
    from nnwarmstart.planning import Pipeline
    from nnwarmstart.planning.seeds import seed_network

    base_options, base_pipeline, base_network = planner.options, planner.pipeline, planner.network
    budget = base_options.budget_ms if budget_ms is None else float(budget_ms)
    rows = []
    try:
        for label, changes, kind in settings:
            options = dataclasses.replace(base_options, reverse="never", **changes)  # the forward budget alone
            planner.options, planner.network = options, seed_network(base_network, kind)
            planner.pipeline = Pipeline(planner.refiner, planner.vehicle, options)
            plans = []
            for sc in progress(list(scenarios)):
                r = planner.plan(sc.grid, sc.start, sc.goal, budget_ms=budget)
                ok = r.status != "failed" and check_feasible(r.plan, sc.grid, vehicle, sc.start, sc.goal).ok
                plans.append((r, ok))
            cpu = [r.stage_ms["total"] for r, _ in plans]
            found = [r for r, _ in plans if r.search_status == "found"]
            rows.append({"setting": label, "seeds": kind, "n": len(plans),
                         "accuracy": float(np.mean([ok for _, ok in plans])),
                         "refined": sum(r.status == "refined" for r, _ in plans),
                         "search_only": sum(r.status == "search_only" for r, _ in plans),
                         "failed": sum(r.status == "failed" for r, _ in plans),
                         "false_successes": sum(r.status != "failed" and not ok for r, ok in plans),
                         "cpu_ms_median": float(np.median(cpu)), "cpu_ms_p95": float(np.percentile(cpu, 95)),
                         "cpu_ms_max": float(np.max(cpu)), "max_overrun_ms": float(np.max(cpu) - budget),
                         "no_path": sum(r.search_status == "no_path" for r, _ in plans),
                         "search_found": len(found),
                         "search_refined": (float(np.mean([r.status == "refined" for r in found])) if found
                                            else float("nan"))})
    finally:
        planner.options, planner.pipeline, planner.network = base_options, base_pipeline, base_network
    return rows


def table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table of ``rows`` (floats to 3 significant decimals, shares as %)."""
    cols = list(rows[0])

    def cell(k: str, v: Any) -> str:
        if isinstance(v, float):
            if v != v:
                return "-"
            if k in ("solved", "accuracy", "share", "search_refined", "success") or k.endswith("_accuracy") \
                    or k.endswith("_solved") or k.startswith("share_"):
                return f"{100 * v:.1f} %"
            return f"{v:.2f}"
        return str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cell(k, r.get(k)) for k in cols) + " |" for r in rows]
    return "\n".join(lines)


def plot_study(rows: Sequence[dict[str, Any]], title: str, path: str | Path) -> Path:
    """Accuracy (bars) and median time (line) per setting."""
    from nnwarmstart.plotting import save_figure, use_agg

    plt = use_agg()
    labels = [r["setting"] for r in rows]
    acc_key = next(k for k in ("accuracy", "success", "network_accuracy") if k in rows[0])
    t_key = next(k for k in ("time_ms_median", "cpu_ms_median", "inference_ms_median") if k in rows[0])
    fig, ax = plt.subplots(figsize=(1.6 * len(rows) + 2, 3.2))
    x = np.arange(len(rows))
    ax.bar(x, [100 * r[acc_key] for r in rows], color="tab:blue", alpha=0.7, label=acc_key)
    if "refined_accuracy" in rows[0]:
        ax.plot(x, [100 * r["refined_accuracy"] for r in rows], "s", color="tab:red", label="refined_accuracy")
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("accuracy [%]")
    ax.set_ylim(0, 105)
    ax2 = ax.twinx()
    ax2.plot(x, [r[t_key] for r in rows], "o-", color="black", label=t_key)
    ax2.set_ylabel(f"{t_key} [ms]")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower left", fontsize=7)
    ax2.legend(loc="lower right", fontsize=7)
    return save_figure(fig, path)


def write_ablation(out: str | Path, studies: dict[str, list[dict[str, Any]]], meta: dict[str, Any]) -> Path:
    """``ablation.md`` (a table per study), ``ablation.json`` and ``<study>.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    parts = []
    for name, rows in studies.items():
        if not rows:
            continue
        parts.append(f"## {name}\n\n{table(rows)}\n")
        plot_study(rows, name, out / f"{name.split(' ')[0].strip('()').replace('/', '_')}.png")
    (out / "ablation.md").write_text("\n".join(parts))
    (out / "ablation.json").write_text(json.dumps({"studies": studies, "meta": meta}, indent=1, default=float))
    return out


def reverse_seed_study(planner: Any, scenarios: Sequence[Scenario], vehicle: Vehicle,
                       progress: Callable[[Any], Any] = iter, limit_ms: float = 300.0) -> list[dict[str, Any]]:
    """(9) the learned reversing seed against the search's: on every (parking) scenario the maneuver network's
    best-scored maneuver judged alone, and the multi-segment refiner (``limit_ms`` of CPU time) run from it and
    from the reversing search's maneuver (200 ms); then ``Planner.plan`` with the network seed first (the
    default) and without it (the search at once). Per row: scenarios with a seed, success (the exact checker
    on the maneuver: a refinement counts only when solved), CPU time of the refinement or plan (median, p95;
    the median of the successes alone; and, for the two refinements, the median over the scenarios where
    both succeed, the same problems for both rows), the refiner's iterations (median), the share of
    refinements that end at their start point (0 iterations: the seed meets every constraint of the
    program) and the median cusps of the successes."""
    from nnwarmstart.search.reverse import search_maneuver
    from optimizer.segments import segment_refiner

    from .feasibility import check_feasible
    from .metrics import time_stats

    net = planner.maneuver_network
    if net is None:
        raise InputError("study (9) needs the maneuver network (nnwarmstart/data/maneuver_default.pt or "
                         "--maneuver-weights)")
    seg = segment_refiner(planner.refiner)
    seg.warm(4)
    no_net = dataclasses.replace(planner.options, reverse_network=False)
    from nnwarmstart.planner import Planner

    without = Planner(planner.vehicle, planner.network, planner.refiner, no_net, maneuver_network=None)
    rows_of: dict[str, list[tuple[bool, float, int, int]]] = {k: [] for k in (
        "network seed alone", "refined from the network seed", "refined from the search seed",
        "planner (network seed first)", "planner (search only)")}
    refined_at: dict[str, dict[int, tuple[bool, float]]] = {"network": {}, "search": {}}
    for index, sc in enumerate(progress(list(scenarios))):
        def ok(m: Any) -> bool:
            return m is not None and check_feasible(m, sc.grid, vehicle, sc.start, sc.goal).ok

        proposals = net.propose(sc.grid, sc.start, sc.goal)
        seeds = {"network": proposals[0][0] if proposals else None}
        found = search_maneuver(sc.grid, sc.start, sc.goal, vehicle, 200.0)
        seeds["search"] = found.maneuver() if found.found else None
        if seeds["network"] is not None:
            m = seeds["network"]
            rows_of["network seed alone"].append((ok(m), 0.0, 0, m.cusps))
        for kind, m in seeds.items():
            if m is None:
                continue
            c0 = time.thread_time()
            out = seg.refine(sc.grid, sc.start, sc.goal, m, limit_ms)
            cpu = (time.thread_time() - c0) * 1e3
            good = out.solved and ok(out.maneuver)
            rows_of[f"refined from the {kind} seed"].append((good, cpu, out.iterations, out.maneuver.cusps))
            refined_at[kind][index] = (good, cpu)
        for label, p in (("planner (network seed first)", planner), ("planner (search only)", without)):
            r = p.plan(sc.grid, sc.start, sc.goal)
            good = r.status != "failed" and ok(r.plan)
            rows_of[label].append((good, r.stage_ms["total"], r.iterations, r.cusps))
    both = [i for i, (g, _) in refined_at["network"].items() if g and refined_at["search"].get(i, (False,))[0]]
    rows = []
    for label, got in rows_of.items():
        t = time_stats([c for _, c, _, _ in got]) if "alone" not in label else {"median": math.nan, "p95": math.nan}
        wins = [k for g, _, _, k in got if g]
        solved = [c for g, c, _, _ in got if g]
        kind = label.split(" ")[-2] if label.startswith("refined from") else None
        rows.append({"setting": label, "n": len(got), "success": float(np.mean([g for g, *_ in got])) if got else 0.0,
                     "cpu_ms_median": t["median"], "cpu_ms_p95": t["p95"],
                     "cpu_ms_median_of_successes": float(np.median(solved)) if solved and "alone" not in label else math.nan,
                     "cpu_ms_median_paired": (float(np.median([refined_at[kind][i][1] for i in both]))
                                              if kind and both else math.nan),
                     "n_paired": len(both) if kind else 0,
                     "iterations_median": float(np.median([i for _, _, i, _ in got])) if got else math.nan,
                     "share_ended_at_start": (float(np.mean([i == 0 for _, _, i, _ in got]))
                                              if got and kind else math.nan),
                     "cusps_median": float(np.median(wins)) if wins else math.nan})
    return rows
