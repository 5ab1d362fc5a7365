"""``mssr gps``: decode NMEA captures, or read a GPS receiver (real or simulated).

* ``mssr gps decode FILE [--json] [--strict]``: one line per fix epoch, then a summary.
  With ``--json`` each epoch is a JSON object (``time``, ``date``, ``lat``, ``lon``, ``alt``,
  ``status``, ``quality``, ``fix_type``, ``satellites_used``, ``hdop``; ``lat``/``lon`` are
  null without a valid fix) and the summary is ``{"summary": {...}}`` with the sentence,
  checksum-failure and skipped-byte counts. ``FILE`` may be ``-`` for standard input.
* ``mssr gps read --port URL [--baud N] [--count N] [--json]``: fixes from a receiver.
* ``mssr gps read --sim [--count N]``: the same from the built-in simulator (a virtual
  serial pair, a robot standing still at the datum).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from mssr.drivers.nmea import decode_capture
from mssr.errors import ConfigurationError


def register(sub: Any) -> None:
    """Add the ``gps`` subcommand group."""
    p: argparse.ArgumentParser = sub.add_parser("gps", help="decode NMEA captures, read a GPS")
    gsub = p.add_subparsers(dest="gps_command", metavar="ACTION")
    d = gsub.add_parser("decode", help="decode an NMEA capture file into fix epochs")
    d.add_argument("file", help="capture file ('-' for standard input)")
    d.add_argument("--json", action="store_true", help="one JSON object per line")
    d.add_argument("--strict", action="store_true", help="reject sentences without checksum")
    d.set_defaults(func=run_decode)
    r = gsub.add_parser("read", help="print fixes from a receiver or the simulator")
    src = r.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help="serial device or pyserial URL")
    src.add_argument("--sim", action="store_true", help="use the built-in GPS simulator")
    r.add_argument("--baud", type=int, default=4800, help="line rate, bit/s (default 4800)")
    r.add_argument("--count", type=int, default=5, help="fixes to print (default 5)")
    r.add_argument("--timeout", type=float, default=3.0, help="seconds to wait per fix")
    r.add_argument("--json", action="store_true", help="one JSON object per line")
    r.set_defaults(func=run_read)

    def usage(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=usage)


def run_decode(args: argparse.Namespace) -> int:
    """Decode a capture; print epochs and a summary. Returns 0, or 1 if it cannot be read."""
    try:
        if args.file == "-":
            data = sys.stdin.buffer.read()
        else:
            with open(args.file, "rb") as fh:
                data = fh.read()
    except OSError as exc:
        print(f"mssr gps decode: error: cannot read {args.file!r}: {exc}", file=sys.stderr)
        return 1
    epochs, dec = decode_capture(data, strict=args.strict)
    st = dec.stats
    summary = {
        "epochs": len(epochs),
        "fixes": sum(1 for e in epochs if e.has_fix),
        "sentences": st.sentences,
        "checksum_failures": st.checksum_failures,
        "malformed": st.malformed,
        "truncated": st.truncated,
        "missing_checksum": st.missing_checksum,
        "bytes_skipped": st.bytes_skipped,
    }
    out = sys.stdout
    for e in epochs:
        if args.json:
            out.write(json.dumps(e.to_json()) + "\n")
        else:
            j = e.to_json()
            pos = (f"{j['lat']:.7f} {j['lon']:.7f}" if j["lat"] is not None
                   else "no fix".ljust(23))
            out.write(f"{j['time'] or '--:--:--.---'}  {pos}  {e.status.name:16s} "
                      f"q={j['quality']} sats={j['satellites_used']} hdop={j['hdop']}\n")
    if args.json:
        out.write(json.dumps({"summary": summary}) + "\n")
    else:
        out.write(" ".join(f"{k}={v}" for k, v in summary.items()) + "\n")
    return 0


def run_read(args: argparse.Namespace) -> int:
    """Print ``--count`` fixes from a port or the simulator."""
    from mssr.drivers.gps import GpsReceiver
    from mssr.errors import MssrTimeoutError

    if args.count < 1:
        raise ConfigurationError(f"--count must be >= 1, got {args.count!r}")

    def show(rx: GpsReceiver) -> int:
        for _ in range(args.count):
            try:
                fix = rx.read(args.timeout)
            except MssrTimeoutError as exc:
                print(f"mssr gps read: {exc}", file=sys.stderr)
                return 1
            rec = {"status": fix.status.name, "lat": fix.latitude if fix.has_fix else None,
                   "lon": fix.longitude if fix.has_fix else None,
                   "alt": fix.altitude if fix.has_fix else None,
                   "var_e": float(fix.position_covariance[0, 0])}
            print(json.dumps(rec) if args.json else
                  " ".join(f"{k}={v}" for k, v in rec.items()), flush=True)
        return 0

    if args.sim:
        from mssr.sim.gps import SimulatedGps
        from mssr.sim.robot import SimulatedRobot
        from mssr.transport import virtual_serial_pair

        with virtual_serial_pair() as pair, SimulatedGps(
            pair.a, SimulatedRobot(), rate_hz=5.0, baudrate=args.baud
        ), GpsReceiver(pair.b, baudrate=args.baud) as rx:
            return show(rx)
    with GpsReceiver(args.port, baudrate=args.baud) as rx:
        return show(rx)
