"""Sonar obstacle stop: drive forward and stop before the wall the front sonars see.

The MSSR sensor board fires its eight SRF05 sonars in pairs, 50 ms apart (a full sweep every
200 ms), and publishes the ranges over MODBUS. This script drives the robot forward at
0.3 m/s, slows down in proportion to the nearest front range below 1.5 m, and stops when it
falls below ``--stop-distance`` (0.5 m by default). Readings outside the SRF05's 0.04-4 m are
flagged invalid and ignored (+inf means no echo: nothing within range).

Without ``--port`` it runs against the simulated board in a 6 m x 4 m room, starting 4 m
from the east wall; ``--port /dev/ttyUSB0`` runs it on the robot.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time

from mssr.drivers.board import SONAR_MOUNTS, MssrBoard, SonarSweep
from mssr.sim import SimulatedRobot, World
from mssr.sim.board import SimulatedBoard
from mssr.transport import virtual_serial_pair

DT = 0.1  # s
CRUISE = 0.3  # m/s
FRONT = ("sonar_front_left", "sonar_front_right")


def front_range(sweep: SonarSweep) -> float:
    """The nearest valid front range, m (+inf when nothing is seen)."""
    ranges = [r.range for r in sweep.ranges if r.header.frame_id in FRONT and r.valid]
    return min(ranges, default=math.inf)


def speed_for(distance: float, stop_distance: float) -> float:
    """Forward speed for an obstacle at ``distance`` m: slow down below 1.5 m, stop at the limit."""
    if distance <= stop_distance:
        return 0.0
    slow = 1.5
    if distance >= slow:
        return CRUISE
    return max(0.05, CRUISE * (distance - stop_distance) / (slow - stop_distance))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--port", help="serial port of the RS-485 line (default: simulator)")
    parser.add_argument("--stop-distance", type=float, default=0.5, help="m")
    parser.add_argument("--duration", type=float, default=30.0, help="give up after, s")
    args = parser.parse_args(argv)

    with contextlib.ExitStack() as stack:
        sim = None
        port = args.port
        if port is None:
            pair = stack.enter_context(virtual_serial_pair())
            robot = SimulatedRobot(World.rectangle(6.0, 4.0), pose=(2.0, 2.0, 0.0), seed=3)
            sim = stack.enter_context(SimulatedBoard(pair.a, robot, seed=3))
            port = pair.b
        board = stack.enter_context(MssrBoard(port))

        distance = math.inf
        stopped = False
        for k in range(round(args.duration / DT)):
            sweep = board.read().sonar
            if not sweep.stale:
                distance = front_range(sweep)
            v = speed_for(distance, args.stop_distance)
            board.drive.set_twist(v, 0.0)
            if v == 0.0:
                stopped = True
                print(f"t={k * DT:4.1f} s: obstacle at {distance:.2f} m, stopped")
                break
            if sim is not None:
                sim.advance(DT)
            else:
                time.sleep(DT)
        board.drive.stop()
        if not stopped:
            print(f"no obstacle within {args.stop_distance} m after {args.duration} s")
        if sim is not None:
            gap = 6.0 - sim.robot.pose[0] - SONAR_MOUNTS[0].x
            print(f"true distance from the front sonars to the wall: {gap:.2f} m")
    return 0 if stopped else 1


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))
