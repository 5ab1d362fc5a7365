"""Command-line options that several subcommands share (stdlib only)."""

from __future__ import annotations

import argparse

__all__ = ["add_device_source"]


def add_device_source(
    parser: argparse.ArgumentParser, *, port_help: str, sim_help: str
) -> None:
    """Add the required choice of where a subcommand's device is: ``--port PORT`` (a serial
    device path or pyserial URL; ``args.port``) or ``--sim`` (a simulated device;
    ``args.sim``), exactly one of them."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help=port_help)
    src.add_argument("--sim", action="store_true", help=sim_help)
