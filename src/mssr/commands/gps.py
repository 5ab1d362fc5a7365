"""``mssr gps``: decode NMEA captures, or read a GPS receiver (real or simulated).

* ``mssr gps decode FILE [--json] [--strict]``: one line per fix epoch, then a summary.
  With ``--json`` each epoch is a JSON object (``time``, ``date``, ``lat``, ``lon``, ``alt``,
  ``status``, ``quality``, ``fix_type``, ``satellites_used``, ``hdop``; ``lat``/``lon`` are
  null without a valid fix) and the summary is ``{"summary": {...}}`` with the sentence,
  checksum-failure and skipped-byte counts. ``FILE`` may be ``-`` for standard input. A
  file holding no NMEA sentence at all (garbage, or empty) is an error (exit 1).
* ``mssr gps read --port URL [--baud N] [--count N] [--timeout S] [--json]``: fixes from a
  receiver, with the receiver's UTC time, positions to 1e-7 deg (1e-9 in JSON).
* ``mssr gps read --sim [--count N]``: the same from the built-in simulator (a virtual
  serial pair, a robot standing still at the datum).

Arguments are checked before any work starts; every error is one line (see :mod:`mssr.cli`).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any, NamedTuple

from mssr._validate import check_int, check_positive
from mssr.commands._options import add_command, add_device_source
from mssr.drivers.nmea import (
    AssemblerStats,
    Epoch,
    FixAssembler,
    NmeaStreamDecoder,
    StreamStats,
    fill_dates,
)
from mssr.errors import ConfigurationError, FrameError

if TYPE_CHECKING:
    from mssr.drivers.gps import GpsReceiver

__all__ = ["Capture", "decode_capture", "register"]


class Capture(NamedTuple):
    """A decoded capture: its epochs and the counters of the decoder and the assembler."""

    epochs: list[Epoch]
    stream: StreamStats
    assembler: AssemblerStats


def decode_capture(
    data: bytes, *, strict: bool = False, max_length: int = 255
) -> Capture:
    """Decode a whole capture (raw receiver bytes) into fix epochs.

    Non-NMEA bytes (comments, binary protocols, garbage) are skipped and counted. Epochs
    before the first dated one get its date when they are within 12 h of it
    (:func:`~mssr.drivers.nmea.fill_dates`).
    """
    dec = NmeaStreamDecoder(strict=strict, max_length=max_length)
    asm = FixAssembler()
    epochs = asm.feed(dec.decode(data))
    last = asm.flush()
    if last is not None:
        epochs.append(last)
    epochs = fill_dates(epochs)
    return Capture(epochs, dec.stats, asm.stats)


def _one_line_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Make ``parser`` report a bad argument in one line (no usage block), exit 2."""

    def error(message: str) -> Any:
        parser.exit(2, f"{parser.prog}: error: {message}\n")

    parser.error = error  # type: ignore[method-assign]
    return parser


def register(sub: Any) -> None:
    """Add the ``gps`` subcommand group."""
    p = add_command(sub, "gps")
    gsub = p.add_subparsers(dest="gps_command", metavar="ACTION")
    d = _one_line_errors(
        gsub.add_parser("decode", help="decode an NMEA capture file into fix epochs")
    )
    d.add_argument("file", help="capture file ('-' for standard input)")
    d.add_argument("--json", action="store_true", help="one JSON object per line")
    d.add_argument("--strict", action="store_true", help="reject sentences without checksum")
    d.set_defaults(func=run_decode)
    r = _one_line_errors(
        gsub.add_parser("read", help="print fixes from a receiver or the simulator")
    )
    add_device_source(r, port_help="serial device or pyserial URL",
                      sim_help="use the built-in GPS simulator")
    r.add_argument("--baud", type=int, default=4800, help="line rate, bit/s (default 4800)")
    r.add_argument("--count", type=int, default=5, help="fixes to print (default 5)")
    r.add_argument("--timeout", type=float, default=3.0, help="seconds to wait per fix")
    r.add_argument("--json", action="store_true", help="one JSON object per line")
    r.set_defaults(func=run_read)

    def usage(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=usage)


def _epoch_line(e: Epoch) -> str:
    j = e.to_json()
    pos = f"{j['lat']:.7f} {j['lon']:.7f}" if j["lat"] is not None else "no fix".ljust(23)
    return (f"{j['time'] or '--:--:--.---'}  {pos}  {e.status.name:16s} "
            f"q={j['quality']} sats={j['satellites_used']} hdop={j['hdop']}")


def run_decode(args: argparse.Namespace) -> int:
    """Decode a capture; print epochs and a summary. Returns 0.

    Raises:
        OSError: the file cannot be read. FrameError: it holds no NMEA sentence.
    """
    if args.file == "-":
        data = sys.stdin.buffer.read()
    else:
        with open(args.file, "rb") as fh:
            data = fh.read()
    cap = decode_capture(data, strict=args.strict)
    st = cap.stream
    if st.sentences == 0:
        where = "standard input" if args.file == "-" else repr(args.file)
        raise FrameError(f"no NMEA sentences found in {where} ({len(data)} bytes)")
    summary = {
        "epochs": len(cap.epochs),
        "fixes": sum(1 for e in cap.epochs if e.has_fix),
        "sentences": st.sentences,
        "checksum_failures": st.checksum_failures,
        "malformed": st.malformed + cap.assembler.malformed,
        "bad_fields": cap.assembler.bad_fields,
        "truncated": st.truncated,
        "missing_checksum": st.missing_checksum,
        "bytes_skipped": st.bytes_skipped,
    }
    out = sys.stdout
    for e in cap.epochs:
        out.write((json.dumps(e.to_json()) if args.json else _epoch_line(e)) + "\n")
    if args.json:
        out.write(json.dumps({"summary": summary}) + "\n")
    else:
        out.write(" ".join(f"{k}={v}" for k, v in summary.items()) + "\n")
    return 0


def fix_record(rx: GpsReceiver) -> dict[str, object]:
    """The newest fix of ``rx`` as ``mssr gps read`` prints it: the receiver's UTC date and
    time of day, status, position (deg, rounded to 1e-9), ellipsoidal altitude (m, to 1 mm)
    and the east variance (m^2, to 1e-6)."""
    e = rx.last_epoch
    fix = rx.latest()
    if e is None or fix is None:
        raise ConfigurationError("fix_record needs a receiver that returned a fix")
    ok = fix.has_fix
    return {
        "time": e.to_json()["time"],
        "date": None if e.date is None else e.date.isoformat(),
        "status": fix.status.name,
        "lat": round(fix.latitude, 9) if ok else None,
        "lon": round(fix.longitude, 9) if ok else None,
        "alt": round(fix.altitude, 3) if ok else None,
        "var_e": round(float(fix.position_covariance[0, 0]), 6),
    }


def _fix_line(rec: dict[str, object]) -> str:
    lat, lon, alt = rec["lat"], rec["lon"], rec["alt"]
    pos = (f"lat={lat:.7f} lon={lon:.7f} alt={alt:.3f}" if isinstance(lat, float)
           and isinstance(lon, float) and isinstance(alt, float) else "no fix")
    return (f"{rec['date'] or '----------'} {rec['time'] or '--:--:--.---'}  "
            f"{rec['status']}  {pos}  var_e={rec['var_e']}")


def run_read(args: argparse.Namespace) -> int:
    """Print ``--count`` fixes from a port or the simulator.

    Returns 0, or 1 when the receiver sends no fix within ``--timeout``.
    """
    count = check_int(args.count, "--count", min=1)
    timeout = check_positive(args.timeout, "--timeout")
    baud = check_int(args.baud, "--baud", min=1)

    from mssr.drivers.gps import GpsReceiver
    from mssr.errors import MssrTimeoutError

    def show(rx: GpsReceiver) -> int:
        for _ in range(count):
            try:
                rx.read(timeout)
            except MssrTimeoutError as exc:
                print(f"mssr gps read: error: {exc}", file=sys.stderr)
                return 1
            rec = fix_record(rx)
            print(json.dumps(rec) if args.json else _fix_line(rec), flush=True)
        return 0

    if args.sim:
        from mssr.sim.gps import SimulatedGps
        from mssr.sim.robot import SimulatedRobot
        from mssr.transport import virtual_serial_pair

        with virtual_serial_pair() as pair, SimulatedGps(
            pair.a, SimulatedRobot(), rate_hz=5.0, baudrate=baud
        ), GpsReceiver(pair.b, baudrate=baud) as rx:
            return show(rx)
    with GpsReceiver(args.port, baudrate=baud) as rx:
        return show(rx)
