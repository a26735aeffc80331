"""Training data in memory: scenarios bit-packed for fast batching, loaded from shards by several processes
and cached on disk."""

from __future__ import annotations

import os
import threading

from pathlib import Path
from typing import Any, Iterable

import numpy as np
import torch

from ..errors import InputError, MapFileError, ShapeError
from ..grid import LOCAL_SIZE

#: Quantisation step of the SDF kept in memory for training [m] (int8: -3.2 m to 3.175 m; the loss and
#: the network input only look at distances below about 2 m).
SDF_STEP = 0.025


def mirror_batch(batch: dict[str, torch.Tensor], mask: Any) -> dict[str, torch.Tensor]:
    """``batch`` with the scenarios where ``mask`` (bool per scenario) holds mirrored across the car's axis:
    the window's rows flipped (its y range is symmetric about the start, so row ``i`` becomes row
    ``LOCAL_SIZE - 1 - i`` exactly), goal and reference y, heading and curvature negated, ``kappa0``
    negated. The paper's loss is symmetric under this mirror, so a mirrored scenario is another valid
    training scenario (a left turn becomes a right one). The other entries are kept; the input tensors
    are not changed."""
    m = torch.as_tensor(mask, dtype=torch.bool).reshape(-1)
    if m.shape[0] != batch["goal"].shape[0]:
        raise ShapeError(f"mirror mask has {m.shape[0]} entries for a batch of {batch['goal'].shape[0]}")
    if not bool(m.any()):
        return batch
    out = dict(batch)
    m = m.to(batch["goal"].device)
    for key in ("occupied", "sdf"):
        if key in out:
            out[key] = torch.where(m[:, None, None], out[key].flip(-2), out[key])
    sign = torch.ones(out["goal"].shape[-1], dtype=out["goal"].dtype, device=out["goal"].device)
    sign[1:] = -1.0
    out["goal"] = torch.where(m[:, None], out["goal"] * sign, out["goal"])
    if "reference" in out:
        ref = out["reference"]
        rsign = torch.ones(ref.shape[-1], dtype=ref.dtype, device=ref.device)
        rsign[1:4] = -1.0  # y, theta and (where stored) kappa
        out["reference"] = torch.where(m[:, None, None], ref * rsign, ref)
    out["kappa0"] = torch.where(m, -out["kappa0"], out["kappa0"])
    return out


class PackedScenarios:
    """Scenarios held in memory for fast batching: occupancy bit-packed, SDF as int8 (``SDF_STEP`` m),
    goal (n, 3), kappa0 (n,), reference poses (n, R, 4), category (n,). About 18 kB per scenario."""

    def __init__(self, occupied: np.ndarray, sdf: Any, goal: Any, kappa0: Any, reference: Any,
                 category: Any | None = None) -> None:
        occ = np.asarray(occupied)
        n = occ.shape[0]
        if occ.shape != (n, LOCAL_SIZE, LOCAL_SIZE):
            raise ShapeError(f"occupied must be (n, {LOCAL_SIZE}, {LOCAL_SIZE}), got {occ.shape}")
        sdf_t = torch.as_tensor(np.asarray(sdf, dtype=np.float32))
        if tuple(sdf_t.shape) != occ.shape:
            raise ShapeError(f"sdf must have the shape of occupied {occ.shape}, got {tuple(sdf_t.shape)}")
        self.occupied = np.packbits(occ.reshape(n, -1) > 0, axis=1)
        self.sdf = torch.clamp(torch.round(sdf_t / SDF_STEP), -128, 127).to(torch.int8)
        self.goal = torch.as_tensor(np.asarray(goal, dtype=np.float32)).reshape(n, 3)
        self.kappa0 = torch.as_tensor(np.asarray(kappa0, dtype=np.float32)).reshape(n)
        self.reference = torch.as_tensor(np.asarray(reference, dtype=np.float32))
        if self.reference.ndim != 3 or self.reference.shape[0] != n or self.reference.shape[2] < 3:
            raise ShapeError(f"reference must be (n, R, >=3), got {tuple(self.reference.shape)}")
        self.category = torch.as_tensor(np.zeros(n, np.int64) if category is None else np.asarray(category, np.int64)).reshape(n)

    def __len__(self) -> int:
        return int(self.goal.shape[0])

    @classmethod
    def _from_parts(cls, occupied_packed: np.ndarray, sdf_q: Any, goal: Any, kappa0: Any, reference: Any,
                    category: Any) -> "PackedScenarios":
        out = object.__new__(cls)
        out.occupied = np.ascontiguousarray(occupied_packed, dtype=np.uint8)
        out.sdf = torch.as_tensor(np.asarray(sdf_q, dtype=np.int8))
        out.goal = torch.as_tensor(np.asarray(goal, dtype=np.float32))
        out.kappa0 = torch.as_tensor(np.asarray(kappa0, dtype=np.float32))
        out.reference = torch.as_tensor(np.asarray(reference, dtype=np.float32))
        out.category = torch.as_tensor(np.asarray(category, dtype=np.int64))
        n = out.goal.shape[0]
        if out.occupied.shape != (n, LOCAL_SIZE * LOCAL_SIZE // 8) or tuple(out.sdf.shape) != (n, LOCAL_SIZE, LOCAL_SIZE):
            raise ShapeError("packed scenario arrays have inconsistent shapes")
        return out

    def save(self, path: str | Path) -> Path:
        """Write the packed arrays (uncompressed ``.npz``, ~18 kB per scenario) for fast reloading."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # a name of this process and thread alone: two trainings may fill the same cache at once
        tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
        np.savez(tmp, occupied=self.occupied, sdf=self.sdf.numpy(), goal=self.goal.numpy(), kappa0=self.kappa0.numpy(),
                 reference=self.reference.numpy(), category=self.category.numpy())
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "PackedScenarios":
        """Read arrays written by :meth:`save`; a damaged file raises :class:`MapFileError`."""
        try:
            with np.load(path) as z:
                return cls._from_parts(z["occupied"], z["sdf"], z["goal"], z["kappa0"], z["reference"], z["category"])
        except (OSError, KeyError, ValueError, ShapeError) as exc:
            raise MapFileError(f"packed scenario cache {path} is unreadable: {exc}") from exc

    @classmethod
    def from_dataset(cls, dataset: Any, limit: int | None = None, progress: bool = True,
                     desc: str = "loading scenarios", index: Iterable[int] | None = None) -> "PackedScenarios":
        """Read the first ``limit`` items (or the items ``index``) of a dataset of dicts (the
        :class:`ScenarioDataset` contract)."""
        from tqdm import tqdm

        rows = list(range(len(dataset) if limit is None else min(int(limit), len(dataset)))) if index is None else list(index)
        n = len(rows)
        if n < 1:
            raise InputError("the dataset holds no scenarios")
        occ = np.empty((n, LOCAL_SIZE, LOCAL_SIZE), np.uint8)
        sdf = np.empty((n, LOCAL_SIZE, LOCAL_SIZE), np.float32)
        goal = np.empty((n, 3), np.float32)
        kappa0 = np.empty(n, np.float32)
        cat = np.zeros(n, np.int64)
        refs = []
        for i, row in enumerate(tqdm(rows, desc=desc, disable=not progress, leave=False)):
            item = dataset[row]
            occ[i] = np.asarray(item["occupied"])
            sdf[i] = np.asarray(item["sdf"])
            goal[i] = np.asarray(item["goal"])
            kappa0[i] = float(item["kappa0"])
            refs.append(np.asarray(item["reference"], np.float32))
            if "category" in item:
                cat[i] = int(item["category"])
        return cls(occ, sdf, goal, kappa0, np.stack(refs), cat)

    def batch(self, index: Any, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
        """Scenarios ``index`` as a batch dict (occupied uint8, sdf float32 [m], goal, kappa0, reference, category)."""
        idx = torch.as_tensor(index, dtype=torch.long).reshape(-1)
        occ = np.unpackbits(self.occupied[idx.numpy()], axis=1, count=LOCAL_SIZE * LOCAL_SIZE)
        out = {
            "occupied": torch.from_numpy(occ.reshape(-1, LOCAL_SIZE, LOCAL_SIZE)),
            "sdf": self.sdf[idx].to(torch.float32) * SDF_STEP,
            "goal": self.goal[idx], "kappa0": self.kappa0[idx], "reference": self.reference[idx],
            "category": self.category[idx],
        }
        return {k: v.to(device) for k, v in out.items()}


def _pack_range(args: tuple[str, int, int]) -> tuple[np.ndarray, ...]:
    """Worker: items ``lo .. hi-1`` of a shard directory as packed arrays (occupancy bits, int8 SDF, ...)."""
    from ..dataset import ScenarioDataset

    directory, lo, hi = args
    part = PackedScenarios.from_dataset(ScenarioDataset(directory), progress=False, index=range(lo, hi))
    return (part.occupied, part.sdf.numpy(), part.goal.numpy(), part.kappa0.numpy(), part.reference.numpy(),
            part.category.numpy())


def load_split(directory: str | Path, limit: int | None = None, progress: bool = True, workers: int = 2,
               cache_dir: str | Path | None = None) -> PackedScenarios:
    """A split from scenario shards (:class:`nnwarmstart.dataset.ScenarioDataset`) packed in memory.

    Computing every map's SDF dominates (about 5 ms per map here), so ``workers`` processes share the
    work, and with ``cache_dir`` the packed arrays are kept in ``cache_dir`` (keyed by the shards'
    manifest and ``limit``) and reloaded in seconds the next time (``--resume``, a second run)."""
    import hashlib
    import json
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from ..dataset import ScenarioDataset

    ds = ScenarioDataset(directory)
    n = len(ds) if limit is None else min(int(limit), len(ds))
    if n < 1:
        raise InputError(f"{directory} holds no scenarios")
    cache = None
    if cache_dir is not None:
        key = hashlib.sha256((json.dumps(ds.manifest, sort_keys=True, default=str) + f"|{n}|{SDF_STEP}").encode()).hexdigest()[:16]
        cache = Path(cache_dir) / f"{Path(directory).name}-{n}-{key}.npz"
        if cache.is_file():
            try:
                return PackedScenarios.load(cache)
            except MapFileError:
                cache.unlink()
    step = int(getattr(ds, "shard_size", 1000)) or 1000
    ranges = [(str(directory), lo, min(lo + step, n)) for lo in range(0, n, step)]
    bar = tqdm(total=n, desc=f"loading {directory}", disable=not progress, leave=False)
    parts = []
    if workers > 1 and len(ranges) > 1:
        # spawn, not fork: a forked child of a process whose torch/OpenMP threads already ran can deadlock
        with ProcessPoolExecutor(max_workers=int(workers), mp_context=multiprocessing.get_context("spawn")) as pool:
            for r, part in zip(ranges, pool.map(_pack_range, ranges)):
                parts.append(part)
                bar.update(r[2] - r[1])
    else:
        for r in ranges:
            parts.append(_pack_range(r))
            bar.update(r[2] - r[1])
    bar.close()
    data = PackedScenarios._from_parts(*(np.concatenate(arrays) for arrays in zip(*parts)))
    if cache is not None:
        data.save(cache)
    return data


def _subset(data: PackedScenarios, limit: int) -> PackedScenarios:
    sub = object.__new__(PackedScenarios)
    sub.occupied = data.occupied[:limit]
    for name in ("sdf", "goal", "kappa0", "reference", "category"):
        setattr(sub, name, getattr(data, name)[:limit])
    return sub
