"""``nnws info``: versions of the project and its numerical libraries, and the default vehicle."""

from __future__ import annotations

import argparse
import importlib
from dataclasses import asdict


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print versions, the default vehicle and the machine",
                       description="Print the versions of nnwarmstart and its numerical libraries, the default vehicle and the machine "
                                   "(CPU, cores, memory), as results files record it.")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .._version import __version__
    from ..footprint import Vehicle
    from ..machine import describe, machine_info

    print(f"nnwarmstart {__version__}")
    for mod in ("numpy", "scipy", "torch", "casadi", "fcl", "ompl"):
        try:
            version = getattr(importlib.import_module(mod), "__version__", "installed")
        except ImportError:
            version = "not installed"
        print(f"  {mod:<7} {version}")
    print("vehicle: " + ", ".join(f"{k}={v}" for k, v in asdict(Vehicle()).items()))
    print(f"machine: {describe(machine_info())}")
    return 0
