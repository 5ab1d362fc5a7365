"""``mssr lms``: decode SICK LMS 2xx captures and read scans.

* ``mssr lms decode FILE [--json] [--measuring-mode N]``: decode a capture (raw bytes, or
  hex text with any whitespace) and print each telegram; with ``--json`` one JSON object
  per line per telegram and a final summary line (bytes skipped, CRC failures). Ranges
  that are not finite (NaN erroneous, +inf no return) are written as ``null``; the raw
  distance counts are in ``values``. The measuring mode (how many bits a value has) is
  followed from the capture's configuration and status telegrams unless given.
* ``mssr lms scan --port URL`` reads scans from a scanner; ``mssr lms scan --sim`` runs
  the driver against a simulated LMS 221 in a simulated room.
* ``mssr lms sweep (--port URL | --sim) --ply FILE`` records one vertical sweep of the
  pitching 3D scanner (a known triangular sweep profile gives alpha) into a PLY file.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import string
from collections.abc import Iterator
from typing import Any

from mssr._validate import check_choice, check_finite, check_int, check_positive
from mssr.commands._options import (
    add_command,
    add_device_source,
    check_input_file,
    check_output_file,
)
from mssr.drivers.sick_lms import (
    BAUD_CODES,
    MEASURING_MODES,
    Command,
    ConfigReply,
    GenericReply,
    MeasuredValues,
    ModeReply,
    NotAcknowledged,
    Reply,
    StatusReply,
    Telegram,
    TelegramDecoder,
    TypeReply,
    Unit,
    VariantReply,
    check_variant,
    describe,
    expect_reply,
    parse_reply,
)
from mssr.drivers.sick_lms import measuring_mode as find_measuring_mode
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrTimeoutError
from mssr.messages import LaserScan
from mssr.timing import Deadline

__all__ = ["MAX_CAPTURE", "decode_capture", "read_capture", "register", "run"]

_HEX = set(string.hexdigits)


def register(sub: Any) -> None:
    """Add the ``lms`` subcommand group."""
    p = add_command(sub, "lms")
    lsub = p.add_subparsers(dest="lms_command", metavar="ACTION")
    d = lsub.add_parser("decode", help="decode a capture file (raw bytes or hex text)")
    d.add_argument("file", help="capture file")
    d.add_argument("--json", action="store_true", help="one JSON object per line")
    d.add_argument(
        "--measuring-mode",
        default=None,
        metavar="MODE",
        help="measuring mode of the values, one of "
        f"{', '.join(f'0x{m:02X}' for m in MEASURING_MODES)} (decimal or 0x hex; default: "
        "follow the capture, else 0)",
    )
    s = lsub.add_parser("scan", help="read scans from a scanner or the simulator")
    add_device_source(s, port_help="device path or pyserial URL of the scanner",
                      sim_help="use a simulated LMS 221")
    s.add_argument("--baud", type=int, default=38400, help="session rate (default 38400)")
    s.add_argument("--variant", default=None, help="ANGLE:RESOLUTION, e.g. 180:0.5")
    s.add_argument("--units", choices=("cm", "mm"), default=None, help="set the units")
    s.add_argument("--count", type=int, default=1, help="scans to read (default 1)")
    s.add_argument("--json", action="store_true", help="one JSON object per scan")
    s.add_argument("--on-request", action="store_true",
                   help="request each scan instead of streaming")
    w = lsub.add_parser("sweep", help="record one vertical sweep of the pitching 3D scanner")
    add_device_source(w, port_help="device path or pyserial URL of the scanner",
                      sim_help="use a simulated pitching LMS 221")
    w.add_argument("--ply", help="write the point cloud to this PLY file")
    w.add_argument("--record", metavar="FILE.mcap",
                   help="write the sweep as ROS 2 messages in an MCAP file: every scan on "
                   "/scan, the finished cloud on /points (sensor_msgs/PointCloud2)")
    w.add_argument("--baud", type=int, default=38400, help="session rate (default 38400)")
    w.add_argument("--period", type=float, default=2.0,
                   help="period of the triangular pitch sweep, s (default 2)")
    w.add_argument("--sweep-deg", type=float, default=25.0,
                   help="vertical sweep, deg, centred on level (default 25)")
    w.add_argument("--dz", type=float, default=0.0,
                   help="mirror centre above the pitch axis, m (default 0)")
    w.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run, lms_parser=p)


def _measuring_mode_arg(text: str | None) -> int | None:
    """``--measuring-mode``: a mode byte the LMS 2xx has (decimal or 0x hex)."""
    if text is None:
        return None
    valid = ", ".join(f"0x{m:02X}" for m in MEASURING_MODES)
    try:
        value = int(text, 0)
    except ValueError:
        value = -1
    if value not in MEASURING_MODES:
        raise ConfigurationError(
            f"--measuring-mode {text!r} is not a measuring mode of the LMS 2xx; expected one "
            f"of {valid}"
        )
    return value


def run(args: argparse.Namespace) -> int:
    """Dispatch ``mssr lms ACTION``."""
    action = getattr(args, "lms_command", None)
    if action == "decode":
        return _run_decode(args)
    if action == "scan":
        return _run_scan(args)
    if action == "sweep":
        return _run_sweep(args)
    args.lms_parser.print_help()
    return 2


# -- decode ----------------------------------------------------------------------------
#: The largest capture ``mssr lms decode`` reads, bytes (about an hour of 75 Hz scans).
MAX_CAPTURE = 256 << 20


def read_capture(path: str | os.PathLike[str]) -> bytes:
    """The bytes of a capture: hex text (any whitespace or commas between bytes, optional
    ``0x`` prefixes, ``#`` comments to the end of a line) is converted, anything else is
    taken as raw bytes. A hex dump cut inside its last byte loses that half byte.

    Raises:
        ConfigurationError: the file does not exist, is larger than :data:`MAX_CAPTURE`,
            or is a dump of one hex byte a word with a one-digit word before its end.
        DeviceError: the file cannot be read.
    """
    check_input_file(path, "capture")
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_CAPTURE + 1)
    except OSError as exc:
        raise DeviceError(f"cannot read capture {os.fspath(path)!r}: {exc}") from exc
    if len(data) > MAX_CAPTURE:
        raise ConfigurationError(
            f"capture {os.fspath(path)!r} is larger than {MAX_CAPTURE >> 20} MiB (an endless "
            "device?); decode it in parts"
        )
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        return data
    # '#' starts a comment to the end of its line (a dump's own notes)
    words = " ".join(line.split("#", 1)[0] for line in text.splitlines()).replace(",", " ")
    hexwords = [w[2:] if w[:2].lower() == "0x" else w for w in words.split()]
    if not hexwords or not all(w and set(w) <= _HEX for w in hexwords):
        return data
    joined = "".join(hexwords)
    if all(len(w) <= 2 for w in hexwords):  # one byte a word: a 1-digit word is a typo...
        odd = [i for i, w in enumerate(hexwords[:-1]) if len(w) == 1]
        if odd:
            raise ConfigurationError(
                f"capture {os.fspath(path)!r}: hex word {odd[0] + 1} "
                f"({hexwords[odd[0]]!r}) is one digit, not a byte"
            )
    if len(joined) % 2:  # ...but a dump cut inside its last byte loses that half byte
        joined = joined[:-1]
    return bytes.fromhex(joined)


def _finite(values: Any, decimals: int | None = None) -> list[float | None]:
    """Ranges as JSON numbers (None for NaN/inf), rounded to ``decimals`` places of a metre
    (the device's resolution) when given, so float32 storage noise does not show."""
    if decimals is None:
        return [float(v) if math.isfinite(v) else None for v in values.tolist()]
    return [round(float(v), decimals) if math.isfinite(v) else None for v in values.tolist()]


def _describe_reply(reply: Reply) -> dict[str, Any]:
    if isinstance(reply, MeasuredValues):
        return {
            "type": "measured_values",
            "count": reply.count,
            "unit": reply.unit.name.lower(),
            "measuring_mode": reply.mode.code,
            "status": reply.status,
            "ranges": _finite(reply.ranges, reply.unit.decimals),
            "flags": reply.flags.tolist(),
            "values": reply.values.tolist(),
        }
    if isinstance(reply, ModeReply):
        return {"type": "mode_reply", "accepted": reply.accepted, "code": reply.code,
                "status": reply.status}
    if isinstance(reply, VariantReply):
        return {"type": "variant_reply", "accepted": reply.accepted,
                "angle_deg": reply.angle_deg, "resolution_deg": reply.resolution_deg,
                "status": reply.status}
    if isinstance(reply, ConfigReply):
        out: dict[str, Any] = {"type": "config" if reply.code is None else "configure_reply",
                               "status": reply.status}
        if reply.code is not None:
            out["accepted"] = reply.accepted
            out["code"] = reply.code
        if reply.config is not None:
            out.update(units=reply.config.units, measuring_mode=reply.config.measuring_mode,
                       blanking=reply.config.blanking)
        return out
    if isinstance(reply, StatusReply):
        return {"type": "status", "software_version": reply.software_version,
                "operating_mode": reply.operating_mode, "error": reply.error,
                "measuring_mode": reply.measuring_mode, "angle_deg": reply.angle_deg,
                "resolution_cdeg": reply.resolution_cdeg, "units": reply.units,
                "status": reply.status}
    if isinstance(reply, TypeReply):
        return {"type": "type", "type_string": reply.type_string, "status": reply.status}
    if isinstance(reply, NotAcknowledged):
        return {"type": "not_acknowledged", "code": reply.code, "status": reply.status}
    reply = expect_reply(reply, GenericReply)
    return {"type": "other", "data": reply.data.hex(), "status": reply.status}


def decode_capture(
    data: bytes, measuring_mode: int | None = None, chunk: int = 4096
) -> Iterator[dict[str, Any]]:
    """Decode a capture: one dict per telegram, then a summary dict (``"summary": True``).

    The measuring mode follows the capture's 0xF4/0xF7/0xB1 replies and 0x77 requests
    unless ``measuring_mode`` is given.
    """
    if measuring_mode is not None:
        find_measuring_mode(measuring_mode)
    mode = 0 if measuring_mode is None else measuring_mode
    dec = TelegramDecoder()
    malformed = 0
    index = 0

    def one(tg: Telegram) -> dict[str, Any]:
        nonlocal mode, malformed
        base: dict[str, Any] = {
            "index": index,
            "direction": "reply" if tg.is_reply else "request",
            "address": tg.address,
            "command": f"0x{tg.command:02X}",
            "description": describe(tg),
        }
        if not tg.is_reply:
            base["type"] = "request"
            base["data"] = tg.data.hex()
            if (measuring_mode is None and tg.command == Command.CONFIGURE
                    and len(tg.data) > 5 and tg.data[5] in MEASURING_MODES):
                mode = tg.data[5]
            return base
        try:
            reply = parse_reply(tg, mode)
        except FrameError as exc:
            malformed += 1
            base.update(type="malformed", error=str(exc), data=tg.data.hex())
            return base
        if measuring_mode is None:
            learned = None
            if isinstance(reply, ConfigReply) and reply.config is not None and reply.accepted:
                learned = reply.config.measuring_mode
            elif isinstance(reply, StatusReply):
                learned = reply.measuring_mode
            if learned in MEASURING_MODES:
                mode = int(learned)
        base.update(_describe_reply(reply))
        return base

    for start in range(0, len(data), chunk):
        for tg in dec.feed(data[start : start + chunk]):
            yield one(tg)
            index += 1
    for tg in dec.settle():  # the capture ended: nothing more will complete
        yield one(tg)
        index += 1
    trailing = dec.pending
    dec.reset()
    st = dec.stats
    yield {
        "summary": True,
        "telegrams": st.messages,
        "bytes": len(data),
        "bytes_skipped": st.bytes_skipped,
        "crc_failures": st.crc_failures,
        "acks": st.acks,
        "naks": st.naks,
        "malformed": malformed,
        "trailing_bytes": trailing,
    }


def _text_line(item: dict[str, Any]) -> str:
    if item.get("summary"):
        return (
            f"summary: {item['telegrams']} telegrams in {item['bytes']} bytes; "
            f"{item['bytes_skipped']} bytes skipped, {item['crc_failures']} CRC failures, "
            f"{item['acks']} ACK, {item['naks']} NAK, {item['malformed']} malformed"
        )
    head = f"#{item['index']} {item['description']}"
    kind = item["type"]
    if kind == "measured_values":
        finite = [r for r in item["ranges"] if r is not None]
        span = f"{min(finite):.3f}..{max(finite):.3f} m" if finite else "no valid range"
        flagged = sum(1 for f in item["flags"] if f)
        return (
            f"{head}: {item['count']} values in {item['unit']}, {span}, "
            f"{item['count'] - len(finite)} not finite, {flagged} flagged, "
            f"status 0x{item['status']:02X}"
        )
    skip = {"index", "description", "type", "direction", "address", "command"}
    rest = ", ".join(f"{k}={v}" for k, v in item.items() if k not in skip)
    return f"{head} [{kind}] {rest}"


def _run_decode(args: argparse.Namespace) -> int:
    mode = _measuring_mode_arg(args.measuring_mode)
    data = read_capture(args.file)
    for item in decode_capture(data, mode):
        if item.get("summary") and not item["telegrams"]:
            raise FrameError(
                f"no telegrams found in {args.file!r} ({item['bytes']} bytes)"
            )
        if args.json:
            print(json.dumps(item, allow_nan=False))
        else:
            print(_text_line(item))
    return 0


# -- scan ------------------------------------------------------------------------------
def _scan_dict(i: int, scan: LaserScan, unit: Unit) -> dict[str, Any]:
    return {
        "index": i,
        "stamp_ns": scan.header.stamp_ns,
        "frame_id": scan.header.frame_id,
        "angle_min": scan.angle_min,
        "angle_max": scan.angle_max,
        "angle_increment": scan.angle_increment,
        "scan_time": scan.scan_time,
        "range_max": scan.range_max,
        "ranges": _finite(scan.ranges, unit.decimals),
        "flags": scan.flags.tolist(),
    }


def _scan_text(i: int, scan: LaserScan) -> str:
    r = scan.ranges
    finite = [(float(v), k) for k, v in enumerate(r.tolist()) if math.isfinite(v)]
    if finite:
        near, k = min(finite)
        nearest = f"nearest {near:.3f} m at {math.degrees(scan.angles[k]):+.1f} deg"
    else:
        nearest = "no valid range"
    return (
        f"scan {i}: {len(scan)} beams {math.degrees(scan.angle_min):+.1f}.."
        f"{math.degrees(scan.angle_max):+.1f} deg, {nearest}, {len(finite)} finite"
    )


def _parse_variant(text: str | None) -> tuple[int, float] | None:
    if text is None:
        return None
    try:
        a, r = text.replace(",", ":").split(":")
        variant = int(a), float(r)
    except ValueError:
        raise ConfigurationError(f"--variant must be ANGLE:RESOLUTION, got {text!r}") from None
    try:
        check_variant(*variant)
    except ConfigurationError as exc:
        raise ConfigurationError(f"--variant {text!r}: {exc}") from None
    return variant


def _check_baud(baud: int) -> int:
    return check_choice(baud, "--baud", tuple(BAUD_CODES))


def _run_scan(args: argparse.Namespace) -> int:
    from mssr.drivers.sick_lms.driver import Lms2xx

    variant = _parse_variant(args.variant)
    _check_baud(args.baud)
    check_int(args.count, "--count", min=1)
    with contextlib.ExitStack() as stack:
        port = args.port
        settle = 0.25
        if args.sim:
            from mssr.sim.lms import SimulatedLms
            from mssr.sim.robot import SimulatedRobot
            from mssr.sim.world import World
            from mssr.transport import virtual_serial_pair

            pair = stack.enter_context(virtual_serial_pair(match_speeds=True))
            world = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))
            robot = SimulatedRobot(world, pose=(3.0, 2.5, 0.3))
            stack.enter_context(SimulatedLms(pair.a, robot, mount=(0.2, 0.0, 0.0)))
            port = pair.b
            settle = 0.05
        lms = stack.enter_context(
            Lms2xx(port, baudrate=args.baud, variant=variant, units=args.units,
                   stream=not args.on_request, baud_settle=settle)
        )
        for i in range(args.count):
            scan = lms.read()
            if args.json:
                print(json.dumps(_scan_dict(i, scan, lms.units), allow_nan=False), flush=True)
            else:
                print(_scan_text(i, scan), flush=True)
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    import time

    from mssr.drivers.sick_lms.cloud import write_ply
    from mssr.drivers.sick_lms.driver import Lms2xx
    from mssr.drivers.sick_lms.pitching import MountGeometry, SweepAccumulator, SweepProfile

    if not (0.0 < args.sweep_deg < 180.0):
        raise ConfigurationError(f"--sweep-deg must be in (0, 180), got {args.sweep_deg!r}")
    _check_baud(args.baud)
    check_positive(args.period, "--period")
    check_finite(args.dz, "--dz")
    if args.ply is None and args.record is None:
        raise ConfigurationError("mssr lms sweep needs --ply FILE.ply and/or --record FILE.mcap")
    if args.ply is not None:
        check_output_file(args.ply, "--ply")
    if args.record is not None:
        from mssr.commands._recording import check_record_path

        check_record_path(args.record)
    half = math.radians(args.sweep_deg) / 2.0
    # The mount is assumed to start at the bottom of its sweep when the command starts
    # (for hardware: start the external drive together with this command).
    profile = SweepProfile(alpha_min=-half, alpha_max=half, period=args.period,
                           t0_ns=time.monotonic_ns())
    acc = SweepAccumulator(profile, geometry=MountGeometry(dz=args.dz),
                           sweep=2.0 * half)
    with contextlib.ExitStack() as stack:
        port = args.port
        settle = 0.25
        if args.sim:
            from mssr.sim.lms import SimulatedLms
            from mssr.sim.robot import SimulatedRobot
            from mssr.sim.world import World
            from mssr.transport import virtual_serial_pair

            pair = stack.enter_context(virtual_serial_pair())
            world = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))
            robot = SimulatedRobot(world, pose=(3.0, 2.5, 0.3))
            stack.enter_context(SimulatedLms(pair.a, robot, pitch=profile, height=0.5))
            port = pair.b
            settle = 0.05
        lms = stack.enter_context(
            Lms2xx(port, baudrate=args.baud, variant=(180, 1.0), stream=True,
                   baud_settle=settle)
        )
        deadline = Deadline(2.0 * args.period + 5.0)
        scans: list[LaserScan] = []
        while not acc.complete:
            if deadline.expired():
                raise MssrTimeoutError(
                    f"the sweep did not cover {args.sweep_deg} deg within "
                    f"{2.0 * args.period + 5.0:g} s"
                )
            scan = lms.read()
            acc.add(scan)
            scans.append(scan)
    cloud = acc.cloud()
    n = cloud.points.shape[0]
    if args.ply is not None:
        n = write_ply(args.ply, cloud)
    if args.record is not None:
        from mssr.record.writer import Recorder

        with Recorder(args.record, overwrite=True) as rec:
            for scan in scans:
                rec.scan(scan)
            rec.points(cloud)
    outputs = [str(o) for o in (args.ply, args.record) if o is not None]
    summary = {"scans": len(acc), "points": n, "span_deg": math.degrees(acc.span),
               "ply": args.ply, "record": args.record}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{len(acc)} scans over {summary['span_deg']:.1f} deg: {n} points -> "
              + ", ".join(outputs))
    return 0

