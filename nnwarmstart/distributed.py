"""Scale-out on Ray: ``--ray auto`` (start a local cluster) or ``--ray ADDRESS`` (join one) for the commands.

A generic, ordered map over long-lived Ray actors: each actor runs an initializer once (e.g. build the
planner: the network and the compiled refiner) and then jobs in chunks; results come back in job order,
so a Ray run gives the rows of the in-process run. The initializer and job functions are module-level
functions of this package or of ``eval`` (passed by reference), so this core module imports neither.
Ray is optional: ``pip install -e ".[scale]"``; asking for ``--ray`` without it raises
:class:`~nnwarmstart.errors.InputError`. Joining an existing cluster needs nnwarmstart installed on its
nodes.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from typing import Any, Callable, Iterator, Sequence

from .errors import InputError


def add_ray_arguments(parser: argparse.ArgumentParser) -> None:
    """``--ray`` and ``--ray-cpus`` for a command."""
    parser.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                        help="run the workers as Ray actors: 'auto' starts a local Ray cluster, ADDRESS (e.g. "
                             "HOST:6379 or ray://HOST:10001) joins an existing one (needs the [scale] extra)")
    parser.add_argument("--ray-cpus", type=int, default=None, metavar="N",
                        help="with --ray auto: CPUs of the local cluster (default: all); one actor per CPU")


@contextlib.contextmanager
def ray_session(address: str | None, num_cpus: int | None = None) -> Iterator[int]:
    """Connect to Ray for the duration of a ``with`` block; yields the cluster's CPU count.

    ``address == "auto"`` starts a private local cluster (``num_cpus`` CPUs, no dashboard), shut down on
    exit; any other address joins that cluster (left running on exit)."""
    try:
        import ray
    except ImportError as exc:
        raise InputError("--ray needs Ray: pip install -e '.[scale]'") from exc
    if not address:
        raise InputError("--ray needs 'auto' or a cluster address")
    if num_cpus is not None and num_cpus < 1:
        raise InputError(f"--ray-cpus must be positive, got {num_cpus}")
    started = not ray.is_initialized()
    if started:
        if address == "auto":
            # Ray renices its workers to 15 by default; on a machine shared with other jobs that starves them
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, logging_level="ERROR",
                     log_to_driver=True)
        else:
            _check_reachable(address)
            try:
                ray.init(address=address, logging_level="ERROR")
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise InputError(f"cannot join the Ray cluster at {address}: {exc}") from exc
    try:
        yield max(1, int(ray.cluster_resources().get("CPU", 1)))
    finally:
        if started:
            ray.shutdown()


def _check_reachable(address: str) -> None:
    """Fail fast with :class:`InputError` when ``[ray://]HOST:PORT`` refuses a TCP connection (Ray itself
    retries for minutes)."""
    import socket

    host, _, port = address.split("://", 1)[-1].rpartition(":")
    if not host or not port.isdigit():
        return  # another form Ray understands (e.g. "local"); let Ray judge it
    try:
        socket.create_connection((host, int(port)), timeout=5.0).close()
    except OSError as exc:
        raise InputError(f"cannot reach the Ray cluster at {address}: {exc}") from exc


def _actor_class() -> Any:
    import ray

    @ray.remote(num_cpus=1)
    class Worker:
        """One long-lived worker process: state built once by ``init``, then chunks of jobs."""

        def __init__(self, init: Callable[..., None] | None, init_args: tuple) -> None:
            if init is not None:
                init(*init_args)

        def run(self, fn: Callable[[Any], Any], chunk: list) -> list:
            return [fn(job) for job in chunk]

    return Worker


def actor_map(fn: Callable[[Any], Any], jobs: Sequence[Any], actors: int, init: Callable[..., None] | None = None,
              init_args: tuple = (), chunk: int = 1, progress: Callable[[list], None] | None = None) -> list:
    """``[fn(job) for job in jobs]`` on ``actors`` Ray actors that each ran ``init(*init_args)`` once, in job
    order; ``chunk`` jobs per remote call; ``progress(results of the chunk)`` after every chunk. Needs a Ray
    session."""
    import ray
    from ray.util import ActorPool

    if actors < 1 or chunk < 1:
        raise InputError(f"actors and chunk must be positive, got {actors}, {chunk}")
    jobs = list(jobs)
    if not jobs:
        return []
    worker = _actor_class()
    args_ref = ray.put(init_args)
    pool = ActorPool([worker.remote(init, args_ref) for _ in range(min(actors, len(jobs)))])
    chunks = [jobs[lo:lo + chunk] for lo in range(0, len(jobs), chunk)]
    out: list = []
    for part in pool.map(lambda actor, c: actor.run.remote(fn, c), chunks):
        out.extend(part)
        if progress is not None:
            progress(part)
    return out
