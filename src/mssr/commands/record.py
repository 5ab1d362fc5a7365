"""``mssr record info FILE.mcap [--json]``: a recording's topics, types, counts, rates and
duration, like ``ros2 bag info``; ``mssr record recover CUT.mcap FIXED.mcap``: a complete
copy of a cut recording.

A file cut short (a crash, SIGKILL, power loss) is read up to its last complete chunk and
reported as such, with the ``recover`` command that writes a complete copy (exit status 0:
what it holds is readable). ``recover`` writes every intact message with a summary,
statistics and an index (:mod:`mssr.record.recover`), so the indexed readers (the ``mcap``
package's, rosbags' ``AnyReader``, Foxglove) read it too. Not an MCAP file, an empty file
or nothing readable: one line, exit status 2.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from mssr.commands._options import add_command

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    """Add the ``record`` subcommand (with its ``info`` and ``recover`` actions)."""
    p = add_command(sub, "record", description="Inspect the MCAP recordings (ROS 2 messages) "
                    "of 'mssr run/demo --record': 'mssr record info FILE.mcap' prints the "
                    "topics, types, message counts, rates and duration (like 'ros2 bag "
                    "info'); 'mssr record recover CUT.mcap FIXED.mcap' writes a complete copy "
                    "of a recording cut by a crash or power loss.")
    actions = p.add_subparsers(dest="record_command", metavar="ACTION", required=True)
    info = actions.add_parser("info", help="topics, types, counts, rates, duration")
    info.add_argument("file", metavar="FILE.mcap", help="the recording")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    rec = actions.add_parser(
        "recover", help="write a complete copy (summary, statistics, index) of a cut file",
        description="Read every intact message of CUT.mcap (a recording cut by a crash, "
        "SIGKILL or power loss: no summary, no footer, a last chunk incomplete) and write "
        "them to FIXED.mcap with a summary, statistics and an index, so that every MCAP "
        "reader (mcap's indexed reader, rosbags' AnyReader, Foxglove) opens it.")
    rec.add_argument("file", metavar="CUT.mcap", help="the cut recording (only read)")
    rec.add_argument("output", metavar="FIXED.mcap", help="the complete file to write")
    rec.add_argument("--force", action="store_true", help="replace FIXED.mcap if it exists")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``mssr record ACTION``; returns the exit status."""
    if args.record_command == "recover":
        from mssr.commands._recording import check_record_path
        from mssr.record.recover import recover

        if not args.force:
            import os

            if os.path.exists(args.output):
                from mssr.errors import ConfigurationError

                raise ConfigurationError(f"FIXED.mcap {args.output!r} exists (--force "
                                         "replaces it)")
        check_record_path(args.output, "FIXED.mcap")
        print(recover(args.file, args.output, overwrite=True).text())
        return 0
    from mssr.record.reader import RecordingFile

    info = RecordingFile(args.file).info()
    if args.json:
        print(json.dumps(info.to_dict()))
    else:
        print(info.text())
    return 0
