"""``nnws generate``: write a scenario dataset (compressed shards and a manifest) with both cores."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from ..distributed import add_ray_arguments

    p = sub.add_parser(
        "generate", help="generate a scenario dataset (shards of maps, goals and reference paths)",
        description="Generate planning scenarios (path first, then a local map that keeps clear of its swept "
                    "footprint) into compressed .npz shards plus manifest.json. Resumable: complete shards are kept. "
                    "Use --split train|val|test for the fixed, shared splits, or --n and --seed for your own.")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--split", choices=["train", "val", "test"],
                   help="a fixed split: picks its seed and size (train 100000, val 2000, test 1000)")
    p.add_argument("--n", type=int, help="number of scenarios (default: the split's size)")
    p.add_argument("--seed", type=int, help="random seed (default: the split's seed)")
    p.add_argument("--workers", type=int, default=2, help="processes to use (default 2)")
    p.add_argument("--shard-size", type=int, default=1000, help="scenarios per shard (default 1000)")
    p.add_argument("--categories", nargs="+", metavar="NAME",
                   help="only these categories (default: all six, mixed evenly)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_ray_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..scenarios.storage import SPLITS, generate_dataset

    if args.split is None and (args.n is None or args.seed is None):
        raise InputError("give --split, or both --n and --seed")
    seed, n = SPLITS[args.split] if args.split else (None, None)
    if args.split and ((args.n is not None and args.n != n) or (args.seed is not None and args.seed != seed)):
        raise InputError(f"--split {args.split} fixes seed {seed} and n {n}; drop --n/--seed or the split")
    n = args.n if args.n is not None else n
    seed = args.seed if args.seed is not None else seed
    kwargs = dict(shard_size=args.shard_size, workers=args.workers, categories=args.categories, split=args.split,
                  progress=not args.quiet)
    if args.ray:
        from ..distributed import ray_session

        with ray_session(args.ray, args.ray_cpus) as cpus:
            out = generate_dataset(args.out, n, seed, ray_actors=cpus, **kwargs)
    else:
        out = generate_dataset(args.out, n, seed, **kwargs)
    print(f"wrote {n} scenarios (seed {seed}) to {out}")
    return 0
