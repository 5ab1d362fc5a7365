"""``mssr record info FILE.mcap [--json]``: a recording's topics, types, counts, rates and
duration, like ``ros2 bag info``.

A file cut short (a crash, SIGKILL, power loss) is read up to its last complete chunk and
reported as such (exit status 0: what it holds is readable). Not an MCAP file, an empty file
or nothing readable: one line, exit status 2.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from mssr.commands._options import add_command

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    """Add the ``record`` subcommand (with its ``info`` action)."""
    p = add_command(sub, "record", description="Inspect the MCAP recordings (ROS 2 messages) "
                    "of 'mssr run/demo --record': 'mssr record info FILE.mcap' prints the "
                    "topics, types, message counts, rates and duration (like 'ros2 bag info').")
    actions = p.add_subparsers(dest="record_command", metavar="ACTION", required=True)
    info = actions.add_parser("info", help="topics, types, counts, rates, duration")
    info.add_argument("file", metavar="FILE.mcap", help="the recording")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``mssr record ACTION``; returns the exit status."""
    from mssr.record.reader import RecordingFile

    info = RecordingFile(args.file).info()
    if args.json:
        print(json.dumps(info.to_dict()))
    else:
        print(info.text())
    return 0
