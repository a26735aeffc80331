"""Compile CasADi SX functions to C once and reuse the shared library across processes.

CasADi's virtual machine evaluates the refiner's derivative functions several times slower than
gcc-compiled C. The generated source is hashed, so a library is built once per distinct problem
(a few seconds to tens of seconds) and found again by every later Refiner with the same
configuration, in this process or another.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from nnwarmstart.errors import CompileError

DEFAULT_FLAGS = ("-O1", "-fPIC", "-shared")


def cache_directory() -> Path:
    """``$NNWARMSTART_CACHE`` or ``~/.cache/nnwarmstart``, subfolder ``casadi``."""
    root = os.environ.get("NNWARMSTART_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "nnwarmstart"
    return base / "casadi"


def compile_functions(functions: list[ca.Function], name: str, flags: tuple[str, ...] = DEFAULT_FLAGS,
                      compiler: str = "gcc", directory: Path | None = None) -> list[ca.Function]:
    """The same functions, evaluated by one compiled shared library (built unless cached)."""
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for f in functions:
        gen.add(f)
    source = gen.dump()
    digest = hashlib.sha256((source + " ".join(flags) + compiler).encode()).hexdigest()[:20]
    directory = cache_directory() if directory is None else Path(directory)
    library = directory / f"{name}_{digest}.so"
    if not library.exists():
        if shutil.which(compiler) is None:
            raise CompileError(f"C compiler {compiler!r} not found; set RefinerConfig.compile=False")
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=directory) as tmp:
            c_file = Path(tmp) / f"{name}.c"
            c_file.write_text(source)
            out = Path(tmp) / library.name
            proc = subprocess.run([compiler, *flags, "-o", str(out), str(c_file)], capture_output=True, text=True)
            if proc.returncode != 0:
                raise CompileError(f"{compiler} failed on the generated code: {proc.stderr[-2000:]}")
            os.replace(out, library)
    return [ca.external(f.name(), str(library)) for f in functions]
