"""Scenario datasets on disk: compressed ``.npz`` shards plus a small ``manifest.json``.

A shard holds, for K scenarios: ``occupied`` (K, 2048) uint8 (the 128 x 128 window packed with
:func:`numpy.packbits`, row-major), ``kappa0`` (K,) float32, ``goal`` (K, 4) float32 (x, y, theta,
kappa), ``reference`` (K, R, 4) float32, ``category`` (K,) int16 (index into ``CATEGORY_NAMES``) and
``index`` (K,) int64 (scenario index within its seed). Generated scenarios are rounded to float32
when made, so a stored dataset reproduces them exactly.

The fixed splits (:data:`SPLITS`) let everyone regenerate identical data: ``nnws generate --split test``.
``train``, ``val`` and ``test`` mix the six original categories evenly; ``hard``, ``train-mix``,
``val-mix``, ``train-hard``, ``train-city`` and ``train-city-hard`` follow the named mixes of :mod:`.mixes`
(:func:`split_categories`); ``city`` holds problems on city street maps (:mod:`.city_split`), evaluated
on their own maps (:data:`WORLD_SPLITS`).
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import InputError, MapFileError
from ..geometry import Pose
from ..grid import LOCAL_ORIGIN, LOCAL_RESOLUTION, LOCAL_SIZE, OccupancyGrid
from .scenario import CATEGORIES, CATEGORY_NAMES, REFERENCE_POSES, Scenario

#: Storage format version (bump when the layout of shards or manifest changes).
FORMAT_VERSION = 1
#: Generator version: bump when the same seed would give different scenarios.
GENERATOR_VERSION = 2
#: The fixed splits: name -> (seed, number of scenarios).
SPLITS: dict[str, tuple[int, int]] = {
    "train": (1001, 100_000),
    "val": (2002, 2_000),
    "test": (3003, 1_000),
    "hard": (4004, 600),
    "train-mix": (5005, 100_000),
    "val-mix": (6006, 2_000),
    "train-hard": (7007, 100_000),
    "city": (8008, 1_000),
    "train-city": (9009, 100_000),
    "train-city-hard": (10010, 100_000),
}
#: Splits whose problems live on their own maps (world frame, any resolution) when evaluated: each is
#: planned and judged on its own map; ``nnws generate`` writes their network windows.
WORLD_SPLITS = ("city",)
DEFAULT_SHARD_SIZE = 1000
MANIFEST = "manifest.json"
_ORIGIN = LOCAL_ORIGIN
_CELLS = LOCAL_SIZE * LOCAL_SIZE


def split_categories(split: str) -> tuple[str, ...]:
    """The category cycle of a fixed split: the six categories for train/val/test, the named mix's
    cycle (:func:`.mixes.mix_cycle`) for the others."""
    from .mixes import MIXES, mix_cycle

    if split not in SPLITS:
        raise InputError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    return mix_cycle(MIXES[split]) if split in MIXES else CATEGORIES


def shard_name(k: int) -> str:
    return f"shard-{k:05d}.npz"


def shard_counts(n: int, shard_size: int) -> list[int]:
    """Number of scenarios in each shard of a dataset of ``n``."""
    return [min(shard_size, n - k) for k in range(0, n, shard_size)]


def _check_local(s: Scenario) -> None:
    g = s.grid
    if g.shape != (LOCAL_SIZE, LOCAL_SIZE) or abs(g.resolution - LOCAL_RESOLUTION) > 1e-12 \
            or max(abs(g.origin[0] - _ORIGIN[0]), abs(g.origin[1] - _ORIGIN[1])) > 1e-9:
        raise InputError("only scenarios on the local window (128 x 128 cells of 0.2 m, origin (-1.4, -12.8)) can be stored")
    if s.reference is None or s.reference.shape != (REFERENCE_POSES, 4):
        raise InputError(f"stored scenarios need a reference of {REFERENCE_POSES} poses")
    if abs(s.start.x) > 1e-9 or abs(s.start.y) > 1e-9 or abs(s.start.theta) > 1e-9:
        raise InputError("stored scenarios must start at the origin with heading 0")


def pack(scenarios: Sequence[Scenario], indices: Sequence[int] | None = None) -> dict[str, np.ndarray]:
    """The shard arrays for ``scenarios``."""
    for s in scenarios:
        _check_local(s)
    k = len(scenarios)
    occ = np.stack([np.asarray(s.grid.occupied) for s in scenarios]) if k else np.zeros((0, LOCAL_SIZE, LOCAL_SIZE), bool)
    return {
        "occupied": np.packbits(occ.reshape(k, _CELLS), axis=1),
        "kappa0": np.array([s.start.kappa for s in scenarios], dtype=np.float32),
        "goal": np.array([[s.goal.x, s.goal.y, s.goal.theta, s.goal.kappa] for s in scenarios], dtype=np.float32).reshape(k, 4),
        "reference": np.array([s.reference for s in scenarios], dtype=np.float32).reshape(k, REFERENCE_POSES, 4),
        "category": np.array([s.category_index for s in scenarios], dtype=np.int16),
        "index": np.asarray(range(k) if indices is None else indices, dtype=np.int64),
    }


def unpack_occupied(packed_row: np.ndarray) -> np.ndarray:
    """(128, 128) bool from one packed row of a shard."""
    return np.unpackbits(packed_row, count=_CELLS).reshape(LOCAL_SIZE, LOCAL_SIZE).astype(bool)


def write_shard(path: str | Path, scenarios: Sequence[Scenario], indices: Sequence[int] | None = None) -> Path:
    """Write one compressed shard atomically (a temporary file renamed into place)."""
    return _write_arrays(path, pack(scenarios, indices))


def _write_arrays(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")  # unique to this writer
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    os.replace(tmp, path)
    return path


def read_shard(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of one shard (raises :class:`MapFileError` if it is missing or corrupt)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in ("occupied", "kappa0", "goal", "reference", "category", "index")}
    except FileNotFoundError as exc:
        raise MapFileError(f"{path}: no such shard") from exc
    except (OSError, ValueError, KeyError) as exc:
        raise MapFileError(f"{path}: not a readable scenario shard ({exc})") from exc
    return arrays


def unpack(arrays: dict[str, np.ndarray]) -> list[Scenario]:
    """Scenario objects from shard arrays."""
    out = []
    for k in range(len(arrays["kappa0"])):
        grid = OccupancyGrid(unpack_occupied(arrays["occupied"][k]), LOCAL_RESOLUTION, _ORIGIN)
        ref = arrays["reference"][k].astype(np.float64)
        kappa0 = float(arrays["kappa0"][k])
        out.append(Scenario(grid, Pose(0.0, 0.0, 0.0, kappa0), Pose.from_array(arrays["goal"][k].astype(np.float64)),
                            ref, CATEGORY_NAMES[int(arrays["category"][k])]))
    return out


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """The manifest of a dataset directory."""
    path = Path(directory) / MANIFEST
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise MapFileError(f"{directory}: no {MANIFEST}; is this a dataset made by 'nnws generate'?") from exc
    except (OSError, ValueError) as exc:
        raise MapFileError(f"{path}: not a readable manifest ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != "nnwarmstart-scenarios" or "n" not in meta:
        raise MapFileError(f"{path}: not an nnwarmstart scenario manifest")
    if meta.get("version") != FORMAT_VERSION:
        raise MapFileError(f"{path}: format version {meta.get('version')} is not {FORMAT_VERSION}")
    return meta


def shard_paths(directory: str | Path, meta: dict[str, Any] | None = None) -> list[tuple[Path, int]]:
    """``(path, count)`` of every shard of a dataset, checking that all exist."""
    directory = Path(directory)
    meta = meta or read_manifest(directory)
    out = []
    for k, count in enumerate(shard_counts(int(meta["n"]), int(meta["shard_size"]))):
        path = directory / shard_name(k)
        if not path.exists():
            raise MapFileError(f"{directory}: shard {path.name} is missing; rerun 'nnws generate' to complete it")
        out.append((path, count))
    return out


def load_split(directory: str | Path, limit: int | None = None) -> list[Scenario]:
    """Every scenario of a dataset directory (or the first ``limit``) as :class:`Scenario` objects."""
    out: list[Scenario] = []
    for path, _ in shard_paths(directory):
        out.extend(unpack(read_shard(path)))
        if limit is not None and len(out) >= limit:
            return out[:limit]
    return out


def write_scenarios(directory: str | Path, scenarios: Sequence[Scenario], shard_size: int = DEFAULT_SHARD_SIZE,
                    **meta: Any) -> Path:
    """Store any list of local-window scenarios (e.g. read from the paper's data) as a dataset."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    n = len(scenarios)
    manifest = {"format": "nnwarmstart-scenarios", "version": FORMAT_VERSION, "n": n, "shard_size": int(shard_size),
                "reference_poses": REFERENCE_POSES, "category_names": list(CATEGORY_NAMES), **meta}
    for k, start in enumerate(range(0, n, shard_size)):
        write_shard(directory / shard_name(k), scenarios[start:start + shard_size], range(start, min(n, start + shard_size)))
    (directory / MANIFEST).write_text(json.dumps(manifest, indent=2))
    return directory


def merge_datasets(sources: Sequence[str | Path], out: str | Path, exclude: Sequence[str] = (),
                   only: Sequence[str] | None = None, shard_size: int = DEFAULT_SHARD_SIZE,
                   ranges: Sequence[tuple[int, int] | None] | None = None, noise_seed: int | None = None) -> Path:
    """Write the scenarios of the datasets ``sources`` (in order) into one new dataset ``out``, keeping
    only the categories in ``only`` (``None`` = every category) that are not in ``exclude``, and of each
    source only the kept scenarios ``start <= k < stop`` of its ``ranges`` entry (``None``: all of them).

    Expensive scenarios (city windows take seconds each) are generated once and reused: a training set for
    a network that must never see some families is the union of stored sets without them. Every scenario
    keeps its arrays exactly; the manifest records each source's seed, size and how many it gave.
    ``noise_seed``: instead, every scenario gets sensor-like noise drawn into its window
    (:func:`.city_split.add_window_noise`, seeded by ``noise_seed`` and the scenario's place in ``out``),
    the cheap way to noisy copies of clean windows."""
    names = set(exclude) | set(only or ())
    unknown = sorted(names - set(CATEGORY_NAMES))
    if unknown:
        raise InputError(f"unknown categories {', '.join(unknown)}; choose from {', '.join(CATEGORY_NAMES)}")
    if not sources:
        raise InputError("give at least one source dataset")
    if shard_size < 1:
        raise InputError(f"shard size must be positive, got {shard_size}")
    ranges = list(ranges) if ranges is not None else [None] * len(sources)
    if len(ranges) != len(sources):
        raise InputError(f"give one range per source: {len(ranges)} ranges for {len(sources)} sources")
    out = Path(out)
    if (out / MANIFEST).exists():
        raise InputError(f"{out} already holds a dataset; choose another directory")
    keep = np.array([(only is None or c in only) and c not in exclude for c in CATEGORY_NAMES])
    parts: dict[str, list[np.ndarray]] = {}
    record = []
    for src, span in zip(sources, ranges):
        meta = read_manifest(src)
        stored = list(meta.get("category_names", CATEGORY_NAMES))
        if stored != list(CATEGORY_NAMES[:len(stored)]):  # names are only ever appended
            raise InputError(f"{src}: stored with other category names; regenerate it with this version")
        lo, hi = (0, None) if span is None else (int(span[0]), int(span[1]))
        if lo < 0 or (hi is not None and hi < lo):
            raise InputError(f"{src}: range {span} is not 0 <= start <= stop")
        seen = kept = 0
        for path, _ in shard_paths(src, meta):
            arrays = read_shard(path)
            kind = keep[arrays["category"].astype(np.int64)]
            rank = seen + np.cumsum(kind) - 1  # index of each scenario among this source's kept ones
            mask = kind & (rank >= lo) & (hi is None or rank < hi)
            seen = int(rank[-1]) + 1 if len(rank) else seen
            kept += int(mask.sum())
            for key, value in arrays.items():
                parts.setdefault(key, []).append(value[mask])
        if hi is not None and seen < hi:
            raise InputError(f"{src}: range {span} asks for more than the {seen} scenarios it holds of the kept categories")
        record.append({"path": str(src), "seed": meta.get("seed"), "n": int(meta["n"]), "range": span, "kept": kept,
                       **({"noise_seed": meta["noise_seed"]} if meta.get("noise_seed") is not None else {})})
    merged = {key: np.concatenate(values) for key, values in parts.items()}
    n = len(merged["kappa0"])
    if n == 0:
        raise InputError("no scenario of the sources is of the kept categories")
    if noise_seed is not None:
        merged = _noised(merged, int(noise_seed))
    out.mkdir(parents=True, exist_ok=True)
    for k, start in enumerate(range(0, n, shard_size)):
        _write_arrays(out / shard_name(k), {key: value[start:start + shard_size] for key, value in merged.items()})
    manifest = {"format": "nnwarmstart-scenarios", "version": FORMAT_VERSION, "generator_version": GENERATOR_VERSION,
                "n": n, "shard_size": int(shard_size), "category_names": list(CATEGORY_NAMES),
                "reference_poses": REFERENCE_POSES, "merged_from": record, "exclude": sorted(exclude),
                "only": None if only is None else sorted(only), "noise_seed": noise_seed,
                "grid": {"size": LOCAL_SIZE, "resolution": LOCAL_RESOLUTION, "origin": list(_ORIGIN)}}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=2))
    return out


def _noised(arrays: dict[str, np.ndarray], seed: int) -> dict[str, np.ndarray]:
    """``arrays`` (shard layout) with window noise on every scenario, scenario ``k`` drawn from ``(seed, k)``."""
    from .city_split import add_window_noise

    scenarios = unpack(arrays)
    noisy = [add_window_noise(s, np.random.default_rng([seed, k, 31])) for k, s in enumerate(scenarios)]
    return {**pack(noisy, arrays["index"]), "index": arrays["index"]}


def _make_shard(job: tuple[str, int, int, int, int, tuple[str, ...]]) -> int:
    out, k, seed, start, count, cats = job
    from .generator import generate

    write_shard(Path(out) / shard_name(k), generate(count, seed, cats, start=start), range(start, start + count))
    return count


def generate_dataset(out: str | Path, n: int, seed: int, shard_size: int = DEFAULT_SHARD_SIZE, workers: int = 2,
                     categories: Sequence[str] | None = None, split: str | None = None, progress: bool = True,
                     ray_actors: int | None = None, weights: dict[str, float] | None = None) -> Path:
    """Generate ``n`` scenarios of ``seed`` into shards under ``out`` using ``workers`` processes (or
    ``ray_actors`` Ray actors, in a session of :func:`nnwarmstart.distributed.ray_session`; every shard
    depends only on the seed and its index, so the files are the same; on a multi-node cluster ``out``
    must be a folder every node can write).

    ``categories`` is the category cycle (default: the six, evenly); ``weights`` (category -> fraction)
    gives it as a mix instead (:func:`.mixes.mix_cycle`, recorded in the manifest as ``mix``).

    Resumable: shards already on disk are kept (they are written atomically, so an existing
    shard is complete). Refuses a directory that holds a different dataset.
    """
    from tqdm import tqdm

    from .generator import _check_categories
    from .mixes import check_weights, mix_cycle

    if weights is not None:
        if categories is not None:
            raise InputError("give categories or weights, not both")
        categories = mix_cycle(weights)

    if n < 1 or shard_size < 1 or workers < 1:
        raise InputError(f"n, shard size and workers must be positive, got {n}, {shard_size}, {workers}")
    cats = _check_categories(categories)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = {"format": "nnwarmstart-scenarios", "version": FORMAT_VERSION, "generator_version": GENERATOR_VERSION,
                "seed": int(seed), "n": int(n), "shard_size": int(shard_size), "categories": list(cats),
                "category_names": list(CATEGORY_NAMES), "reference_poses": REFERENCE_POSES, "split": split,
                "mix": None if weights is None else {c: round(w, 12) for c, w in check_weights(weights).items()},
                "grid": {"size": LOCAL_SIZE, "resolution": LOCAL_RESOLUTION, "origin": list(_ORIGIN)}}
    path = out / MANIFEST
    if path.exists():
        old = read_manifest(out)
        keys = ("seed", "n", "shard_size", "categories", "generator_version")
        if any(old.get(k) != manifest[k] for k in keys):
            raise InputError(f"{out} already holds a different dataset ({', '.join(f'{k}={old.get(k)}' for k in keys)}); "
                             "choose another directory")
    else:
        path.write_text(json.dumps(manifest, indent=2))
    jobs = []
    done = 0
    for k, count in enumerate(shard_counts(n, shard_size)):
        if (out / shard_name(k)).exists():
            done += count
        else:
            jobs.append((str(out), k, int(seed), k * shard_size, count, cats))
    bar = tqdm(total=n, initial=done, unit="scen", desc=f"generate {out.name}", disable=not progress)
    try:
        if ray_actors is not None:
            from ..distributed import actor_map

            actor_map(_make_shard, jobs, ray_actors, progress=lambda counts: bar.update(sum(counts)))
        elif workers == 1 or len(jobs) <= 1:
            for job in jobs:
                bar.update(_make_shard(job))
        else:
            import multiprocessing as mp

            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
            with ctx.Pool(min(workers, len(jobs))) as pool:
                for count in pool.imap_unordered(_make_shard, jobs):
                    bar.update(count)
    finally:
        bar.close()
    return out


__all__ = ["CATEGORIES", "DEFAULT_SHARD_SIZE", "FORMAT_VERSION", "SPLITS", "generate_dataset", "load_split", "merge_datasets",
           "pack", "read_manifest", "read_shard", "shard_paths", "split_categories", "unpack", "unpack_occupied",
           "write_scenarios", "write_shard"]
