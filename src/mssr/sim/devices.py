"""The experiment's measurements through the real drivers, from device simulators.

:class:`DeviceSource` is a :class:`~mssr.sim.experiment.MeasurementSource` that builds the
whole MSSR sensor stack in simulation, each device on its own virtual serial pair
(:func:`mssr.transport.virtual_serial_pair`) and each read by its unmodified driver:

* the MSSR boards (:class:`~mssr.sim.board.SimulatedBoard`, MODBUS RTU): the motor
  controllers' PID loops turn the wheels of the :class:`~mssr.sim.robot.SimulatedRobot`
  (speeds within +-5 %), their 32-bit encoder counters, the eight SRF05 sonars and the CMPS03
  bearing the sensor board relays; read with :class:`~mssr.drivers.board.MssrBoard`
  (:class:`~mssr.drivers.board.DifferentialDrive` takes the wheel speed commands);
* the SICK LMS 221 (:class:`~mssr.sim.lms.SimulatedLms`, LMS 2xx telegrams), one
  180 deg / 1 deg scan on request every ``laser_every`` steps, read with
  :class:`~mssr.drivers.sick_lms.Lms2xx`;
* the GPS (:class:`~mssr.sim.gps.SimulatedGps`, NMEA 0183 at 1 Hz), read with
  :class:`~mssr.drivers.gps.GpsReceiver` and converted to the world (local ENU) frame;
* the CMPS03 compass (:class:`~mssr.sim.cmps03.SimulatedCmps03`) on the register-file I2C
  bus (:class:`~mssr.drivers.i2c.RegisterFileBus`), read with
  :class:`~mssr.drivers.cmps03.Cmps03` (or, with ``compass="board"``, the bearing the
  sensor board relays).

Everything runs in simulated time: each :meth:`DeviceSource.step` writes the command,
advances the board simulator (and so the robot) by ``dt``, then polls the devices, so a run
is as deterministic as the in-process one and faster than real time.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, Self

import numpy as np
import numpy.typing as npt

from mssr.drivers.board import MssrBoard
from mssr.drivers.cmps03 import CMPS03_ADDRESS, Cmps03
from mssr.drivers.gps import GpsReceiver
from mssr.drivers.i2c import RegisterFileBus
from mssr.drivers.sick_lms import Lms2xx
from mssr.errors import ConfigurationError, MssrError, MssrTimeoutError
from mssr.messages import NavSatStatus
from mssr.sim.board import SimulatedBoard
from mssr.sim.cmps03 import SimulatedCmps03
from mssr.sim.experiment import ExperimentConfig, Reading, SourceFactory
from mssr.sim.gps import SimulatedGps
from mssr.sim.lms import SimulatedLms
from mssr.sim.robot import SimClock, SimulatedRobot
from mssr.sim.world import World
from mssr.transport import virtual_serial_pair

__all__ = ["GPS_DATUM", "DeviceSource", "device_source_factory"]

FloatArray = npt.NDArray[np.float64]

#: (lat deg, lon deg, h m) of the world frame's origin for the simulated GPS.
GPS_DATUM = (48.1371, 11.5754, 520.0)


class DeviceSource:
    """Sensors read through the real drivers from simulators on virtual serial pairs.

    Args:
        config: the experiment settings (robot, seed, compass noise, laser period).
        pose0: the robot's start pose, m and rad.
        world: the room.
        laser: start the LMS simulator and driver.
        gps: start the GPS simulator and driver.
        gps_noise_std: the simulated receiver's horizontal error, m (1 sigma).
        compass: ``"cmps03"``: the CMPS03 driver on the I2C register-file bus;
            ``"board"``: the bearing relayed by the sensor board over MODBUS.
        command_deadband: a wheel speed command within this of the last one sent is not
            re-sent, m/s (spares the RS-485 line: each command is two transactions) ...
        refresh_steps: ... except at least every this many steps, to feed the boards'
            command watchdog (0.5 s; 3 steps of 100 ms).
        encoder_start: initial (right, left) 32-bit counter values of the simulated board
            (start near 2**32 to drive the counters through their wrap).

    Raises:
        DeviceError / MssrTimeoutError: a driver could not connect to its simulator
        (everything opened so far is closed).
    """

    name = "devices"
    encoder_bits = 32

    def __init__(
        self,
        config: ExperimentConfig,
        pose0: tuple[float, float, float],
        world: World,
        *,
        laser: bool = True,
        gps: bool = True,
        gps_noise_std: float = 1.5,
        compass: str = "cmps03",
        command_deadband: float = 0.002,
        refresh_steps: int = 3,
        encoder_start: tuple[int, int] = (0, 0),
    ) -> None:
        if not (command_deadband >= 0 and math.isfinite(command_deadband)):
            raise ConfigurationError(
                f"command_deadband must be >= 0 m/s, got {command_deadband!r}"
            )
        if type(refresh_steps) is not int or refresh_steps < 1:
            raise ConfigurationError(f"refresh_steps must be an int >= 1, got {refresh_steps!r}")
        if compass not in ("cmps03", "board"):
            raise ConfigurationError(f"compass must be 'cmps03' or 'board', got {compass!r}")
        self.compass = compass
        self.command_deadband = float(command_deadband)
        self.refresh_steps = refresh_steps
        self._sent: tuple[float, float] | None = None
        self._since_sent = 0
        self.config = config
        self.world = world
        self.robot = SimulatedRobot(
            world,
            pose=pose0,
            wheel_radius=config.wheel_radius,
            wheelbase=config.wheelbase,
            radius_scale=config.radius_scale,
            slip_std=config.slip_std,
            seed=config.seed,
        )
        self.t = 0.0
        self._step = 0
        self.clock = SimClock(config.dt, realtime_factor=config.realtime_factor)
        self.laser_angles: FloatArray | None = None
        self.lms: Lms2xx | None = None
        self.gps: GpsReceiver | None = None
        self.gps_sim: SimulatedGps | None = None
        self.cmps03: Cmps03 | None = None
        self.stats: dict[str, int] = {
            "laser_scans": 0,
            "gps_fixes": 0,
            "compass_missing": 0,
            "commands_sent": 0,
        }
        self._stack = contextlib.ExitStack()
        try:
            self._open(
                laser=laser, gps=gps, gps_noise_std=gps_noise_std, encoder_start=encoder_start
            )
        except BaseException:
            self._stack.close()
            raise

    def _open(
        self, *, laser: bool, gps: bool, gps_noise_std: float, encoder_start: tuple[int, int]
    ) -> None:
        c = self.config
        enter = self._stack.enter_context
        pair = enter(virtual_serial_pair())
        self.board_sim = enter(
            SimulatedBoard(
                pair.a,
                self.robot,
                seed=c.seed,
                geometry=c.geometry,
                compass_noise=c.compass_noise_std,
                encoder_start=encoder_start,
            )
        )
        self.board = enter(MssrBoard(pair.b, geometry=c.geometry, max_wheel_speed=0.5))
        if laser and c.laser_every:
            lpair = enter(virtual_serial_pair())
            enter(
                SimulatedLms(
                    lpair.a, self.robot, self.world, seed=c.seed + 1, range_noise=0.01
                )
            )
            self.lms = enter(
                Lms2xx(lpair.b, baudrate=38400, variant=(180, 1.0), stream=False,
                       baud_settle=0.02)
            )
            scan = self.lms.request_scan()
            n = scan.ranges.shape[0]
            self.laser_angles = np.asarray(
                scan.angle_min + scan.angle_increment * np.arange(n), dtype=np.float64
            )
        if self.compass == "cmps03":
            module = SimulatedCmps03(
                self.robot, noise_std_deg=math.degrees(c.compass_noise_std), seed=c.seed + 3
            )
            bus = enter(RegisterFileBus({CMPS03_ADDRESS: module}))
            self.cmps03 = enter(Cmps03(bus, variance=c.compass_sigma**2))
        if gps:
            gpair = enter(virtual_serial_pair())
            self.gps_sim = enter(
                SimulatedGps(
                    gpair.a,
                    self.robot,
                    datum=GPS_DATUM,
                    seed=c.seed + 2,
                    clock_driven=True,
                    noise_std=gps_noise_std,
                )
            )
            # The simulator writes a whole epoch at once: 10 ms of quiet ends it.
            self.gps = enter(GpsReceiver(gpair.b, datum=GPS_DATUM, epoch_gap=0.01))

    def _read(self) -> Reading:
        c = self.config
        p = self.board.poll()
        heading = p.heading
        if self.cmps03 is not None:
            try:
                heading = self.cmps03.read()
            except MssrTimeoutError:
                heading = None
        if heading is None:
            self.stats["compass_missing"] += 1
            yaw = math.nan
        else:
            yaw = float(heading.yaw)
        laser = None
        if self.lms is not None and self._step % c.laser_every == 0:
            scan = self.lms.request_scan()
            laser = np.asarray(scan.ranges, dtype=np.float64)
            self.stats["laser_scans"] += 1
        gps_xy = None
        if self.gps_sim is not None and self.gps is not None and self.gps_sim.tick(self.t):
            fix = self.gps.read(timeout=2.0)
            if fix.status != NavSatStatus.STATUS_NO_FIX:
                z, _ = self.gps.enu(fix)
                gps_xy = (float(z[0]), float(z[1]))
                self.stats["gps_fixes"] += 1
        x, y, th = self.robot.pose
        return Reading(
            t=self.t,
            ticks_left=int(p.ticks.left),
            ticks_right=int(p.ticks.right),
            compass_yaw=yaw,
            truth=(x, y, th),
            gps_xy=gps_xy,
            laser=laser,
            sonar=p.sonar.distances,
        )

    def reset(self) -> Reading:
        """Readings at the start."""
        return self._read()

    def step(self, v_right: float, v_left: float) -> Reading:
        """Command (v_right, v_left) m/s through DifferentialDrive, advance dt, read."""
        last = self._sent
        self._since_sent += 1
        if (
            last is None
            or self._since_sent >= self.refresh_steps
            or abs(v_right - last[0]) > self.command_deadband
            or abs(v_left - last[1]) > self.command_deadband
        ):
            self._sent = self.board.drive.set_wheel_speeds(v_right, v_left)
            self._since_sent = 0
            self.stats["commands_sent"] += 1
        self.board_sim.step(self.config.dt)
        self._step += 1
        self.t = self.clock.tick()
        return self._read()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the motors and close every driver, simulator and pair (idempotent)."""
        with contextlib.suppress(MssrError):
            if not self.board.closed:
                self.board.drive.stop()
        self._stack.close()


def device_source_factory(**kwargs: Any) -> SourceFactory:
    """A ``source_factory`` for :func:`~mssr.sim.experiment.run_experiment`: a
    :class:`DeviceSource` with the given keyword options."""

    def make(
        config: ExperimentConfig, pose0: tuple[float, float, float], world: World
    ) -> DeviceSource:
        return DeviceSource(config, pose0, world, **kwargs)

    return make
