"""The ``nnws`` command line: one entry point, one subcommand per module in ``COMMANDS``.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``func(args) -> int``; heavy imports happen inside ``func`` so ``nnws --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shlex
import sys
from typing import Sequence

# torch's OpenMP threads spin while waiting by default, which slows every call many times over when the
# other core is busy (measured on the 2-core machine: 2.07 s instead of 0.25 s per training step);
# waiting passively costs nothing when it is idle.
# It must be set before torch is first imported.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from ._version import __version__
from .errors import NNWarmstartError

COMMANDS = [
    "nnwarmstart.commands.plan",
    "nnwarmstart.commands.drive",
    "nnwarmstart.commands.evaluate",
    "nnwarmstart.commands.reachable",
    "nnwarmstart.commands.ablate",
    "nnwarmstart.commands.generate",
    "nnwarmstart.commands.show_scenarios",
    "nnwarmstart.commands.train",
    "nnwarmstart.commands.train_maneuver",
    "nnwarmstart.commands.export",
    "nnwarmstart.commands.report",
    "nnwarmstart.commands.info",
    "nnwarmstart.commands.ros_node",
]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="nnws",
        description="Plan local car maneuvers with a neural B-spline warm start refined by CasADi/IPOPT.",
    )
    parser.add_argument("--version", action="version", version=f"nnws {__version__}",
                        help="print the version of nnwarmstart and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``nnws``; errors the library raises on purpose print one line and exit with status 2."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.command_line = shlex.join(["nnws", *argv])  # recorded in the results files a command writes
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except NNWarmstartError as exc:
        print(f"nnws {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
