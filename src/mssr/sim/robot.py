"""The simulated robot's true motion, and a simulation clock.

:class:`SimulatedRobot` is the ground truth every simulator reads: its pose in the
:class:`~mssr.sim.world.World`, and the true rotation of each wheel shaft (what a quadrature
encoder counts). Wheels are driven by angular speeds (rad/s) that a motor model, for
instance the simulated MSSR board's PID loop, sets; :meth:`SimulatedRobot.advance` moves
it on in simulated time. The ground distance a wheel covers is
its rotation times its *true* radius (which may differ from the nominal radius that
odometry assumes: the systematic error) times a random slip factor (the non-systematic
error), so dead reckoning from the encoders drifts exactly as the paper describes.

Given a ``footprint`` (the body's polygon in base_link), the robot has a body: a step that
would make it touch anything in the world (a wall, a pole, an obstacle, an occupied map
cell) does not happen, as if a bumper had stopped it there (the wheels stall, so the
encoders stop too). Each new contact is counted in :attr:`SimulatedRobot.collisions` and
described in :attr:`SimulatedRobot.contacts` (touching again within :data:`CONTACT_RELEASE`
of where it stopped is the same contact); moving away (reversing out, turning free) is
possible at once.

:class:`SimClock` steps simulated time by ``dt`` (the paper's dT = 100 ms) and can run
faster than real time or paced to the wall clock.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite_tuple
from mssr.errors import ConfigurationError
from mssr.kinematics.geometry import wrap_angle
from mssr.sim.world import World, footprint_array

__all__ = ["CONTACT_RELEASE", "Contact", "RobotState", "SimClock", "SimulatedRobot"]

#: a contact ends (the next one counts as a new collision) once the body has moved this far
#: from where it stopped, m
CONTACT_RELEASE = 0.02


class SimClock:
    """Simulated time in steps of ``dt`` seconds.

    Args:
        dt: step, s (default 0.1 s, the paper's dT).
        realtime_factor: 0 runs as fast as possible; 1.0 paces steps to the wall clock;
            2.0 runs twice as fast as real time.
    """

    def __init__(self, dt: float = 0.1, *, realtime_factor: float = 0.0) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigurationError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (realtime_factor >= 0 and math.isfinite(realtime_factor)):
            raise ConfigurationError(f"realtime_factor must be >= 0, got {realtime_factor!r}")
        self.dt = float(dt)
        self.realtime_factor = float(realtime_factor)
        self.steps = 0
        self._wall0 = time.monotonic()

    @property
    def now(self) -> float:
        """Simulated time since start, s."""
        return self.steps * self.dt

    @property
    def now_ns(self) -> int:
        """Simulated time since start, integer ns."""
        return round(self.steps * self.dt * 1e9)

    def tick(self) -> float:
        """Advance one step (waiting for the wall clock when paced); returns the new time."""
        self.steps += 1
        if self.realtime_factor > 0:
            due = self._wall0 + self.now / self.realtime_factor
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return self.now


@dataclass(frozen=True, slots=True)
class RobotState:
    """A snapshot of the true robot.

    Attributes:
        x, y: position in the world, m.
        theta: heading, rad, counter-clockwise from +x, in (-pi, pi].
        phi_right, phi_left: accumulated wheel shaft angles, rad.
        omega_right, omega_left: wheel angular speeds, rad/s.
        t: simulated time, s.
        collisions: contacts of the body with the world so far (0 without a footprint).
        contact: what the body is pressed against now (``"wall"``, ``"box"``, ...), or None.
    """

    x: float
    y: float
    theta: float
    phi_right: float
    phi_left: float
    omega_right: float
    omega_left: float
    t: float
    collisions: int = 0
    contact: str | None = None


@dataclass(frozen=True, slots=True)
class Contact:
    """One collision of the simulated body: where the robot stopped and what it touched.

    Attributes:
        t: simulated time, s.
        x, y, theta: the pose it stopped at, m and rad.
        what: ``"wall"``, ``"cylinder"`` (a pole or a cylinder), ``"box"`` or
            ``"occupied cell"``.
    """

    t: float
    x: float
    y: float
    theta: float
    what: str


class SimulatedRobot:
    """True differential-drive motion with wheel-radius mismatch and slip.

    Args:
        world: the world the robot moves in (sensors ray-cast in it).
        pose: initial (x, y, theta), m and rad.
        wheel_radius: nominal wheel radius, m (paper: 0.05).
        wheelbase: distance between the wheels, m (paper: 0.6).
        radius_scale: (right, left) true radius / nominal radius, e.g. (1.0, 0.99) for a
            1 % smaller left wheel: the systematic odometry error.
        slip_std: standard deviation of the per-step relative slip of each wheel
            (0.02 = 2 %): the non-systematic error.
        seed: seed of the slip noise.
        footprint: the body's polygon (P, 2) in base_link, m; None: a point robot that
            passes through everything (no collisions).

    Raises:
        ConfigurationError: a bad argument, or a footprint that touches the world at the
            start pose.

    Thread-safe: simulators read it from their own threads while a driver loop steps it.
    """

    def __init__(
        self,
        world: World | None = None,
        *,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        wheel_radius: float = 0.05,
        wheelbase: float = 0.6,
        radius_scale: tuple[float, float] = (1.0, 1.0),
        slip_std: float = 0.0,
        seed: int = 0,
        footprint: npt.ArrayLike | None = None,
    ) -> None:
        for name, v in (("wheel_radius", wheel_radius), ("wheelbase", wheelbase)):
            if not (v > 0 and math.isfinite(v)):
                raise ConfigurationError(f"{name} must be positive and finite, got {v!r}")
        if not all(s > 0 and math.isfinite(s) for s in radius_scale) or len(radius_scale) != 2:
            raise ConfigurationError(
                f"radius_scale must be two positive factors, got {radius_scale!r}"
            )
        if not (slip_std >= 0 and math.isfinite(slip_std)):
            raise ConfigurationError(f"slip_std must be >= 0, got {slip_std!r}")
        x, y, theta = check_finite_tuple(pose, "pose", 3, form="(x m, y m, theta rad)")
        self.world = world if world is not None else World.rectangle()
        self.wheel_radius = float(wheel_radius)
        self.wheelbase = float(wheelbase)
        self.radius_scale = (float(radius_scale[0]), float(radius_scale[1]))
        self.slip_std = float(slip_std)
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._x, self._y, self._theta = x, y, wrap_angle(theta)
        self._phi_r = self._phi_l = 0.0
        self._w_r = self._w_l = 0.0
        self._t = 0.0
        self.footprint = None if footprint is None else footprint_array(footprint)
        #: every collision so far, oldest first (at most the last 1000)
        self.contacts: list[Contact] = []
        self._collisions = 0
        self._contact: str | None = None
        if self.footprint is not None:
            what = self.world.contact(self.footprint, (x, y, theta))
            if what is not None:
                raise ConfigurationError(
                    f"the robot's footprint at its start pose ({x:g}, {y:g}, {theta:g}) "
                    f"touches {'an' if what[0] in 'aeiou' else 'a'} {what} of the world: "
                    "start it in free space"
                )

    def set_wheel_rates(self, omega_right: float, omega_left: float) -> None:
        """Set the wheels' angular speeds, rad/s (positive drives forward)."""
        if not (math.isfinite(omega_right) and math.isfinite(omega_left)):
            raise ConfigurationError(
                f"wheel speeds must be finite, got ({omega_right!r}, {omega_left!r})"
            )
        with self._lock:
            self._w_r, self._w_l = float(omega_right), float(omega_left)

    def advance(self, dt: float) -> RobotState:
        """Advance the true motion by ``dt`` seconds (the one verb of simulated time, as
        every simulator's ``advance(dt)``); returns the new state."""
        if not (dt >= 0 and math.isfinite(dt)):
            raise ConfigurationError(f"dt must be >= 0 s, got {dt!r}")
        with self._lock:
            dphi_r, dphi_l = self._w_r * dt, self._w_l * dt
            slip = self._rng.normal(0.0, self.slip_std, 2) if self.slip_std else (0.0, 0.0)
            ds_r = dphi_r * self.wheel_radius * self.radius_scale[0] * (1.0 + slip[0])
            ds_l = dphi_l * self.wheel_radius * self.radius_scale[1] * (1.0 + slip[1])
            ds = 0.5 * (ds_r + ds_l)
            dth = (ds_r - ds_l) / self.wheelbase
            # Exact arc (the true motion, not the midpoint approximation odometry uses).
            if abs(dth) > 1e-12:
                rad = ds / dth
                x = self._x + rad * (math.sin(self._theta + dth) - math.sin(self._theta))
                y = self._y - rad * (math.cos(self._theta + dth) - math.cos(self._theta))
            else:
                x = self._x + ds * math.cos(self._theta)
                y = self._y + ds * math.sin(self._theta)
            theta = wrap_angle(self._theta + dth)
            self._t += dt
            if self.footprint is not None and (ds_r or ds_l):
                what = self.world.contact(self.footprint, (x, y, theta))
                if what is not None:  # the bumper: no motion, the wheels stall
                    last = self.contacts[-1] if self.contacts else None
                    # one collision per contact: pressing on (and the chatter of slip
                    # turning the body a hair off and back on) is the same one until it
                    # has backed off CONTACT_RELEASE m
                    if last is None or (self._contact is None and math.hypot(
                            self._x - last.x, self._y - last.y) > CONTACT_RELEASE):
                        self._collisions += 1
                        self.contacts.append(Contact(self._t, self._x, self._y, self._theta,
                                                     what))
                        del self.contacts[:-1000]
                    self._contact = what
                    return self._state()
                self._contact = None
            self._x, self._y, self._theta = x, y, theta
            self._phi_r += dphi_r
            self._phi_l += dphi_l
            return self._state()

    def _state(self) -> RobotState:
        return RobotState(
            self._x, self._y, self._theta, self._phi_r, self._phi_l, self._w_r, self._w_l,
            self._t, self._collisions, self._contact,
        )

    @property
    def state(self) -> RobotState:
        """The current true state."""
        with self._lock:
            return self._state()

    @property
    def pose(self) -> tuple[float, float, float]:
        """The current true (x, y, theta), m and rad."""
        with self._lock:
            return self._x, self._y, self._theta

    @property
    def collisions(self) -> int:
        """Contacts of the body with the world so far (a contact held is counted once)."""
        with self._lock:
            return self._collisions

    @property
    def contact(self) -> str | None:
        """What the body is pressed against now, or None."""
        with self._lock:
            return self._contact
