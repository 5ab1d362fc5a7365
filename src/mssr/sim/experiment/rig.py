"""The simulated rig: the whole MSSR sensor stack in simulation, read through the real drivers.

:class:`SimulatedRig` starts each device simulator on its own virtual serial pair
(:func:`mssr.transport.virtual_serial_pair`), opens the unmodified driver on the other end,
and hands the drivers and a clock to a :class:`~mssr.control.source.DriverSource`: the
same source a real robot's loop uses with device paths. The rig adds only what a
simulation knows: the simulated time and the truth.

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

Everything runs in simulated time: the clock the rig hands to the source advances the board
simulator (and so the robot) by ``dt`` at each tick and lets the GPS simulator send the
epochs due, so a run is as deterministic as the in-process one and faster than real time.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr._validate import check_choice, check_int, check_nonnegative
from mssr.control.source import DriverSource, DriverSourceStats, Reading
from mssr.drivers.board import MssrBoard
from mssr.drivers.cmps03 import CMPS03_ADDRESS, Cmps03
from mssr.drivers.gps import GpsReceiver
from mssr.drivers.i2c import RegisterFileBus
from mssr.drivers.sick_lms import Lms2xx
from mssr.resource import Resource
from mssr.sim.board import SimulatedBoard
from mssr.sim.cmps03 import SimulatedCmps03
from mssr.sim.experiment.config import ExperimentConfig
from mssr.sim.experiment.sources import SourceFactory
from mssr.sim.gps import SimulatedGps
from mssr.sim.lms import SimulatedLms
from mssr.sim.robot import SimClock
from mssr.sim.world import World
from mssr.transport import virtual_serial_pair

__all__ = ["GPS_DATUM", "SimulatedRig", "rig_factory"]

FloatArray = npt.NDArray[np.float64]

#: (lat deg, lon deg, h m) of the world frame's origin for the simulated GPS.
GPS_DATUM = (48.1371, 11.5754, 520.0)

#: how long the rig waits for a GPS epoch its simulator has sent, s
GPS_READ_TIMEOUT = 2.0


class _SimulatedTime:
    """The rig's :class:`~mssr.control.clock.Clock`: each tick moves the simulation on."""

    def __init__(self, rig: SimulatedRig, clock: SimClock) -> None:
        self._rig = rig
        self._clock = clock

    @property
    def dt(self) -> float:
        return self._clock.dt

    @property
    def now(self) -> float:
        return self._clock.now

    def tick(self) -> float:
        dt = self._clock.dt
        self._rig.board_sim.advance(dt)  # the boards' PID loops move the robot
        t = self._clock.tick()
        self._rig._emit_gps(dt)
        return t


class SimulatedRig(Resource):
    """Simulators on virtual serial pairs, their drivers, and a :class:`DriverSource` on them.

    A :class:`~mssr.control.source.MeasurementSource` (the readings carry the truth).

    Args:
        config: the experiment settings (robot, seed, compass noise, laser period).
        pose0: the robot's start pose, m and rad.
        world: the room.
        laser: start the LMS simulator and driver.
        gps: start the GPS simulator and driver.
        gps_noise_std: the simulated receiver's horizontal error, m (1 sigma).
        compass: ``"cmps03"``: the CMPS03 driver on the I2C register-file bus;
            ``"board"``: the bearing relayed by the sensor board over MODBUS.
        command_deadband, refresh_steps: for the :class:`DriverSource`.
        encoder_start: initial (right, left) 32-bit counter values of the simulated board
            (start near 2**32 to drive the counters through their wrap).

    Raises:
        DeviceError / MssrTimeoutError: a driver could not connect to its simulator
        (everything opened so far is closed).
    """

    name = "devices"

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
        super().__init__()
        check_choice(compass, "compass", ("cmps03", "board"))
        check_nonnegative(command_deadband, "command_deadband")
        check_int(refresh_steps, "refresh_steps", min=1)
        self.config = config
        self.world = world
        self.robot = config.robot(pose0, world)
        c = config
        own = self._own
        pair = own(virtual_serial_pair())
        self.board_sim = own(
            SimulatedBoard(
                pair.a,
                self.robot,
                seed=c.seed,
                geometry=c.geometry,
                compass_noise=c.compass_noise_std,
                encoder_start=encoder_start,
            )
        )
        self.board = own(MssrBoard(pair.b, geometry=c.geometry, max_wheel_speed=0.5))
        self.lms: Lms2xx | None = None
        if laser and c.laser_every:
            lpair = own(virtual_serial_pair())
            own(SimulatedLms(lpair.a, self.robot, world, seed=c.seed + 1, range_noise=0.01))
            self.lms = own(
                Lms2xx(lpair.b, baudrate=38400, variant=(180, 1.0), stream=False,
                       baud_settle=0.02)
            )
        self.cmps03: Cmps03 | None = None
        if compass == "cmps03":
            module = SimulatedCmps03(
                self.robot, noise_std_deg=math.degrees(c.compass_noise_std), seed=c.seed + 3
            )
            bus = own(RegisterFileBus({CMPS03_ADDRESS: module}))
            self.cmps03 = own(Cmps03(bus, variance=c.compass_sigma**2))
        self.gps_sim: SimulatedGps | None = None
        self.gps: GpsReceiver | None = None
        if gps:
            gpair = own(virtual_serial_pair())
            self.gps_sim = own(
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
            self.gps = own(GpsReceiver(gpair.b, datum=GPS_DATUM, epoch_gap=0.01))
        self.clock = SimClock(c.dt, realtime_factor=c.realtime_factor)
        self.source = own(
            DriverSource(
                self.board,
                clock=_SimulatedTime(self, self.clock),
                compass=self.cmps03,
                gps=self.gps,
                lms=self.lms,
                laser_every=max(1, c.laser_every),
                command_deadband=command_deadband,
                refresh_steps=refresh_steps,
                name=self.name,
            )
        )
        self.encoder_bits = self.source.encoder_bits
        self.laser_angles: FloatArray | None = self.source.laser_angles

    @property
    def stats(self) -> DriverSourceStats:
        """The source's counts (commands sent, scans, fixes, missing compass readings)."""
        return self.source.stats

    def _emit_gps(self, dt: float) -> None:
        """Move the GPS simulator on by ``dt`` (s); when it sent an epoch, wait for the
        driver to have the fix, so the source's newest fix is the one due (deterministic)."""
        if self.gps_sim is None or self.gps is None:
            return
        sent = self.gps_sim.epochs_sent
        self.gps_sim.advance(dt)
        if self.gps_sim.epochs_sent > sent:
            self.gps.read(timeout=GPS_READ_TIMEOUT)

    def _with_truth(self, r: Reading) -> Reading:
        return dataclasses.replace(r, truth=self.robot.pose)

    def reset(self) -> Reading:
        """Readings at the start."""
        self._emit_gps(0.0)  # the epoch due at the start
        return self._with_truth(self.source.reset())

    def step(self, v_right: float, v_left: float) -> Reading:
        """Command (v_right, v_left) m/s through DifferentialDrive, advance dt, read."""
        return self._with_truth(self.source.step(v_right, v_left))

    def _resource_label(self) -> str:
        return "simulated rig"


def rig_factory(**kwargs: Any) -> SourceFactory:
    """A ``source_factory`` for :func:`~mssr.sim.experiment.run_experiment`: a
    :class:`SimulatedRig` with the given keyword options."""

    def make(
        config: ExperimentConfig, pose0: tuple[float, float, float], world: World
    ) -> SimulatedRig:
        return SimulatedRig(config, pose0, world, **kwargs)

    return make
