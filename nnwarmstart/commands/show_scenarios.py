"""``nnws show-scenarios``: a PNG sheet of example scenarios, one row per category."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "show-scenarios", help="draw example scenarios per category into a PNG sheet",
        description="Generate a few scenarios per category and draw them (map, reference path in red, footprint "
                    "every 2 m in blue, start green, goal orange; forward is up) into OUT/scenarios.png (or --name).")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--per-category", type=int, default=4, help="examples per category (default 4)")
    p.add_argument("--categories", default=None, metavar="A,B,...",
                   help="comma-separated categories to draw (default: the six originals), e.g. u_turn,chicane_tight")
    p.add_argument("--split", default=None,
                   help="draw every category of this fixed split's mix instead (e.g. hard, train-mix)")
    p.add_argument("--name", default="scenarios.png", help="file name of the sheet (default scenarios.png)")
    p.add_argument("--dpi", type=int, default=80, help="resolution of the sheet (default 80)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import InputError
    from ..scenarios import CATEGORIES, SPLITS, generate, split_categories
    from ..scenarios.generator import _check_categories
    from ..scenarios.plot import scenario_sheet

    k = args.per_category
    if k < 1 or k > 20:
        raise InputError(f"--per-category must be between 1 and 20, got {k}")
    if args.split is not None and args.categories is not None:
        raise InputError("give --categories or --split, not both")
    if args.split is not None:
        if args.split not in SPLITS:
            raise InputError(f"unknown split {args.split!r}; choose from {', '.join(SPLITS)}")
        cats = tuple(dict.fromkeys(split_categories(args.split)))
    elif args.categories is not None:
        cats = _check_categories([c.strip() for c in args.categories.split(",") if c.strip()])
    else:
        cats = CATEGORIES
    scenarios = generate(k * len(cats), args.seed, cats)
    ordered = [scenarios[c + len(cats) * i] for c in range(len(cats)) for i in range(k)]
    titles = [f"{s.category}  |g|={s.goal.distance_to(s.start):.1f} m" for s in ordered]
    path = scenario_sheet(ordered, Path(args.out) / args.name, k, titles, dpi=args.dpi)
    print(f"wrote {path}")
    return 0
