"""``nnws ablate``: warm start vs naive start, tree depth, optimizer samples, knot insertion, hypotheses K,
pipeline stages, leave-one-family-out generalization."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from ..errors import InputError
from ..scenarios.storage import SPLITS

STUDIES = ("warm", "depth", "samples", "knots", "hypotheses", "pipeline", "generalization", "reverse_seed")
#: Studies that draw their own problems (not the --split/--data scenarios).
OWN_PROBLEMS = ("generalization", "reverse_seed")


def _ints(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise InputError(f"expected comma-separated integers, got {text!r}") from exc


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ablate", help="ablation studies: warm start, tree depth, optimizer samples, knot insertion, hypotheses K, pipeline stages",
        description="Run the ablations on the first --n scenarios of --split (or of --data) and write ablation.md (a "
                    "table per study), ablation.json and a plot per study to --out: (1) warm: the refiner from network "
                    "seeds against the naive phi = 0 seed (iterations, time, success); (2) depth: one small model per "
                    "tree depth, trained by `nnws train`'s own loop (or taken from --depth-runs if already there); "
                    "(3) samples: the optimizer's number of curvature and collision samples; (4) knots: knot "
                    "insertion on or off; (5) hypotheses: the --weights network (K_max hypotheses) truncated to "
                    "its top k scored ones for each k of --k-values: any-hypothesis and best-scored network accuracy, "
                    "refined accuracy (hypotheses refined in score order), inference time of a k-hypothesis network; "
                    "(6) pipeline: Planner.plan on every scenario, grouped by the stage that "
                    "ended the plan (hypothesis 1, a later hypothesis, the search seed, the search path alone, "
                    "failed): the share of problems each ends, their accuracy and what every stage cost them; "
                    "(7) the same plans under each budget schedule (sequential, anytime and its slice lengths) and "
                    "with bad seeds (the network's hypotheses shuffled, the naive phi = 0 seed alone): accuracy, "
                    "statuses, false successes, CPU time, the largest overrun of the budget, no_path proofs; "
                    "(8) generalization (not in the default set: it trains): per family of --families, a network "
                    "of the bundled architecture trained for --budget-min minutes on train-city-hard "
                    "without that family (and its tight variant), judged network-only, any-of-K and planner on "
                    "--n held-out problems of that family; with --groups one network per group of families, judged on "
                    "each of them; from random weights, or with --pretrain-min from a base trained on the generic family "
                    "alone (--city-pool, --generic-share, --pretrain-min: see docs/generalization.md); (9) reverse_seed (not in the "
                    "default set: it runs on the parking split): the learned reversing seed (the maneuver network's "
                    "best maneuver) alone and refined by the multi-segment refiner, against the reversing search's "
                    "maneuver refined the same way, and the planner with and without the network seed (success, "
                    "CPU time, iterations, cusps; see docs/reversing.md).")
    p.add_argument("--out", required=True, type=Path, help="folder for the results")
    p.add_argument("--studies", default=",".join(s for s in STUDIES if s not in OWN_PROBLEMS),
                   help=f"comma-separated subset of {', '.join(STUDIES)} (default: all but generalization)")
    p.add_argument("--n", type=int, default=200, help="scenarios per study (default 200)")
    p.add_argument("--split", choices=sorted(SPLITS), default="test", help="fixed split to regenerate (default test)")
    p.add_argument("--data", type=Path, default=None,
                   help="read the scenarios from this dataset folder (written by `nnws generate`) instead")
    p.add_argument("--weights", type=Path, default=None, help="network for studies 1, 3, 4, 5, 6 (default: bundled weights)")
    p.add_argument("--maneuver-weights", type=Path, default=None,
                   help="maneuver network for study 9 (default: the bundled nnwarmstart/data/maneuver_default.pt)")
    p.add_argument("--k-values", type=_ints, default=[1, 2, 4, 8],
                   help="hypotheses per inference for study 5 (default 1,2,4,8; those above the network's K are skipped)")
    p.add_argument("--budget-ms", type=float, default=None,
                   help="CPU-time budget per plan for studies 6 and 7 (default: PlannerOptions.budget_ms)")
    p.add_argument("--samples-values", type=_ints, default=[12, 20, 40, 80],
                   help="optimizer sample counts to compare (default 12,20,40,80)")
    p.add_argument("--knots-values", type=_ints, default=[0, 2, 4], help="extra knots to compare (default 0,2,4)")
    p.add_argument("--depths", type=_ints, default=[2, 3, 4, 5], help="tree depths for study 2 (default 2,3,4,5)")
    p.add_argument("--depth-runs", type=Path, default=Path("runs/ablate_depth"),
                   help="folder with depth<D>/best.pt per depth; missing ones are trained there (default %(default)s)")
    p.add_argument("--depth-config", type=Path, default=Path("configs/ablate_depth.yaml"),
                   help="training config for the per-depth models (its network.depth is replaced; default %(default)s)")
    p.add_argument("--depth-minutes", type=float, default=None,
                   help="training budget per depth in minutes (default: the config's max_minutes)")
    add_generalization_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def add_generalization_arguments(p: argparse.ArgumentParser) -> None:
    """The options of study (7), leave-one-family-out."""
    from eval.generalization import LOFO_FAMILIES

    p.add_argument("--families", default=",".join(LOFO_FAMILIES),
                   help=f"study 7: families to hold out, one network each (default: all of {', '.join(LOFO_FAMILIES)})")
    p.add_argument("--groups", default=None, metavar="F1,F2;F3,...",
                   help="study 7: hold out groups of families instead, one network per group judged on each of its "
                        "families (';' between groups, ',' within one); replaces --families")
    p.add_argument("--city-pool", type=Path, nargs="+", default=(), metavar="DIR",
                   help="study 7: stored datasets whose city windows stand in for generated ones (city windows take "
                        "seconds each to make; e.g. the data folders of earlier runs of this study, which hold no "
                        "path-first family of a group that keeps city)")
    p.add_argument("--generic-share", type=float, default=0.0,
                   help="study 7: share of each training mix drawn from the generic family random_path (random "
                        "curvature profiles in random clutter, never held out; default 0)")
    p.add_argument("--pretrain-min", type=float, default=0.0,
                   help="study 7: first train a generic base network for this many minutes on the generic family "
                        "alone (it sees no named family) and start every leave-out network from it; one base, in "
                        "LOFO_RUNS/generic-base, serves every group (default 0: each network from random weights)")
    p.add_argument("--pretrain-n", type=int, default=20_000,
                   help="study 7: generic scenarios the base trains on (default %(default)s)")
    p.add_argument("--pretrain-threads", type=int, default=None,
                   help="study 7: torch threads of the base's training (default: the config's)")
    p.add_argument("--lofo-threads", type=int, default=None,
                   help="study 7: torch threads of each training run (default: the config's)")
    p.add_argument("--budget-min", type=float, default=20.0,
                   help="study 7: training minutes per held-out family (wall clock, resumes count; default 20)")
    p.add_argument("--train-n", type=int, default=4000, help="study 7: training scenarios generated per family (default 4000)")
    p.add_argument("--val-n", type=int, default=200, help="study 7: validation scenarios per family (default 200)")
    p.add_argument("--seed", type=int, default=0, help="study 7: seed of the training runs and their data (default 0)")
    p.add_argument("--lofo-runs", type=Path, default=Path("runs/generalization"),
                   help="study 7: folder of the per-family data and runs; finished ones are reused (default %(default)s)")
    p.add_argument("--lofo-config", type=Path, default=Path("configs/generalization.yaml"),
                   help="study 7: training config of the per-family networks (default %(default)s)")
    p.add_argument("--with-bundled", action="store_true",
                   help="study 7: also judge the bundled weights (which saw every family) on the same problems")
    p.add_argument("--workers", type=int, default=2, help="study 7: processes for data and judging (default 2)")


def generalization(args: argparse.Namespace) -> list:
    """Study (7): the leave-one-family-out rows."""
    from eval.generalization import LofoSettings, group_study

    from .train import exact_judge

    if args.groups:
        groups = [[f.strip() for f in g.split(",") if f.strip()] for g in args.groups.split(";") if g.strip()]
    else:
        groups = [[f.strip()] for f in args.families.split(",") if f.strip()]
    settings = LofoSettings(args.lofo_config, args.budget_min, args.train_n, args.val_n, args.seed, args.lofo_runs,
                            args.n, args.workers, tuple(args.city_pool), args.lofo_threads,
                            args.generic_share, args.pretrain_min, args.pretrain_n, args.pretrain_threads)
    return group_study(groups, settings, exact_judge(), args.with_bundled, progress=not args.quiet)


def depth_models(args: argparse.Namespace) -> dict[int, object]:
    """A trained model per depth: loaded from ``--depth-runs`` or trained there now."""
    from ..checkpoint import load_model
    from ..training import TrainConfig, train
    from .train import exact_judge

    models = {}
    for depth in args.depths:
        if depth < 1:
            raise InputError(f"tree depth must be >= 1, got {depth}")
        run_dir = Path(args.depth_runs) / f"depth{depth}"
        best = run_dir / "best.pt"
        if not best.is_file():
            cfg = TrainConfig.load(args.depth_config)
            cfg = dataclasses.replace(cfg, network=dataclasses.replace(cfg.network, depth=depth))
            if args.depth_minutes is not None:
                cfg = cfg.with_overrides(max_minutes=args.depth_minutes)
            print(f"training the depth-{depth} model into {run_dir}")
            train(cfg, run_dir, resume=(run_dir / "last.pt").is_file(), judge=exact_judge(),
                  progress=not args.quiet, judge_name="exact")
        models[depth] = load_model(best)
    return models


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from eval.ablate import (depth_study, hypotheses_study, pipeline_schedules, pipeline_stages, refiner_variants,
                             warm_start, write_ablation)
    from optimizer import Refiner, RefinerConfig

    from ..footprint import Vehicle
    from ..network import PlannerNet
    from ..scenarios import generate, load_split

    studies = [s.strip() for s in args.studies.split(",") if s.strip()]
    unknown = [s for s in studies if s not in STUDIES]
    if unknown or not studies:
        raise InputError(f"--studies must name some of {', '.join(STUDIES)}, got {args.studies!r}")
    if args.n < 1:
        raise InputError("--n must be positive")
    if all(s in OWN_PROBLEMS for s in studies):
        scenarios = []
    elif args.data is not None:
        scenarios = load_split(args.data, limit=args.n)
    else:
        from ..scenarios.storage import split_categories

        seed, size = SPLITS[args.split]
        scenarios = generate(min(args.n, size), seed, split_categories(args.split))  # the split's own mix
    vehicle = Vehicle()

    def progress(items):  # noqa: ANN001, ANN202
        return tqdm(items, leave=False, disable=args.quiet)

    network = None
    if any(s in studies for s in ("warm", "samples", "knots", "hypotheses", "pipeline")):
        if args.weights is None:
            network = PlannerNet.default()
        else:
            from ..checkpoint import load_model

            network = load_model(args.weights)
    if network is not None:
        vehicle = network.vehicle  # the car the network was trained for (checkpoints record it)
    refiner = Refiner(vehicle, RefinerConfig(n_control=2 ** network.depth + 4)) if network is not None else None
    results: dict[str, list] = {}
    t0 = time.perf_counter()
    if "warm" in studies:
        results["(1) warm start vs naive start"] = warm_start(network, refiner, scenarios, vehicle, progress)
    if "depth" in studies:
        models = depth_models(args)

        def refiner_for(depth: int) -> Refiner:
            return Refiner(vehicle, RefinerConfig(n_control=2 ** depth + 4))

        results["(2) tree depth"] = depth_study(models, refiner_for, scenarios, vehicle, progress)
    if "samples" in studies:
        results["(3) optimizer samples"] = refiner_variants(network, refiner, scenarios, vehicle, "n_samples",
                                                            args.samples_values, progress)
    if "knots" in studies:
        results["(4) knot insertion"] = refiner_variants(network, refiner, scenarios, vehicle, "extra_knots",
                                                         args.knots_values, progress)
    if "hypotheses" in studies:
        k_max = network.hypotheses
        if any(k > k_max for k in args.k_values):
            print(f"study (5): the network has {k_max} hypotheses; k above it is skipped")
        results["(5) hypotheses per inference"] = hypotheses_study(network, refiner, scenarios, vehicle, args.k_values,
                                                                   progress)
    if "pipeline" in studies:
        from ..planner import Planner, PlannerOptions

        # the forward stages alone: studies (6) and (7) are about how their budget is spent
        planner = Planner(vehicle, network, refiner, PlannerOptions(reverse="never"))
        results["(6) pipeline stages"] = pipeline_stages(planner, scenarios, vehicle, progress, args.budget_ms)
        results["(7) pipeline schedules and bad seeds"] = pipeline_schedules(planner, scenarios, vehicle, progress,
                                                                             args.budget_ms)
    if "generalization" in studies:
        results["(8) leave-one-family-out"] = generalization(args)
    if "reverse_seed" in studies:
        from eval.ablate import reverse_seed_study

        from ..planner import Planner
        from ..scenarios.parking import PARKING_SEED, parking_scenario

        parking = [parking_scenario(PARKING_SEED, i) for i in range(args.n)]
        planner = Planner(vehicle, maneuver_network="default" if args.maneuver_weights is None
                          else str(args.maneuver_weights))
        results["(9) learned reversing seed"] = reverse_seed_study(planner, parking, planner.vehicle, progress)
    from ..machine import run_record

    out = write_ablation(args.out, results, {"n": len(scenarios), "studies": studies,
                                             "split": None if args.data else args.split,
                                             "data": None if args.data is None else str(args.data),
                                             "weights": str(args.weights or "bundled"),
                                             "wall_s": time.perf_counter() - t0,
                                             **run_record(getattr(args, "command_line", None))})
    print((out / "ablation.md").read_text())
    print(f"wrote {out}/ablation.md, ablation.json and one PNG per study")
    return 0
