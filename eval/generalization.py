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
(best-scored hypothesis), any-of-K, and the whole ``planner``, each by the exact checker.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any, Callable, Sequence

from nnwarmstart.errors import InputError
from nnwarmstart.scenarios import CATEGORIES, FAMILIES, SPLITS, GeneratedScenario
from nnwarmstart.scenarios.mixes import MIXES, check_weights
from nnwarmstart.scenarios.scenario import CITY, TIGHT_CATEGORIES, TIGHT_SUFFIX

#: Families held out one at a time.
LOFO_FAMILIES: tuple[str, ...] = CATEGORIES + FAMILIES + (CITY,)
#: The training mix every leave-one-out network draws from (minus its held-out family).
BASE_MIX = "train-city-hard"
#: Seed of the held-out test problems of the path-first families (disjoint from every training seed).
EVAL_SEED = 12012
#: Methods each held-out family is judged by.
METHODS = ("network", "network-any", "planner")


def held_out(family: str) -> tuple[str, ...]:
    """The categories a held-out ``family`` removes from training: itself and its tight variant."""
    if family not in LOFO_FAMILIES:
        raise InputError(f"unknown family {family!r}; choose from {', '.join(LOFO_FAMILIES)}")
    tight = family + TIGHT_SUFFIX
    return (family, tight) if tight in TIGHT_CATEGORIES else (family,)


def training_mix(family: str) -> dict[str, float]:
    """:data:`BASE_MIX` without ``family`` (and its tight variant), renormalised."""
    out = held_out(family)
    return check_weights({c: w for c, w in MIXES[BASE_MIX].items() if c not in out})


def family_seeds(family: str, seed: int) -> tuple[int, int]:
    """Seeds (train, val) of the data of the network without ``family``: fixed per family and ``seed``."""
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
    ``runs`` the folder of the per-family data and runs, ``n_eval`` held-out problems per family, ``workers``."""

    config: Path
    budget_min: float
    train_n: int
    val_n: int
    seed: int
    runs: Path
    n_eval: int
    workers: int = 2

    def __post_init__(self) -> None:
        if not self.budget_min > 0:
            raise InputError(f"budget_min must be positive, got {self.budget_min}")
        for name in ("train_n", "val_n", "n_eval", "workers"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")


def family_model(family: str, settings: LofoSettings, judge: Any = None, progress: bool = True) -> Path:
    """The best checkpoint (the last one if no epoch ended) of the network trained without ``family``:
    trained now unless ``runs/without-<family>/done.json`` names it; an interrupted run resumes, and the
    budget counts the time of every part. Never initialised from another checkpoint."""
    from nnwarmstart.scenarios.storage import generate_dataset
    from nnwarmstart.training import TrainConfig, train

    import json

    base = settings.runs / f"without-{family}"
    run_dir = base / "run"
    done = base / "done.json"
    if done.is_file():
        return Path(json.loads(done.read_text())["weights"])
    mix = training_mix(family)
    train_seed, val_seed = family_seeds(family, settings.seed)
    train_dir, val_dir = base / "data" / "train", base / "data" / "val"
    generate_dataset(train_dir, settings.train_n, train_seed, workers=settings.workers, weights=mix, progress=progress)
    generate_dataset(val_dir, settings.val_n, val_seed, workers=settings.workers, weights=mix, progress=progress)
    cfg = TrainConfig.load(settings.config)
    cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, train=str(train_dir), val=str(val_dir),
                                                            train_limit=None, val_limit=settings.val_n,
                                                            cache_dir=None))
    cfg = cfg.with_overrides(max_minutes=settings.budget_min, seed=settings.seed, init_from=None)
    result = train(cfg, run_dir, resume=(run_dir / "last.pt").is_file(), judge=judge, progress=progress,
                   judge_name="exact" if judge is not None else "sdf")
    weights = result.best_path if Path(result.best_path).is_file() else result.last_path
    done.write_text(json.dumps({"family": family, "held_out": list(held_out(family)), "weights": str(weights),
                                "best_val_accuracy": result.best_accuracy, "train_seed": train_seed,
                                "val_seed": val_seed, "mix": mix, "budget_min": settings.budget_min,
                                "train_n": settings.train_n, "seed": settings.seed}, indent=1))
    return Path(weights)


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


def generalization_study(families: Sequence[str], settings: LofoSettings, judge: Any = None,
                         with_bundled: bool = False, progress: bool = True,
                         log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Per family: train (or reuse) the network without it and judge it on it; with ``with_bundled`` also
    the bundled weights on the same problems (which saw the family: an in-distribution reference)."""
    rows = []
    for family in families:
        held_out(family)
    for family in families:
        log(f"generalization: the network without {family} ({', '.join(held_out(family))} held out)")
        best = family_model(family, settings, judge, progress)
        rows.append(family_rows(family, str(best), settings, "held out", progress))
        if with_bundled:
            rows.append(family_rows(family, None, settings, "bundled, saw it", progress))
    return rows
