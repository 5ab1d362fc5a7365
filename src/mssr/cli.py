"""The ``mssr`` command (also ``python -m mssr``).

Each subcommand lives in a module of :mod:`mssr.commands` that defines
``register(subparsers)``; ``register`` adds one parser and sets ``func`` (called with the
parsed arguments, returning an exit status). Only the module of the subcommand that runs is
imported: ``mssr --help`` lists the commands from :data:`SUBCOMMANDS` without loading any of
them, so it starts fast and never loads OpenCV, pymodbus or numba.

The rules every command follows (checked here once):

* bad input or an unusable output path: one line ``mssr <command>: error: <message>`` on
  stderr naming the argument and the value, exit status 2 for a bad argument or setting
  (:class:`~mssr.errors.ConfigurationError`), 1 for anything else (a device, a file);
* never a traceback, unless ``--debug`` is given;
* output piped into a program that stops reading (``| head -1``) ends quietly;
* Ctrl-C: exit status 130.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

import mssr
from mssr.errors import ConfigurationError, MssrError

#: name -> (module, one-line help) of every subcommand, in the order ``--help`` lists them
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": (
        "mssr.commands.demo",
        "simulate the paper's experiment: odometry alone vs EKF with compass",
    ),
    "replay": (
        "mssr.commands.replay",
        "re-run the fusion over a recording made by 'mssr run/demo --record'",
    ),
    "record": ("mssr.commands.record",
               "inspect MCAP recordings (topics, types, counts, rates), recover cut ones"),
    "board": ("mssr.commands.board", "check the MSSR boards' identity and print one full poll"),
    "run": ("mssr.commands.run", "run the robot (or the simulated one) in real time from a config"),
    "teleop": ("mssr.commands.teleop", "drive or watch a robot over Zenoh from the keyboard"),
    "lms": ("mssr.commands.lms", "SICK LMS 2xx laser: decode captures, read scans"),
    "gps": ("mssr.commands.gps", "decode NMEA captures, read a GPS"),
    "omni": (
        "mssr.commands.omni",
        "omnidirectional camera: unwarp, landmark bearings, mirror calibration",
    ),
    "map": ("mssr.commands.map", "occupancy maps: plan a path on a saved map, save a recording's"),
    "bench": (
        "mssr.commands.bench",
        "run the benchmarks (benchmarks/bench_*.py) and print their tables",
    ),
    "vserial": (
        "mssr.commands.vserial",
        "create a linked pair of pseudo-terminals and keep it open",
    ),
}

#: kept for callers that iterate the modules
SUBCOMMAND_MODULES: tuple[str, ...] = tuple(module for module, _ in SUBCOMMANDS.values())


def _selected(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word that is not an option), if known."""
    for word in argv:
        if word == "--":
            return None
        if not word.startswith("-"):
            return word if word in SUBCOMMANDS else None
    return None


def build_parser(command: str | None = None, *, full: bool = False) -> argparse.ArgumentParser:
    """The parser of the ``mssr`` command.

    Args:
        command: the subcommand whose module is imported to register its full parser; the
            other subcommands are listed by name and help only (nothing is imported for them).
        full: import and register every subcommand fully (for documentation tools).
    """
    parser = argparse.ArgumentParser(
        prog="mssr",
        description="Drivers, simulators and EKF localisation for the MSSR mobile robot.",
    )
    parser.add_argument("--version", action="version", version=f"mssr {mssr.__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error (for bug reports)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    parser._mssr_subparsers = sub  # type: ignore[attr-defined]
    for name, (module, help_text) in SUBCOMMANDS.items():
        if full or name == command:
            importlib.import_module(module).register(sub)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def _quiet_broken_pipe() -> None:
    """The reader of our output went away: drop what is left without another error."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``mssr`` command; returns the exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_selected(args_list))
    args = parser.parse_args(args_list)
    func = getattr(args, "func", None)
    if func is None:
        sub = getattr(parser, "_mssr_subparsers", None)
        if args.command is not None and sub is not None and args.command in sub.choices:
            sub.choices[args.command].print_help()  # a command group without its action
        else:
            parser.print_help()
        return 2
    where = " ".join(
        [args.command] + [str(v) for k, v in vars(args).items() if k.endswith("_command") and v]
    )
    try:
        status = int(func(args))
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        _quiet_broken_pipe()
        return 0
    except KeyboardInterrupt:
        return 130
    except MssrError as exc:
        if args.debug:
            raise
        print(f"mssr {where}: error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ConfigurationError) else 1
    except OSError as exc:  # a file or port the command was given
        if args.debug:
            raise
        print(f"mssr {where}: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:
        if args.debug:
            raise
        print(
            f"mssr {where}: internal error: {type(exc).__name__}: {exc} "
            "(run 'mssr --debug ...' for the traceback, and please report it)",
            file=sys.stderr,
        )
        return 1
