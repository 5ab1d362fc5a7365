"""A 3D sweep with the pitching laser, saved as a PLY point cloud.

The paper's 3D scanner pitches the SICK LMS 221 through 25 deg while it scans 180 deg
horizontally. Each scan's beams (beta, R) are combined with the mount's pitch alpha at that
scan's time and the mount geometry (offset of the pitch axis from the mirror centre) into
x, y, z points (numba kernels); one full vertical sweep is written as binary little-endian
PLY that any point-cloud viewer (MeshLab, CloudCompare, Open3D) opens.

The pitch comes from a known triangular sweep profile (``--period`` s per sweep) that starts
at the bottom of its travel when the script starts. Without ``--port`` a simulated pitching
LMS 221 in an 8 m x 6 m room with four poles answers on a virtual serial pair. The cloud
goes to demo-output/sweep.ply unless --out says otherwise; the path is printed.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time
from pathlib import Path

import numpy as np

from mssr.drivers.sick_lms import (
    Lms2xx,
    MountGeometry,
    SweepAccumulator,
    SweepProfile,
    write_ply,
)
from mssr.errors import MssrTimeoutError
from mssr.sim import SimulatedRobot, World
from mssr.sim.lms import SimulatedLms
from mssr.timing import Deadline
from mssr.transport import virtual_serial_pair

SWEEP = math.radians(25.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--port", help="serial port of the scanner (default: simulator)")
    parser.add_argument("--period", type=float, default=1.0, help="s per vertical sweep")
    parser.add_argument("--dz", type=float, default=0.0,
                        help="height of the mirror centre above the pitch axis, m")
    parser.add_argument("--out", type=Path, default=Path("demo-output") / "sweep.ply",
                        help="PLY file to write (default: %(default)s)")
    args = parser.parse_args(argv)

    profile = SweepProfile(alpha_min=-SWEEP / 2, alpha_max=SWEEP / 2, period=args.period,
                           t0_ns=time.monotonic_ns())
    sweep = SweepAccumulator(profile, geometry=MountGeometry(dz=args.dz), sweep=SWEEP)
    with contextlib.ExitStack() as stack:
        port, settle = args.port, 0.25
        if port is None:
            pair = stack.enter_context(virtual_serial_pair())
            room = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))
            robot = SimulatedRobot(room, pose=(3.0, 2.5, 0.3))
            stack.enter_context(SimulatedLms(pair.a, robot, pitch=profile, height=0.5))
            port, settle = pair.b, 0.02
        lms = stack.enter_context(Lms2xx(port, baudrate=38400, variant=(180, 1.0),
                                         stream=True, baud_settle=settle))
        deadline = Deadline(2 * args.period + 5.0)
        while not sweep.complete:
            if deadline.expired():
                raise MssrTimeoutError(f"no complete sweep within {2 * args.period + 5.0} s")
            sweep.add(lms.read())

    cloud = sweep.cloud()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    n = write_ply(args.out, cloud)
    z = cloud.points[:, 2]
    print(f"{len(sweep)} scans over {math.degrees(sweep.span):.1f} deg -> {n} points "
          f"(z from {float(np.min(z)):.2f} to {float(np.max(z)):.2f} m) -> {args.out.resolve()}")
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))
