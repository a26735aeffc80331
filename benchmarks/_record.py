"""What every benchmark records: the machine line it prints first, and, with ``--json PATH``, a file
holding the command line, the machine, everything it printed and its figures, which ``nnws report`` reads.

    rec = Recorder("bench_x", args.json)   # prints the machine; from here on stdout is also kept
    ...
    rec.finish(result)                     # writes PATH (when given) and stops keeping stdout
"""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import Any, Mapping

from nnwarmstart.machine import describe, machine_info, write_json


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
        """Stop keeping stdout; write the JSON file (``result`` under "result", the printed text under
        "output") when a path was given, and return it."""
        if sys.stdout is self._tee:
            sys.stdout = self._tee.stream
        if self.path is None:
            return None
        payload = {"output": self._tee.kept.getvalue(), **dict(result or {})}
        write_json(self.path, payload, self.name)
        print(f"wrote {self.path}")
        return self.path
