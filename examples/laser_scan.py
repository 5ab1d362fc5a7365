"""Read one scan from the SICK LMS 2xx and save it.

The driver connects at the power-on 9600 Bd (probing the other rates if the scanner was
left at one), switches the line to 38400 Bd, selects the 180 deg / 0.5 deg variant with
millimetre units, and reads one scan: a LaserScan in REP-103 (0 rad straight ahead,
counter-clockwise) with ranges in metres, NaN for erroneous or dazzled beams and +inf for no
return (REP-117). The scan is written as CSV (angle_rad, range_m, flags) and summarised.

Without ``--port`` a simulated LMS 221 in an 8 m x 6 m room answers on a virtual serial
pair (the pair garbles bytes while the two ends disagree on the baud rate, as a real line
does); ``--port /dev/ttyUSB0`` reads the real scanner. The CSV goes to
demo-output/laser_scan.csv unless --out says otherwise; the path is printed.
"""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path

import numpy as np

from mssr.drivers.sick_lms import Lms2xx
from mssr.sim import SimulatedRobot, World
from mssr.sim.lms import SimulatedLms
from mssr.transport import virtual_serial_pair


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--port", help="serial port of the scanner (default: simulator)")
    parser.add_argument("--baudrate", type=int, default=38400, choices=[9600, 19200, 38400, 500000])
    parser.add_argument("--out", type=Path, default=Path("demo-output") / "laser_scan.csv",
                        help="CSV file to write (default: %(default)s)")
    args = parser.parse_args(argv)

    with contextlib.ExitStack() as stack:
        port, settle = args.port, 0.25  # s to wait after a baud change (the scanner's need)
        if port is None:
            pair = stack.enter_context(virtual_serial_pair(match_speeds=True))
            robot = SimulatedRobot(World.rectangle(8.0, 6.0), pose=(3.0, 2.0, math.radians(30)))
            stack.enter_context(SimulatedLms(pair.a, robot, mount=(0.2, 0.0, 0.0), seed=5,
                                             range_noise=0.01))
            port, settle = pair.b, 0.02
        lms = stack.enter_context(Lms2xx(port, baudrate=args.baudrate, variant=(180, 0.5),
                                         units="mm", stream=False, baud_settle=settle))
        print(f"{lms.device_type()} at {lms.baudrate} Bd, variant {lms.variant}")
        scan = lms.read()

    angles = scan.angles
    table = np.column_stack([angles, scan.ranges, scan.flags if len(scan.flags) else
                             np.zeros(len(scan))])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(args.out, table, delimiter=",", header="angle_rad,range_m,flags",
               fmt=["%.6f", "%.4f", "%d"], comments="")
    finite = np.isfinite(scan.ranges)
    nearest = int(np.nanargmin(np.where(finite, scan.ranges, np.nan)))
    print(f"{len(scan)} beams from {math.degrees(scan.angle_min):.1f} to "
          f"{math.degrees(scan.angle_max):.1f} deg; {int((~finite).sum())} without a range; "
          f"nearest {scan.ranges[nearest]:.3f} m at {math.degrees(angles[nearest]):.1f} deg "
          f"-> {args.out.resolve()}")
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))
