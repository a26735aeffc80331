"""Leave-one-family-out: how the network does on a family of problems it never saw in training.

A random split of one generator measures memory; an honest generalization figure holds a whole family
out of the training data of the judged network's whole lineage and tests on it (docs/design.md §16).

Families (:data:`LOFO_FAMILIES`): the six original categories (:mod:`nnwarmstart.scenarios.categories`),
the four families at the vehicle's limits (:mod:`nnwarmstart.scenarios.families`) and the city street
problems (:mod:`nnwarmstart.scenarios.city_split`). Holding a family out removes it and its tight
variant (``u_turn`` and ``u_turn_tight``) from the training mix :data:`BASE_MIX` (``train-city-hard``:
half city windows, half ``train-hard``); the rest is renormalised (:func:`training_mix`).

Per family, :func:`family_model` generates that mix's training and validation data (seeds fixed per
family, :func:`family_seeds`), trains a network of the bundled architecture from scratch (never from the
bundled weights, which saw every family) for a fixed CPU budget in minutes, and keeps its best
checkpoint. :func:`family_rows` then judges it on problems of the held-out family only (its tight variant
included; city problems on their own maps, the first of the fixed ``city`` split): network-only
(the planner's first hypothesis, ``plan(refine=False)``), any-of-K, and the whole ``planner``, each by the exact checker.

Groups (:func:`group_model`): one network trained without several families at once (their union held out)
is judged on each of them. It is a stricter test than holding one family out, and it lets one longer
training run stand for several families. Its city windows, which take seconds each to generate, can come
from stored datasets (``city_pool``: for instance the data of earlier leave-one-out runs, which never hold
the group's path-first families) through :func:`nnwarmstart.scenarios.storage.merge_datasets`; the
path-first part of the mix is generated fresh.

A generic base (:func:`generic_base`): with ``pretrain_min`` > 0, one network is first trained on the
generic family alone (:mod:`nnwarmstart.scenarios.generic`, never a named family), and every leave-out
network fine-tunes from it. The base's training counts once for all groups; no held-out family enters any
judged network's lineage.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any, Callable, Sequence

from nnwarmstart.errors import InputError
from nnwarmstart.scenarios import CATEGORIES, FAMILIES, SPLITS, GeneratedScenario
from nnwarmstart.scenarios.generic import RANDOM_PATH
from nnwarmstart.scenarios.mixes import MIXES, check_weights
from nnwarmstart.scenarios.scenario import CITY, TIGHT_CATEGORIES, TIGHT_SUFFIX

#: Families held out one at a time.
LOFO_FAMILIES: tuple[str, ...] = CATEGORIES + FAMILIES + (CITY,)
#: The training mix every leave-one-out network draws from (minus its held-out family).
BASE_MIX = "train-city-hard"
#: Seed of the held-out test problems of the path-first families (disjoint from every training seed).
EVAL_SEED = 12012
#: Folder (under the study's runs folder) of the generic base network (:func:`generic_base`).
GENERIC_BASE = "generic-base"
#: Methods each held-out family is judged by.
METHODS = ("network", "network-any", "planner")


def held_out(family: str) -> tuple[str, ...]:
    """The categories a held-out ``family`` removes from training: itself and its tight variant."""
    if family not in LOFO_FAMILIES:
        raise InputError(f"unknown family {family!r}; choose from {', '.join(LOFO_FAMILIES)}")
    tight = family + TIGHT_SUFFIX
    return (family, tight) if tight in TIGHT_CATEGORIES else (family,)


def held_out_group(families: Sequence[str]) -> tuple[str, ...]:
    """The categories a held-out group of ``families`` removes from training (each with its tight variant)."""
    if not families:
        raise InputError("a held-out group needs at least one family")
    if len(set(families)) != len(families):
        raise InputError(f"a held-out group names a family twice: {', '.join(families)}")
    return tuple(c for f in families for c in held_out(f))


def group_name(families: Sequence[str]) -> str:
    """The name of a held-out group: its families joined by ``+`` (one family: its own name)."""
    held_out_group(families)
    return "+".join(families)


def training_mix(family: str | Sequence[str], generic: float = 0.0) -> dict[str, float]:
    """:data:`BASE_MIX` without ``family`` (or a group of families), each with its tight variant, renormalised;
    with ``generic`` > 0 that share of the mix is the generic family (:data:`RANDOM_PATH`), which is never
    held out."""
    _check_generic(generic)
    out = held_out_group((family,) if isinstance(family, str) else tuple(family))
    kept = {c: w for c, w in MIXES[BASE_MIX].items() if c not in out}
    if not kept:
        raise InputError("the group holds out every family of the training mix")
    mix = check_weights(kept)
    if generic == 0.0:
        return mix
    return {**{c: w * (1.0 - generic) for c, w in mix.items()}, RANDOM_PATH: float(generic)}


def _check_generic(generic: float) -> None:
    if isinstance(generic, bool) or not (isinstance(generic, (int, float)) and 0.0 <= generic < 1.0):
        raise InputError(f"the generic share must lie in [0, 1), got {generic!r}")


def family_seeds(family: str, seed: int) -> tuple[int, int]:
    """Seeds (train, val) of the data of the network without ``family`` (or a :func:`group_name`): fixed per
    family and ``seed``."""
    h = int(hashlib.sha256(f"{family}|{seed}".encode()).hexdigest()[:6], 16)
    return 20_000 + 2 * h, 20_001 + 2 * h


def family_sources(family: str, n: int) -> list[GeneratedScenario]:
    """``n`` held-out test problems of ``family``: city problems on their own maps (the first ``n`` of the
    fixed ``city`` split), the others in the window frame from :data:`EVAL_SEED`, the family and its
    tight variant in turn."""
    cats = held_out(family)
    if family == CITY:
        seed = SPLITS["city"][0]
        return [GeneratedScenario(seed, k, "world", None, (CITY,)) for k in range(n)]
    return [GeneratedScenario(EVAL_SEED, k, "window", None, cats) for k in range(n)]


@dataclasses.dataclass(frozen=True)
class LofoSettings:
    """One leave-one-out study: ``config`` (a training YAML whose data paths are replaced), ``budget_min``
    minutes of training per family, ``train_n`` / ``val_n`` scenarios generated per family, ``seed``,
    ``runs`` the folder of the per-family data and runs, ``n_eval`` held-out problems per family, ``workers``,
    ``city_pool`` stored datasets whose city windows stand in for generated ones (empty: generate them),
    ``threads`` torch threads of each training run (``None``: the config's), ``generic`` the share of the
    training mix drawn from the generic family (:func:`training_mix`); ``pretrain_min`` > 0 first trains
    the generic base (:func:`generic_base`: that many minutes on ``pretrain_n`` generic scenarios, with
    ``pretrain_threads`` torch threads) and starts every leave-out network from it."""

    config: Path
    budget_min: float
    train_n: int
    val_n: int
    seed: int
    runs: Path
    n_eval: int
    workers: int = 2
    city_pool: tuple[Path, ...] = ()
    threads: int | None = None
    generic: float = 0.0
    pretrain_min: float = 0.0
    pretrain_n: int = 20_000
    pretrain_threads: int | None = None

    def __post_init__(self) -> None:
        _check_generic(self.generic)
        if not self.budget_min > 0:
            raise InputError(f"budget_min must be positive, got {self.budget_min}")
        if not self.pretrain_min >= 0:
            raise InputError(f"pretrain_min must be >= 0, got {self.pretrain_min}")
        for name in ("train_n", "val_n", "n_eval", "workers", "pretrain_n"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("threads", "pretrain_threads"):
            if getattr(self, name) is not None and int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")
        for path in self.city_pool:
            if not (Path(path) / "manifest.json").is_file():
                raise InputError(f"city pool {path}: not a dataset folder (no manifest.json)")


def family_model(family: str, settings: LofoSettings, judge: Any = None, progress: bool = True) -> Path:
    """The best checkpoint (the last one if no epoch ended) of the network trained without ``family``:
    trained now unless ``runs/without-<family>/done.json`` names it; an interrupted run resumes, and the
    budget counts the time of every part. Initialised at random, or from the generic base
    (:func:`generic_base`), never from a checkpoint that saw a named family."""
    return group_model((family,), settings, judge, progress)


def _train_run(settings: LofoSettings, train_dir: Path, val_dir: Path, run_dir: Path, minutes: float,
               threads: int | None, init_from: Path | None, judge: Any, progress: bool) -> tuple[Path, float]:
    """Train the study's configured network on ``train_dir`` for ``minutes`` (resuming ``run_dir``): its best
    checkpoint (the last one if no epoch ended) and best validation accuracy."""
    from nnwarmstart.training import TrainConfig, train

    cfg = TrainConfig.load(settings.config)
    cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, train=str(train_dir), val=str(val_dir),
                                                            train_limit=None, val_limit=settings.val_n,
                                                            cache_dir=None))
    overrides: dict[str, Any] = {"max_minutes": minutes, "seed": settings.seed,
                                 "init_from": None if init_from is None else str(init_from)}
    if threads is not None:
        overrides["threads"] = int(threads)
    cfg = cfg.with_overrides(**overrides)
    result = train(cfg, run_dir, resume=(run_dir / "last.pt").is_file(), judge=judge, progress=progress,
                   judge_name="exact" if judge is not None else "sdf")
    weights = result.best_path if Path(result.best_path).is_file() else result.last_path
    return Path(weights), float(result.best_accuracy)


def _check_done(done: dict[str, Any], want: dict[str, float], what: str) -> Path:
    """The weights of a finished run whose record (``done.json``) holds the values of ``want``. A record
    written before a key was recorded lacks it: a missing generic share or pretraining was 0, a missing
    seed or base size counts as matching."""
    for key, value in want.items():
        if float(done.get(key, {"generic": 0.0, "pretrain_min": 0.0}.get(key, value))) != float(value):
            raise InputError(f"{what} was trained with {key} {done.get(key, 0.0)}, not {value}: "
                             "name another runs folder (--lofo-runs)")
    return Path(done["weights"])


def generic_base(settings: LofoSettings, judge: Any = None, progress: bool = True) -> Path | None:
    """The generic base every leave-out network starts from, or ``None`` when ``settings.pretrain_min`` is 0.

    A network of the study's configuration trained from random weights on the generic family alone
    (:data:`RANDOM_PATH`: ``pretrain_n`` scenarios, seeds from :func:`family_seeds`) for ``pretrain_min``
    minutes, kept in ``runs/generic-base``. It never sees a named family, so starting a leave-out network
    from it puts no held-out family in that network's lineage, and one base serves every group. Reused
    when ``done.json`` names it; an interrupted run resumes."""
    import json

    from nnwarmstart.scenarios.storage import generate_dataset

    if settings.pretrain_min == 0:
        return None
    base = settings.runs / GENERIC_BASE
    done = base / "done.json"
    if done.is_file():  # the generic share of the groups' mixes does not enter the base
        want = {"seed": settings.seed, "pretrain_min": settings.pretrain_min, "pretrain_n": settings.pretrain_n}
        return _check_done(json.loads(done.read_text()), want, str(base))
    train_seed, val_seed = family_seeds(RANDOM_PATH, settings.seed)
    train_dir, val_dir = base / "data" / "train", base / "data" / "val"
    for out, n, seed in ((train_dir, settings.pretrain_n, train_seed), (val_dir, settings.val_n, val_seed)):
        generate_dataset(out, n, seed, workers=settings.workers, categories=(RANDOM_PATH,), progress=progress)
    weights, best = _train_run(settings, train_dir, val_dir, base / "run", settings.pretrain_min,
                               settings.pretrain_threads, None, judge, progress)
    done.write_text(json.dumps({"weights": str(weights), "best_val_accuracy": best, "mix": {RANDOM_PATH: 1.0},
                                "train_seed": train_seed, "val_seed": val_seed, "pretrain_min": settings.pretrain_min,
                                "pretrain_n": settings.pretrain_n, "seed": settings.seed}, indent=1))
    return weights


def _group_data(families: Sequence[str], mix: dict[str, float], settings: LofoSettings, base: Path,
                progress: bool) -> tuple[Path, Path]:
    """The training and validation sets of the network without ``families``: the mix generated from the
    group's seeds, or, with a city pool, its city share taken from the pool (training from the front,
    validation from the back, so they never share a window) and the rest generated."""
    from nnwarmstart.scenarios.scenario import CITY_CATEGORIES
    from nnwarmstart.scenarios.storage import generate_dataset, merge_datasets, read_manifest

    train_seed, val_seed = family_seeds(group_name(families), settings.seed)
    train_dir, val_dir = base / "data" / "train", base / "data" / "val"
    city_share = sum(w for c, w in mix.items() if c in CITY_CATEGORIES)
    if not settings.city_pool or city_share == 0.0:
        for out, n, seed in ((train_dir, settings.train_n, train_seed), (val_dir, settings.val_n, val_seed)):
            generate_dataset(out, n, seed, workers=settings.workers, weights=mix, progress=progress)
        return train_dir, val_dir
    pool = base / "data" / "city_pool"
    if not (pool / "manifest.json").is_file():
        merge_datasets(settings.city_pool, pool, only=CITY_CATEGORIES)
    have = int(read_manifest(pool)["n"])
    need = round(settings.train_n * city_share) + round(settings.val_n * city_share)
    if need > have:
        raise InputError(f"the city pool holds {have} city windows; --train-n and --val-n ask for {need}")
    rest = {c: w for c, w in mix.items() if c not in CITY_CATEGORIES}
    for out, n, seed, part in ((train_dir, settings.train_n, train_seed, "front"),
                               (val_dir, settings.val_n, val_seed, "back")):
        if (out / "manifest.json").is_file():
            continue
        n_city = round(n * city_share)
        pieces = [(pool, (0, n_city) if part == "front" else (have - n_city, have))]
        if n - n_city > 0 and rest:
            generated = base / "data" / f"{out.name}_path_first"
            generate_dataset(generated, n - n_city, seed, workers=settings.workers, weights=check_weights(rest),
                             progress=progress)
            pieces.append((generated, None))
        merge_datasets([p for p, _ in pieces], out, ranges=[r for _, r in pieces])
    return train_dir, val_dir


def group_model(families: Sequence[str], settings: LofoSettings, judge: Any = None, progress: bool = True) -> Path:
    """The best checkpoint (the last one if no epoch ended) of the network trained without every family of
    ``families``: trained now unless ``runs/without-<group>/done.json`` names it (:func:`group_name`); an
    interrupted run resumes, and the budget counts the time of every part. Initialised at random, or with
    ``settings.pretrain_min`` > 0 from the generic base (:func:`generic_base`, trained first if missing)."""
    import json

    name = group_name(families)
    base = settings.runs / f"without-{name}"
    done = base / "done.json"
    if done.is_file():
        want = {"seed": settings.seed, "generic": settings.generic, "pretrain_min": settings.pretrain_min}
        return _check_done(json.loads(done.read_text()), want, str(base))
    init = generic_base(settings, judge, progress)
    mix = training_mix(families, settings.generic)
    train_seed, val_seed = family_seeds(name, settings.seed)
    train_dir, val_dir = _group_data(families, mix, settings, base, progress)
    weights, best = _train_run(settings, train_dir, val_dir, base / "run", settings.budget_min, settings.threads,
                               init, judge, progress)
    done.write_text(json.dumps({"family": name, "families": list(families), "held_out": list(held_out_group(families)),
                                "weights": str(weights), "best_val_accuracy": best,
                                "train_seed": train_seed, "val_seed": val_seed, "mix": mix,
                                "budget_min": settings.budget_min, "train_n": settings.train_n, "seed": settings.seed,
                                "city_pool": [str(p) for p in settings.city_pool],
                                "generic": settings.generic, "pretrain_min": settings.pretrain_min,
                                "init_from": None if init is None else str(init)}, indent=1))
    return weights


def family_rows(family: str, weights: str | None, settings: LofoSettings, label: str,
                progress: bool = True) -> dict[str, Any]:
    """One table row: ``weights`` judged on the held-out problems of ``family`` by :data:`METHODS`."""
    from .run import evaluate, summarize_rows

    sources = family_sources(family, settings.n_eval)
    rows = evaluate(sources, METHODS, weights, workers=settings.workers, progress=progress)
    summary = summarize_rows(rows, METHODS)["methods"]
    return {"setting": f"{family} ({label})", "family": family, "weights": label,
            "n": summary["network"]["n"],
            "network_accuracy": summary["network"]["accuracy"],
            "any_accuracy": summary["network-any"]["accuracy"],
            "planner_accuracy": summary["planner"]["accuracy"],
            "time_ms_median": summary["planner"]["time_ms"]["median"],
            "budget_min": settings.budget_min, "train_n": settings.train_n, "seed": settings.seed}


def group_study(groups: Sequence[Sequence[str]], settings: LofoSettings, judge: Any = None,
                with_bundled: bool = False, progress: bool = True,
                log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Per group of families: train (or reuse) the network without all of them and judge it on each
    (label ``held out``, or ``held out with <group>``); with ``with_bundled`` also the bundled weights."""
    seen: set[str] = set()
    for group in groups:
        held_out_group(group)
        if seen & set(group):
            raise InputError(f"a family is in two groups: {', '.join(sorted(seen & set(group)))}")
        seen |= set(group)
    rows = []
    for group in groups:
        log(f"generalization: the network without {', '.join(group)} ({', '.join(held_out_group(group))} held out)")
        best = group_model(group, settings, judge, progress)
        label = "held out" if len(group) == 1 else f"held out with {len(group)} families"
        for family in group:
            row = family_rows(family, str(best), settings, label, progress)
            row["group"] = list(group)
            rows.append(row)
            if with_bundled:
                rows.append(family_rows(family, None, settings, "bundled, saw it", progress))
    return rows
