"""``mssr vserial``: create a virtual null-modem pair and keep it open.

Useful to connect a third-party tool (a terminal, a MODBUS scanner) to an mssr simulator or
driver: both device paths are printed, and the pair stays up until interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import threading
from typing import Any

from mssr.commands._options import add_command
from mssr.transport import virtual_serial_pair


def register(sub: Any) -> None:
    """Add the ``vserial`` subcommand."""
    p = add_command(sub, "vserial")
    p.add_argument("--json", action="store_true", help="print the two paths as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the two ends of a new pair and relay until SIGINT/SIGTERM."""
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with virtual_serial_pair() as pair:
        if args.json:
            print(json.dumps({"a": pair.a, "b": pair.b}), flush=True)
        else:
            print(f"end A: {pair.a}\nend B: {pair.b}\n(Ctrl-C to close)", flush=True)
        with contextlib.suppress(KeyboardInterrupt):
            done.wait()
    return 0
