"""Persistent worker processes for :meth:`nnwarmstart.Planner.plan_batch` (part of the facade).

A pool is started once per :class:`~nnwarmstart.Planner` and size, and its initializer builds the
refiner once per worker (a fresh interpreter: ``forkserver`` where the platform has it, else
``spawn``; forking a process after torch has started its thread pools is unsafe, and macOS and
Windows have no ``fork`` default anyway). Workers never import torch: the network runs in the caller's
process, and a job carries what the rest of the pipeline needs: the checked problem without the
caller's grid or the network's window (:meth:`~nnwarmstart.planning.Problem.for_worker`: the poses and
the crop of the caller's cells), the network's hypotheses, the CPU time already spent on the plan, the
budget and the refinement cap. The worker runs the same :class:`~nnwarmstart.planning.Pipeline` as
:meth:`Planner.plan`, so both give the same statuses. ``Planner.close()`` (or leaving ``with
Planner(...)``) shuts the pools down.
"""

from __future__ import annotations

import multiprocessing
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from typing import TYPE_CHECKING, Any, Iterable, Iterator

if TYPE_CHECKING:
    from optimizer import RefinerConfig

    from .footprint import Vehicle
    from .planning import Outcome, PlannerOptions, Problem, Seed

_WORKER: dict[str, Any] = {}


def _context() -> multiprocessing.context.BaseContext:
    """``forkserver`` where available (Linux, macOS), else ``spawn``: never a fork of this process."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _init(vehicle: "Vehicle", config: "RefinerConfig", options: "PlannerOptions") -> None:
    """Worker initializer: build the refiner (the compiled problem) and the pipeline once for every job."""
    from optimizer import Refiner

    from .planning import Pipeline

    _WORKER["pipeline"] = Pipeline(Refiner(vehicle, config), vehicle, options)


def _jobs(jobs: list[tuple[Any, ...]], budget: float, limit: float | None) -> list["Outcome"]:
    """Run the pipeline in a worker for a chunk of ``(problem, seeds, spent_ms)`` under ``budget`` [ms] and
    the refinement cap ``limit`` [ms]."""
    pipeline = _WORKER["pipeline"]
    return [pipeline.run(problem, seeds, spent, budget, limit) for problem, seeds, spent in jobs]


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

    def run(self, jobs: Iterable[tuple["Problem", tuple["Seed", ...], float]], budget_ms: float,
            time_limit_ms: float | None, workers: int, chunk: int = 1) -> Iterator["Outcome"]:
        """Run the pipeline for every ``(problem, seeds, spent_ms)`` on ``workers`` processes, ``chunk`` jobs
        per task: the outcomes in job order, each as soon as its chunk is done (a generator: the work
        starts at the first ``next``). ``jobs`` may be a generator too: each chunk goes to the workers as
        soon as it is complete, so they refine while the caller still runs the network on later problems,
        and the caller may finish the first results while they refine the last."""
        pool = self.pool(workers)
        chunk = max(1, int(chunk))
        futures: list[Future[list[Outcome]]] = []
        pending: list[tuple[Any, ...]] = []
        try:
            for problem, seeds, spent in jobs:
                pending.append((problem.for_worker(), seeds, spent))
                if len(pending) == chunk:
                    futures.append(pool.submit(_jobs, pending, budget_ms, time_limit_ms))
                    pending = []
        except BaseException:  # a bad problem further on (a typed error): drop the chunks not started yet
            for f in futures:
                f.cancel()
            raise
        if pending:
            futures.append(pool.submit(_jobs, pending, budget_ms, time_limit_ms))
        try:
            for f in futures:
                yield from f.result()
        finally:  # a failed chunk or a caller that stops early: drop what has not started
            for f in futures:
                f.cancel()

    def close(self) -> None:
        """Stop every worker (waits for running jobs); later use raises :class:`~nnwarmstart.errors.InputError`."""
        with self._lock:
            pools, self._pools, self._closed = list(self._pools.values()), {}, True
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=True)
