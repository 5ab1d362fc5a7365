"""Odometry only: drive the robot and dead-reckon its pose from the wheel encoders.

The robot drives a square with rounded corners at the paper's speeds (0.3 m/s straight, the
inner wheel at 0.05 m/s in turns). Encoder counts come from the MSSR motor controllers over
MODBUS RTU; each 100 ms step's wheel increments (metres, counter wrap handled) go through the
odometry integrator, equations (3)-(5) of the paper.

Without ``--port`` the script starts the simulated MSSR board on a virtual serial pair and
prints the dead-reckoning error against the simulator's ground truth. With
``--port /dev/ttyUSB0`` the same code drives the real robot (keep it on blocks first!).

    python examples/odometry.py                   # simulation
    python examples/odometry.py --port /dev/ttyUSB0
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time

import numpy as np

from mssr.drivers.board import MssrBoard
from mssr.kinematics import integrate_odometry
from mssr.sim import SimulatedRobot, World
from mssr.sim.board import SimulatedBoard
from mssr.transport import virtual_serial_pair

DT = 0.1  # s, the paper's sampling period
STRAIGHT = (0.3, 0.3)  # (right, left) wheel speeds, m/s
TURN_LEFT = (0.3, 0.05)


def schedule(duration: float) -> list[tuple[float, float]]:
    """Wheel speed commands, one per step: 4 s straight, then a quarter turn, repeated."""
    quarter_turn = (math.pi / 2) / ((TURN_LEFT[0] - TURN_LEFT[1]) / 0.6)  # s
    pattern = [STRAIGHT] * 40 + [TURN_LEFT] * round(quarter_turn / DT)
    steps = round(duration / DT)
    return [pattern[i % len(pattern)] for i in range(steps)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--port", help="serial port of the RS-485 line (default: simulator)")
    parser.add_argument("--duration", type=float, default=40.0, help="seconds to drive")
    args = parser.parse_args(argv)

    with contextlib.ExitStack() as stack:
        sim = None
        port = args.port
        if port is None:
            pair = stack.enter_context(virtual_serial_pair())
            robot = SimulatedRobot(World.rectangle(10.0, 10.0), pose=(2.0, 2.0, 0.0),
                                   radius_scale=(1.0, 0.995), slip_std=0.01, seed=1)
            sim = stack.enter_context(SimulatedBoard(pair.a, robot, seed=1))
            port = pair.b
        board = stack.enter_context(MssrBoard(port))

        prev = board.read().ticks
        d_right, d_left, truth = [], [], []
        for v_right, v_left in schedule(args.duration):
            board.drive.set_wheel_speeds(v_right, v_left)
            if sim is not None:
                sim.advance(DT)          # simulated time: as fast as the link allows
                truth.append(sim.robot.pose)  # ground truth, simulation only
            else:
                time.sleep(DT)        # real time on the real robot
            ticks = board.read().ticks
            dr, dl = board.encoders.increments(prev, ticks)
            prev = ticks
            d_right.append(dr)
            d_left.append(dl)
        board.drive.stop()

        pose0 = np.array([2.0, 2.0, 0.0]) if sim is not None else np.zeros(3)
        poses = integrate_odometry(pose0, np.array(d_right), np.array(d_left), wheelbase=0.6)
        x, y, th = poses[-1]
        print(f"steps: {len(poses)}  odometry pose: x={x:.3f} m  y={y:.3f} m  "
              f"theta={math.degrees(th):.1f} deg")
        if truth:
            err = np.hypot(*(poses[:, :2] - np.array(truth)[:, :2]).T)
            print(f"position error vs ground truth: final {err[-1]:.3f} m, max {err.max():.3f} m")
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))
