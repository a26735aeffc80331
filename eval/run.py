"""Evaluation runs: every method on the same scenarios, judged by the exact checker, summarised.

``evaluate`` returns one row per (scenario, method); ``summarize_rows`` turns rows into the
``summary.json`` structure; ``write_results`` writes the summary, the per-scenario CSV, the markdown
table and the plots into a folder.

Scenarios come as :class:`~nnwarmstart.scenarios.Scenario` objects or as sources (a generated
scenario's seed and index, a user's file) that each worker loads when it gets to them, so a
world-frame split streams through. Every scenario is planned and judged in its own frame, on its own
grid. A problem that cannot be planned (an unreadable file, a start or goal footprint in collision or
off the map, a goal behind the start or outside the window) gives rows with status ``invalid`` and the
reason; the run goes on, and the summary counts them apart from the accuracy. A method that raises a
typed error on a valid problem gets a row with status ``refused``, counted as not feasible.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from nnwarmstart.errors import InputError, NNWarmstartError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.machine import run_record
from nnwarmstart.scenarios import Scenario, ScenarioSource
from nnwarmstart.scenarios.checks import problem_issues

from .feasibility import check_feasible
from .methods import build_methods
from .metrics import path_metrics, summarize, time_stats

ROW_FIELDS = ("scenario", "category", "method", "status", "feasible", "reason", "time_ms", "iterations",
              "length", "max_abs_kappa", "kappa_sq_integral", "aol", "min_clearance", "continuity", "cusps",
              "reverse_length", "source", "cpu_ms", "seed_source", "search_status")
#: Status of the rows of a problem that cannot be planned (left out of the accuracy), and of a method
#: that raised a typed error on a valid problem (counted as not feasible).
INVALID = "invalid"
REFUSED = "refused"

_WORKER: dict[str, Any] = {}


def judge(scenario: Scenario, index: int, method: str, outcome: Any, vehicle: Vehicle) -> dict[str, Any]:
    """One result row: the exact verdict and the metrics of ``outcome.path`` for ``scenario``."""
    row: dict[str, Any] = {"scenario": index, "category": scenario.category, "method": method,
                           "status": outcome.status, "time_ms": outcome.time_ms, "iterations": outcome.iterations,
                           "cpu_ms": outcome.cpu_ms, "seed_source": outcome.seed_source,
                           "search_status": outcome.search_status}
    if outcome.path is None:
        row.update(feasible=False, reason="no path")
        return row
    verdict = check_feasible(outcome.path, scenario.grid, vehicle, scenario.start, scenario.goal)
    row.update(feasible=verdict.ok, reason=verdict.reasons[0] if verdict.reasons else "")
    row.update(path_metrics(outcome.path, scenario.grid, vehicle).as_dict())
    return row


def _init_worker(names: tuple[str, ...], weights: str | None, threads: int, planner: dict[str, Any] | None = None) -> None:
    import torch

    torch.set_num_threads(threads)
    try:
        _WORKER["methods"] = build_methods(names, weights, planner=planner)
    except Exception as exc:  # noqa: BLE001 - a pool restarts a worker whose initializer raises, forever
        _WORKER["error"] = exc  # the first job raises it in the caller instead
    _WORKER["vehicle"] = Vehicle()


def invalid_row(index: int, category: str, method: str, reason: str, source: str = "") -> dict[str, Any]:
    """The row of a problem ``method`` could not be given: status ``invalid``, not feasible, ``reason``."""
    return {"scenario": index, "category": category, "method": method, "status": INVALID, "feasible": False,
            "reason": reason, "time_ms": math.nan, "iterations": 0, "source": source}


def _run_one(job: tuple[int, Scenario | ScenarioSource]) -> list[dict[str, Any]]:
    index, item = job
    if "error" in _WORKER:
        raise _WORKER["error"]
    methods, vehicle = _WORKER["methods"], _WORKER["vehicle"]
    label = str(index) if isinstance(item, Scenario) else item.label
    try:
        scenario = item if isinstance(item, Scenario) else item.load()
    except NNWarmstartError as exc:
        return [invalid_row(index, item.category_hint(), name, str(exc), label) for name in methods]
    issues = problem_issues(scenario.grid, scenario.start, scenario.goal, vehicle)
    if issues:
        return [invalid_row(index, scenario.category, name, "; ".join(issues), label) for name in methods]
    rows = []
    for name, method in methods.items():
        try:
            outcome = method(scenario, index)
        except NNWarmstartError as exc:  # the problem is valid: a method refusing it has failed on it
            rows.append({**invalid_row(index, scenario.category, name, f"{type(exc).__name__}: {exc}", label),
                         "status": REFUSED})
            continue
        rows.append({**judge(scenario, index, name, outcome, vehicle), "source": label})
    return rows


def evaluate(scenarios: Iterable[Scenario | ScenarioSource], names: Sequence[str], weights: str | None = None,
             workers: int = 1, progress: bool = True, ray_actors: int | None = None,
             planner: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Run every method in ``names`` on every scenario (in ``workers`` processes) and judge each plan.

    ``scenarios`` may be sources (:data:`~nnwarmstart.scenarios.ScenarioSource`), loaded one at a time
    by the process that plans them; it is consumed lazily. ``ray_actors``: run on that many Ray actors
    instead (needs a session, :func:`nnwarmstart.distributed.ray_session`), each holding its own methods
    (network, compiled refiner); the rows come back in the same order as in process. ``planner``: how the
    learned methods' planner is built (:func:`eval.methods.build_methods`)."""
    from tqdm import tqdm

    if workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    names = tuple(names)
    total = len(scenarios) if hasattr(scenarios, "__len__") else None
    jobs = enumerate(scenarios)
    rows: list[dict[str, Any]] = []
    bar = tqdm(total=total, desc="eval", unit="scenario", disable=not progress)
    if ray_actors is not None:
        from nnwarmstart.distributed import actor_map

        for got in actor_map(_run_one, list(jobs), ray_actors, _init_worker, (names, weights, 1, planner), chunk=1,
                             progress=lambda part: bar.update(len(part))):
            rows.extend(got)
    elif workers == 1:
        _init_worker(names, weights, 2, planner)
        for job in jobs:
            rows.extend(_run_one(job))
            bar.update()
    else:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(names, weights, 1, planner)) as pool:
            for got in pool.imap(_run_one, jobs, chunksize=1 if total is None or total < 64 else 4):
                rows.extend(got)
                bar.update()
    bar.close()
    return rows


def summarize_rows(rows: Iterable[dict[str, Any]], names: Sequence[str]) -> dict[str, Any]:
    """``{"methods": {NAME: {"n", "accuracy", "time_ms": {...}, "mean_max_kappa", "by_category", "invalid",
    ...}}, "invalid": [{"scenario", "source", "category", "reason"}, ...]}``.

    ``invalid`` rows are left out of ``n``, the accuracy and the per-category blocks; each method's
    ``invalid`` counts them, and the top-level list names every problem invalid for some method."""
    rows = list(rows)
    out: dict[str, Any] = {"methods": {}}
    seen: dict[int, dict[str, Any]] = {}
    for r in rows:
        if r["status"] == INVALID and r["scenario"] not in seen:
            seen[r["scenario"]] = {"scenario": r["scenario"], "source": r.get("source", ""),
                                   "category": r["category"], "reason": r["reason"]}
    out["invalid"] = [seen[k] for k in sorted(seen)]
    for name in names:
        everything = [r for r in rows if r["method"] == name]
        mine = [r for r in everything if r["status"] != INVALID]
        block = summarize([r["feasible"] for r in mine], [r["time_ms"] for r in mine],
                          [r.get("max_abs_kappa") for r in mine], [r["category"] for r in mine],
                          length=[r.get("length") for r in mine],
                          min_clearance=[r.get("min_clearance") for r in mine],
                          iterations=[r.get("iterations") for r in mine],
                          cusps=[r.get("cusps") for r in mine],
                          reverse_length=[r.get("reverse_length") for r in mine])
        feasible_cusps = [r["cusps"] for r in mine if r["feasible"] and r.get("cusps") is not None]
        block["median_cusps"] = float(np.median(feasible_cusps)) if feasible_cusps else math.nan
        conts = sorted({r["continuity"] for r in mine if r.get("continuity")})
        block["continuity"] = "/".join(conts) if conts else ""
        block["invalid"] = len(everything) - len(mine)
        cpu = [float(r["cpu_ms"]) for r in mine if r.get("cpu_ms") is not None and math.isfinite(float(r["cpu_ms"]))]
        if cpu:  # the planner's own clock (CPU time of its thread): fair under load, unlike the wall times
            block["cpu_ms"] = {**time_stats(cpu), "max": max(cpu)}
            block["statuses"] = {st: sum(r["status"] == st for r in mine) for st in sorted({r["status"] for r in mine})}
            block["false_successes"] = sum(r["status"] in ("refined", "search_only") and not r["feasible"] for r in mine)
        out["methods"][name] = block
    return out


def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def markdown_table(summary: dict[str, Any]) -> str:
    """The paper's Table I layout: one row per method."""
    lines = ["| method | n | invalid | accuracy | time [ms] mean +- std | median | p95 | mean max kappa [1/m] | continuity | mean length [m] | median cusps | mean reverse [m] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, m in summary["methods"].items():
        t = m["time_ms"]
        lines.append(f"| {name} | {m['n']} | {m.get('invalid', 0)} | {_fmt(100 * m['accuracy'], '.1f')} % | "
                     f"{_fmt(t['mean'], '.1f')} +- {_fmt(t['std'], '.1f')} | {_fmt(t['median'], '.1f')} | "
                     f"{_fmt(t['p95'], '.1f')} | {_fmt(m['mean_max_kappa'], '.3f')} | {m.get('continuity', '')} | "
                     f"{_fmt(m.get('mean_length'), '.2f')} | {_fmt(m.get('median_cusps'), '.1f')} | "
                     f"{_fmt(m.get('mean_reverse_length'), '.2f')} |")
    cpu = {name: m for name, m in summary["methods"].items() if "cpu_ms" in m}
    if cpu:
        lines += ["", "| method | CPU ms median | p95 | max | statuses | claimed success, checker rejects |",
                  "|---|---|---|---|---|---|"]
        for name, m in cpu.items():
            c = m["cpu_ms"]
            st = ", ".join(f"{k} {v}" for k, v in m["statuses"].items())
            lines.append(f"| {name} | {_fmt(c['median'], '.1f')} | {_fmt(c['p95'], '.1f')} | {_fmt(c['max'], '.1f')} | "
                         f"{st} | {m['false_successes']} |")
    return "\n".join(lines)


def invalid_table(summary: dict[str, Any]) -> str:
    """One line per invalid problem (scenario, source, category, reason); a note when there is none."""
    bad = summary.get("invalid", [])
    if not bad:
        return "No invalid problems."
    lines = [f"{len(bad)} invalid problem(s), left out of n and accuracy:", "",
             "| scenario | source | category | reason |", "|---|---|---|---|"]
    for b in bad:
        reason = str(b["reason"]).replace("|", "/").replace("\n", " ")
        lines.append(f"| {b['scenario']} | {b['source']} | {b['category']} | {reason} |")
    return "\n".join(lines)


def category_table(summary: dict[str, Any]) -> str:
    """Accuracy per category (rows) and method (columns)."""
    names = list(summary["methods"])
    cats = sorted({c for m in summary["methods"].values() for c in m.get("by_category", {})})
    lines = ["| category | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for c in cats:
        cells = []
        for n in names:
            b = summary["methods"][n].get("by_category", {}).get(c)
            cells.append("-" if b is None else f"{100 * b['accuracy']:.1f} % ({_fmt(b['time_ms']['median'], '.1f')} ms)")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_results(out: str | Path, rows: list[dict[str, Any]], summary: dict[str, Any], meta: dict[str, Any]) -> Path:
    """Write ``summary.json``, ``per_scenario.csv`` and ``table.md`` into ``out``. ``meta`` gains the command
    line and the machine (:func:`nnwarmstart.machine.run_record`) where it does not name them."""
    out = Path(out)
    meta = {**run_record(meta.get("command")), **meta}
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps({**summary, "meta": meta}, indent=1, default=float))
    with open(out / "per_scenario.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ROW_FIELDS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    (out / "table.md").write_text(markdown_table(summary) + "\n\nAccuracy (median time) per category:\n\n"
                                  + category_table(summary) + "\n\n" + invalid_table(summary) + "\n")
    return out
