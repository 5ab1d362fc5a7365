"""Velocity commands: where they come from when the robot does not follow a path, and
the limits every wheel command is clamped to.

* :class:`VelocityCommand` and the :class:`CommandSource` protocol (the remote-control
  source :class:`mssr.telecontrol.RemoteCommands` is one); :class:`LatestCommand` holds the
  newest pushed command for a while (``hold`` s: a silent commander stops the robot);
  :class:`ScriptedCommands` plays a fixed list (tests, demonstrations).
* :func:`clamp_wheel_speeds`: the configured limits, scaling both wheels together so that
  the commanded curvature is kept; :func:`command_wheel_speeds`: the one way from a
  :class:`VelocityCommand` to wheel speeds (the body velocity clamped first, so that any
  finite command, 1e308 m/s included, gives finite clamped wheel speeds: no command, from
  any source, can end the run).

**One clock.** ``command(now)`` is called by the control loop with ``now`` on the loop's
clock, in s: the reading the cycle started at (:attr:`mssr.robot.Runtime.clock`'s
``now()``: :func:`time.monotonic` on the wall clock, the rig's simulated seconds on a
simulated clock). A source that stamps commands itself must stamp them on that same clock
(:class:`LatestCommand`'s ``clock``, :func:`time.monotonic` by default, the wall clock's).

Units: m/s, rad/s, s; REP-103 (forward x, counter-clockwise positive).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from mssr._validate import check_finite, check_positive
from mssr.errors import ConfigurationError

__all__ = [
    "CommandSource",
    "LatestCommand",
    "ScriptedCommands",
    "VelocityCommand",
    "clamp_body_velocity",
    "clamp_wheel_speeds",
    "command_wheel_speeds",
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
    """Gives the velocity command in force at time ``now`` (s, on the loop's clock: see the
    module docstring), or None: stand still. Called once per cycle from the control loop;
    must not block."""

    def command(self, now: float) -> VelocityCommand | None: ...


class LatestCommand:
    """The newest pushed command, in force for ``hold`` s after it was pushed.

    Thread-safe: any thread may :meth:`push`; the loop reads :meth:`command`.

    Args:
        hold: seconds a command stays in force, > 0.
        clock: the clock ``push`` stamps with, s: the one ``command``'s ``now`` is on, the
            loop's clock (default :func:`time.monotonic`, a wall-clock runtime's; on a
            simulated clock set ``latest.clock = runtime.clock.now`` once the
            runtime is made).
    """

    def __init__(self, *, hold: float = 0.5, clock: Callable[[], float] = time.monotonic) -> None:
        self.hold = check_positive(hold, "hold")
        #: the stamping clock (see Args)
        self.clock = clock
        self._lock = threading.Lock()
        self._cmd: VelocityCommand | None = None
        self._until = -math.inf

    def push(self, v: float, omega: float) -> None:
        """Command ``v`` m/s, ``omega`` rad/s from now for ``hold`` s."""
        cmd = VelocityCommand(v, omega)
        with self._lock:
            self._cmd = cmd
            self._until = self.clock() + self.hold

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

    Any finite input gives finite output: the wheels are scaled to ``max_wheel_speed``
    first, by a division, so no sum or difference of two huge speeds overflows.

    Raises:
        ConfigurationError: a speed that is not a finite number.
    """
    vr = check_finite(v_right, "v_right (m/s)")
    vl = check_finite(v_left, "v_left (m/s)")
    peak = max(abs(vr), abs(vl))
    if peak > max_wheel_speed:
        vr, vl = vr / peak * max_wheel_speed, vl / peak * max_wheel_speed
    v = 0.5 * (vr + vl)
    omega = (vr - vl) / wheelbase
    k = 1.0
    if abs(v) > max_speed:
        k = min(k, max_speed / abs(v))
    if abs(omega) > max_turn_rate:
        k = min(k, max_turn_rate / abs(omega))
    return vr * k, vl * k


def clamp_body_velocity(v: float, omega: float, *, max_speed: float,
                        max_turn_rate: float) -> tuple[float, float]:
    """``(v m/s, omega rad/s)`` scaled down together (the curvature kept) until
    ``|v| <= max_speed`` and ``|omega| <= max_turn_rate``; finite for any finite input.

    Raises:
        ConfigurationError: a component that is not a finite number.
    """
    vv = check_finite(v, "v (m/s)")
    ww = check_finite(omega, "omega (rad/s)")
    k = 1.0
    if abs(vv) > max_speed:
        k = max_speed / abs(vv)
    if abs(ww) * k > max_turn_rate:
        k = min(k, max_turn_rate / abs(ww))
    return vv * k, ww * k


def command_wheel_speeds(
    cmd: VelocityCommand,
    *,
    wheelbase: float,
    max_wheel_speed: float,
    max_speed: float,
    max_turn_rate: float,
) -> tuple[float, float]:
    """The wheel speeds ``(v_right, v_left)`` m/s of ``cmd``, within every limit: the body
    velocity clamped (:func:`clamp_body_velocity`), turned into wheel speeds, then
    :func:`clamp_wheel_speeds`. The runtime's one path from a command to the wheels: every
    command source (local, remote, scripted) gets the same clamps, and a command of any
    finite size gives finite wheel speeds."""
    v, omega = clamp_body_velocity(cmd.v, cmd.omega, max_speed=max_speed,
                                   max_turn_rate=max_turn_rate)
    half = 0.5 * wheelbase
    return clamp_wheel_speeds(v + omega * half, v - omega * half, wheelbase=wheelbase,
                              max_wheel_speed=max_wheel_speed, max_speed=max_speed,
                              max_turn_rate=max_turn_rate)
