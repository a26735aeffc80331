"""``nnws eval``: every method on the same scenarios, judged by the exact checker, in one run."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..errors import InputError

QUICK_N = 12


def register(sub: argparse._SubParsersAction) -> None:
    from eval.methods import ALL_METHODS, DEFAULT_METHODS

    from ..distributed import add_ray_arguments
    from ..planning.schedule import BUDGET_CLOCKS, SCHEDULES
    from ..planning.seeds import SEED_KINDS
    from ..scenarios.storage import SPLITS

    p = sub.add_parser(
        "eval", help="compare network, refined, the whole planner and classical planners on the same scenarios",
        description="Run each method on the same scenarios, judge every plan with the exact feasibility "
                    "checker (docs/design.md §7), print a table like the paper's Table I with a per-category "
                    "breakdown, and write summary.json, per_scenario.csv, table.md and PNG plots to --out.")
    p.add_argument("--out", required=True, type=Path, help="folder for the results (created if missing)")
    p.add_argument("--split", choices=list(SPLITS) + ["parking"], default="test",
                   help="fixed scenario split to evaluate (regenerated from its recorded seed and category mix; "
                        "default test; hard: the families at the vehicle's limits and the tight variants; city: problems on city "
                        "street maps, each on its own map at 0.05-0.2 m cells, --frame ignored; parking: maneuvers that need "
                        "reversing, on 25.6 m maps at 0.1 m centred on the start, see docs/reversing.md)")
    p.add_argument("--data", type=Path, default=None,
                   help="read the split from this dataset folder (written by `nnws generate`) instead of regenerating it")
    p.add_argument("--scenarios", type=Path, default=None,
                   help="evaluate scenario JSON file(s) you wrote instead: one file or a folder of *.json; each is "
                        "planned and judged on its own map, in its own frame and resolution; a file that cannot be "
                        "planned becomes rows with status 'invalid' and the reason, and the run goes on")
    p.add_argument("--frame", choices=["window", "world"], default="window",
                   help="window (default): the split as the network's 25.6 m start-frame window at 0.2 m; world: the "
                        "same scenarios drawn into a 64 m world map at --resolution, cells aligned with the map, "
                        "the start at a random pose (generated split only)")
    p.add_argument("--resolution", type=float, default=None,
                   help="cell size [m] of the world maps with --frame world (e.g. 0.05, 0.1, 0.2; default 0.1)")
    p.add_argument("--n", type=int, default=None, help="evaluate the first N scenarios (default: all of the split)")
    p.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                   help=f"comma-separated methods out of {', '.join(ALL_METHODS)} (default: %(default)s)")
    p.add_argument("--weights", type=Path, default=None,
                   help="network checkpoint written by `nnws train` (default: the bundled weights)")
    p.add_argument("--maneuver-weights", type=Path, default=None,
                   help="maneuver network checkpoint written by `nnws train-maneuver` (the learned reversing seed; "
                        "default: the bundled weights)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes (default 1: timings then use the 2 cores for one plan at a time)")
    p.add_argument("--quick", action="store_true",
                   help=f"a smoke run of under a minute: the first {QUICK_N} test scenarios, default methods")
    p.add_argument("--examples", type=int, default=6, help="scenarios drawn in examples.png (default 6)")
    p.add_argument("--budget-ms", type=float, default=None,
                   help="the planner's budget per plan [ms] (default PlannerOptions.budget_ms, 100)")
    p.add_argument("--schedule", choices=list(SCHEDULES), default=None,
                   help="how the planner shares its budget: anytime (default: every hypothesis a slice, the search "
                        "interleaved) or sequential (hypotheses to their cap, then the search)")
    p.add_argument("--budget-clock", choices=list(BUDGET_CLOCKS), default=None,
                   help="what the budget counts: cpu (default: CPU time of the planning thread) or work (solver "
                        "iterations and search expansions: results repeat exactly on any machine)")
    p.add_argument("--seeds", choices=list(SEED_KINDS), default="network",
                   help="where the planner's seeds come from: network (default), naive (the phi = 0 tree alone: "
                        "the pipeline without the network's help) or shuffled (the network's hypotheses in random "
                        "order)")
    add_ray_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def load_scenarios(args: argparse.Namespace) -> list:
    """What ``--scenarios``, ``--data`` or ``--split`` (first ``--n``) select: scenario files and generated
    scenarios as sources (each is loaded by the process that plans it), a dataset folder as scenarios."""
    from ..scenarios import CATEGORIES, SPLITS, GeneratedScenario, ScenarioFile, load_split, split_categories
    from ..scenarios.generator import check_frame
    from ..scenarios.storage import WORLD_SPLITS

    n = QUICK_N if args.quick and args.n is None else args.n
    if n is not None and n < 1:
        raise InputError(f"--n must be positive, got {n}")
    frame = getattr(args, "frame", "window")
    resolution = getattr(args, "resolution", None)
    if args.scenarios is None and args.data is None and args.split in WORLD_SPLITS:
        frame = "world"  # problems on their own maps, at their own cell sizes unless --resolution
    if frame == "window" and resolution is not None:
        raise InputError("--resolution applies to --frame world (the window frame has 0.2 m cells)")
    if frame == "world" and (args.scenarios is not None or args.data is not None):
        raise InputError("--frame world draws a generated split; --scenarios files are always evaluated in their "
                         "own frame, and --data shards hold window-frame maps")
    check_frame(frame, resolution)
    if args.scenarios is not None:
        path = Path(args.scenarios)
        if not path.exists():
            raise InputError(f"no such scenario file or folder: {path}")
        files = sorted(path.glob("*.json")) if path.is_dir() else [path]
        if not files:
            raise InputError(f"no scenario files (*.json) in {path}")
        out = [ScenarioFile(str(f)) for f in files]
        return out[:n] if n is not None else out
    if args.data is not None:
        return load_split(args.data, limit=n)
    if args.split == "parking":
        from ..scenarios.parking import PARKING_SEED, PARKING_SIZE, ParkingScenario

        if frame != "window":
            raise InputError("--split parking has its own maps (0.1 m, centred on the start); leave out --frame")
        return [ParkingScenario(PARKING_SEED, k) for k in range(min(n or PARKING_SIZE, PARKING_SIZE))]
    seed, size = SPLITS[args.split]
    cats = split_categories(args.split)
    cats = None if cats == CATEGORIES else cats
    return [GeneratedScenario(seed, k, frame, resolution, cats) for k in range(min(n or size, size))]


def planner_spec(args: argparse.Namespace) -> dict:
    """The planner behind the learned methods, from ``--budget-ms``, ``--schedule``, ``--budget-clock`` and
    ``--seeds`` (checked here, so a bad value fails before any worker starts)."""
    from ..planning import PlannerOptions

    options = {k: v for k, v in (("budget_ms", getattr(args, "budget_ms", None)),
                                 ("schedule", getattr(args, "schedule", None)),
                                 ("budget_clock", getattr(args, "budget_clock", None))) if v is not None}
    PlannerOptions(**options)
    spec = {"options": options, "seeds": getattr(args, "seeds", "network")}
    if getattr(args, "maneuver_weights", None) is not None:
        spec["maneuver_weights"] = str(args.maneuver_weights)
    return spec


def run(args: argparse.Namespace) -> int:
    from eval.methods import ALL_METHODS, build_methods
    from eval.report import accuracy_vs_time, example_sheet, time_histograms
    from eval.run import INVALID, category_table, evaluate, invalid_table, judge, markdown_table, summarize_rows, write_results

    from ..footprint import Vehicle
    from ..machine import run_record
    from ..scenarios.storage import WORLD_SPLITS

    names = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not names:
        raise InputError("--methods names no method")
    weights = None if args.weights is None else str(args.weights)
    unknown = [n for n in names if n not in ALL_METHODS]
    if unknown:
        raise InputError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(ALL_METHODS)}")
    scenarios = load_scenarios(args)
    planner = planner_spec(args)
    t0 = time.perf_counter()
    if args.ray:
        from ..distributed import ray_session

        with ray_session(args.ray, args.ray_cpus) as cpus:
            rows = evaluate(scenarios, names, weights, progress=not args.quiet, ray_actors=cpus, planner=planner)
    else:
        rows = evaluate(scenarios, names, weights, workers=args.workers, progress=not args.quiet, planner=planner)
    summary = summarize_rows(rows, names)
    meta = {"split": None if args.scenarios or args.data else args.split, "n": len(scenarios), "methods": list(names),
            "frame": "own" if args.scenarios or (args.split in WORLD_SPLITS and not args.data) else args.frame,
            "resolution": args.resolution if args.frame == "world" or args.split in WORLD_SPLITS else None,
            "invalid": len(summary["invalid"]),
            "workers": args.workers, "ray": args.ray, "planner": planner, "weights": weights or "bundled", "wall_s": time.perf_counter() - t0,
            **run_record(getattr(args, "command_line", None))}
    out = write_results(args.out, rows, summary, meta)
    accuracy_vs_time(summary, out / "accuracy_vs_time.png")
    time_histograms(rows, names, out / "time_histograms.png")
    if args.examples > 0:
        picks: dict[str, int] = {}
        for r in rows:
            if r["status"] != INVALID:
                picks.setdefault(r["category"], r["scenario"])
        chosen = list(picks.values())[: args.examples]
        loaded = {k: scenarios[k] if hasattr(scenarios[k], "grid") else scenarios[k].load() for k in chosen}
        drawn = [n for n in ("network", "planner", "refined", "bitstar-dubins", "refined-naive") if n in names][:3]
        methods = build_methods(tuple(drawn), weights, planner=planner) if drawn else {}
        vehicle = Vehicle()
        plans = []
        for k in chosen:
            entry = {}
            for name, method in methods.items():
                o = method(loaded[k], k)
                poses = None if o.path is None else (o.path if not hasattr(o.path, "sample") else o.path.sample(256).poses)
                poses = poses.poses if hasattr(poses, "segments") else poses  # a maneuver: its poses
                entry[name] = (poses, judge(loaded[k], k, name, o, vehicle)["feasible"])
            plans.append(entry)
        example_sheet([loaded[k] for k in chosen], plans, out / "examples.png")
    print(markdown_table(summary))
    print()
    print(category_table(summary))
    print()
    print(invalid_table(summary))
    print(f"\nwrote {out}/summary.json, per_scenario.csv, table.md, accuracy_vs_time.png, time_histograms.png"
          + (", examples.png" if args.examples > 0 else ""))
    return 0
