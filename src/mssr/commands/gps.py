"""``mssr gps``: decode NMEA captures, or read a GPS receiver (real or simulated).

* ``mssr gps decode FILE [--json] [--strict]``: one line per fix epoch, then a summary.
  With ``--json`` each epoch is a JSON object (``time``, ``date``, ``lat``, ``lon``, ``alt``,
  ``status``, ``quality``, ``fix_type``, ``satellites_used``, ``hdop``; ``lat``/``lon`` are
  null without a valid fix) and the summary is ``{"summary": {...}}`` with the sentence,
  checksum-failure and skipped-byte counts. ``FILE`` may be ``-`` for standard input. A pipe,
  FIFO or serial device is decoded as it arrives (each epoch is printed when it completes;
  epochs wait for the first date, at most :data:`DATE_HOLD` of them); a regular file is one
  capture (every epoch before its first date gets that date, within 12 h). A missing file
  is a bad argument (exit 2); a file holding no valid NMEA sentence (garbage, empty, or
  every sentence rejected: the error says why) is an error (exit 1).
* ``mssr gps read --port URL [--baud N] [--count N] [--timeout S] [--json]``: fixes from a
  receiver, with the receiver's UTC time, positions to 1e-7 deg (1e-9 in JSON).
* ``mssr gps read --sim [--count N]``: the same from the built-in simulator (a virtual
  serial pair, a robot standing still at the datum).

Arguments are checked before any work starts; every error is one line (see :mod:`mssr.cli`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import stat
import sys
from typing import TYPE_CHECKING, Any, NamedTuple

from mssr._validate import check_int, check_positive
from mssr.commands._options import add_command, add_device_source, check_input_file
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

__all__ = ["DATE_HOLD", "Capture", "CaptureDecoder", "decode_capture", "register"]


class Capture(NamedTuple):
    """A decoded capture: its epochs and the counters of the decoder and the assembler."""

    epochs: list[Epoch]
    stream: StreamStats
    assembler: AssemblerStats


class CaptureDecoder:
    """Raw receiver bytes, chunk by chunk, to fix epochs, ready to print as they complete.

    Epochs before the first dated one are held back until it arrives, to be given its
    date (:func:`~mssr.drivers.nmea.fill_dates`, within 12 h); with ``hold`` at most that
    many are held (a receiver that never sends a date still streams), None: all of them.
    """

    def __init__(
        self, *, strict: bool = False, max_length: int = 255, hold: int | None = None
    ) -> None:
        self.decoder = NmeaStreamDecoder(strict=strict, max_length=max_length)
        self.assembler = FixAssembler()
        self.hold = None if hold is None else check_int(hold, "hold", min=1)
        self._held: list[Epoch] | None = []  # None once a date came (or the hold was full)

    def feed(self, data: bytes) -> list[Epoch]:
        """The epochs that ``data`` completes and that need not wait for a date."""
        return self._ready(self.assembler.feed(self.decoder.feed(data)))

    def finish(self) -> list[Epoch]:
        """End of the capture: every epoch still held or unfinished."""
        epochs = self.assembler.feed(self.decoder.flush())
        last = self.assembler.flush()
        if last is not None:
            epochs.append(last)
        held, self._held = self._held, None
        return fill_dates(held + epochs) if held is not None else epochs

    def _ready(self, epochs: list[Epoch]) -> list[Epoch]:
        if self._held is None:
            return epochs
        self._held += epochs
        dated = any(e.date is not None and not e.date_inferred for e in epochs)
        if not dated and (self.hold is None or len(self._held) < self.hold):
            return []
        held, self._held = self._held, None
        return fill_dates(held)


def decode_capture(
    data: bytes, *, strict: bool = False, max_length: int = 255
) -> Capture:
    """Decode a whole capture (raw receiver bytes) into fix epochs.

    Non-NMEA bytes (comments, binary protocols, garbage) are skipped and counted. Epochs
    before the first dated one get its date when they are within 12 h of it
    (:func:`~mssr.drivers.nmea.fill_dates`).
    """
    cap = CaptureDecoder(strict=strict, max_length=max_length)
    epochs = cap.feed(data) + cap.finish()
    return Capture(epochs, cap.decoder.stats, cap.assembler.stats)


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


#: Epochs ``mssr gps decode`` holds back waiting for a date (an hour at 1 Hz).
DATE_HOLD = 3600


def run_decode(args: argparse.Namespace) -> int:
    """Decode a capture as it is read (a pipe from a live receiver prints each epoch as it
    completes); print epochs and a summary. Returns 0.

    Raises:
        ConfigurationError: the file does not exist or is a directory. OSError: it cannot
            be read. FrameError: it holds no valid NMEA sentence (the message says what
            was rejected, if anything).
    """
    stdin = args.file == "-"
    where = "standard input" if stdin else repr(args.file)
    if not stdin:
        check_input_file(args.file, "capture")
    # A pipe, FIFO or device is live: print epochs as they complete, hold few for a date.
    # A regular file is a whole capture: every epoch before the first date gets it.
    live = not _regular_file(sys.stdin.buffer if stdin else args.file)
    cap = CaptureDecoder(strict=args.strict, hold=DATE_HOLD if live else None)
    out = sys.stdout
    epochs = fixes = size = 0

    def emit(batch: list[Epoch]) -> None:
        nonlocal epochs, fixes
        for e in batch:
            out.write((json.dumps(e.to_json()) if args.json else _epoch_line(e)) + "\n")
            epochs += 1
            fixes += e.has_fix
        if batch and live:
            out.flush()

    with contextlib.ExitStack() as stack:
        src = sys.stdin.buffer if stdin else stack.enter_context(open(args.file, "rb"))
        # read1: what a pipe holds now (a live receiver's lines arrive a few at a time)
        read = getattr(src, "read1", src.read) if live else src.read
        while True:
            chunk = read(1 << 16 if live else 1 << 20)
            if not chunk:
                break
            size += len(chunk)
            emit(cap.feed(chunk))
        emit(cap.finish())
    st = cap.decoder.stats
    if st.sentences == 0:
        why = _rejected(st, args.strict)
        raise FrameError(f"no valid NMEA sentences in {where} ({size} bytes){why}")
    summary = {
        "epochs": epochs,
        "fixes": fixes,
        "sentences": st.sentences,
        "checksum_failures": st.checksum_failures,
        "malformed": st.malformed + cap.assembler.stats.malformed,
        "bad_fields": cap.assembler.stats.bad_fields,
        "truncated": st.truncated,
        "missing_checksum": st.missing_checksum,
        "bytes_skipped": st.bytes_skipped,
    }
    if args.json:
        out.write(json.dumps({"summary": summary}) + "\n")
    else:
        out.write(" ".join(f"{k}={v}" for k, v in summary.items()) + "\n")
    return 0


def _regular_file(source: Any) -> bool:
    """Whether ``source`` (a path, or an open stream) is a regular file (not a pipe, FIFO or
    device); a stream without a file descriptor counts as a pipe."""
    try:
        mode = os.stat(source).st_mode if isinstance(source, str) else os.fstat(
            source.fileno()).st_mode
    except (OSError, AttributeError, ValueError):
        return False
    return stat.S_ISREG(mode)


def _rejected(st: StreamStats, strict: bool) -> str:
    """What the decoder refused, for the 'no valid sentences' error."""
    checksum = "with a missing or bad checksum (--strict)" if strict else "with a bad checksum"
    parts = [f"{n} {what}" for n, what in (
        (st.checksum_failures, checksum),
        (st.malformed, "malformed"),
        (st.truncated, "cut off"),
    ) if n]
    return f": rejected {', '.join(parts)}" if parts else ""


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
