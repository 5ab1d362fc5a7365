"""Drivers for the MSSR boards on a shared MODBUS RTU line.

All drivers take a :class:`~mssr.drivers.modbus.ModbusRtuMaster` and only move register
values between it and the codec in :mod:`mssr.drivers.board.regmap`. Several drivers share
one master (one RS-485 line): its lock serialises their transactions. A driver never closes
the master it was given; :class:`MssrBoard` closes the master it opened itself.

* :class:`WheelEncoders`: a Sensor of :class:`~mssr.messages.WheelTicks` (raw 32-bit counts;
  turn them into metres with :meth:`mssr.kinematics.DiffDriveGeometry.increments`, which
  handles the wrap).
* :class:`DifferentialDrive`: wheel speeds (m/s) or a twist (m/s, rad/s) to the motor
  controllers' setpoints, with limits, watchdog feeding and stop on close and on error.
* :class:`Srf05Array`: a Sensor of :class:`SonarSweep` (eight :class:`~mssr.messages.Range`).
* :class:`BoardCompass`: a Sensor of :class:`~mssr.messages.Heading` (REP-103 yaw) from the
  CMPS03 bearing the sensor board relays.
* :class:`MssrBoard`: connects, checks every board's identity, builds all of the above, and
  polls everything in three transactions.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Self, TypeVar

from mssr.drivers.board import regmap as rm
from mssr.drivers.modbus import ModbusRtuMaster
from mssr.errors import ConfigurationError, DeviceError, MssrError, MssrTimeoutError
from mssr.kinematics import DiffDriveGeometry
from mssr.messages import Header, Heading, RadiationType, Range, WheelTicks, now_ns
from mssr.sensor import SensorBase, check_timeout

__all__ = [
    "BoardCompass",
    "BoardPoll",
    "DifferentialDrive",
    "IdentityError",
    "MssrBoard",
    "SonarSweep",
    "Srf05Array",
    "WheelEncoders",
    "check_identity",
    "read_identity",
]

_log = logging.getLogger(__name__)
_T = TypeVar("_T")


class IdentityError(DeviceError):
    """A device on the line is not the board (or register map version) that was expected."""


def read_identity(master: ModbusRtuMaster, device_id: int) -> rm.Identity:
    """Read a board's identity block (input registers 0..2)."""
    return rm.decode_identity(master.read_input_registers(device_id, 0, 3))


def check_identity(master: ModbusRtuMaster, device_id: int, firmware_id: int) -> rm.Identity:
    """Read and check a board's identity.

    Raises:
        IdentityError: another kind of device answers, or its register map's major version
            differs from :data:`~mssr.drivers.board.regmap.MAP_VERSION`'s.
        MssrTimeoutError: nothing answers at ``device_id``.
    """
    ident = read_identity(master, device_id)
    want = rm.Identity(firmware_id, rm.MAP_VERSION, 0).kind
    if ident.firmware_id != firmware_id:
        raise IdentityError(
            f"device {device_id} on {master.port!r} is a {ident.kind}, expected a {want} "
            f"(firmware id 0x{firmware_id:04X}); check the device id switches"
        )
    if ident.map_version >> 8 != rm.MAP_VERSION >> 8:
        raise IdentityError(
            f"device {device_id} ({want}) speaks register map {ident.map_version_str}, this "
            f"driver speaks {rm.MAP_VERSION >> 8}.x; update the firmware or mssr"
        )
    return ident


def _check_id(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 247:
        raise ConfigurationError(f"{name} must be a device id 1..247, got {value!r}")
    return value


def _wait_new(poll: Callable[[], _T | None], timeout: float, period: float) -> _T | None:
    """Call ``poll()`` until it returns non-None or ``timeout`` s pass (returns None then)."""
    checked = check_timeout(timeout)
    deadline = time.monotonic() + (0.0 if checked is None else checked)
    while True:
        got = poll()
        if got is not None:
            return got
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        time.sleep(min(period, left))


# -- encoders ----------------------------------------------------------------------------


class WheelEncoders(SensorBase[WheelTicks]):
    """Both wheels' encoder counters (a Sensor of WheelTicks, ``bits=32``).

    Each read takes two transactions (right, then left); the stamp is their midpoint. A
    read is bounded by the master's ``timeout * (retries + 1)`` per transaction (the
    ``timeout`` argument of :meth:`read` is not used: the counters are always current).
    The measured wheel speeds and status words of the same poll are kept in
    :attr:`last_right` and :attr:`last_left`.

    Args:
        master: the line.
        right_id, left_id: motor controller device ids.
        geometry: converts counts to metres in :meth:`increments`.
        frame_id: frame of the readings.
    """

    def __init__(
        self,
        master: ModbusRtuMaster,
        *,
        right_id: int = rm.DEFAULT_RIGHT_ID,
        left_id: int = rm.DEFAULT_LEFT_ID,
        geometry: DiffDriveGeometry | None = None,
        frame_id: str = "base_link",
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=max(1.0, master.timeout * 4))
        self.master = master
        self.geometry = geometry if geometry is not None else DiffDriveGeometry()
        self.right_id = _check_id(right_id, "right_id")
        self.left_id = _check_id(left_id, "left_id")
        self.last_right: rm.MotorSample | None = None
        self.last_left: rm.MotorSample | None = None

    def _poll_motor(self, device_id: int) -> rm.MotorSample:
        return rm.decode_motor_poll(
            self.master.read_input_registers(device_id, rm.MOTOR_POLL_ADDRESS, rm.MOTOR_POLL_COUNT)
        )

    def ticks_from(self, right: rm.MotorSample, left: rm.MotorSample, stamp_ns: int) -> WheelTicks:
        """WheelTicks from two motor samples (used by :meth:`MssrBoard.poll` too)."""
        self.last_right, self.last_left = right, left
        header = Header(stamp_ns, self.frame_id)
        return WheelTicks(header, left=left.count, right=right.count, bits=32)

    def increments(self, prev: WheelTicks, curr: WheelTicks) -> tuple[float, float]:
        """Wheel travel ``(d_right, d_left)`` in m between two readings, wrap-aware.

        Uses :meth:`mssr.kinematics.DiffDriveGeometry.increments` (signed difference modulo
        2**bits, so a counter passing 2**32 - 1 -> 0 reads as a small step).
        """
        if prev.bits != curr.bits:
            raise ConfigurationError(f"readings of {prev.bits} and {curr.bits} bits do not mix")
        return self.geometry.increments(prev.left, prev.right, curr.left, curr.right, curr.bits)

    def _read(self, timeout: float) -> WheelTicks:
        t0 = now_ns()
        right = self._poll_motor(self.right_id)
        left = self._poll_motor(self.left_id)
        return self.ticks_from(right, left, (t0 + now_ns()) // 2)


# -- drive -------------------------------------------------------------------------------


class DifferentialDrive:
    """The two drive motors: wheel speeds in SI units to the motor controllers.

    Args:
        master: the line.
        geometry: wheel radius (m/s to rad/s) and wheelbase (twist to wheel speeds).
        max_wheel_speed: limit of each wheel's ground speed, m/s; larger commands are
            scaled down together, keeping the ratio of the two wheels (the path's curvature).
        right_id, left_id: motor controller device ids.
        watchdog: command watchdog to program into both controllers, s (None leaves the
            boards' setting; 0 disables it). Commands must be repeated (:meth:`feed`, or
            any set_*) faster than this or the motors stop.
        enable: switch the H-bridges on at construction.

    On any error while commanding, both motors are sent a stop before the error propagates.
    :meth:`close` stops the motors; it does not close the master. A context manager.
    """

    def __init__(
        self,
        master: ModbusRtuMaster,
        *,
        geometry: DiffDriveGeometry | None = None,
        max_wheel_speed: float = 0.5,
        right_id: int = rm.DEFAULT_RIGHT_ID,
        left_id: int = rm.DEFAULT_LEFT_ID,
        watchdog: float | None = 0.5,
        enable: bool = True,
    ) -> None:
        if not (isinstance(max_wheel_speed, int | float) and math.isfinite(max_wheel_speed)):
            raise ConfigurationError(f"max_wheel_speed must be finite, got {max_wheel_speed!r}")
        if max_wheel_speed <= 0:
            raise ConfigurationError(f"max_wheel_speed must be > 0 m/s, got {max_wheel_speed!r}")
        self.master = master
        self.geometry = geometry if geometry is not None else DiffDriveGeometry()
        self.max_wheel_speed = float(max_wheel_speed)
        self.right_id = _check_id(right_id, "right_id")
        self.left_id = _check_id(left_id, "left_id")
        self._closed = False
        self._last = (0.0, 0.0)
        if watchdog is not None:
            if not (math.isfinite(watchdog) and (watchdog == 0 or 0.02 <= watchdog <= 60.0)):
                raise ConfigurationError(f"watchdog must be 0 or 0.02..60 s, got {watchdog!r}")
            for dev in (self.right_id, self.left_id):
                master.write_register(dev, rm.MotorHolding.WATCHDOG_MS, round(watchdog * 1000))
        if enable:
            self.enable(True)

    @property
    def closed(self) -> bool:
        """True once closed."""
        return self._closed

    @property
    def command(self) -> tuple[float, float]:
        """The last commanded (v_right, v_left), m/s, after limiting."""
        return self._last

    def limit(self, v_right: float, v_left: float) -> tuple[float, float]:
        """Check and limit a wheel-speed command (m/s); returns the command that will be sent.

        Raises:
            ConfigurationError: a speed is not a finite number.
        """
        for name, v in (("v_right", v_right), ("v_left", v_left)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigurationError(f"{name} must be a finite speed in m/s, got {v!r}")
        peak = max(abs(v_right), abs(v_left))
        if peak > self.max_wheel_speed:
            k = self.max_wheel_speed / peak
            return float(v_right) * k, float(v_left) * k
        return float(v_right), float(v_left)

    def _send(self, v_right: float, v_left: float) -> None:
        r = self.geometry.wheel_radius  # setpoints are wheel (not motor) angular speeds
        regs = (
            rm.speed_to_register(v_right / r, "right wheel speed"),
            rm.speed_to_register(v_left / r, "left wheel speed"),
        )
        try:
            self.master.write_register(self.right_id, rm.MotorHolding.SETPOINT, regs[0])
            self.master.write_register(self.left_id, rm.MotorHolding.SETPOINT, regs[1])
        except MssrError:
            self._emergency_stop()
            raise
        self._last = (v_right, v_left)

    def _emergency_stop(self) -> None:
        for dev in (self.right_id, self.left_id):
            with contextlib.suppress(MssrError):
                self.master.write_register(dev, rm.MotorHolding.SETPOINT, 0)
        self._last = (0.0, 0.0)

    def set_wheel_speeds(self, v_right: float, v_left: float) -> tuple[float, float]:
        """Command wheel ground speeds, m/s (forward positive); returns what was sent.

        Raises:
            ConfigurationError: a non-finite speed (nothing is sent).
            DeviceError: the drive is closed, or a board refused (the motors were stopped).
        """
        if self._closed:
            raise DeviceError("DifferentialDrive is closed")
        cmd = self.limit(v_right, v_left)
        self._send(*cmd)
        return cmd

    def set_twist(self, v: float, omega: float) -> tuple[float, float]:
        """Command a body twist: ``v`` m/s forward, ``omega`` rad/s counter-clockwise.

        Returns the (v_right, v_left) sent, m/s, after limiting.
        """
        for name, x in (("v", v), ("omega", omega)):
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ConfigurationError(f"{name} must be finite, got {x!r}")
        v_r, v_l = self.geometry.wheel_speeds(float(v), float(omega))
        return self.set_wheel_speeds(v_r, v_l)

    def feed(self) -> None:
        """Repeat the last command, which feeds both boards' watchdogs."""
        if self._closed:
            raise DeviceError("DifferentialDrive is closed")
        self._send(*self._last)

    def stop(self) -> None:
        """Set both setpoints to 0 (tries both motors; raises the first error afterwards)."""
        first: MssrError | None = None
        for dev in (self.right_id, self.left_id):
            try:
                self.master.write_register(dev, rm.MotorHolding.SETPOINT, 0)
            except MssrError as exc:
                first = first or exc
        self._last = (0.0, 0.0)
        if first is not None:
            raise first

    def enable(self, on: bool = True) -> None:
        """Switch both H-bridges on or off (DRIVE_ENABLE coil)."""
        for dev in (self.right_id, self.left_id):
            self.master.write_coil(dev, rm.MotorCoil.DRIVE_ENABLE, bool(on))

    def clear_faults(self) -> None:
        """Clear both controllers' latched faults (FAULT_RESET coil)."""
        for dev in (self.right_id, self.left_id):
            self.master.write_coil(dev, rm.MotorCoil.FAULT_RESET, True)

    def set_gains(self, kp: float, ki: float, kd: float = 0.0) -> None:
        """Program both speed loops' PID gains (duty per rad/s, per rad, per rad/s^2)."""
        regs = [
            rm.gain_to_register(kp, "kp"),
            rm.gain_to_register(ki, "ki"),
            rm.gain_to_register(kd, "kd"),
        ]
        for dev in (self.right_id, self.left_id):
            self.master.write_registers(dev, rm.MotorHolding.KP, regs)

    def gains(self, side: str = "right") -> tuple[float, float, float]:
        """One controller's (kp, ki, kd)."""
        dev = self._side(side)
        regs = self.master.read_holding_registers(dev, rm.MotorHolding.KP, 3)
        return (
            rm.gain_from_register(regs[0]),
            rm.gain_from_register(regs[1]),
            rm.gain_from_register(regs[2]),
        )

    def _side(self, side: str) -> int:
        if side == "right":
            return self.right_id
        if side == "left":
            return self.left_id
        raise ConfigurationError(f"side must be 'right' or 'left', got {side!r}")

    def status(self) -> tuple[rm.MotorSample, rm.MotorSample]:
        """(right, left) motor samples: counts, measured speeds, status and fault bits."""
        out = []
        for dev in (self.right_id, self.left_id):
            out.append(
                rm.decode_motor_poll(
                    self.master.read_input_registers(
                        dev, rm.MOTOR_POLL_ADDRESS, rm.MOTOR_POLL_COUNT
                    )
                )
            )
        return out[0], out[1]

    def close(self) -> None:
        """Stop the motors (best effort) and refuse further commands; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self.master.closed:
            return
        try:
            self.stop()
        except MssrError as exc:
            _log.warning("could not stop the motors while closing: %s", exc)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


# -- sonar array -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SonarSweep:
    """One reading of the whole sonar array.

    Attributes:
        header: stamp and frame (``base_link``).
        ranges: eight Range messages, index i = sonar i (frame ``SonarMount.name``):
            +inf no object, NaN not measured yet, ``valid`` False outside 0.04..4 m.
        sweep_counter: the board's sweep counter for these values.
        stale: True when the counter had not advanced since the previous reading.
    """

    header: Header
    ranges: tuple[Range, ...]
    sweep_counter: int
    stale: bool

    @property
    def distances(self) -> tuple[float, ...]:
        """The eight ranges, m."""
        return tuple(r.range for r in self.ranges)

    def __iter__(self) -> Iterator[Range]:
        return iter(self.ranges)

    def __len__(self) -> int:
        return len(self.ranges)


class Srf05Array(SensorBase[SonarSweep]):
    """The eight SRF05 sonars on the sensor board (a Sensor of SonarSweep).

    :meth:`read` waits (polling the sweep counter) for a sweep newer than the previous one
    and raises MssrTimeoutError when none arrives in time: a stuck sweep counter is how
    stale values are detected. :meth:`poll` returns the current values at once, marked
    ``stale`` when the counter has not moved.

    Args:
        master: the line.
        sensor_id: sensor board device id.
        mounts: the sonars' placement (frame names come from it).
        frame_id: frame of the sweep.
        poll_period: seconds between polls while waiting for a new sweep.
    """

    def __init__(
        self,
        master: ModbusRtuMaster,
        *,
        sensor_id: int = rm.DEFAULT_SENSOR_ID,
        mounts: Sequence[rm.SonarMount] = rm.SONAR_MOUNTS,
        frame_id: str = "base_link",
        poll_period: float = 0.025,
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=1.0)
        self.master = master
        self.sensor_id = _check_id(sensor_id, "sensor_id")
        if len(mounts) != rm.SONAR_COUNT:
            raise ConfigurationError(f"mounts must list {rm.SONAR_COUNT} sonars, got {len(mounts)}")
        self.mounts = tuple(mounts)
        self.poll_period = float(poll_period)
        self._last_counter: int | None = None

    def sweep_from(self, sample: rm.SensorSample, stamp_ns: int) -> SonarSweep:
        """A SonarSweep from a decoded sensor-board poll (marks it stale or not)."""
        stale = sample.sweep_counter == self._last_counter
        self._last_counter = sample.sweep_counter
        ranges = tuple(
            Range(
                Header(stamp_ns, m.name),
                RadiationType.ULTRASOUND,
                rm.SONAR_FIELD_OF_VIEW,
                rm.SONAR_MIN_RANGE,
                rm.SONAR_MAX_RANGE,
                rm.echo_to_range(sample.echo_us[m.index]),
            )
            for m in self.mounts
        )
        return SonarSweep(Header(stamp_ns, self.frame_id), ranges, sample.sweep_counter, stale)

    def _sample(self) -> tuple[rm.SensorSample, int]:
        regs = self.master.read_input_registers(
            self.sensor_id, rm.SENSOR_POLL_ADDRESS, rm.SENSOR_POLL_COUNT
        )
        return rm.decode_sensor_poll(regs), now_ns()

    def poll(self) -> SonarSweep:
        """The current values at once (``stale`` when the sweep counter has not moved)."""
        return self.sweep_from(*self._sample())

    def wait_for_sweep(self, timeout: float = 1.0) -> int:
        """Wait until the board completes a sweep; returns the new sweep counter.

        Unlike :meth:`read` this consumes nothing: the next :meth:`poll` is not stale.

        Raises:
            MssrTimeoutError: the sweep counter did not move within ``timeout`` s.
        """
        start = self._sample()[0].sweep_counter

        def moved() -> int | None:
            c = self._sample()[0].sweep_counter
            return None if c == start else c

        got = _wait_new(moved, timeout, self.poll_period)
        if got is None:
            raise MssrTimeoutError(
                f"sonar sweep counter of device {self.sensor_id} stuck at {start} for {timeout} s"
            )
        return got

    def _read(self, timeout: float) -> SonarSweep:
        def fresh() -> SonarSweep | None:
            sample, stamp = self._sample()
            if sample.sweep_counter == self._last_counter:
                return None
            return self.sweep_from(sample, stamp)

        got = _wait_new(fresh, timeout, self.poll_period)
        if got is None:
            raise MssrTimeoutError(
                f"no new sonar sweep from device {self.sensor_id} within {timeout} s "
                f"(sweep counter stuck at {self._last_counter}): values are stale"
            )
        return got

    def read_sensor(self, index: int, timeout: float | None = None) -> Range:
        """The next reading of sonar ``index`` (0..7) alone: a Range in metres (REP-117),
        waiting at most ``timeout`` s (``None``: ``default_timeout``)."""
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < rm.SONAR_COUNT:
            raise ConfigurationError(f"sonar index must be 0..{rm.SONAR_COUNT - 1}, got {index!r}")
        return self.read(timeout).ranges[index]


# -- compass relay -----------------------------------------------------------------------


class BoardCompass(SensorBase[Heading]):
    """The CMPS03 bearing relayed by the sensor board (a Sensor of Heading).

    The bearing (tenths of a degree clockwise from magnetic north) becomes REP-103 yaw:
    ``yaw = pi/2 - (bearing + declination)``, wrapped into (-pi, pi].

    :meth:`read` waits for a compass reading newer than the previous one (the compass
    counter); :meth:`poll` returns the current one at once.

    Args:
        master: the line.
        sensor_id: sensor board device id.
        declination: magnetic declination at the site, rad, east positive.
        yaw_std: standard deviation of the heading, rad (the variance of each Heading).
        frame_id: frame of the readings.
        poll_period: seconds between polls while waiting for a new reading.

    Raises (from read/poll):
        DeviceError: the sensor board reports that the compass does not answer.
    """

    def __init__(
        self,
        master: ModbusRtuMaster,
        *,
        sensor_id: int = rm.DEFAULT_SENSOR_ID,
        declination: float = 0.0,
        yaw_std: float = math.radians(1.0),
        frame_id: str = "base_link",
        poll_period: float = 0.02,
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=1.0)
        if not math.isfinite(declination):
            raise ConfigurationError(f"declination must be finite, got {declination!r}")
        if not (math.isfinite(yaw_std) and yaw_std > 0):
            raise ConfigurationError(f"yaw_std must be > 0 rad, got {yaw_std!r}")
        self.master = master
        self.sensor_id = _check_id(sensor_id, "sensor_id")
        self.declination = float(declination)
        self.yaw_std = float(yaw_std)
        self.poll_period = float(poll_period)
        self._last_counter: int | None = None
        self.last_bearing: int | None = None

    def heading_from(self, sample: rm.SensorSample, stamp_ns: int) -> Heading:
        """A Heading from a decoded sensor-board poll."""
        if sample.bearing is None or not sample.status & rm.SensorStatus.COMPASS_OK:
            raise DeviceError(
                f"the compass on sensor board {self.sensor_id} does not answer "
                "(check the CMPS03 wiring)"
            )
        self._last_counter = sample.compass_counter
        self.last_bearing = sample.bearing
        yaw = rm.bearing_to_yaw(sample.bearing, self.declination)
        return Heading(Header(stamp_ns, self.frame_id), yaw, self.yaw_std**2)

    def _sample(self) -> tuple[rm.SensorSample, int]:
        regs = self.master.read_input_registers(
            self.sensor_id, rm.SENSOR_POLL_ADDRESS, rm.SENSOR_POLL_COUNT
        )
        return rm.decode_sensor_poll(regs), now_ns()

    def poll(self) -> Heading:
        """The current heading at once."""
        return self.heading_from(*self._sample())

    def _read(self, timeout: float) -> Heading:
        def fresh() -> Heading | None:
            sample, stamp = self._sample()
            if sample.compass_counter == self._last_counter and sample.bearing is not None:
                return None
            return self.heading_from(sample, stamp)

        got = _wait_new(fresh, timeout, self.poll_period)
        if got is None:
            raise MssrTimeoutError(
                f"no new compass reading from device {self.sensor_id} within {timeout} s "
                f"(compass counter stuck at {self._last_counter})"
            )
        return got


# -- the whole board set -----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BoardPoll:
    """Everything one full poll returns (three transactions).

    Attributes:
        ticks: both encoder counters.
        right, left: the motor samples (measured speeds in rad/s, status, faults).
        sonar: the sonar sweep.
        heading: the compass heading, or None when the compass does not answer.
    """

    ticks: WheelTicks
    right: rm.MotorSample
    left: rm.MotorSample
    sonar: SonarSweep
    heading: Heading | None


class MssrBoard:
    """The MSSR board set on one line: identity check, drivers, and a full poll.

    Args:
        port: a device path / pyserial URL (a master is opened and owned), or an existing
            :class:`ModbusRtuMaster` (shared, not closed by :meth:`close`).
        baudrate, timeout, retries: for the master when ``port`` is a string.
        right_id, left_id, sensor_id: device ids.
        geometry, max_wheel_speed, watchdog: for the :class:`DifferentialDrive`.
        enable_drive: switch the H-bridges on at connect (False: write nothing to the
            motor controllers at connect, e.g. to only inspect them).
        declination: for the :class:`BoardCompass`, rad.

    Raises:
        IdentityError: a device id answers as the wrong board or map version.
        MssrTimeoutError: a board does not answer.

    Attributes: ``master``, ``identities`` (device id -> Identity), ``encoders``, ``drive``,
    ``sonars``, ``compass``.
    """

    def __init__(
        self,
        port: str | ModbusRtuMaster,
        *,
        baudrate: int = 115200,
        timeout: float = 0.1,
        retries: int = 1,
        right_id: int = rm.DEFAULT_RIGHT_ID,
        left_id: int = rm.DEFAULT_LEFT_ID,
        sensor_id: int = rm.DEFAULT_SENSOR_ID,
        geometry: DiffDriveGeometry | None = None,
        max_wheel_speed: float = 0.5,
        watchdog: float | None = 0.5,
        declination: float = 0.0,
        enable_drive: bool = True,
    ) -> None:
        self._owns_master = not isinstance(port, ModbusRtuMaster)
        self.master = (
            ModbusRtuMaster(port, baudrate=baudrate, timeout=timeout, retries=retries)
            if isinstance(port, str)
            else port
        )
        self._closed = False
        try:
            self.identities = {
                right_id: check_identity(self.master, right_id, rm.FIRMWARE_ID_MOTOR),
                left_id: check_identity(self.master, left_id, rm.FIRMWARE_ID_MOTOR),
                sensor_id: check_identity(self.master, sensor_id, rm.FIRMWARE_ID_SENSOR),
            }
            self.encoders = WheelEncoders(
                self.master, right_id=right_id, left_id=left_id, geometry=geometry
            )
            self.sonars = Srf05Array(self.master, sensor_id=sensor_id)
            self.compass = BoardCompass(self.master, sensor_id=sensor_id, declination=declination)
            self.drive = DifferentialDrive(
                self.master,
                geometry=geometry,
                max_wheel_speed=max_wheel_speed,
                right_id=right_id,
                left_id=left_id,
                watchdog=watchdog,
                enable=enable_drive,
            )
        except BaseException:
            self.close()
            raise

    def poll(self) -> BoardPoll:
        """One full poll in three transactions: right motor, left motor, sensor board."""
        t0 = now_ns()
        right = self.encoders._poll_motor(self.encoders.right_id)
        left = self.encoders._poll_motor(self.encoders.left_id)
        t1 = now_ns()
        sample, stamp = self.sonars._sample()
        ticks = self.encoders.ticks_from(right, left, (t0 + t1) // 2)
        sweep = self.sonars.sweep_from(sample, stamp)
        try:
            heading: Heading | None = self.compass.heading_from(sample, stamp)
        except DeviceError:
            heading = None
        return BoardPoll(ticks, right, left, sweep, heading)

    @property
    def closed(self) -> bool:
        """True once closed."""
        return self._closed

    def close(self) -> None:
        """Stop the motors, close the drivers, and the master if this object opened it."""
        if self._closed:
            return
        self._closed = True
        for name in ("drive", "compass", "sonars", "encoders"):
            obj = self.__dict__.get(name)
            if obj is not None:
                obj.close()
        if self._owns_master:
            self.master.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
