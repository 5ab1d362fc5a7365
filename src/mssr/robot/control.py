"""What the runtime's controller adds to the library's path follower: velocity commands,
the sonar guard, and the safety limits.

* :class:`VelocityCommand` and the :class:`CommandSource` protocol: where velocity commands
  come from when the robot does not follow a path (the remote-control issue plugs its
  network source in here). :class:`LatestCommand` holds the newest pushed command for a
  while (``hold`` s: a silent commander stops the robot); :class:`ScriptedCommands` plays a
  fixed list (tests, demonstrations).
* :class:`SonarGuard`: stops forward motion while an obstacle ahead is nearer than
  ``stop_distance`` and allows it again once it is farther than ``clear_distance``
  (hysteresis: no chattering at the threshold); turning on the spot and reversing stay
  allowed. No sonar data (sensor board silent) counts as blocked: the guard fails safe.
* :func:`clamp_wheel_speeds`: the configured limits, scaling both wheels together so that
  the commanded curvature is kept.

Units: m/s, rad/s, m, s; REP-103 (forward x, counter-clockwise positive).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from mssr._validate import check_finite, check_nonnegative, check_positive
from mssr.drivers.board.regmap import SONAR_MOUNTS, SonarMount
from mssr.errors import ConfigurationError
from mssr.messages import SonarSweep

__all__ = [
    "CommandSource",
    "LatestCommand",
    "ScriptedCommands",
    "SonarGuard",
    "VelocityCommand",
    "clamp_wheel_speeds",
]


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """A body velocity: ``v`` m/s forward, ``omega`` rad/s counter-clockwise."""

    v: float
    omega: float

    def __post_init__(self) -> None:
        check_finite(self.v, "v (m/s)")
        check_finite(self.omega, "omega (rad/s)")


@runtime_checkable
class CommandSource(Protocol):
    """Gives the velocity command in force at time ``now`` (s, the runtime's clock), or
    None: stand still. Called once per cycle from the control loop; must not block."""

    def command(self, now: float) -> VelocityCommand | None: ...


class LatestCommand:
    """The newest pushed command, in force for ``hold`` s after it was pushed.

    Thread-safe: any thread may :meth:`push`; the loop reads :meth:`command`.

    Args:
        hold: seconds a command stays in force, > 0.
        clock: the clock ``push`` stamps with and ``command``'s ``now`` is on (s).
    """

    def __init__(self, *, hold: float = 0.5, clock: Callable[[], float] = time.monotonic) -> None:
        self.hold = check_positive(hold, "hold")
        self._clock = clock
        self._lock = threading.Lock()
        self._cmd: VelocityCommand | None = None
        self._until = -math.inf

    def push(self, v: float, omega: float) -> None:
        """Command ``v`` m/s, ``omega`` rad/s from now for ``hold`` s."""
        cmd = VelocityCommand(v, omega)
        with self._lock:
            self._cmd = cmd
            self._until = self._clock() + self.hold

    def stop(self) -> None:
        """Withdraw the command (stand still)."""
        with self._lock:
            self._cmd = None

    def command(self, now: float) -> VelocityCommand | None:
        """The command pushed less than ``hold`` s before ``now``, else None."""
        with self._lock:
            return self._cmd if now <= self._until else None


class ScriptedCommands:
    """A fixed list of ``(duration s, v m/s, omega rad/s)`` segments, from the first call.

    After the last segment: None (stand still).
    """

    def __init__(self, segments: Sequence[tuple[float, float, float]]) -> None:
        self.segments: list[tuple[float, VelocityCommand]] = []
        end = 0.0
        for i, seg in enumerate(segments):
            if len(seg) != 3:
                raise ConfigurationError(f"segment {i} must be (duration, v, omega), got {seg!r}")
            end += check_positive(seg[0], f"segment {i} duration (s)")
            self.segments.append((end, VelocityCommand(seg[1], seg[2])))
        self._t0: float | None = None

    def command(self, now: float) -> VelocityCommand | None:
        """The segment in force at ``now`` (time since the first call), or None."""
        if self._t0 is None:
            self._t0 = now
        t = now - self._t0
        for end, cmd in self.segments:
            if t < end:
                return cmd
        return None


class SonarGuard:
    """Stop forward motion near an obstacle ahead, with hysteresis.

    The sonars "ahead" are those whose beam points within ``cone`` rad of forward. An
    obstacle nearer than ``stop_distance`` blocks forward motion until every sonar ahead
    reads farther than ``clear_distance`` (or no echo). ``stop_distance = 0`` disables the
    guard.

    Args:
        stop_distance, clear_distance: m, ``clear_distance >= stop_distance``.
        mounts: the sonars' placement.
        cone: half-angle of "ahead", rad.
    """

    def __init__(
        self,
        stop_distance: float,
        clear_distance: float,
        *,
        mounts: Sequence[SonarMount] = SONAR_MOUNTS,
        cone: float = math.pi / 4,
    ) -> None:
        self.stop_distance = check_nonnegative(stop_distance, "stop_distance (m)")
        self.clear_distance = check_nonnegative(clear_distance, "clear_distance (m)")
        if self.clear_distance < self.stop_distance:
            raise ConfigurationError(
                f"clear_distance {clear_distance!r} m must be >= stop_distance "
                f"{stop_distance!r} m"
            )
        c = check_positive(cone, "cone (rad)")
        self.ahead = tuple(m.index for m in mounts if abs(math.remainder(m.yaw, math.tau)) <= c)
        self.blocked = False
        #: times the guard went from clear to blocked
        self.stops = 0
        #: the nearest range ahead in the last sweep, m (+inf: nothing; NaN: no data)
        self.nearest = math.nan

    @property
    def enabled(self) -> bool:
        """False when ``stop_distance`` is 0."""
        return self.stop_distance > 0

    def update(self, sweep: SonarSweep | None) -> bool:
        """Take a sweep (None: no sonar data); returns whether forward motion is blocked."""
        if not self.enabled:
            self.blocked = False
            return False
        if sweep is None:
            near = math.nan
        else:
            d = sweep.distances
            vals = [d[i] for i in self.ahead if i < len(d) and not math.isnan(d[i])]
            near = min(vals) if vals else math.nan
        self.nearest = near
        was = self.blocked
        if math.isnan(near):
            self.blocked = True  # no data: fail safe
        elif self.blocked:
            self.blocked = near <= self.clear_distance
        else:
            self.blocked = near < self.stop_distance
        if self.blocked and not was:
            self.stops += 1
        return self.blocked

    def apply(self, v: float, omega: float) -> tuple[float, float]:
        """``(v, omega)`` with forward motion removed while blocked (m/s, rad/s)."""
        if self.blocked and v > 0.0:
            return 0.0, omega
        return v, omega


def clamp_wheel_speeds(
    v_right: float,
    v_left: float,
    *,
    wheelbase: float,
    max_wheel_speed: float,
    max_speed: float,
    max_turn_rate: float,
) -> tuple[float, float]:
    """``(v_right, v_left)`` m/s scaled down together until the robot's speed is within
    ``max_speed`` m/s, its turn rate within ``max_turn_rate`` rad/s and each wheel within
    ``max_wheel_speed`` m/s (one factor for both wheels keeps the curvature).

    Raises:
        ConfigurationError: a speed that is not a finite number.
    """
    vr = check_finite(v_right, "v_right (m/s)")
    vl = check_finite(v_left, "v_left (m/s)")
    v = 0.5 * (vr + vl)
    omega = (vr - vl) / wheelbase
    k = 1.0
    if abs(v) > max_speed:
        k = min(k, max_speed / abs(v))
    if abs(omega) > max_turn_rate:
        k = min(k, max_turn_rate / abs(omega))
    peak = max(abs(vr), abs(vl))
    if peak > max_wheel_speed:
        k = min(k, max_wheel_speed / peak)
    return vr * k, vl * k
