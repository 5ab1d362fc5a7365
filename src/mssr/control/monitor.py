"""The collision monitor: every velocity command filtered against the obstacles around.

Semantics after Nav2's collision_monitor, with one polygon (the robot's footprint) and three
checks, applied to the obstacle points of every sensor (laser, 3D sweep, sonars) in
``base_link``:

* **stop zone** (the footprint grown by ``stop_margin``): an obstacle in it stops a command
  that would bring the body closer to it (v and omega to 0); a command that does not (turning
  away, reversing out, sliding along) passes at ``slowdown_ratio``;
* **slowdown zone** (grown by ``slowdown_margin``): an obstacle in it scales a command that
  is not moving away from it by ``slowdown_ratio``;
* **approach**: the command is simulated forward for ``time_before_collision`` s (exact
  arcs, ``simulation_dt`` steps) against the current points; if the footprint would come
  within ``stop_margin`` of one (or nearer than it is now, when already inside) after ``t``
  s, v and omega are both scaled by ``t / time_before_collision`` (the path stays the same,
  the robot arrives at the stop zone's edge no sooner than after the whole horizon), so a
  robot driven at full speed at a wall slows down and stops short of it; once the scaled
  command would move the body slower than ``min_approach_speed`` it stops (action "stop")
  rather than creep on.

No obstacle data at all (``None``) is treated as blocked ahead: forward motion is removed,
turning and reversing pass (fail safe, as the sonar guard did). The result is the filtered
(v, omega) and a frozen :class:`MonitorState`: the action (free / slow / stop), the nearest
obstacle's distance from the footprint and which sensor saw it, and why.

Units: m, s, m/s, rad/s; REP-103 (``base_link``: x forward, y left).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_int, check_nonnegative, check_positive
from mssr.control import monitor_kernels as _k
from mssr.errors import ConfigurationError
from mssr.kinematics.arrays import check_array
from mssr.perception.scan import Obstacles, ObstacleSource

__all__ = [
    "MSSR_FOOTPRINT",
    "CollisionMonitor",
    "MonitorParams",
    "MonitorState",
    "check_footprint",
    "footprint_radius",
]

FloatArray = npt.NDArray[np.float64]

#: the MSSR's body: a 0.7 m x 0.7 m square centred on base_link (the sonars sit on its
#: sides, 0.35 m out; wheelbase 0.6 m), counter-clockwise from front-left, m
MSSR_FOOTPRINT: tuple[tuple[float, float], ...] = (
    (0.35, 0.35), (-0.35, 0.35), (-0.35, -0.35), (0.35, -0.35))


def check_footprint(footprint: Sequence[Sequence[float]] | npt.ArrayLike) -> FloatArray:
    """A footprint polygon as a (K, 2) float64 array (K >= 3, finite, containing base_link,
    counter-clockwise or clockwise)."""
    poly = check_array(footprint, "footprint", ((None, 2),), finite=True)
    if poly.shape[0] < 3:
        raise ConfigurationError(f"footprint needs at least 3 points, got {poly.tolist()}")
    if _k.signed_distance(0.0, 0.0, poly) >= 0.0:
        raise ConfigurationError(f"footprint {poly.tolist()} must contain base_link (0, 0)")
    out: FloatArray = np.ascontiguousarray(poly)
    out.setflags(write=False)
    return out


def footprint_radius(footprint: Sequence[Sequence[float]] | npt.ArrayLike) -> float:
    """The circumscribed radius of a footprint about base_link, m."""
    poly = check_footprint(footprint)
    return float(np.sqrt((poly * poly).sum(axis=1)).max())


@dataclass(frozen=True)
class MonitorParams:
    """Parameters of :class:`CollisionMonitor` (Nav2 collision_monitor's, for one polygon).

    Attributes:
        footprint: the robot's outline in base_link, (K, 2) m (default: the MSSR's body).
        stop_margin: width of the stop zone around the footprint, m.
        slowdown_margin: width of the slowdown zone around the footprint, m.
        slowdown_ratio: speed factor in the slowdown zone (0..1).
        time_before_collision: approach horizon, s (0: no approach check).
        simulation_dt: step of the approach simulation, s.
        min_points: points needed in a zone before it acts (noise rejection).
        min_approach_speed: an approach-scaled command whose fastest footprint point
            would move slower than this is a stop instead (no endless creeping), m/s.
    """

    footprint: tuple[tuple[float, float], ...] = MSSR_FOOTPRINT
    stop_margin: float = 0.05
    slowdown_margin: float = 0.3
    slowdown_ratio: float = 0.5
    time_before_collision: float = 1.5
    simulation_dt: float = 0.1
    min_points: int = 1
    min_approach_speed: float = 0.02
    _poly: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        poly = check_footprint(self.footprint)
        object.__setattr__(self, "footprint", tuple((float(x), float(y)) for x, y in poly))
        object.__setattr__(self, "_poly", poly)
        stop = check_nonnegative(self.stop_margin, "stop_margin (m)")
        slow = check_nonnegative(self.slowdown_margin, "slowdown_margin (m)")
        if slow < stop:
            raise ConfigurationError(
                f"slowdown_margin {slow!r} m must be >= stop_margin {stop!r} m")
        check_finite(self.slowdown_ratio, "slowdown_ratio", min=0.0, max=1.0)
        check_nonnegative(self.time_before_collision, "time_before_collision (s)")
        check_positive(self.simulation_dt, "simulation_dt (s)")
        check_int(self.min_points, "min_points", min=1)
        check_nonnegative(self.min_approach_speed, "min_approach_speed (m/s)")

    @property
    def polygon(self) -> FloatArray:
        """The footprint as a read-only (K, 2) array."""
        return self._poly

    @property
    def radius(self) -> float:
        """The footprint's circumscribed radius, m."""
        return float(np.sqrt((self._poly * self._poly).sum(axis=1)).max())


@dataclass(frozen=True, slots=True)
class MonitorState:
    """What the monitor did to the last command.

    Attributes:
        action: ``"free"`` (passed as it was), ``"slow"`` (scaled) or ``"stop"``.
        nearest_m: distance of the nearest obstacle point from the footprint, m (negative:
            inside it; inf: none within reach).
        sensor: which sensor saw that point (``"laser"``, ``"3d"``, ``"sonar"``, ``"map"``
            (an occupied cell of the grid), or ``""``).
        scale: the factor applied to v and omega (0..1).
        reason: one line saying why (empty when free).
    """

    action: str
    nearest_m: float
    sensor: str
    scale: float
    reason: str = ""

    def as_dict(self) -> dict[str, object]:
        """For a status line or JSON (nearest_m None when nothing is within reach)."""
        return {"action": self.action,
                "nearest_m": round(self.nearest_m, 3) if math.isfinite(self.nearest_m) else None,
                "sensor": self.sensor, "scale": round(self.scale, 3), "reason": self.reason}


_FREE = MonitorState("free", math.inf, "", 1.0)


class CollisionMonitor:
    """Filters (v, omega) commands against obstacle points (see the module docstring).

    Args:
        params: zones and horizon (:class:`MonitorParams`).

    Attributes:
        state: the last :class:`MonitorState`.
        stops: how many times the action went to ``"stop"`` from another.
    """

    def __init__(self, params: MonitorParams | None = None) -> None:
        self.params = params if params is not None else MonitorParams()
        p = self.params
        self._steps = max(1, math.ceil(p.time_before_collision / p.simulation_dt - 1e-9))
        self._out = np.empty(3)
        self.state = _FREE
        self.stops = 0

    def filter(self, v: float, omega: float,
               obstacles: Obstacles | None) -> tuple[float, float, MonitorState]:
        """The command (v m/s, omega rad/s) made safe against ``obstacles`` (base_link;
        None: no obstacle data). Returns (v, omega, state)."""
        v = check_finite(v, "v (m/s)")
        omega = check_finite(omega, "omega (rad/s)")
        prev = self.state.action
        st, v, omega = self._filter(v, omega, obstacles)
        if st.action == "stop" and prev != "stop":
            self.stops += 1
        self.state = st
        return v, omega, st

    def _filter(self, v: float, omega: float,
                obstacles: Obstacles | None) -> tuple[MonitorState, float, float]:
        p = self.params
        if obstacles is None:
            if v > 0.0:
                return (MonitorState("stop", math.nan, "", 0.0,
                                     "no obstacle data: forward motion blocked"), 0.0, omega)
            return MonitorState("free", math.nan, "", 1.0, "no obstacle data"), v, omega
        if not isinstance(obstacles, Obstacles):
            raise ConfigurationError(
                f"obstacles must be Obstacles or None, got {type(obstacles).__name__}")
        if len(obstacles) == 0:
            return _FREE, v, omega
        T = p.time_before_collision
        reach = p.radius + p.slowdown_margin + abs(v) * T + 1e-6
        out = self._out
        # the nearest point now, and after the first simulated step
        i0 = _k.sweep(obstacles.points, p.polygon, reach, v, omega, p.simulation_dt,
                      1, -math.inf, out)
        if i0 < 0:
            return _FREE, v, omega
        d0, d1 = float(out[0]), float(out[1])
        sensor = ObstacleSource(int(obstacles.sources[i0])).label
        moving = v != 0.0 or omega != 0.0
        approaching = moving and d1 < d0 - 1e-6
        receding = moving and d1 > d0 + 1e-6
        scale = 1.0
        reason = ""
        if moving and d0 < p.stop_margin and self._count(obstacles, p.stop_margin) >= p.min_points:
            if approaching:
                return (MonitorState("stop", d0, sensor, 0.0,
                                     f"stop zone: {sensor} obstacle {d0:.2f} m away"), 0.0, 0.0)
            scale = p.slowdown_ratio
            reason = f"stop zone: moving away from a {sensor} obstacle {d0:.2f} m away"
        elif (moving and d0 < p.slowdown_margin and not receding
              and self._count(obstacles, p.slowdown_margin) >= p.min_points):
            scale = p.slowdown_ratio
            reason = f"slowdown zone: {sensor} obstacle {d0:.2f} m away"
        if moving and T > 0.0:
            threshold = min(p.stop_margin, d0 - 1e-6)
            _k.sweep(obstacles.points, p.polygon, reach, v, omega, p.simulation_dt,
                     self._steps, threshold, out)
            t_hit = float(out[2])
            if t_hit < T:
                s = t_hit / T
                # creeping up on it is stopping short of it (a deliberate, steady stop)
                if s * (abs(v) + abs(omega) * p.radius) < p.min_approach_speed:
                    s = 0.0
                if s < scale:
                    scale = s
                    reason = f"approach: {sensor} obstacle would be reached in {t_hit:.1f} s"
        if scale >= 1.0:
            return MonitorState("free", d0, sensor, 1.0), v, omega
        action = "stop" if scale <= 0.0 else "slow"
        return MonitorState(action, d0, sensor, scale, reason), v * scale, omega * scale

    def _count(self, obstacles: Obstacles, margin: float) -> int:
        """How many points lie within ``margin`` of the footprint (only when min_points > 1)."""
        if self.params.min_points == 1:
            return 1
        p = self.params
        return int(_k.count_within(obstacles.points, p.polygon, p.radius + margin + 1e-6,
                                   margin))
