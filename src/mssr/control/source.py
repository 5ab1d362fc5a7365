"""A robot's drivers as one measurement source for a control loop.

:class:`DriverSource` takes drivers that are already open (the MSSR board set, optionally
a CMPS03 compass, a GPS receiver and a SICK LMS) and a :class:`~mssr.control.clock.Clock`.
Each :meth:`DriverSource.step` commands the wheel speeds, waits for the next period and
reads the sensors: one board poll (encoder counters, sonars, the relayed compass), the
compass, the newest laser scan and the newest GPS fix. What a loop does with the
:class:`Reading` (predict, update, steer) is the loop's business; the same source serves a
real robot (device paths, :class:`~mssr.control.clock.PeriodicClock`) and the simulated
rig of :mod:`mssr.sim.experiment` (virtual serial pairs, simulated time).

:class:`MeasurementSource` is the protocol every source satisfies (also the in-process
simulation, which has no drivers at all).

Units: metres, seconds, radians, REP-103 (x east/forward, yaw counter-clockwise from east).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, Self, runtime_checkable

import numpy as np
import numpy.typing as npt

from mssr._validate import check_int, check_nonnegative
from mssr.control.clock import Clock
from mssr.errors import MssrError, MssrTimeoutError
from mssr.messages import NavSatStatus

if TYPE_CHECKING:
    from mssr.drivers.board import MssrBoard
    from mssr.drivers.cmps03 import Cmps03
    from mssr.drivers.gps import GpsReceiver
    from mssr.drivers.sick_lms import Lms2xx

__all__ = ["ENCODER_BITS", "DriverSource", "DriverSourceStats", "MeasurementSource", "Reading"]

FloatArray = npt.NDArray[np.float64]

#: width of the MSSR motor controllers' encoder counters
ENCODER_BITS = 32


@dataclass(frozen=True)
class Reading:
    """What the sensors report at the end of one step.

    Attributes:
        t: time since the start, s.
        ticks_left, ticks_right: raw encoder counters (wrapping at the counter width).
        compass_yaw: heading from the compass, rad (REP-103), NaN when none was read.
        truth: the true (x, y, theta) at ``t``, m and rad, where a simulation knows it
            (for the metrics only; the fusion never sees it); None on a real robot.
        gps_xy: (east, north) position fix in the world frame, m, or None (no new fix).
        laser: ranges of a scan in the robot frame, m (+inf: no return), or None.
        sonar: the sonar ranges of the latest sweep, m (+inf: no echo), or None.
    """

    t: float
    ticks_left: int
    ticks_right: int
    compass_yaw: float
    truth: tuple[float, float, float] | None = None
    gps_xy: tuple[float, float] | None = None
    laser: FloatArray | None = None
    sonar: tuple[float, ...] | None = None


@runtime_checkable
class MeasurementSource(Protocol):
    """A robot plus its sensors as a control loop sees them.

    ``reset()`` returns the readings at t = 0 (the encoder baseline); each ``step(v_right,
    v_left)`` commands the wheel speeds (m/s) for one period, waits for its end and returns
    the readings then. ``laser_angles`` are the beam angles of a scan in the robot frame
    (rad) or None; ``encoder_bits`` the width of the encoder counters. ``close()`` stops
    the robot and releases what the source owns.
    """

    name: str
    laser_angles: FloatArray | None
    encoder_bits: int

    def reset(self) -> Reading: ...

    def step(self, v_right: float, v_left: float) -> Reading: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class DriverSourceStats:
    """Counts since a :class:`DriverSource` was made.

    Attributes:
        steps: periods stepped.
        commands_sent: wheel speed commands written to the motor controllers.
        laser_scans: scans taken into readings.
        gps_fixes: GPS fixes taken into readings.
        compass_missing: readings without a compass heading.
    """

    steps: int = 0
    commands_sent: int = 0
    laser_scans: int = 0
    gps_fixes: int = 0
    compass_missing: int = 0


class DriverSource:
    """The robot's open drivers as a :class:`MeasurementSource`.

    The drivers stay the caller's: :meth:`close` stops the wheels but closes no driver.

    Args:
        board: the MSSR board set (encoders, drive, sonars, relayed compass).
        clock: paces the steps and stamps the readings.
        compass: a CMPS03 driver read every step; None: the bearing the sensor board relays.
        gps: a GPS receiver; each reading carries the newest fix not yet used (converted to
            the receiver's local ENU frame), or none.
        lms: a SICK LMS; on request (``lms.streaming`` False) a scan is requested every
            ``laser_every`` steps, streaming the newest scan not yet used is taken.
        laser_every: steps between laser scans (from step 0, the reset).
        command_deadband: a wheel speed command within this of the last one sent is not
            re-sent, m/s (spares the RS-485 line: each command is two transactions) ...
        refresh_steps: ... except at least every this many steps, to feed the boards'
            command watchdog (0.5 s: 3 steps of 100 ms).
        name: the source's name in recordings.
    """

    encoder_bits = ENCODER_BITS

    def __init__(
        self,
        board: MssrBoard,
        *,
        clock: Clock,
        compass: Cmps03 | None = None,
        gps: GpsReceiver | None = None,
        lms: Lms2xx | None = None,
        laser_every: int = 1,
        command_deadband: float = 0.002,
        refresh_steps: int = 3,
        name: str = "drivers",
    ) -> None:
        self.command_deadband = check_nonnegative(command_deadband, "command_deadband")
        self.refresh_steps = check_int(refresh_steps, "refresh_steps", min=1)
        self.laser_every = check_int(laser_every, "laser_every", min=1)
        self.board = board
        self.clock = clock
        self.compass = compass
        self.gps = gps
        self.lms = lms
        self.name = name
        self._sent: tuple[float, float] | None = None
        self._since_sent = 0
        self._step = 0
        self._last_fix: Any = None
        self._last_scan: Any = None
        self._counts = {f: 0 for f in ("commands_sent", "laser_scans", "gps_fixes",
                                       "compass_missing")}
        self.laser_angles: FloatArray | None = None
        if lms is not None:
            scan = lms.read() if lms.streaming else lms.request_scan()
            n = scan.ranges.shape[0]
            self.laser_angles = np.asarray(
                scan.angle_min + scan.angle_increment * np.arange(n), dtype=np.float64
            )

    @property
    def stats(self) -> DriverSourceStats:
        """A snapshot of the counts."""
        return DriverSourceStats(steps=self._step, **self._counts)

    # -- the loop's three calls ---------------------------------------------------------
    def command(self, v_right: float, v_left: float) -> None:
        """Send the wheel speeds, m/s, unless within the deadband of the last command sent
        (and that one is younger than ``refresh_steps``)."""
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
            self._counts["commands_sent"] += 1

    def read(self) -> Reading:
        """Poll the board and read the sensors now (truth None)."""
        p = self.board.read()
        heading = p.heading
        if self.compass is not None:
            try:
                heading = self.compass.read()
            except MssrTimeoutError:
                heading = None
        if heading is None:
            self._counts["compass_missing"] += 1
            yaw = math.nan
        else:
            yaw = float(heading.yaw)
        return Reading(
            t=self.clock.now,
            ticks_left=int(p.ticks.left),
            ticks_right=int(p.ticks.right),
            compass_yaw=yaw,
            gps_xy=self._gps_xy(),
            laser=self._laser(),
            sonar=None if p.sonar is None else p.sonar.distances,
        )

    def reset(self) -> Reading:
        """The readings at the start (the encoder baseline)."""
        return self.read()

    def step(self, v_right: float, v_left: float) -> Reading:
        """Command (v_right, v_left) m/s, wait for the next period, read the sensors."""
        self.command(v_right, v_left)
        self.clock.tick()
        self._step += 1
        return self.read()

    # -- sensors ------------------------------------------------------------------------
    def _laser(self) -> FloatArray | None:
        if self.lms is None or self._step % self.laser_every:
            return None
        if self.lms.streaming:
            scan = self.lms.latest()
            if scan is None or scan is self._last_scan:
                return None
            self._last_scan = scan
        else:
            scan = self.lms.request_scan()
        self._counts["laser_scans"] += 1
        return np.asarray(scan.ranges, dtype=np.float64)

    def _gps_xy(self) -> tuple[float, float] | None:
        if self.gps is None:
            return None
        fix = self.gps.latest()
        if fix is None or fix is self._last_fix:
            return None
        self._last_fix = fix
        if fix.status == NavSatStatus.STATUS_NO_FIX:
            return None
        z, _ = self.gps.enu(fix)
        self._counts["gps_fixes"] += 1
        return float(z[0]), float(z[1])

    # -- lifecycle ----------------------------------------------------------------------
    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the wheels (idempotent; the drivers stay open)."""
        with contextlib.suppress(MssrError):
            if not self.board.closed:
                self.board.drive.stop()
