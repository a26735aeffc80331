"""``nnws generate``: write a scenario dataset (compressed shards and a manifest) with both cores."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from ..distributed import add_ray_arguments
    from ..scenarios.storage import SPLITS

    p = sub.add_parser(
        "generate", help="generate a scenario dataset (shards of maps, goals and reference paths)",
        description="Generate planning scenarios (path first, then a local map that keeps clear of its swept "
                    "footprint) into compressed .npz shards plus manifest.json. Resumable: complete shards are kept. "
                    "Use --split for the fixed, shared splits (train/val/test: the six original categories; hard: "
                    "the families at the vehicle's limits and the tight variants; train-mix/val-mix: half original, "
                    "half new; train-city: city street problems through the conservative window, as a user's map goes; "
                    "train-city-hard: half train-city, half train-hard; city: the city eval split's problems as training "
                    "windows, road clutter added), or --n and --seed (with --categories or --mix) for your own.")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--split", choices=list(SPLITS),
                   help="a fixed split: picks its seed, size and category mix ("
                        + ", ".join(f"{k} {n} (seed {s})" for k, (s, n) in SPLITS.items()) + ")")
    p.add_argument("--n", type=int, help="number of scenarios (default: the split's size)")
    p.add_argument("--seed", type=int, help="random seed (default: the split's seed)")
    p.add_argument("--workers", type=int, default=2, help="processes to use (default 2)")
    p.add_argument("--shard-size", type=int, default=1000, help="scenarios per shard (default 1000)")
    p.add_argument("--categories", nargs="+", metavar="NAME",
                   help="only these categories, round robin (default: the six originals, mixed evenly)")
    p.add_argument("--mix", metavar="NAME=W,...",
                   help="category fractions, e.g. u_turn=0.3,chicane_tight=0.7 (normalised), or a named mix "
                        "(hard, train-mix, val-mix, train-hard, train-city, train-city-hard)")
    p.add_argument("--merge", nargs="+", metavar="DIR",
                   help="instead of generating, copy the scenarios of these stored datasets (in order) into --out; "
                        "with --categories only those, with --exclude all but those")
    p.add_argument("--exclude", nargs="+", metavar="NAME", default=(),
                   help="with --merge: leave out these categories")
    p.add_argument("--ranges", nargs="+", metavar="START:STOP",
                   help="with --merge: one per source, the source's kept scenarios START <= k < STOP "
                        "('all' for every one), e.g. --ranges all 0:25000")
    p.add_argument("--noise-seed", type=int, metavar="SEED",
                   help="with --merge: draw sensor-like noise (speckle, unknown patches) into every merged window, "
                        "off its reference path's footprint, seeded by SEED (clean city windows become city_noisy)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_ray_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..scenarios.mixes import MIXES, parse_mix
    from ..scenarios.storage import SPLITS, generate_dataset, merge_datasets, read_manifest

    if args.merge:
        if args.split or args.n is not None or args.seed is not None or args.mix:
            raise InputError("--merge copies stored datasets; drop --split, --n, --seed and --mix")
        out = merge_datasets(args.merge, args.out, exclude=tuple(args.exclude), only=args.categories,
                             shard_size=args.shard_size, noise_seed=args.noise_seed,
                             ranges=None if args.ranges is None else [_span(r) for r in args.ranges])
        print(f"wrote {read_manifest(out)['n']} scenarios of {len(args.merge)} datasets to {out}")
        return 0
    if args.exclude or args.noise_seed is not None or args.ranges:
        raise InputError("--exclude, --ranges and --noise-seed go with --merge")
    if args.split is None and (args.n is None or args.seed is None):
        raise InputError("give --split, or both --n and --seed")
    seed, n = SPLITS[args.split] if args.split else (None, None)
    if args.split and ((args.n is not None and args.n != n) or (args.seed is not None and args.seed != seed)):
        raise InputError(f"--split {args.split} fixes seed {seed} and n {n}; drop --n/--seed or the split")
    if args.split and (args.categories or args.mix):
        raise InputError(f"--split {args.split} fixes its categories; drop --categories/--mix or the split")
    if args.categories and args.mix:
        raise InputError("give --categories or --mix, not both")
    n = args.n if args.n is not None else n
    seed = args.seed if args.seed is not None else seed
    weights = parse_mix(args.mix) if args.mix else (dict(MIXES[args.split]) if args.split in MIXES else None)
    kwargs = dict(shard_size=args.shard_size, workers=args.workers, categories=args.categories, split=args.split,
                  progress=not args.quiet, weights=weights)
    if args.ray:
        from ..distributed import ray_session

        with ray_session(args.ray, args.ray_cpus) as cpus:
            out = generate_dataset(args.out, n, seed, ray_actors=cpus, **kwargs)
    else:
        out = generate_dataset(args.out, n, seed, **kwargs)
    print(f"wrote {n} scenarios (seed {seed}) to {out}")
    return 0


def _span(text: str) -> tuple[int, int] | None:
    """``'all'`` -> None, ``'START:STOP'`` -> (START, STOP)."""
    from ..errors import InputError

    if text == "all":
        return None
    try:
        lo, hi = (int(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"--ranges takes START:STOP or 'all' per source, got {text!r}") from None
    return lo, hi
