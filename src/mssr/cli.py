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
from collections.abc import Callable, Sequence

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


def quiet_libraries(debug: bool = False) -> None:
    """Silence the libraries that log on their own what mssr reports itself: pymodbus logs
    an unanswered request or a stray frame during a shutdown (``ERROR ... Skipping.`` and
    20 lines of hex dumps); the error, when it matters, reaches the user as one line.
    With ``debug`` nothing is silenced."""
    import logging

    if not debug:
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)


def guarded(call: Callable[[], int], where: str, *, debug: bool = False,
            debug_hint: str = "run 'mssr --debug ...' for the traceback") -> int:
    """Run ``call()`` under the rules of the ``mssr`` command (see the module docstring)
    and return its exit status: an :class:`~mssr.errors.MssrError` or :class:`OSError` is
    one line ``<where>: error: <message>`` on stderr (exit 2 for a
    :class:`~mssr.errors.ConfigurationError`, else 1), any other exception one line
    ``internal error`` with ``debug_hint``, Ctrl-C exit 130 quietly, a closed output pipe
    exit 0; ``debug`` re-raises instead (the traceback)."""
    quiet_libraries(debug)
    try:
        status = int(call())
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        _quiet_broken_pipe()
        return 0
    except KeyboardInterrupt:
        return 130
    except MssrError as exc:
        if debug:
            raise
        print(f"{where}: error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ConfigurationError) else 1
    except OSError as exc:  # a file or port the command was given
        if debug:
            raise
        print(f"{where}: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:
        if debug:
            raise
        print(f"{where}: internal error: {type(exc).__name__}: {exc} ({debug_hint}, and "
              "please report it)", file=sys.stderr)
        return 1


def check_record_path(path: str, option: str = "--record") -> str:
    """For a script's ``--record``: the check ``mssr run --record`` makes before any work
    (an ``.mcap`` name, an existing directory, a real write); returns ``path``.

    Raises:
        ConfigurationError: naming ``option`` and ``path``.
    """
    from mssr.commands._recording import check_record_path as check

    return check(path, option)


def run_script(main: Callable[[list[str]], int], argv: Sequence[str] | None = None, *,
               name: str | None = None) -> int:
    """A script's ``main(argv)`` under the rules of the ``mssr`` command (:func:`guarded`):
    what the examples end with, ``raise SystemExit(run_script(main))``. ``--debug``
    anywhere in ``argv`` (default ``sys.argv[1:]``) is taken out and shows the traceback
    of an error; errors are named after the script (``name``, default the basename of
    ``sys.argv[0]``: ``odometry.py: error: ...``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    where = name or os.path.basename(sys.argv[0]) or "script"
    return guarded(lambda: main(args), where, debug=debug,
                   debug_hint="run it again with --debug for the traceback")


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
    return guarded(lambda: func(args), f"mssr {where}", debug=args.debug)
