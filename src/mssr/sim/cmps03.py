"""A simulated CMPS03 compass: the module's register file, fed by the robot's true heading.

:class:`SimulatedCmps03` is a :class:`~mssr.drivers.i2c.RegisterFile` for a
:class:`~mssr.drivers.i2c.RegisterFileBus`. By default it measures at the start of each I2C
transaction: it samples the robot and refreshes registers 1-3 (so registers 2 and 3 read in
one transaction always belong together, as on the real module). With ``update_period`` set
it measures instead every ``update_period`` s of simulated time, moved on by
:meth:`SimulatedCmps03.advance` (as every simulator's clock), and a transaction reads the
latest measurement (faster polls see repeats, as on the module). The magnetic bearing it
reports is

    bearing = true bearing - declination + noise + anomalies(x, y) + disturbance(x, y)
              + deviation(bearing)

with the true bearing ``pi/2 - theta`` (clockwise from north; the robot's world frame is ENU),
Gaussian ``noise_std_deg``, local magnetic ``anomalies`` (steel, motors: an offset that
fades with distance) and, until the four-point calibration has been written to register 15,
a heading-dependent ``deviation_deg * sin(bearing + 30 deg)`` (uncalibrated hard-iron error).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mssr._validate import check_finite, check_int, check_nonnegative, check_positive
from mssr.drivers.i2c import RegisterFile
from mssr.errors import DeviceError
from mssr.sim.robot import SimulatedRobot
from mssr.units import yaw_to_bearing_deg

__all__ = ["MagneticAnomaly", "SimulatedCmps03"]


@dataclass(frozen=True, slots=True)
class MagneticAnomaly:
    """A local disturbance of the magnetic field.

    Attributes:
        x, y: centre in the world frame, m.
        radius: 1/e distance of the Gaussian fall-off, m.
        peak_deg: bearing offset at the centre, degrees.
    """

    x: float
    y: float
    radius: float
    peak_deg: float

    def offset_deg(self, x: float, y: float) -> float:
        """Bearing offset at (x, y), degrees."""
        d2 = (x - self.x) ** 2 + (y - self.y) ** 2
        return self.peak_deg * math.exp(-d2 / (self.radius * self.radius))


class SimulatedCmps03(RegisterFile):
    """CMPS03 registers driven by a :class:`~mssr.sim.robot.SimulatedRobot`.

    Args:
        robot: the ground truth.
        declination: magnetic declination, rad, east positive.
        noise_std_deg: bearing noise, 1 sigma, degrees.
        anomalies: local magnetic disturbances (:class:`MagneticAnomaly`).
        disturbance: any further disturbance, a function of the robot's (x, y) in m
            returning a bearing offset in degrees (e.g. a motor's field that depends on where
            the robot is, or a slowly drifting offset read from a shared clock).
        deviation_deg: amplitude of the uncalibrated heading-dependent error, degrees
            (removed by the calibration procedure).
        revision: value of register 0.
        seed: noise seed.
        busy_every: if > 0, every n-th transaction is not acknowledged (the module busy
            measuring); the bus reports it as a missing device answer.
        update_period: None (default): a new measurement at every transaction; else the
            module measures every this many s of simulated time (:meth:`advance`).
    """

    def __init__(
        self,
        robot: SimulatedRobot,
        *,
        declination: float = 0.0,
        noise_std_deg: float = 0.5,
        anomalies: Sequence[MagneticAnomaly] = (),
        disturbance: Callable[[float, float], float] | None = None,
        deviation_deg: float = 0.0,
        revision: int = 14,
        seed: int = 0,
        busy_every: int = 0,
        update_period: float | None = None,
    ) -> None:
        super().__init__(16, read_only=range(0, 15))
        self.noise_std_deg = check_nonnegative(noise_std_deg, "noise_std_deg (degrees)")
        deviation_deg = check_nonnegative(deviation_deg, "deviation_deg (degrees)")
        self.declination = check_finite(declination, "declination (rad)")
        busy_every = check_int(busy_every, "busy_every", min=0)
        revision = check_int(revision, "revision", min=0, max=255)
        self.update_period = (
            None if update_period is None else check_positive(update_period, "update_period (s)")
        )
        #: simulated time, s (moved on by :meth:`advance`)
        self.t = 0.0
        self._next_measurement = 0.0
        self.robot = robot
        self.anomalies = tuple(anomalies)
        self.disturbance = disturbance
        self.deviation_deg = deviation_deg
        self.calibration_points = 0
        self.busy_every = busy_every
        self._rng = np.random.default_rng(seed)
        self.registers[0] = revision
        self.last_bearing_deg = 0.0
        self._refresh()
        self._next_measurement = self.update_period or 0.0

    @property
    def calibrated(self) -> bool:
        """True once the four cardinal points have been stored."""
        return self.calibration_points >= 4

    def true_bearing_deg(self) -> float:
        """The robot's true bearing, degrees clockwise from true north, in [0, 360)."""
        _, _, theta = self.robot.pose
        return yaw_to_bearing_deg(theta)

    def magnetic_bearing_deg(self) -> float:
        """The bearing the module measures now, degrees in [0, 360) (noise included)."""
        x, y, _ = self.robot.pose
        b = self.true_bearing_deg() - math.degrees(self.declination)
        b += sum(a.offset_deg(x, y) for a in self.anomalies)
        if self.disturbance is not None:
            b += float(self.disturbance(x, y))
        if not self.calibrated and self.deviation_deg:
            b += self.deviation_deg * math.sin(math.radians(b + 30.0))
        if self.noise_std_deg:
            b += float(self._rng.normal(0.0, self.noise_std_deg))
        return b % 360.0

    def _refresh(self) -> None:
        b = self.magnetic_bearing_deg()
        word = round(b * 10.0) % 3600
        self.last_bearing_deg = word / 10.0
        self.registers[1] = round(b * 256.0 / 360.0) % 256
        self.registers[2] = word >> 8
        self.registers[3] = word & 0xFF

    def advance(self, dt: float) -> None:
        """Move the module's clock on by ``dt`` s; with ``update_period`` set, measure when
        a measurement falls due (at most one per call: the registers hold only the latest)."""
        self.t += check_nonnegative(dt, "dt (s)")
        period = self.update_period
        if period is not None and self.t >= self._next_measurement - 1e-12:
            self._refresh()
            steps = math.floor((self.t - self._next_measurement) / period + 1e-9) + 1
            self._next_measurement += steps * period

    def begin(self) -> None:
        """A transaction starts: without ``update_period``, sample the robot once for the
        whole transaction."""
        super().begin()
        if self.busy_every and self.transactions % self.busy_every == 0:
            raise DeviceError("CMPS03 busy measuring: transaction not acknowledged")
        if self.update_period is None:
            self._refresh()

    def on_write(self, register: int, value: int) -> None:
        """Register 15 = 255 stores one calibration point."""
        if register == 15 and value == 255:
            self.calibration_points += 1
