"""Command-line options that several subcommands share (stdlib only)."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import tempfile
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

from mssr.errors import ConfigurationError

__all__ = [
    "add_command",
    "add_device_source",
    "check_input_file",
    "check_output_dir",
    "check_output_file",
    "stop_on_signals",
]


def add_command(
    sub: Any, name: str, *, description: str | None = None
) -> argparse.ArgumentParser:
    """The parser of subcommand ``name`` in ``sub`` (what ``add_subparsers`` returned): its
    one-line help is the one ``mssr --help`` lists (:data:`mssr.cli.SUBCOMMANDS`, the one
    place it is written), ``description`` the longer text of ``mssr NAME --help``."""
    from mssr.cli import SUBCOMMANDS

    parser: argparse.ArgumentParser = sub.add_parser(
        name, help=SUBCOMMANDS[name][1], description=description
    )
    return parser


def add_device_source(
    parser: argparse.ArgumentParser, *, port_help: str, sim_help: str
) -> None:
    """Add the required choice of where a subcommand's device is: ``--port PORT`` (a serial
    device path or pyserial URL; ``args.port``) or ``--sim`` (a simulated device;
    ``args.sim``), exactly one of them."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help=port_help)
    src.add_argument("--sim", action="store_true", help=sim_help)


def check_input_file(path: str | os.PathLike[str], what: str) -> str:
    """An input that exists and is not a directory (a file, FIFO or device), before a run.

    Raises:
        ConfigurationError: ``what`` and the path, and which of the two it is not.
    """
    name = os.fspath(path)
    if os.path.isdir(name):
        raise ConfigurationError(f"{what} {name!r} is a directory")
    if not os.path.exists(name):
        raise ConfigurationError(f"{what} {name!r} does not exist")
    return name


def check_output_dir(path: str, option: str) -> str:
    """Make sure ``path`` is a directory we can write into, before a run: an existing
    writable directory, or a new one made now in an existing directory.

    Raises:
        ConfigurationError: naming ``option`` and ``path`` (a file, a missing parent, no
            permission).
    """
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise ConfigurationError(f"{option} {path!r} is not a directory")
        try:  # a real write: permission bits say nothing for root or a read-only mount
            with tempfile.TemporaryFile(dir=path):
                pass
        except OSError as exc:
            raise ConfigurationError(
                f"{option} {path!r}: cannot write into the directory: {exc.strerror or exc}"
            ) from exc
        return path
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ConfigurationError(f"{option} {path!r}: the directory {parent!r} does not exist")
    try:
        os.mkdir(path)
    except OSError as exc:
        raise ConfigurationError(
            f"{option} {path!r}: cannot create the directory: {exc.strerror or exc}"
        ) from exc
    return path


def check_output_file(path: str, option: str) -> str:
    """Make sure a file can be written at ``path``, before a run (a new file is created and
    removed again to prove it).

    Raises:
        ConfigurationError: naming ``option`` and ``path`` (a directory, a missing parent,
            no permission).
    """
    if os.path.isdir(path):
        raise ConfigurationError(f"{option} {path!r} is a directory, not a file")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ConfigurationError(f"{option} {path!r}: the directory {parent!r} does not exist")
    try:
        if os.path.exists(path):
            with open(path, "ab"):
                pass
        else:
            with open(path, "xb"):
                pass
            os.remove(path)
    except OSError as exc:
        raise ConfigurationError(
            f"{option} {path!r}: cannot write the file: {exc.strerror or exc}"
        ) from exc
    return path


@contextlib.contextmanager
def stop_on_signals(request_stop: Callable[[str], object]) -> Iterator[dict[str, str]]:
    """While the block runs, SIGINT and SIGTERM call ``request_stop(name)`` (a runtime ends
    its run at the next cycle, the wheels stopped, its recording finished); a second SIGINT
    raises KeyboardInterrupt at once (the boards' watchdog still stops the motors). Yields
    a dict that holds ``"signal"``: the first signal's name, once one came."""
    got: dict[str, str] = {}

    def handler(signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        got.setdefault("signal", name)
        request_stop(name)
        if signum == signal.SIGINT:  # a second Ctrl-C interrupts even a stuck shutdown
            signal.signal(signal.SIGINT, signal.default_int_handler)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield got
    finally:
        for s, h in old.items():
            signal.signal(s, h)
