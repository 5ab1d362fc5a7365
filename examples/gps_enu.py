"""A GPS track in a local east-north (ENU) frame, ready for the EKF's position update.

Fixes come from an NMEA 0183 capture file, a live receiver (``--port``), or, with neither,
the simulated GPS on a virtual serial pair while a simulated robot drives a 10 m circle.
Each fix is converted to (east, north) metres about the first fix (the datum) with its
2x2 covariance from HDOP and the receiver's error model: exactly the ``(z, R)`` that
``DiffDriveEKF.update_position`` takes. Epochs without a valid fix are counted and skipped.

    python examples/gps_enu.py                    # simulation
    python examples/gps_enu.py tests/fixtures/gpsd/GPSmap-76S.log --out track.csv
    python examples/gps_enu.py --port /dev/ttyUSB0 --duration 60

The track is written as CSV to demo-output/gps_enu.csv unless --out says otherwise; the
path is printed.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator
from pathlib import Path

from mssr.commands.gps import decode_capture
from mssr.drivers.gps import GpsReceiver
from mssr.errors import MssrTimeoutError
from mssr.fusion.geodesy import GpsPositionConverter
from mssr.messages import NavSatFix
from mssr.sim import SimulatedRobot, World
from mssr.sim.gps import SimulatedGps
from mssr.transport import virtual_serial_pair


def fixes_from_file(path: Path) -> Iterator[NavSatFix]:
    """Every epoch of an NMEA capture, as NavSatFix messages stamped with the receiver's
    UTC time (POSIX ns; time of day alone when the capture carries no date)."""
    epochs, s, _ = decode_capture(path.read_bytes())
    for epoch in epochs:
        utc = epoch.timestamp
        if utc is not None:
            stamp: int | None = round(utc.timestamp() * 1e9)
        else:
            stamp = None if epoch.time is None else round(epoch.time * 1e9)
        yield epoch.to_navsatfix(stamp_ns=stamp)
    print(f"{path.name}: {s.sentences} sentences, {s.checksum_failures} checksum failures, "
          f"{s.bytes_skipped} bytes skipped", file=sys.stderr)


def fixes_from_receiver(port: str, baudrate: int, duration: float) -> Iterator[NavSatFix]:
    """Fixes from a receiver for ``duration`` s (wall clock)."""
    with GpsReceiver(port, baudrate=baudrate) as gps:
        for _ in range(max(1, round(duration))):  # about one epoch per second
            try:
                yield gps.read()
            except MssrTimeoutError as exc:
                print(f"no fix: {exc}", file=sys.stderr)


def fixes_from_simulation(duration: float) -> Iterator[NavSatFix]:
    """A simulated receiver (1 Hz) on a robot driving a circle of radius ~10 m."""
    robot = SimulatedRobot(World.rectangle(40.0, 40.0), pose=(20.0, 10.0, 0.0))
    robot.set_wheel_rates(6.0, 5.82)  # 0.3 / 0.291 m/s over a 0.6 m wheelbase
    with virtual_serial_pair() as pair, \
            SimulatedGps(pair.a, robot, clock_driven=True, seed=4) as sim, \
            GpsReceiver(pair.b) as gps:
        for second in range(1, max(2, round(duration)) + 1):
            for _ in range(10):
                robot.advance(0.1)
            sim.advance(float(second) - sim.now)
            yield gps.read()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("capture", nargs="?", type=Path, help="an NMEA capture file")
    parser.add_argument("--port", help="serial port of a live receiver")
    parser.add_argument("--baudrate", type=int, default=4800)
    parser.add_argument("--duration", type=float, default=30.0, help="s, live or simulated")
    parser.add_argument("--out", type=Path, default=Path("demo-output") / "gps_enu.csv",
                        help="CSV file to write the track to (default: %(default)s)")
    args = parser.parse_args(argv)

    if args.capture is not None:
        fixes = fixes_from_file(args.capture)
    elif args.port is not None:
        fixes = fixes_from_receiver(args.port, args.baudrate, args.duration)
    else:
        fixes = fixes_from_simulation(args.duration)

    to_enu = GpsPositionConverter()  # datum: the first valid fix
    rows = []
    skipped = 0
    for fix in fixes:
        if not fix.has_fix:
            skipped += 1
            continue
        z, R = to_enu(fix)
        rows.append((fix.header.stamp_ns * 1e-9, z[0], z[1],
                     math.sqrt(R[0, 0]), math.sqrt(R[1, 1])))
    if not rows:
        print(f"no valid fix ({skipped} epochs without one)")
        return 1
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w") as out:
        out.write("stamp_s,east_m,north_m,sigma_east_m,sigma_north_m\n")
        for row in rows:
            out.write(",".join(f"{v:.3f}" for v in row) + "\n")
    east = [r[1] for r in rows]
    north = [r[2] for r in rows]
    assert to_enu.plane is not None
    print(f"{len(rows)} fixes ({skipped} epochs without a fix); datum "
          f"{to_enu.plane.lat0:.6f}, {to_enu.plane.lon0:.6f}; track spans "
          f"{max(east) - min(east):.1f} m east x {max(north) - min(north):.1f} m north")
    print(f"wrote {args.out.resolve()}")
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))
