"""``nnws info``: versions of the project and its numerical libraries, and the default vehicle."""

from __future__ import annotations

import argparse
import importlib
from dataclasses import asdict


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print versions and the default vehicle",
                       description="Print the versions of nnwarmstart and its numerical libraries and the default vehicle.")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .._version import __version__
    from ..footprint import Vehicle

    print(f"nnwarmstart {__version__}")
    for mod in ("numpy", "scipy", "torch", "casadi", "fcl", "ompl"):
        try:
            version = getattr(importlib.import_module(mod), "__version__", "installed")
        except ImportError:
            version = "not installed"
        print(f"  {mod:<7} {version}")
    print("vehicle: " + ", ".join(f"{k}={v}" for k, v in asdict(Vehicle()).items()))
    return 0
