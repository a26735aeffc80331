"""Evaluation runs: every method on the same scenarios, judged by the exact checker, summarised.

``evaluate`` returns one row per (scenario, method); ``summarize_rows`` turns rows into the
``summary.json`` structure; ``write_results`` writes the summary, the per-scenario CSV, the markdown
table and the plots into a folder.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
from pathlib import Path
from typing import Any, Iterable, Sequence

from nnwarmstart.errors import InputError
from nnwarmstart.footprint import Vehicle
from nnwarmstart.scenarios import Scenario

from .feasibility import check_feasible
from .methods import build_methods
from .metrics import path_metrics, summarize

ROW_FIELDS = ("scenario", "category", "method", "status", "feasible", "reason", "time_ms", "iterations",
              "length", "max_abs_kappa", "kappa_sq_integral", "aol", "min_clearance", "continuity")

_WORKER: dict[str, Any] = {}


def judge(scenario: Scenario, index: int, method: str, outcome: Any, vehicle: Vehicle) -> dict[str, Any]:
    """One result row: the exact verdict and the metrics of ``outcome.path`` for ``scenario``."""
    row: dict[str, Any] = {"scenario": index, "category": scenario.category, "method": method,
                           "status": outcome.status, "time_ms": outcome.time_ms, "iterations": outcome.iterations}
    if outcome.path is None:
        row.update(feasible=False, reason="no path")
        return row
    verdict = check_feasible(outcome.path, scenario.grid, vehicle, scenario.start, scenario.goal)
    row.update(feasible=verdict.ok, reason=verdict.reasons[0] if verdict.reasons else "")
    row.update(path_metrics(outcome.path, scenario.grid, vehicle).as_dict())
    return row


def _init_worker(names: tuple[str, ...], weights: str | None, threads: int) -> None:
    import torch

    torch.set_num_threads(threads)
    _WORKER["methods"] = build_methods(names, weights)
    _WORKER["vehicle"] = Vehicle()


def _run_one(job: tuple[int, Scenario]) -> list[dict[str, Any]]:
    index, scenario = job
    rows = []
    for name, method in _WORKER["methods"].items():
        rows.append(judge(scenario, index, name, method(scenario, index), _WORKER["vehicle"]))
    return rows


def evaluate(scenarios: Sequence[Scenario], names: Sequence[str], weights: str | None = None, workers: int = 1,
             progress: bool = True, ray_actors: int | None = None) -> list[dict[str, Any]]:
    """Run every method in ``names`` on every scenario (in ``workers`` processes) and judge each plan.

    ``ray_actors``: run on that many Ray actors instead (needs a session,
    :func:`nnwarmstart.distributed.ray_session`), each holding its own methods (network, compiled refiner);
    the rows come back in the same order as in process."""
    from tqdm import tqdm

    if workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    names = tuple(names)
    jobs = list(enumerate(scenarios))
    rows: list[dict[str, Any]] = []
    bar = tqdm(total=len(jobs), desc="eval", unit="scenario", disable=not progress)
    if ray_actors is not None:
        from nnwarmstart.distributed import actor_map

        for got in actor_map(_run_one, jobs, ray_actors, _init_worker, (names, weights, 1), chunk=1,
                             progress=lambda part: bar.update(len(part))):
            rows.extend(got)
    elif workers == 1:
        _init_worker(names, weights, 2)
        for job in jobs:
            rows.extend(_run_one(job))
            bar.update()
    else:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(names, weights, 1)) as pool:
            for got in pool.imap(_run_one, jobs, chunksize=4):
                rows.extend(got)
                bar.update()
    bar.close()
    return rows


def summarize_rows(rows: Iterable[dict[str, Any]], names: Sequence[str]) -> dict[str, Any]:
    """``{"methods": {NAME: {"n", "accuracy", "time_ms": {...}, "mean_max_kappa", "by_category", ...}}}``."""
    rows = list(rows)
    out: dict[str, Any] = {"methods": {}}
    for name in names:
        mine = [r for r in rows if r["method"] == name]
        block = summarize([r["feasible"] for r in mine], [r["time_ms"] for r in mine],
                          [r.get("max_abs_kappa") for r in mine], [r["category"] for r in mine],
                          length=[r.get("length") for r in mine],
                          min_clearance=[r.get("min_clearance") for r in mine],
                          iterations=[r.get("iterations") for r in mine])
        conts = sorted({r["continuity"] for r in mine if r.get("continuity")})
        block["continuity"] = "/".join(conts) if conts else ""
        out["methods"][name] = block
    return out


def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def markdown_table(summary: dict[str, Any]) -> str:
    """The paper's Table I layout: one row per method."""
    lines = ["| method | n | accuracy | time [ms] mean +- std | median | p95 | mean max kappa [1/m] | continuity | mean length [m] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, m in summary["methods"].items():
        t = m["time_ms"]
        lines.append(f"| {name} | {m['n']} | {_fmt(100 * m['accuracy'], '.1f')} % | {_fmt(t['mean'], '.1f')} +- "
                     f"{_fmt(t['std'], '.1f')} | {_fmt(t['median'], '.1f')} | {_fmt(t['p95'], '.1f')} | "
                     f"{_fmt(m['mean_max_kappa'], '.3f')} | {m.get('continuity', '')} | {_fmt(m.get('mean_length'), '.2f')} |")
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
    """Write ``summary.json``, ``per_scenario.csv`` and ``table.md`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps({**summary, "meta": meta}, indent=1, default=float))
    with open(out / "per_scenario.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ROW_FIELDS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    (out / "table.md").write_text(markdown_table(summary) + "\n\nAccuracy (median time) per category:\n\n"
                                  + category_table(summary) + "\n")
    return out
