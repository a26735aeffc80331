"""``docs/results.md`` from the results files: every figure with the command that produced it and the
machine that measured it.

It reads what the commands write under one folder (``results/`` by default):
- ``nnws eval``: ``summary.json`` (per-method figures, and under ``meta`` the run's split, frame,
  command and machine);
- ``nnws ablate``: ``ablation.json``; ``nnws reachable``: ``summary.json`` with ``kind: reachable``;
- the scripts under ``benchmarks/`` run with ``--json PATH``: a file naming its ``benchmark``, with the
  command, the machine, what the script printed (``output``) and its figures.

The headline table puts the test, ``hard`` and world-frame runs side by side with the OMPL rows; it also
replaces the block between :data:`README_START` and :data:`README_END` in a README when asked.
:data:`RUNS` lists the commands behind the page, so that a missing run is named with the command to run.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from nnwarmstart.errors import InputError
from nnwarmstart.machine import describe

from .ablate import table as ablation_table
from .run import category_table, markdown_table

#: Markers of the README block the headline table replaces.
README_START = "<!-- headline-results:start -->"
README_END = "<!-- headline-results:end -->"

_EVAL = ("nnws eval --n 1000 --methods network,network-any,refined,hypotheses,planner,reference,refined-naive,"
         "bitstar-dubins,rrtstar-dubins,rrtconnect-dubins --workers 2 --out results/eval")
_HARD = ("nnws eval --split hard --n 600 --methods network,network-any,refined,hypotheses,planner,bitstar-dubins,"
         "rrtstar-dubins --workers 2 --out results/eval_hard")


#: The methods of the parking run.
PARKING_METHODS = ("planner,planner-search-reverse,planner-refine-reverse,planner-forward,network-reverse,"
                   "network-reverse-any,reverse-search,reeds-shepp,bitstar-rs,rrtstar-rs,reference")


def _world(r: str) -> str:
    return (f"nnws eval --frame world --resolution {r} --n 1000 --methods network,refined,planner --workers 2 "
            f"--out results/eval_world_{r}")


#: The two held-out groups of the leave-a-group-out runs, and the city pool of the group that keeps city: the
#: data of the short leave-one-out runs (generalization, _more and _rest), which hold no family of that group.
LOFO_GROUPS = {"a": "city,u_turn,chicane,parking,narrow_passage,open_area",
               "b": "bay_entry,side_street,intersection,curved_road,lane_change"}
_POOL = " ".join(f"runs/generalization/without-{f}/data/{part}" for f in
                 ("bay_entry", "chicane", "curved_road", "lane_change", "narrow_passage", "open_area", "parking",
                  "side_street", "u_turn") for part in ("train", "val"))


#: The variants of the leave-a-group-out runs: runs folder -> (generic share, pretraining, city pool).
_VARIANTS = {"generalization_groups": ("", "", True), "generalization_generic": (" --generic-share 0.3", "", True),
             "generalization_generic2": (" --generic-share 0.3", "", False),
             "generalization_base": (" --generic-share 0.3",
                                     " --pretrain-min 45 --pretrain-n 40000 --pretrain-threads 2", False)}


def _group(name: str, runs: str = "generalization_groups", n: int = 60) -> str:
    """The command of a leave-a-group-out run of variant ``runs`` (:data:`_VARIANTS`): from random weights
    without or with the generic family in the mix (group B's city windows from the pool, or generated), or
    fine-tuned from the generic base (which the run that starts first trains); ``n`` problems per family
    (other than 60: the finished networks judged again on more, in a folder ending ``_n<n>``)."""
    share, pretrain, pooled = _VARIANTS[runs]
    pool = f" --city-pool {_POOL}" if name == "b" and pooled else ""
    suffix = "" if n == 60 else f"_n{n}"
    return (f'nnws ablate --studies generalization --groups "{LOFO_GROUPS[name]}"{share}{pretrain}{pool} '
            f"--budget-min 40 --train-n 10000 --val-n 400 --n {n} --workers {1 if n == 60 else 2} --lofo-threads 1 "
            f"--lofo-runs runs/{runs} --out results/{runs.replace('groups', 'group')}_{name}{suffix}")


#: The runs behind the page: (path under the results folder, the command that writes it).
RUNS: tuple[tuple[str, str], ...] = (
    ("eval/summary.json", _EVAL),
    ("eval_hard/summary.json", _HARD),
    ("eval_world_0.2/summary.json", _world("0.2")),
    ("eval_world_0.1/summary.json", _world("0.1")),
    ("eval_world_0.05/summary.json", _world("0.05")),
    ("eval_city/summary.json", "nnws eval --split city --n 1000 --methods network,network-any,refined,planner "
                               "--workers 2 --out results/eval_city"),
    ("eval_parking/summary.json", "nnws eval --split parking --n 200 --methods " + PARKING_METHODS
                                  + " --workers 2 --out results/eval_parking"),
    ("ablate_reverse_seed/ablation.json", "nnws ablate --studies reverse_seed --n 90 --out results/ablate_reverse_seed"),
    ("eval_hard_50ms/summary.json", "nnws eval --split hard --n 600 --methods planner,planner-forward --budget-ms 50 "
                                    "--workers 2 --out results/eval_hard_50ms"),
    ("eval_hard_naive/summary.json", "nnws eval --split hard --n 600 --methods planner-forward --seeds naive "
                                     "--workers 2 --out results/eval_hard_naive"),
    ("eval_hard_naive_1s/summary.json", "nnws eval --split hard --n 600 --methods planner --seeds naive --budget-ms 1000 "
                                        "--workers 2 --out results/eval_hard_naive_1s"),
    ("generalization/ablation.json", "nnws ablate --studies generalization --budget-min 20 --n 200 "
                                     "--out results/generalization"),
    ("generalization_more/ablation.json", "nnws ablate --studies generalization --families narrow_passage,chicane,"
                                          "parking,bay_entry,intersection --budget-min 8 --train-n 1500 --val-n 100 "
                                          "--n 60 --workers 1 --out results/generalization_more"),
    ("generalization_rest/ablation.json", "nnws ablate --studies generalization --families curved_road,lane_change,"
                                          "open_area,side_street --budget-min 8 --train-n 1500 --val-n 100 "
                                          "--n 60 --workers 1 --out results/generalization_rest"),
    *((f"{runs.replace('groups', 'group')}_{g}/ablation.json", _group(g, runs)) for runs in _VARIANTS for g in "ab"),
    *((f"{runs}_{g}_n200/ablation.json", _group(g, runs, 200))
      for runs in ("generalization_generic2", "generalization_base") for g in "ab"),
    ("no_path/no_path.json", "python benchmarks/bench_no_path.py --json results/no_path/no_path.json"),
    ("drive/bench_drive.json", "python benchmarks/bench_drive.py --routes 24 --reach 300 --out results/drive"),
    ("parking_world/bench_parking_world.json", "python benchmarks/bench_parking_world.py --n 90 --out results/parking_world"),
    ("verify/bench_verify.json", "python benchmarks/bench_verify.py --n 60 --out results/verify"),
    ("maneuver_selection/selection.json",
     "python benchmarks/select_maneuver_weights.py runs/P4L/best.pt runs/P4L/last.pt runs/PM/best.pt runs/PMa/best.pt "
     "runs/PMb/best.pt --n 1000 --out results/maneuver_selection --export nnwarmstart/data/maneuver_default.pt"),
    ("drive_reverse/bench_drive_reverse.json",
     "python benchmarks/bench_drive_reverse.py --per-family 2 --street 3 --out results/drive_reverse"),
    ("ros_node/results.json", "python benchmarks/bench_ros_node.py --out results/ros_node"),
    ("ablate/ablation.json", "nnws ablate --n 200 --out results/ablate"),
    ("ablate_hard/ablation.json", "nnws ablate --studies hypotheses,pipeline --split hard --n 200 --out results/ablate_hard"),
    ("reachable/summary.json", "nnws reachable --map examples/intersection.npy --out results/reachable"),
    ("bench/planner.json", "python benchmarks/bench_planner.py --n 1000 --json results/bench/planner.json"),
    ("bench/network.json", "python benchmarks/bench_network.py --repeats 1000 --hypotheses 1,4,8 --json results/bench/network.json"),
    ("bench/refine.json", "python benchmarks/bench_refine.py --n 1000 --kinds network --json results/bench/refine.json"),
    ("bench/search.json", "python benchmarks/bench_search.py --n 200 --methods hybrid-astar bitstar bitstar-fcl --refine --json results/bench/search.json"),
    ("bench/map_size.json", "python benchmarks/bench_map_size.py --n 60 --resolution 0.05 --big 200 --json results/bench/map_size.json"),
    ("bench/world_ratio.json", "python benchmarks/bench_world_ratio.py --n 100 --resolutions 0.05,0.1,0.2 --json results/bench/world_ratio.json"),
    ("bench/world_frame_table.json", "python benchmarks/world_frame_table.py --json results/bench/world_frame_table.json"),
    ("bench/onnx_equality.json", "python benchmarks/check_onnx_equality.py --n 1000 --json results/bench/onnx_equality.json"),
    ("bench/checker_agreement.json", "python benchmarks/bench_checker_agreement.py --n 5000 --json results/bench/checker_agreement.json"),
    ("bench/deadline.json", "python benchmarks/bench_deadline.py --n 100 --json results/bench/deadline.json"),
    ("bench/scenarios.json", "python benchmarks/bench_scenarios.py --n 1200 --json results/bench/scenarios.json"),
    ("bench/scenario_stats_hard.json", "python benchmarks/scenario_stats.py --split hard --feasible --json results/bench/scenario_stats_hard.json"),
)

#: Methods of the headline table, in order, with the label a reader sees (of several names, the first a run has).
HEADLINE_METHODS = (
    (("network", "network-reverse"), "network (first hypothesis; parking: the maneuver network's)"),
    ("refined", "refined (first hypothesis + SQP/IPOPT)"),
    ("planner", "planner (`Planner.plan`)"),
    ("planner-forward", "planner, forward only"),
    ("bitstar-dubins", "OMPL BIT* + Dubins, 100 ms"),
    ("rrtstar-dubins", "OMPL RRT* + Dubins, 100 ms"),
    ("rrtconnect-dubins", "OMPL RRT-Connect + Dubins"),
    ("bitstar-rs", "OMPL BIT* + Reeds-Shepp, 1 s"),
    ("rrtstar-rs", "OMPL RRT* + Reeds-Shepp, 1 s"),
)


@dataclass
class Record:
    """One results file: its ``kind`` (``eval``, ``ablation``, ``reachable``, ``benchmark``), where it is
    (relative to the results folder), its content, the command and the machine it names."""

    kind: str
    path: str
    data: dict[str, Any]
    command: str = ""
    machine: dict[str, Any] = field(default_factory=dict)

    @property
    def title(self) -> str:
        if self.kind == "eval":
            return run_label(self.data.get("meta", {}))
        if self.kind == "benchmark":
            return str(self.data.get("benchmark"))
        return self.path


def run_label(meta: dict[str, Any]) -> str:
    """``test``, ``hard``, ``world 0.05 m``, ``own files`` ... for an eval run's ``meta``."""
    if meta.get("frame") == "world":
        return f"{meta.get('split') or 'test'}, world {meta.get('resolution')} m"
    if meta.get("frame") == "own":
        return f"{meta['split']}, own maps" if meta.get("split") else "scenario files"
    return str(meta.get("split") or "scenario shards")


def _read(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def collect(results: str | Path) -> list[Record]:
    """Every results file under ``results`` that a command or benchmark of the project wrote, in path order."""
    root = Path(results)
    if not root.is_dir():
        raise InputError(f"no results folder {root}")
    out = []
    for path in sorted(root.rglob("*.json")):
        data = _read(path)
        if not isinstance(data, dict):
            continue
        rel = path.relative_to(root).as_posix()
        if isinstance(data.get("methods"), dict) and isinstance(data.get("meta"), dict):
            meta = data["meta"]
            out.append(Record("eval", rel, data, meta.get("command", ""), meta.get("machine", {})))
        elif isinstance(data.get("studies"), dict):
            meta = data.get("meta", {})
            out.append(Record("ablation", rel, data, meta.get("command", ""), meta.get("machine", {})))
        elif data.get("kind") == "reachable":
            out.append(Record("reachable", rel, data, data.get("command", ""), data.get("machine", {})))
        elif "benchmark" in data:
            out.append(Record("benchmark", rel, data, data.get("command", ""), data.get("machine", {})))
    return out


def _cell(block: dict[str, Any] | None) -> str:
    if block is None:
        return "–"
    median = block.get("time_ms", {}).get("median")
    t = "" if median is None or (isinstance(median, float) and math.isnan(median)) else f" ({median:.1f} ms)"
    return f"{100 * block['accuracy']:.1f} %{t}"


def headline(records: Sequence[Record]) -> tuple[str, list[Record]]:
    """The headline table: accuracy and median time of each method of :data:`HEADLINE_METHODS` in the
    test run, the ``hard`` run, any other split's window-frame run, and the finest world-frame run (of
    several, the one with the most scenarios), and the runs it came from."""
    runs = [r for r in records if r.kind == "eval" and _default_planner(r.data["meta"])
            and (r.data["meta"].get("frame") in ("window", "world", None)
                 or (r.data["meta"].get("frame") == "own" and r.data["meta"].get("split")))]
    window = [r for r in runs if r.data["meta"].get("frame") != "world"]
    world = sorted((r for r in runs if r.data["meta"].get("frame") == "world"),
                   key=lambda r: (r.data["meta"].get("resolution") or math.inf, -_size(r), r.path))
    chosen: dict[str, Record] = {}
    for r in sorted(window, key=lambda r: (-_size(r), r.path)):  # the largest run of each split
        chosen.setdefault(str(r.data["meta"].get("split")), r)
    order = {"test": 0, "hard": 1, "city": 2, "parking": 3}
    picked = sorted(chosen.values(), key=lambda r: (order.get(r.data["meta"].get("split"), 4), r.path))
    picked += world[:1]
    if not picked:
        return "", []
    lines = ["| method | " + " | ".join(f"{r.title} (n = {_n(r)})" for r in picked) + " |",
             "|---|" + "---|" * len(picked)]
    for names, label in HEADLINE_METHODS:
        names = (names,) if isinstance(names, str) else names
        cells = [_cell(next((r.data["methods"][n] for n in names if n in r.data["methods"]), None)) for r in picked]
        if any(c != "–" for c in cells):
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines), picked


def _default_planner(meta: dict[str, Any]) -> bool:
    """Whether an eval run used the planner's defaults (the bundled weights, no budget, schedule, clock, seeds
    or maneuver network of its own): only those stand in the headline table."""
    spec = meta.get("planner") or {}
    return (not spec.get("options") and spec.get("seeds", "network") == "network" and not spec.get("maneuver_weights")
            and meta.get("weights", "bundled") == "bundled")


def _size(r: Record) -> int:
    n = r.data.get("meta", {}).get("n")
    return n if isinstance(n, int) else 0


def _n(r: Record) -> Any:
    return r.data.get("meta", {}).get("n", "?")


def _origin(r: Record) -> list[str]:
    command = f"`{r.command}`" if r.command else "command not recorded"
    machine = describe(r.machine) if r.machine else "machine not recorded"
    return [f"- command: {command}", f"- machine: {machine}", f"- file: `{r.path}`"]


def _output(text: str) -> list[str]:
    """Printed text as markdown: table rows as they are, the other lines in text blocks."""
    out: list[str] = []
    block: list[str] = []

    def flush() -> None:
        if block:
            out.extend(["```text", *block, "```", ""])
            block.clear()

    rows = text.rstrip("\n").splitlines()
    for i, line in enumerate(rows):
        if line.lstrip().startswith("|"):
            flush()
            out.append(line.strip())
            if i + 1 == len(rows) or not rows[i + 1].lstrip().startswith("|"):
                out.append("")
        elif line.strip() or block:
            block.append(line)
    flush()
    return out


def page(records: Sequence[Record], command: str = "nnws report") -> str:
    """The markdown of ``docs/results.md``."""
    lines = ["# Results", "",
             f"Generated by `{command}` from the results files the commands below wrote; rerun the commands, then "
             "this one, rather than editing the page. Accuracy is the share of plans the exact checker accepts "
             "(docs/design.md §7); times are wall time of the whole call in milliseconds unless a table says "
             "otherwise. Compare times only within one machine.", ""]
    table, runs = headline(records)
    if table:
        lines += ["## Headline: accuracy (median time)", "", table, ""]
        lines += [f"- {r.title}: `{r.command or 'command not recorded'}`" for r in runs]
        machines = {describe(r.machine, load=False) for r in runs if r.machine}
        lines += [f"- machine: {m}" for m in sorted(machines)] + [""]
    evals = [r for r in records if r.kind == "eval"]
    if evals:
        lines += ["## Evaluation runs", ""]
        for r in evals:
            meta = r.data["meta"]
            lines += [f"### {r.title}, {_n(r)} scenarios", "", *_origin(r)]
            if meta.get("wall_s") is not None:
                lines.append(f"- wall time of the run: {meta['wall_s']:.0f} s, {meta.get('workers', 1)} worker(s)")
            lines += ["", markdown_table(r.data), "", "Accuracy (median time) per category:", "",
                      category_table(r.data), ""]
    for r in (r for r in records if r.kind == "ablation"):
        lines += [f"## Ablation: `{r.path}`", "", *_origin(r), ""]
        for name, rows in r.data["studies"].items():
            if rows:
                lines += [f"### {name}", "", ablation_table(rows), ""]
    for r in (r for r in records if r.kind == "reachable"):
        d = r.data
        lines += [f"## Reachable sets: `{r.path}`", "", *_origin(r), "",
                  f"{d.get('admissible_goals')} admissible goals ({d.get('positions')} positions x "
                  f"{d.get('headings')} headings); reached: "
                  + ", ".join(f"{m} {100 * s:.1f} %" for m, s in d.get("reached", {}).items()), ""]
    benches = [r for r in records if r.kind == "benchmark"]
    if benches:
        lines += ["## Benchmarks", ""]
        for r in benches:
            lines += [f"### {r.title}", "", *_origin(r), ""]
            lines += _output(str(r.data.get("output", "")))
    have = {r.path for r in records}
    missing = [(p, c) for p, c in RUNS if p not in have]
    if missing:
        lines += ["## Runs not found", "", "The page covers these when their files exist:", ""]
        lines += [f"- `{c}`" for _, c in missing] + [""]
    return "\n".join(lines).rstrip() + "\n"


def update_readme(readme: str | Path, records: Sequence[Record]) -> bool:
    """Replace the headline block of ``readme`` (between the markers) with the table and its commands;
    False when the README has no such block or no eval run was found."""
    path = Path(readme)
    text = path.read_text()
    table, runs = headline(records)
    if README_START not in text or README_END not in text or not table:
        return False
    head, rest = text.split(README_START, 1)
    _, tail = rest.split(README_END, 1)
    machines = sorted({describe(r.machine, load=False) for r in runs if r.machine})
    body = [table, ""] + [f"- {r.title}: `{r.command or 'command not recorded'}`" for r in runs]
    body += [f"- measured on: {m}" for m in machines]
    path.write_text(head + README_START + "\n" + "\n".join(body) + "\n" + README_END + tail)
    return True


def write_page(results: str | Path, out: str | Path, readme: str | Path | None = None,
               command: str = "nnws report") -> Path:
    """Collect ``results``, write ``out/results.md`` (and the README's headline block); the page's path."""
    records = collect(results)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / "results.md"
    target.write_text(page(records, command))
    if readme is not None:
        update_readme(readme, records)
    return target
