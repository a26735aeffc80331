"""What measured a figure: the machine, the software versions and the command line.

Every results file that the evaluation and the benchmarks write carries :func:`run_record` under
``"machine"`` and ``"command"``, so that ``nnws report`` can print each figure beside the command that
produced it and the machine that measured it. A benchmark script starts a :class:`Recorder` after parsing
its arguments (it prints the machine and keeps what the script prints) and calls ``finish(result)`` at the
end, which writes its ``--json`` file. Versions are read from the installed distributions'
metadata (nothing heavy is imported).
"""

from __future__ import annotations

import io
import json
import os
import platform
import shlex
import sys
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping, Sequence

from ._version import __version__

#: Distributions whose versions a record names (the numerical stack the figures depend on).
DISTRIBUTIONS = ("numpy", "scipy", "torch", "casadi", "onnxruntime", "python-fcl", "ompl")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _memory_gb() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 1024**2, 1)
    except (OSError, ValueError, IndexError):
        pass
    return None


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine_info() -> dict[str, Any]:
    """The machine and software: ``cpu`` (model name), ``cores`` (logical CPUs), ``usable_cores`` (this
    process's affinity), ``memory_gb``, ``load_average`` (1-minute, when the record was made: a busy
    machine slows timings), ``os``, ``python``, ``nnwarmstart`` and the versions of :data:`DISTRIBUTIONS`
    (None where one is not installed)."""
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    try:
        load = round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        load = None
    return {"cpu": _cpu_model(), "cores": os.cpu_count(), "usable_cores": usable, "memory_gb": _memory_gb(),
            "load_average": load,
            "os": platform.platform(), "python": platform.python_version(), "nnwarmstart": __version__,
            "versions": {d: _version(d) for d in DISTRIBUTIONS}}


def command_line(argv: Sequence[str] | None = None) -> str:
    """The command that is running, as a user would type it: ``nnws ...`` for the command line (also when
    started as ``python -m nnwarmstart``), ``python SCRIPT ...`` for a script."""
    args = list(sys.argv if argv is None else argv)
    if not args:
        return ""
    head = Path(args[0]).name
    if head in ("nnws", "__main__.py", "cli.py") or head.startswith("nnwarmstart"):
        return shlex.join(["nnws", *args[1:]])
    return shlex.join(["python", _relative(args[0]), *args[1:]])


def _relative(path: str) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return path


def run_record(command: str | None = None) -> dict[str, Any]:
    """``{"command": ..., "machine": machine_info()}``: what every results file carries."""
    return {"command": command_line() if command is None else command, "machine": machine_info()}


def describe(machine: Mapping[str, Any], load: bool = True) -> str:
    """One line for a reader: ``CPU, N cores (M usable), G GB; Python x, torch y, casadi z, onnxruntime w``
    (and, with ``load``, the load average when the record has one)."""
    v = machine.get("versions", {})
    parts = [f"{machine.get('cpu', 'unknown CPU')}, {machine.get('cores', '?')} cores"
             + (f" ({machine['usable_cores']} usable)" if machine.get("usable_cores") not in (None, machine.get("cores")) else "")
             + (f", {machine['memory_gb']:g} GB" if machine.get("memory_gb") else "")]
    if load and machine.get("load_average") is not None:
        parts.append(f"load average {machine['load_average']:g}")
    soft = [f"Python {machine.get('python', '?')}"] + [f"{d} {v[d]}" for d in ("torch", "casadi", "onnxruntime") if v.get(d)]
    if machine.get("nnwarmstart"):
        soft.append(f"nnwarmstart {machine['nnwarmstart']}")
    return "; ".join(parts + [", ".join(soft)])


def write_json(path: str | Path, result: Mapping[str, Any], benchmark: str, command: str | None = None) -> Path:
    """Write a benchmark's figures ``result`` to ``path``, beside ``benchmark`` (its name), ``command`` and
    ``machine`` (:func:`run_record`), as ``nnws report`` reads it; the figures keep their own keys."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {**dict(result), "benchmark": benchmark, **run_record(command)}
    path.write_text(json.dumps(payload, indent=1, default=_plain))
    return path


def _plain(value: Any) -> Any:
    """JSON for numpy scalars and arrays, paths and anything else printable."""
    if hasattr(value, "tolist"):
        return value.tolist()
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


class _Tee(io.TextIOBase):
    def __init__(self, stream: Any) -> None:
        self.stream, self.kept = stream, io.StringIO()

    def write(self, text: str) -> int:
        self.kept.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.stream.flush()


class Recorder:
    """Prints ``machine: ...`` and keeps what the benchmark prints until :meth:`finish`."""

    def __init__(self, name: str, json_path: str | Path | None) -> None:
        self.name, self.path = name, None if json_path is None else Path(json_path)
        print(f"machine: {describe(machine_info())}", flush=True)
        self._tee = _Tee(sys.stdout)
        sys.stdout = self._tee

    def finish(self, result: Mapping[str, Any] | None = None) -> Path | None:
        """Stop keeping stdout; write the JSON file (the figures of ``result`` and the printed text under
        "output") when a path was given, and return it."""
        if sys.stdout is self._tee:
            sys.stdout = self._tee.stream
        if self.path is None:
            return None
        payload = {"output": self._tee.kept.getvalue(), **dict(result or {})}
        write_json(self.path, payload, self.name)
        print(f"wrote {self.path}")
        return self.path
