"""Persistent refinement worker processes for :meth:`nnwarmstart.Planner.plan_batch` (part of the facade).

A pool is started once per :class:`~nnwarmstart.Planner` and size, and its initializer builds the
refiner once per worker (a fresh interpreter: ``forkserver`` where the platform has it, else
``spawn``; forking a process after torch has started its thread pools is unsafe, and macOS and
Windows have no ``fork`` default anyway). Workers never import torch. A job carries only what the
refinement needs: the prepared problem without the caller's grid (the local window or crop, the
start and goal), the seed's control points and the time limit. The worker runs the same
``Planner._refine`` as the single-problem path, so both give the same result for the same seed.
``Planner.close()`` (or leaving ``with Planner(...)``) shuts the pools down.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import threading
from concurrent.futures import ProcessPoolExecutor
from typing import TYPE_CHECKING, Any, Sequence

if TYPE_CHECKING:
    from optimizer import RefinerConfig

    from .bspline import BSplinePath
    from .footprint import Vehicle
    from .planner import PlannerOptions

_WORKER: dict[str, Any] = {}


def _context() -> multiprocessing.context.BaseContext:
    """``forkserver`` where available (Linux, macOS), else ``spawn``: never a fork of this process."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _init(vehicle: "Vehicle", config: "RefinerConfig", options: "PlannerOptions") -> None:
    """Worker initializer: build the refiner (the compiled problem) once for every job of this worker."""
    from optimizer import Refiner

    from .planner import Planner

    class _RefineOnly(Planner):
        """A planner that only refines: the worker needs no network (and so never imports torch)."""

        def __init__(self) -> None:
            self.vehicle, self.refiner, self.options = vehicle, Refiner(vehicle, config), options

    _WORKER["planner"] = _RefineOnly()


def _job(job: tuple[Any, Any, float | None]) -> Any:
    """Refine one prepared problem in a worker: ``(prepared problem without the user grid, seed, limit)``."""
    prep, seed, limit = job
    return _WORKER["planner"]._refine(prep, seed, limit)


def _strip(prep: Any) -> Any:
    """What a worker needs of a prepared problem: the poses and the crop of the caller's cells under the
    window (``Planner._refine``), neither the caller's whole grid nor the network's window."""
    return dataclasses.replace(prep, grid=None, local=None)


class RefinePools:
    """The worker pools of one planner, one per requested size, started on first use; thread-safe."""

    def __init__(self, vehicle: "Vehicle", config: "RefinerConfig", options: "PlannerOptions") -> None:
        self._initargs = (vehicle, config, options)
        self._pools: dict[int, ProcessPoolExecutor] = {}
        self._lock = threading.Lock()
        self._closed = False

    def pool(self, workers: int) -> ProcessPoolExecutor:
        """The pool of ``workers`` processes (started the first time this size is asked for)."""
        from .errors import InputError

        with self._lock:
            if self._closed:
                raise InputError("this Planner was closed; create a new one")
            pool = self._pools.get(workers)
            if pool is None:
                pool = ProcessPoolExecutor(workers, mp_context=_context(), initializer=_init, initargs=self._initargs)
                self._pools[workers] = pool
            return pool

    def refine(self, jobs: Sequence[tuple[Any, "BSplinePath"]], limit: float | None, workers: int) -> list[Any]:
        """Refine every ``(prepared problem, seed)`` on ``workers`` processes; results in job order."""
        pool = self.pool(workers)
        chunk = max(1, len(jobs) // (4 * workers))
        return list(pool.map(_job, [(_strip(p), s, limit) for p, s in jobs], chunksize=chunk))

    def close(self) -> None:
        """Stop every worker (waits for running jobs); later use raises :class:`~nnwarmstart.errors.InputError`."""
        with self._lock:
            pools, self._pools, self._closed = list(self._pools.values()), {}, True
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=True)
