"""The ``mssr`` command (also ``python -m mssr``).

Each subcommand lives in a module that defines ``register(subparsers)``; ``register`` adds
one parser and sets ``func`` (called with the parsed arguments, returning an exit status).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

import mssr
from mssr.errors import MssrError

# One module per subcommand group, each owning its own parser.
SUBCOMMAND_MODULES: tuple[str, ...] = (
    "mssr.commands.demo",
    "mssr.commands.replay",
    "mssr.commands.board",
    "mssr.commands.lms",
    "mssr.commands.gps",
    "mssr.commands.omni",
    "mssr.commands.bench",
    "mssr.commands.vserial",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mssr`` command with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="mssr",
        description="Drivers, simulators and EKF localisation for the MSSR mobile robot.",
    )
    parser.add_argument("--version", action="version", version=f"mssr {mssr.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``mssr`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args))
    except MssrError as exc:
        print(f"mssr {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
