"""A torch ``Dataset`` over scenario shards written by ``nnws generate`` (read lazily, shards cached).

Each item is a dict of tensors (a default ``DataLoader`` collate stacks them):
``occupied`` uint8 (128, 128), ``sdf`` float32 (128, 128) [m] (:attr:`OccupancyGrid.sdf`), ``goal``
float32 (3,) (x, y, theta in the start frame), ``kappa0`` float32 scalar [1/m], ``reference``
float32 (R, 4) (x, y, theta, kappa), ``category`` int64 (index into ``CATEGORY_NAMES``).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from .errors import InputError
from .grid import LOCAL_ORIGIN, LOCAL_RESOLUTION, OccupancyGrid
from .scenarios.storage import read_manifest, read_shard, shard_paths, unpack_occupied

_ORIGIN = LOCAL_ORIGIN


class ScenarioDataset(Dataset):
    """The scenarios of one dataset directory; keeps the ``cache_shards`` most recently used shards."""

    def __init__(self, directory: str | Path, cache_shards: int = 4) -> None:
        self.directory = Path(directory)
        self.manifest = read_manifest(self.directory)
        self._shards = shard_paths(self.directory, self.manifest)
        self.shard_size = int(self.manifest["shard_size"])
        self._n = int(self.manifest["n"])
        if cache_shards < 1:
            raise InputError(f"cache_shards must be at least 1, got {cache_shards}")
        self.cache_shards = int(cache_shards)
        self._cache: OrderedDict[int, dict[str, np.ndarray]] = OrderedDict()

    def __len__(self) -> int:
        return self._n

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_cache"] = OrderedDict()
        return state

    def _shard(self, k: int) -> dict[str, np.ndarray]:
        if k in self._cache:
            self._cache.move_to_end(k)
            return self._cache[k]
        path, count = self._shards[k]
        arrays = read_shard(path)
        if len(arrays["kappa0"]) != count:
            raise InputError(f"{path}: holds {len(arrays['kappa0'])} scenarios, the manifest says {count}")
        self._cache[k] = arrays
        while len(self._cache) > self.cache_shards:
            self._cache.popitem(last=False)
        return arrays

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if isinstance(i, torch.Tensor):
            i = int(i)
        if not isinstance(i, (int, np.integer)):
            raise InputError(f"index must be an integer, got {type(i).__name__}")
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(f"index {i} out of range for {self._n} scenarios")
        arrays = self._shard(int(i) // self.shard_size)
        row = int(i) % self.shard_size
        occ = unpack_occupied(arrays["occupied"][row])
        sdf = OccupancyGrid(occ, LOCAL_RESOLUTION, _ORIGIN).sdf
        return {
            "occupied": torch.from_numpy(occ.astype(np.uint8)),
            "sdf": torch.from_numpy(np.asarray(sdf, dtype=np.float32)),
            "goal": torch.from_numpy(np.array(arrays["goal"][row, :3], dtype=np.float32)),
            "kappa0": torch.tensor(float(arrays["kappa0"][row]), dtype=torch.float32),
            "reference": torch.from_numpy(np.array(arrays["reference"][row], dtype=np.float32)),
            "category": torch.tensor(int(arrays["category"][row]), dtype=torch.int64),
        }
