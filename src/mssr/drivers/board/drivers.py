"""Drivers for the MSSR boards on a shared MODBUS RTU line.

All drivers take a :class:`~mssr.drivers.modbus.ModbusRtuMaster` and only move register
values between it and the codec in :mod:`mssr.drivers.board.regmap`. Several drivers share
one master (one RS-485 line): its lock serialises their transactions. A driver never closes
the master it was given; :class:`MssrBoard` closes the master it opened itself.

* :class:`WheelEncoders`: a Sensor of :class:`~mssr.messages.WheelTicks` (raw 32-bit counts;
  turn them into metres with :meth:`mssr.kinematics.DiffDriveGeometry.increments`, which
  handles the wrap).
* :class:`DifferentialDrive`: wheel speeds (m/s) or a twist (m/s, rad/s) to the motor
  controllers' setpoints, with limits checked against the boards, the boards' command
  watchdog kept on, and a stop on close, on any refused command and when the master closes.
* :class:`Srf05Array`: a Sensor of :class:`~mssr.messages.SonarSweep` (eight
  :class:`~mssr.messages.Range`).
* :class:`BoardCompass`: a Sensor of :class:`~mssr.messages.Heading` (REP-103 yaw) from the
  CMPS03 bearing the sensor board relays.
* :class:`MssrBoard`: a Sensor of :class:`~mssr.messages.BoardPoll`: connects, checks every
  board's identity, builds all of the above, and reads everything in three transactions.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from mssr._validate import check_bool, check_finite, check_instance, check_int, check_positive
from mssr.drivers.board import regmap as rm
from mssr.drivers.modbus import ModbusRtuMaster
from mssr.errors import (
    ConfigurationError,
    DeviceError,
    MssrError,
    MssrTimeoutError,
)
from mssr.kinematics import DiffDriveGeometry
from mssr.messages import (
    BoardPoll,
    Header,
    Heading,
    MotorSample,
    RadiationType,
    Range,
    SonarSweep,
    WheelTicks,
    now_ns,
)
from mssr.resource import Resource
from mssr.sensor import SensorBase, SensorStats
from mssr.timing import poll_until

__all__ = [
    "BoardCompass",
    "BoardStats",
    "DifferentialDrive",
    "DriveStats",
    "IdentityError",
    "MssrBoard",
    "Srf05Array",
    "WheelEncoders",
    "check_identity",
    "read_identity",
]

_log = logging.getLogger(__name__)
_T = TypeVar("_T")

#: the largest wheel speed an s16 setpoint in mrad/s can hold, rad/s
_SETPOINT_LIMIT = 32.767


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


def _device_id(value: int, name: str) -> int:
    return check_int(value, f"{name} (a device id)", min=1, max=247)


def _wheel_ids(right_id: int, left_id: int) -> tuple[int, int]:
    """The two motor controllers' device ids, checked and distinct."""
    right, left = _device_id(right_id, "right_id"), _device_id(left_id, "left_id")
    if right == left:
        raise ConfigurationError(
            f"right_id and left_id must differ (one motor controller per wheel), got {right} "
            "for both"
        )
    return right, left


def _master_of(master: object) -> ModbusRtuMaster:
    """The line a board driver talks on."""
    hint = " (open one on the port, or give MssrBoard the port)"
    return check_instance(master, "master", ModbusRtuMaster, hint=hint)


def _geometry_of(geometry: object) -> DiffDriveGeometry:
    return check_instance(geometry, "geometry", DiffDriveGeometry, default=DiffDriveGeometry)


def _sensor_poll(master: ModbusRtuMaster, sensor_id: int) -> tuple[rm.SensorSample, int]:
    """One sensor-board poll, decoded, and the time it arrived (ns)."""
    regs = master.read_input_registers(sensor_id, rm.SENSOR_POLL_ADDRESS, rm.SENSOR_POLL_COUNT)
    return rm.decode_sensor_poll(regs), now_ns()


def _wait_fresh(
    fresh: Callable[[], _T | None], timeout: float, period: float, stuck: Callable[[], str]
) -> _T:
    """Poll ``fresh()`` every ``period`` s until it returns something; MssrTimeoutError with
    the message ``stuck()`` after ``timeout`` s."""
    got = poll_until(fresh, timeout, period)
    if got is None:
        raise MssrTimeoutError(stuck())
    return got


def _motor_poll(master: ModbusRtuMaster, device_id: int) -> MotorSample:
    return rm.decode_motor_poll(
        master.read_input_registers(device_id, rm.MOTOR_POLL_ADDRESS, rm.MOTOR_POLL_COUNT)
    )


# -- encoders ----------------------------------------------------------------------------


class WheelEncoders(SensorBase[WheelTicks]):
    """Both wheels' encoder counters (a Sensor of WheelTicks, ``bits=32``).

    Each read takes two transactions (right, then left); the stamp is their midpoint. Every
    read is a new measurement (the counters are always current), bounded by the master's
    ``timeout * (retries + 1)`` per transaction: the ``timeout`` argument of :meth:`read`
    does not shorten it. The measured wheel speeds and status words of the same poll are
    kept in :attr:`last_right` and :attr:`last_left`.

    Args:
        master: the line.
        right_id, left_id: motor controller device ids.
        geometry: converts counts to metres in :meth:`increments`.
        frame_id: frame of the readings.
        timeout: default read timeout, s (None: 4 x the master's reply timeout, at least 1 s).
    """

    def __init__(
        self,
        master: ModbusRtuMaster,
        *,
        right_id: int = rm.DEFAULT_RIGHT_ID,
        left_id: int = rm.DEFAULT_LEFT_ID,
        geometry: DiffDriveGeometry | None = None,
        frame_id: str = "base_link",
        timeout: float | None = None,
    ) -> None:
        master = _master_of(master)
        super().__init__(
            frame_id=frame_id,
            default_timeout=max(1.0, master.timeout * 4) if timeout is None else timeout,
        )
        self.master = master
        self.geometry = _geometry_of(geometry)
        self.right_id, self.left_id = _wheel_ids(right_id, left_id)
        self.last_right: MotorSample | None = None
        self.last_left: MotorSample | None = None

    def ticks_from(self, right: MotorSample, left: MotorSample, stamp_ns: int) -> WheelTicks:
        """WheelTicks from two motor samples (used by :meth:`MssrBoard.read` too)."""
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

    def samples(self) -> tuple[MotorSample, MotorSample, int]:
        """(right, left) motor samples and the midpoint stamp of their two polls, ns."""
        t0 = now_ns()
        right = _motor_poll(self.master, self.right_id)
        left = _motor_poll(self.master, self.left_id)
        return right, left, (t0 + now_ns()) // 2

    def _read(self, timeout: float) -> WheelTicks:
        return self.ticks_from(*self.samples())


# -- drive -------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DriveStats:
    """A snapshot of a :class:`DifferentialDrive`'s counters.

    Attributes:
        messages: wheel-speed commands sent to both boards (feeds included).
        errors: commands refused (a bad number, a board's refusal, a failed line); each
            one stopped the wheels.
        stops: emergency stops sent after a refused command.
    """

    messages: int = 0
    errors: int = 0
    stops: int = 0


class DifferentialDrive(Resource):
    """The two drive motors: wheel speeds in SI units to the motor controllers.

    Safety rules (the drive never leaves wheels running on its own):

    * the boards' command watchdog stays on: ``watchdog`` s is programmed into both
      controllers (commands must be repeated, :meth:`feed` or any ``set_*``, faster than
      that or the boards stop the motors). ``watchdog=0`` (off) is refused unless
      ``unsafe_no_watchdog=True``: without it a host that dies leaves the wheels turning.
      With ``watchdog=None`` the boards' setting is kept, and if a board reports its
      watchdog off no motion command is sent to it (DeviceError) unless
      ``unsafe_no_watchdog=True``;
    * limits are checked against the boards at construction: ``max_wheel_speed`` must fit
      both controllers' MAX_SPEED setting (and the setpoint register), so a command within
      the limit is never refused for its size;
    * a refused command (not a finite number, refused by a board, a failed line) stops both
      wheels before the error propagates: the previous speed does not keep running;
    * :meth:`close` stops the motors; closing the master first stops them too (the drive
      registers a close callback with the master). It never closes the master.

    Args:
        master: the line.
        geometry: wheel radius (m/s to rad/s) and wheelbase (twist to wheel speeds).
        max_wheel_speed: limit of each wheel's ground speed, m/s; larger commands are
            scaled down together, keeping the ratio of the two wheels (the path's curvature).
        right_id, left_id: motor controller device ids.
        watchdog: command watchdog to program into both controllers, 0.02..60 s (None keeps
            the boards' setting; 0 only with ``unsafe_no_watchdog``).
        unsafe_no_watchdog: allow driving with the boards' watchdog off (documented
            opt-out; a crashed host then leaves the wheels running).
        enable: switch the H-bridges on at construction.

    Raises:
        ConfigurationError: a bad argument, or a limit the boards cannot honour.
        MssrTimeoutError: a controller does not answer.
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
        unsafe_no_watchdog: bool = False,
        enable: bool = True,
    ) -> None:
        super().__init__()
        self._commands = self._errors = self._stops = 0
        self._last = (0.0, 0.0)
        self.master = _master_of(master)
        self.geometry = _geometry_of(geometry)
        self.max_wheel_speed = check_positive(max_wheel_speed, "max_wheel_speed (m/s)")
        self.right_id, self.left_id = _wheel_ids(right_id, left_id)
        self.unsafe_no_watchdog = check_bool(unsafe_no_watchdog, "unsafe_no_watchdog")
        enable = check_bool(enable, "enable")
        wd_ms: int | None = None
        if watchdog is not None:
            wd = check_finite(watchdog, "watchdog (s)", min=0.0, max=60.0)
            if wd == 0.0 and not self.unsafe_no_watchdog:
                raise ConfigurationError(
                    "watchdog=0 switches the boards' command watchdog off, so a host that "
                    "dies leaves the wheels running; give 0.02..60 s, or pass "
                    "unsafe_no_watchdog=True to drive without it"
                )
            if 0.0 < wd < 0.02:
                raise ConfigurationError(f"watchdog must be 0 or 0.02..60 s, got {watchdog!r}")
            wd_ms = round(wd * 1000)
        r = self.geometry.wheel_radius
        #: each controller's command watchdog, ms (0: off)
        self.watchdog_ms: dict[int, int] = {}
        for dev in (self.right_id, self.left_id):
            regs = master.read_holding_registers(dev, 0, len(rm.MotorHolding))
            board_max = min(regs[rm.MotorHolding.MAX_SPEED] / 1000.0, _SETPOINT_LIMIT)
            if self.max_wheel_speed / r > board_max + 1e-9:
                raise ConfigurationError(
                    f"max_wheel_speed {max_wheel_speed!r} m/s is "
                    f"{self.max_wheel_speed / r:.3f} rad/s at the wheel (radius {r} m), above "
                    f"what device {dev} accepts ({board_max:.3f} rad/s = "
                    f"{board_max * r:.3f} m/s, its MAX_SPEED setting)"
                )
            self.watchdog_ms[dev] = regs[rm.MotorHolding.WATCHDOG_MS]
        if wd_ms is not None:
            for dev in (self.right_id, self.left_id):
                master.write_register(dev, rm.MotorHolding.WATCHDOG_MS, wd_ms)
                self.watchdog_ms[dev] = wd_ms
        master.add_close_callback(self.close)
        self._on_close(lambda: master.remove_close_callback(self.close))
        if enable:
            self.enable(True)

    @property
    def command(self) -> tuple[float, float]:
        """The last commanded (v_right, v_left), m/s, after limiting."""
        return self._last

    @property
    def stats(self) -> DriveStats:
        """A snapshot of the drive's counters."""
        return DriveStats(messages=self._commands, errors=self._errors, stops=self._stops)

    def limit(self, v_right: float, v_left: float) -> tuple[float, float]:
        """Check and limit a wheel-speed command (m/s); returns the command that would be sent.

        Raises:
            ConfigurationError: a speed is not a finite real number (numpy scalars are fine).
        """
        vr = check_finite(v_right, "v_right (m/s)")
        vl = check_finite(v_left, "v_left (m/s)")
        peak = max(abs(vr), abs(vl))
        if peak > self.max_wheel_speed:
            k = self.max_wheel_speed / peak
            return vr * k, vl * k
        return vr, vl

    def _guarded(self, cmd: tuple[float, float]) -> None:
        if self.unsafe_no_watchdog or cmd == (0.0, 0.0):
            return
        off = [dev for dev, ms in self.watchdog_ms.items() if ms == 0]
        if off:
            raise DeviceError(
                f"the command watchdog of device(s) {off} is off (WATCHDOG_MS = 0): no motion "
                "command is sent without it; give DifferentialDrive a watchdog in s, or pass "
                "unsafe_no_watchdog=True"
            )

    def _command(self, make: Callable[[], tuple[float, float]]) -> tuple[float, float]:
        """Work out a command and send it; on any refusal stop both wheels, then raise."""
        if self.closed:
            raise DeviceError("DifferentialDrive is closed")
        try:
            cmd = make()
            self._guarded(cmd)
            r = self.geometry.wheel_radius  # setpoints are wheel (not motor) angular speeds
            right = rm.speed_to_register(cmd[0] / r, "right wheel speed")
            left = rm.speed_to_register(cmd[1] / r, "left wheel speed")
            self.master.write_register(self.right_id, rm.MotorHolding.SETPOINT, right)
            self.master.write_register(self.left_id, rm.MotorHolding.SETPOINT, left)
        except MssrError:
            self._errors += 1
            self._emergency_stop()
            raise
        self._commands += 1
        self._last = cmd
        return cmd

    def _emergency_stop(self) -> None:
        self._stops += 1
        for dev in (self.right_id, self.left_id):
            with contextlib.suppress(MssrError):
                self.master.write_register(dev, rm.MotorHolding.SETPOINT, 0)
        self._last = (0.0, 0.0)

    def set_wheel_speeds(self, v_right: float, v_left: float) -> tuple[float, float]:
        """Command wheel ground speeds, m/s (forward positive); returns what was sent.

        Raises:
            ConfigurationError: a speed that is not a finite number (the wheels are stopped).
            DeviceError: the drive is closed, or a board refused (the wheels were stopped).
        """
        return self._command(lambda: self.limit(v_right, v_left))

    def set_twist(self, v: float, omega: float) -> tuple[float, float]:
        """Command a body twist: ``v`` m/s forward, ``omega`` rad/s counter-clockwise.

        Returns the (v_right, v_left) sent, m/s, after limiting. A refused twist stops the
        wheels, as :meth:`set_wheel_speeds`.
        """

        def make() -> tuple[float, float]:
            lin = check_finite(v, "v (m/s)")
            ang = check_finite(omega, "omega (rad/s)")
            return self.limit(*self.geometry.wheel_speeds(lin, ang))

        return self._command(make)

    def feed(self) -> None:
        """Repeat the last command, which feeds both boards' watchdogs."""
        last = self._last
        self._command(lambda: last)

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
        value = check_bool(on, "on")
        for dev in (self.right_id, self.left_id):
            self.master.write_coil(dev, rm.MotorCoil.DRIVE_ENABLE, value)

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

    def status(self) -> tuple[MotorSample, MotorSample]:
        """(right, left) motor samples: counts, measured speeds, status and fault bits."""
        return _motor_poll(self.master, self.right_id), _motor_poll(self.master, self.left_id)

    def _before_close(self) -> None:
        """Stop the motors (best effort) while the line is open."""
        if not self.master.line_open:
            return  # the master closed first: its close callback stopped the motors
        try:
            self.stop()
        except MssrError as exc:
            _log.warning("could not stop the motors while closing: %s", exc)


# -- the sensor board's sensors ----------------------------------------------------------


class _SensorBoardReader(SensorBase[_T]):
    """What the sensor board's two sensors share: the line, the board's id, the polling
    pace while waiting for a new reading, and the counter of the last reading taken."""

    def __init__(
        self,
        master: ModbusRtuMaster,
        *,
        sensor_id: int,
        frame_id: str,
        timeout: float,
        poll_period: float,
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=timeout)
        self.master = _master_of(master)
        self.sensor_id = _device_id(sensor_id, "sensor_id")
        self.poll_period = check_positive(poll_period, "poll_period (s)")
        self._last_counter: int | None = None

    def sample(self) -> tuple[rm.SensorSample, int]:
        """One sensor-board poll, decoded, and the time it arrived (ns)."""
        return _sensor_poll(self.master, self.sensor_id)


class Srf05Array(_SensorBoardReader[SonarSweep]):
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
        timeout: default read timeout, s.
        poll_period: seconds between polls while waiting for a new sweep.
    """

    def __init__(
        self,
        master: ModbusRtuMaster,
        *,
        sensor_id: int = rm.DEFAULT_SENSOR_ID,
        mounts: Sequence[rm.SonarMount] = rm.SONAR_MOUNTS,
        frame_id: str = "base_link",
        timeout: float = 1.0,
        poll_period: float = 0.025,
    ) -> None:
        super().__init__(master, sensor_id=sensor_id, frame_id=frame_id, timeout=timeout,
                         poll_period=poll_period)  # fmt: skip
        if (
            not isinstance(mounts, Sequence)
            or len(mounts) != rm.SONAR_COUNT
            or not all(isinstance(m, rm.SonarMount) for m in mounts)
        ):
            raise ConfigurationError(
                f"mounts must be a sequence of {rm.SONAR_COUNT} SonarMount, got {mounts!r}"
            )
        self.mounts = tuple(mounts)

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

    def poll(self) -> SonarSweep:
        """The current values at once (``stale`` when the sweep counter has not moved)."""
        return self.sweep_from(*self.sample())

    def wait_for_sweep(self, timeout: float = 1.0) -> int:
        """Wait until the board completes a sweep; returns the new sweep counter.

        Unlike :meth:`read` this consumes nothing: the next :meth:`poll` is not stale.

        Raises:
            MssrTimeoutError: the sweep counter did not move within ``timeout`` s.
        """
        start = self.sample()[0].sweep_counter

        def moved() -> int | None:
            c = self.sample()[0].sweep_counter
            return None if c == start else c

        return _wait_fresh(
            moved,
            timeout,
            self.poll_period,
            lambda: (
                f"sonar sweep counter of device {self.sensor_id} stuck at {start} for {timeout} s"
            ),
        )

    def _read(self, timeout: float) -> SonarSweep:
        def fresh() -> SonarSweep | None:
            sample, stamp = self.sample()
            if sample.sweep_counter == self._last_counter:
                return None
            return self.sweep_from(sample, stamp)

        return _wait_fresh(
            fresh,
            timeout,
            self.poll_period,
            lambda: (
                f"no new sonar sweep from device {self.sensor_id} within {timeout} s "
                f"(sweep counter stuck at {self._last_counter}): values are stale"
            ),
        )

    def read_sensor(self, index: int, timeout: float | None = None) -> Range:
        """The next reading of sonar ``index`` (0..7) alone: a Range in metres (REP-117),
        waiting at most ``timeout`` s (``None``: ``default_timeout``)."""
        i = check_int(index, "sonar index", min=0, max=rm.SONAR_COUNT - 1)
        return self.read(timeout).ranges[i]


# -- compass relay -----------------------------------------------------------------------


class BoardCompass(_SensorBoardReader[Heading]):
    """The CMPS03 bearing relayed by the sensor board (a Sensor of Heading).

    The bearing (tenths of a degree clockwise from magnetic north) becomes REP-103 yaw
    through :func:`mssr.drivers.board.regmap.bearing_tenths_to_yaw`
    (``yaw = pi/2 - (bearing + declination)``, wrapped into (-pi, pi]).

    :meth:`read` waits for a compass reading newer than the previous one (the compass
    counter); :meth:`poll` returns the current one at once.

    Args:
        master: the line.
        sensor_id: sensor board device id.
        declination: magnetic declination at the site, rad, east positive.
        yaw_std: standard deviation of the heading, rad (the variance of each Heading).
        frame_id: frame of the readings.
        timeout: default read timeout, s.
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
        timeout: float = 1.0,
        poll_period: float = 0.02,
    ) -> None:
        super().__init__(master, sensor_id=sensor_id, frame_id=frame_id, timeout=timeout,
                         poll_period=poll_period)  # fmt: skip
        self.declination = check_finite(declination, "declination (rad)")
        self.yaw_std = check_positive(yaw_std, "yaw_std (rad)")
        #: the last bearing read, tenths of a degree clockwise from magnetic north
        self.last_bearing: int | None = None

    def heading_from(self, sample: rm.SensorSample, stamp_ns: int) -> Heading | None:
        """A Heading from a decoded sensor-board poll; None when the compass does not answer."""
        if sample.bearing is None or not sample.status & rm.SensorStatus.COMPASS_OK:
            return None
        self._last_counter = sample.compass_counter
        self.last_bearing = sample.bearing
        yaw = rm.bearing_tenths_to_yaw(sample.bearing, self.declination)
        return Heading(Header(stamp_ns, self.frame_id), yaw, self.yaw_std**2)

    def _heading(self, sample: rm.SensorSample, stamp_ns: int) -> Heading:
        heading = self.heading_from(sample, stamp_ns)
        if heading is None:
            raise DeviceError(
                f"the compass on sensor board {self.sensor_id} does not answer "
                "(check the CMPS03 wiring)"
            )
        return heading

    def poll(self) -> Heading:
        """The current heading at once."""
        return self._heading(*self.sample())

    def _read(self, timeout: float) -> Heading:
        def fresh() -> Heading | None:
            sample, stamp = self.sample()
            if sample.compass_counter == self._last_counter and sample.bearing is not None:
                return None
            return self._heading(sample, stamp)

        return _wait_fresh(
            fresh,
            timeout,
            self.poll_period,
            lambda: (
                f"no new compass reading from device {self.sensor_id} within {timeout} s "
                f"(compass counter stuck at {self._last_counter})"
            ),
        )


# -- the whole board set -----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BoardStats(SensorStats):
    """A snapshot of an :class:`MssrBoard`'s counters (``messages``, ``errors``,
    ``timeouts`` as every sensor), plus:

    Attributes:
        sonar_missing: polls in which the sensor board did not answer (``sonar`` None).
        compass_missing: polls without a heading (sensor board or its compass silent).
    """

    sonar_missing: int = 0
    compass_missing: int = 0


#: MssrBoard's line settings for the master it opens (refused with a given master)
_LINE_DEFAULTS: dict[str, object] = {
    "baudrate": 115200, "timeout": 0.1, "serial_kwargs": None, "retries": 1,
}  # fmt: skip


class MssrBoard(SensorBase[BoardPoll]):
    """The MSSR board set on one line: a Sensor of :class:`~mssr.messages.BoardPoll`.

    Connecting checks every board's identity and builds the drivers; each :meth:`read` is
    one full poll in three transactions (right motor, left motor, sensor board) and always a
    new measurement. A motor controller that does not answer fails the read
    (MssrTimeoutError); the sensor board not answering is reported only as ``None`` in the
    poll's ``sonar`` and ``heading`` (and a silent compass as ``heading`` None). With the
    master's back-off a dead sensor board costs the encoders almost no poll rate.

    Args:
        port: a device path / pyserial URL (a master is opened and owned), or an existing
            :class:`ModbusRtuMaster` (shared, not closed by :meth:`close`).
        baudrate, timeout, serial_kwargs, retries: for the master when ``port`` is a
            string (``timeout``: each reply's timeout, s); with a given master they are
            left at their defaults or the master's own values (a ConfigurationError names
            any other).
        frame_id: frame of the polls (and of the encoders' and sonars' readings).
        right_id, left_id, sensor_id: device ids.
        geometry, max_wheel_speed, watchdog, unsafe_no_watchdog: for the
            :class:`DifferentialDrive`.
        enable_drive: switch the H-bridges on at connect (False: write nothing to the
            motor controllers at connect, e.g. to only inspect them; with ``watchdog=None``).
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
        frame_id: str = "base_link",
        serial_kwargs: Mapping[str, Any] | None = None,
        retries: int = 1,
        right_id: int = rm.DEFAULT_RIGHT_ID,
        left_id: int = rm.DEFAULT_LEFT_ID,
        sensor_id: int = rm.DEFAULT_SENSOR_ID,
        geometry: DiffDriveGeometry | None = None,
        max_wheel_speed: float = 0.5,
        watchdog: float | None = 0.5,
        unsafe_no_watchdog: bool = False,
        declination: float = 0.0,
        enable_drive: bool = True,
    ) -> None:
        if isinstance(port, ModbusRtuMaster):
            line = {"baudrate": baudrate, "timeout": timeout, "serial_kwargs": serial_kwargs,
                    "retries": retries}  # fmt: skip
            own = {"baudrate": port.baudrate, "timeout": port.timeout, "retries": port.retries}
            given = [
                f"{k}={v!r}" for k, v in line.items()
                if (v or None) != _LINE_DEFAULTS[k] and v != own.get(k)  # {} sets nothing
            ]  # fmt: skip
            if given:
                raise ConfigurationError(
                    f"{', '.join(given)}: a given ModbusRtuMaster keeps its own line settings "
                    f"(set them when opening it, or pass MssrBoard the port name)"
                )
            reply_timeout = port.timeout
        else:
            reply_timeout = check_positive(timeout, "timeout")
        right_id, left_id = _wheel_ids(right_id, left_id)
        sensor_id = _device_id(sensor_id, "sensor_id")
        geometry = _geometry_of(geometry)
        if sensor_id in (right_id, left_id):
            raise ConfigurationError(
                f"sensor_id must differ from the motor controllers' ids ({right_id}, {left_id}), "
                f"got {sensor_id}"
            )
        super().__init__(frame_id=frame_id, default_timeout=max(1.0, 8.0 * reply_timeout))
        self._sonar_missing = self._compass_missing = 0
        if isinstance(port, ModbusRtuMaster):
            self.master = port
        else:
            self.master = self._own(
                ModbusRtuMaster(
                    port,
                    baudrate=baudrate,
                    timeout=timeout,
                    serial_kwargs=serial_kwargs,
                    retries=retries,
                )
            )
        m = self.master
        self.identities = {
            right_id: check_identity(m, right_id, rm.FIRMWARE_ID_MOTOR),
            left_id: check_identity(m, left_id, rm.FIRMWARE_ID_MOTOR),
            sensor_id: check_identity(m, sensor_id, rm.FIRMWARE_ID_SENSOR),
        }
        self.encoders = self._own(
            WheelEncoders(
                m, right_id=right_id, left_id=left_id, geometry=geometry, frame_id=frame_id
            )
        )
        self.sonars = self._own(Srf05Array(m, sensor_id=sensor_id, frame_id=frame_id))
        self.compass = self._own(
            BoardCompass(m, sensor_id=sensor_id, declination=declination, frame_id=frame_id)
        )
        self.drive = self._own(
            DifferentialDrive(
                m,
                geometry=geometry,
                max_wheel_speed=max_wheel_speed,
                right_id=right_id,
                left_id=left_id,
                watchdog=watchdog,
                unsafe_no_watchdog=unsafe_no_watchdog,
                enable=enable_drive,
            )
        )

    def _read(self, timeout: float) -> BoardPoll:
        right, left, stamp = self.encoders.samples()
        ticks = self.encoders.ticks_from(right, left, stamp)
        try:
            sample, when = self.sonars.sample()
        except MssrTimeoutError:
            self._sonar_missing += 1
            self._compass_missing += 1
            return BoardPoll(ticks, right, left, None, None)
        heading = self.compass.heading_from(sample, when)
        if heading is None:
            self._compass_missing += 1
        return BoardPoll(ticks, right, left, self.sonars.sweep_from(sample, when), heading)

    @property
    def stats(self) -> BoardStats:
        """A snapshot of the board set's counters (the master's are ``master.stats``)."""
        base = super().stats
        return BoardStats(
            messages=base.messages,
            errors=base.errors,
            timeouts=base.timeouts,
            sonar_missing=self._sonar_missing,
            compass_missing=self._compass_missing,
        )
