"""Command-line options that several subcommands share (stdlib only)."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_command", "add_device_source"]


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
