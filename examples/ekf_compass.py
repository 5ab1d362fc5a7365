"""The paper's EKF: wheel odometry corrected by the CMPS03 compass.

Each 100 ms step: the wheel increments from the MSSR motor controllers drive the EKF's
prediction (equations 7-8, input noise Q from equation 12 with delta = 0.01), and the CMPS03
heading (REP-103 yaw) corrects it (equations 9-11) with the adaptive r33 of equation 13: the
running mean of the squared compass-minus-odometry heading difference.

Without ``--port`` the script runs the simulated MSSR board on a virtual serial pair and a
simulated CMPS03 on a register-file I2C bus, and compares both estimates with ground truth.
On the robot: ``--port /dev/ttyUSB0 --i2c 1`` (the compass on /dev/i2c-1).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time

import numpy as np

from mssr.drivers.board import MssrBoard
from mssr.drivers.cmps03 import Cmps03
from mssr.drivers.i2c import I2cBusBase, LinuxI2cBus, RegisterFileBus
from mssr.fusion import AdaptiveR33, DiffDriveEKF
from mssr.kinematics import integrate_odometry, wrap_angle
from mssr.sim import SimulatedRobot, World
from mssr.sim.board import SimulatedBoard
from mssr.sim.cmps03 import SimulatedCmps03
from mssr.transport import virtual_serial_pair

DT = 0.1  # s
POSE0 = (2.0, 2.0, 0.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--port", help="serial port of the RS-485 line (default: simulator)")
    parser.add_argument("--i2c", type=int, help="Linux I2C bus number of the CMPS03")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds to drive")
    args = parser.parse_args(argv)

    with contextlib.ExitStack() as stack:
        sim = None
        port = args.port
        bus: I2cBusBase
        if port is None:
            pair = stack.enter_context(virtual_serial_pair())
            robot = SimulatedRobot(World.rectangle(10.0, 10.0), pose=POSE0,
                                   radius_scale=(1.0, 0.99), slip_std=0.02, seed=2)
            sim = stack.enter_context(SimulatedBoard(pair.a, robot, seed=2))
            bus = RegisterFileBus({0x60: SimulatedCmps03(robot, noise_std_deg=0.5, seed=2)})
            port = pair.b
        else:
            bus = LinuxI2cBus(1 if args.i2c is None else args.i2c)
        stack.enter_context(bus)
        board = stack.enter_context(MssrBoard(port))
        compass = stack.enter_context(Cmps03(bus, variance=math.radians(3.0) ** 2))

        ekf = DiffDriveEKF(wheelbase=0.6, delta=0.01, x0=np.array(POSE0))
        r33 = AdaptiveR33(window=20, floor=math.radians(0.1) ** 2)
        prev = board.read().ticks
        d_right, d_left, ekf_poses, truth = [], [], [], []
        odo = np.array(POSE0)
        for k in range(round(args.duration / DT)):
            # a slow left curve with a straight every few seconds
            board.drive.set_wheel_speeds(0.3, 0.3 if (k // 50) % 2 else 0.2)
            if sim is not None:
                sim.advance(DT)
                truth.append(sim.robot.pose)
            else:
                time.sleep(DT)
            ticks = board.read().ticks
            dr, dl = board.encoders.increments(prev, ticks)
            prev = ticks
            d_right.append(dr)
            d_left.append(dl)
            odo = integrate_odometry(odo, np.array([dr]), np.array([dl]))[-1]
            ekf.predict(d_right=dr, d_left=dl)
            heading = compass.read()
            variance = r33.update(heading.yaw, float(odo[2]))
            ekf.update_heading(heading.yaw, max(variance, heading.variance))
            ekf_poses.append(ekf.x)
        board.drive.stop()

        odometry = integrate_odometry(np.array(POSE0), np.array(d_right), np.array(d_left))
        est = np.array(ekf_poses)
        print(f"EKF pose: x={est[-1, 0]:.3f} m  y={est[-1, 1]:.3f} m  "
              f"theta={math.degrees(est[-1, 2]):.1f} deg")
        if truth:
            t = np.array(truth)
            for name, poses in (("odometry", odometry), ("EKF + compass", est)):
                pos = np.hypot(*(poses[:, :2] - t[:, :2]).T)
                head = np.abs([wrap_angle(a) for a in poses[:, 2] - t[:, 2]])
                print(f"{name:>14}: final position error {pos[-1]:.3f} m, "
                      f"heading RMSE {math.degrees(float(np.sqrt(np.mean(head**2)))):.2f} deg")
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))
