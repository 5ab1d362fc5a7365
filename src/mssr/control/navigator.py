"""The navigator: a goal -> a global plan -> the local planner -> reached or failed.

A pure state machine: the runtime calls :meth:`Navigator.step` once per control cycle with
the time, the robot's pose, the newest obstacle points (``base_link``) and the newest
occupancy grid, and gets the command (v, omega) and a frozen :class:`NavState`. The
collision monitor still filters the command in the runtime.

States: ``idle`` (no goal) -> ``planning`` -> ``driving`` -> ``reached`` or ``failed``
(with a reason). While driving it

* replans on the grid inflated by the footprint's circumscribed radius plus ``inflation``
  at least every ``replan_period`` s and at once when a newer grid blocks the path ahead;
  a start that lies inside the inflation band (the robot came near something) is planned
  out of it first;
* drives with the DWA local planner (:mod:`mssr.control.local_planner`);
* when the distance left has not shrunk by ``progress_distance`` for ``progress_timeout``
  s, recovers: turns in place (``recovery_turn`` rad, towards the freer side), backs off
  (``backoff_distance`` m), replans; after ``recoveries`` recoveries without progress it
  fails with the reason;
* fails at once when the first plan finds no path (an unreachable goal, a goal in or near
  an obstacle, outside the map), and when ``replan_failures`` replans in a row find none
  (the map learnt since shows the goal is unreachable), and after ``timeout`` s (0: never).

The goal is reached within ``goal_tolerance`` m, then (when the goal has a yaw) turned to
within ``yaw_tolerance``. A new goal replaces the old; :meth:`cancel` stops.

Units: m, s, rad, m/s, rad/s; poses (x, y, yaw) in the map frame (REP-105).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_int, check_nonnegative, check_positive
from mssr.control.local_planner import DwaParams, DwaPlanner, carrot_on_path
from mssr.control.monitor import MSSR_FOOTPRINT, check_footprint
from mssr.control.planner import GridPlanner, path_length
from mssr.errors import ConfigurationError
from mssr.perception.grid import GridMap
from mssr.perception.scan import Obstacles, check_pose

__all__ = ["NAV_STATES", "NavState", "Navigator", "NavigatorParams"]

FloatArray = npt.NDArray[np.float64]

#: the navigator's states
NAV_STATES = ("idle", "planning", "driving", "reached", "failed")


@dataclass(frozen=True)  # not slots: tight_radii is a cached_property
class NavigatorParams:
    """Parameters of :class:`Navigator` (names as the config's ``[navigation]`` table).

    Attributes:
        footprint: the body's outline in base_link, m.
        inflation: clearance the global planner keeps beyond the footprint's radius, m.
        replan_period: longest time between two global plans, s.
        goal_tolerance: reached within this distance, m; yaw_tolerance: and this yaw, rad.
        progress_timeout: no progress for this long starts a recovery, s.
        progress_distance: progress means this much less distance left, m.
        recoveries: recoveries before navigation fails.
        timeout: navigation fails after this long, s (0: never).
        replan_failures: failed replans in a row (after a first good plan) that fail it.
        grid_period: a new grid object is taken at most this often, s (each costs an
            inflation; a runtime that hands a fresh snapshot every cycle stays cheap).
        recovery_turn: the recovery's turn in place, rad; recovery_turn_rate: rad/s.
        backoff_distance: the recovery's back-off, m; backoff_speed: m/s.
        occupied_threshold: grid cells at or above this (percent) are obstacles.
        unknown_is_free: plan through unknown cells.
        cost_distance: the global plans prefer cells farther than ``radius`` +
            ``cost_distance`` from obstacles, m (the planner's ``cost_radius``: a cost
            gradient, as Nav2's inflation layer; 0: shortest paths that graze the band).
        cost_weight: the planner's ``cost_weight``.
        local: the local planner's parameters (the robot's limits live there).
    """

    footprint: tuple[tuple[float, float], ...] = MSSR_FOOTPRINT
    inflation: float = 0.1
    replan_period: float = 1.0
    goal_tolerance: float = 0.15
    yaw_tolerance: float = 0.2
    progress_timeout: float = 5.0
    progress_distance: float = 0.1
    recoveries: int = 3
    timeout: float = 0.0
    replan_failures: int = 3
    grid_period: float = 0.5
    recovery_turn: float = math.pi / 2
    recovery_turn_rate: float = 0.6
    backoff_distance: float = 0.2
    backoff_speed: float = 0.1
    occupied_threshold: int = 65
    unknown_is_free: bool = True
    cost_distance: float = 0.3
    cost_weight: float = 3.0
    local: DwaParams = field(default_factory=DwaParams)

    def __post_init__(self) -> None:
        poly = check_footprint(self.footprint)
        object.__setattr__(self, "footprint", tuple((float(x), float(y)) for x, y in poly))
        check_nonnegative(self.inflation, "inflation (m)")
        for name in ("replan_period", "goal_tolerance", "yaw_tolerance", "progress_timeout",
                     "progress_distance", "recovery_turn", "recovery_turn_rate",
                     "backoff_speed"):
            check_positive(getattr(self, name), name)
        check_nonnegative(self.backoff_distance, "backoff_distance (m)")
        check_nonnegative(self.timeout, "timeout (s)")
        check_nonnegative(self.grid_period, "grid_period (s)")
        check_nonnegative(self.cost_distance, "cost_distance (m)")
        check_nonnegative(self.cost_weight, "cost_weight")
        check_int(self.recoveries, "recoveries", min=0)
        check_int(self.replan_failures, "replan_failures", min=1)
        check_int(self.occupied_threshold, "occupied_threshold", min=1, max=100)
        if not isinstance(self.local, DwaParams):
            raise ConfigurationError(f"local must be DwaParams, got {self.local!r}")
        if self.local.footprint != self.footprint:
            object.__setattr__(self, "local", _with_footprint(self.local, self.footprint))

    @property
    def radius(self) -> float:
        """The planning radius: the footprint's circumscribed radius plus the inflation, m."""
        poly = np.asarray(self.footprint)
        return float(np.sqrt((poly * poly).sum(axis=1)).max()) + self.inflation

    @functools.cached_property
    def tight_radii(self) -> tuple[float, ...]:
        """The radii tried, smallest last, when the goal is unreachable at :attr:`radius`:
        the circumscribed radius, then the inscribed one plus 10 cm (room for the
        monitor's stop zone), then plus 2 cm, m."""
        poly = check_footprint(self.footprint)
        circ = float(np.sqrt((poly * poly).sum(axis=1)).max())
        k = poly.shape[0]
        inscribed = float(min(-_edge_distance(poly, i) for i in range(k)))
        out = [r for r in (circ, inscribed + 0.1, inscribed + 0.02) if r < self.radius - 1e-9]
        return tuple(sorted(set(out), reverse=True))


def _edge_distance(poly: FloatArray, i: int) -> float:
    """Signed distance of base_link from the line of edge i (negative: on the inside)."""
    a, b = poly[i], poly[(i + 1) % poly.shape[0]]
    e = b - a
    n = math.hypot(e[0], e[1])
    cross = float((e[0] * (0.0 - a[1]) - e[1] * (0.0 - a[0])) / n)
    ccw = 0.5 * float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1)
                             - np.roll(poly[:, 0], -1) * poly[:, 1])) > 0
    return -cross if ccw else cross


def _with_footprint(p: DwaParams, fp: tuple[tuple[float, float], ...]) -> DwaParams:
    from dataclasses import replace

    return replace(p, footprint=fp)


@dataclass(frozen=True, slots=True)
class NavState:
    """The navigator's state after a step.

    Attributes:
        state: one of :data:`NAV_STATES`.
        reason: why it failed, or what it is doing ("" when nothing to say).
        goal: (x, y, yaw or None) in the map frame, or None.
        distance_remaining_m: along the path (straight line before a plan), m.
        time_s: since the goal was given, s.
        path_length_m: the current plan's length, m (0 before one).
        recoveries: recoveries so far for this goal.
        replans: global plans made for this goal.
    """

    state: str
    reason: str = ""
    goal: tuple[float, float, float | None] | None = None
    distance_remaining_m: float = 0.0
    time_s: float = 0.0
    path_length_m: float = 0.0
    recoveries: int = 0
    replans: int = 0

    def as_dict(self) -> dict[str, object]:
        """For a status line, the run summary or JSON."""
        return {"state": self.state, "reason": self.reason,
                "goal": None if self.goal is None else list(self.goal),
                "distance_remaining_m": round(self.distance_remaining_m, 3),
                "time_s": round(self.time_s, 3), "path_length_m": round(self.path_length_m, 3),
                "recoveries": self.recoveries, "replans": self.replans}


class Navigator:
    """Drives to one goal at a time (see the module docstring).

    Attributes:
        path: the current global plan, (N, 2) map-frame points (None without one): what
            the runtime publishes as ``/plan``.
        state: the last :class:`NavState`.
        grid_updates: how many new grids it has taken (each an inflation).
    """

    def __init__(self, params: NavigatorParams | None = None) -> None:
        self.params = params if params is not None else NavigatorParams()
        self.local = DwaPlanner(self.params.local)
        self.path: FloatArray | None = None
        self.state = NavState("idle")
        self._goal: tuple[float, float, float | None] | None = None
        self._reset()

    def _reset(self) -> None:
        self._t0: float | None = None
        self._last_plan = -math.inf
        self._planner: GridPlanner | None = None
        self._grid: GridMap | None = None
        self._grid_t = -math.inf
        self._tight: dict[float, GridPlanner] = {}
        self._tight_grid: GridMap | None = None
        self._fails = 0
        self._best = math.inf
        self._t_best = 0.0
        self._recoveries = 0
        self._replans = 0
        self.grid_updates = 0
        self._recovery: tuple[str, float, float] | None = None  # (phase, until, sign)
        self._yaw_best: tuple[float, float] | None = None  # (|yaw error|, when)
        self._cmd = (0.0, 0.0)
        self.path = None

    # -- goals --------------------------------------------------------------------------

    def set_goal(self, x: float, y: float, yaw: float | None = None) -> None:
        """Drive to (x, y) m in the map frame (and turn to ``yaw`` rad there, if given);
        replaces any goal."""
        g = (check_finite(x, "goal x (m)"), check_finite(y, "goal y (m)"),
             None if yaw is None else check_finite(yaw, "goal yaw (rad)"))
        self._reset()
        self._goal = g
        self.state = NavState("planning", "", g)

    def cancel(self) -> None:
        """Stop: back to idle (the next step commands (0, 0))."""
        self._reset()
        self._goal = None
        self.state = NavState("idle", "cancelled")

    @property
    def active(self) -> bool:
        """True while planning or driving."""
        return self.state.state in ("planning", "driving")

    # -- the cycle ----------------------------------------------------------------------

    def _finish(self, state: str, reason: str, now: float, remaining: float
                ) -> tuple[float, float, NavState]:
        self.state = NavState(state, reason, self._goal, remaining, self._elapsed(now),
                              path_length(self.path) if self.path is not None else 0.0,
                              self._recoveries, self._replans)
        self._cmd = (0.0, 0.0)
        return 0.0, 0.0, self.state

    def _elapsed(self, now: float) -> float:
        return 0.0 if self._t0 is None else now - self._t0

    def _plan(self, now: float, pose: tuple[float, float, float],
              grid: GridMap | None) -> str:
        """Replan; returns "" or the reason there is no path."""
        assert self._goal is not None
        gx, gy, _ = self._goal
        self._last_plan = now
        self._replans += 1
        if grid is None:
            self.path = np.array([[pose[0], pose[1]], [gx, gy]])
            return ""
        if self._planner is None or grid is not self._grid:
            self._planner = self._make_planner(grid, self.params.radius)
            self._grid = grid
            self.grid_updates += 1
        start, goal = (pose[0], pose[1]), (gx, gy)
        # At the planning radius (a start or goal inside the inflation band joined to the
        # free cells by at most the band's width); then, for a tight passage, at the
        # footprint's circumscribed radius without the margin and at the inscribed one
        # plus a margin (a square body fits through going straight; the local planner and
        # the monitor check the real polygon).
        first = self._planner.plan(start, goal, escape_start=True, escape_goal=True,
                                   max_escape=self.params.radius)
        res = first
        tiers = self.params.tight_radii
        if tiers and "occupied" not in first.reason and "outside" not in first.reason:
            # the tightest radius first: a way round at a wider radius may be far longer
            # than the way through a door the body fits (a 1 m door: closed at 0.6 m and
            # at 0.5 m, open at 0.45 m; the way round may lead through the unknown outside
            # a building); the widest radius whose path is not much longer wins
            tight = self._tight_planner(grid, tiers[-1]).plan(
                start, goal, escape_start=True, escape_goal=True, max_escape=tiers[-1])
            if tight.ok and not (first.ok and first.length_m <= self._detour(tight.length_m)):
                res = tight
                for radius in tiers[:-1]:
                    alt = self._tight_planner(grid, radius).plan(
                        start, goal, escape_start=True, escape_goal=True, max_escape=radius)
                    if alt.ok and alt.length_m <= self._detour(tight.length_m):
                        res = alt
                        break
        if not res.ok:
            return first.reason
        self.path = np.array(res.points)
        return ""

    @staticmethod
    def _detour(length: float) -> float:
        """The longest path worth its wider clearance, against a tight path of ``length``
        m: 20 % and 1 m longer, m."""
        return 1.2 * length + 1.0

    def _tight_planner(self, grid: GridMap, radius: float) -> GridPlanner:
        """The planner of ``grid`` at a tight ``radius`` (kept while the grid is the same)."""
        if self._tight_grid is not grid:
            self._tight = {}
            self._tight_grid = grid
        planner = self._tight.get(radius)
        if planner is None:
            planner = self._tight[radius] = self._make_planner(grid, radius)
        return planner

    def _make_planner(self, grid: GridMap, radius: float) -> GridPlanner:
        p = self.params
        return GridPlanner(grid, radius=radius, occupied_threshold=p.occupied_threshold,
                           unknown_is_free=p.unknown_is_free,
                           cost_radius=p.radius + p.cost_distance if p.cost_distance else 0.0,
                           cost_weight=p.cost_weight)

    def _blocked_ahead(self, grid: GridMap | None, seg: int) -> bool:
        if grid is None or self.path is None or grid is self._grid:
            return False
        planner = self._make_planner(grid, self.params.radius)
        self._planner, self._grid = planner, grid
        self.grid_updates += 1
        p = self.path
        return any(not planner.segment_free(p[k], p[k + 1]) for k in range(seg + 1, len(p) - 1))

    def step(
        self,
        now: float,
        pose: Sequence[float],
        obstacles: Obstacles,
        grid: GridMap | None = None,
        *,
        velocity: Sequence[float] | None = None,
    ) -> tuple[float, float, NavState]:
        """One control cycle.

        Args:
            now: the time, s (any monotonic clock: the runtime's, simulated or not).
            pose: the robot's (x, y, yaw) in the map frame, m, rad.
            obstacles: the newest obstacle points in base_link.
            grid: the newest occupancy grid (None: plan straight at the goal). Pass the
                same object until the map changes: a new object costs an inflation (taken
                at most every ``grid_period`` s).
            velocity: the robot's (v, omega) (None: the last command).

        Returns:
            (v m/s, omega rad/s, state).
        """
        now = check_finite(now, "now (s)")
        x, y, th = check_pose(pose)
        if not isinstance(obstacles, Obstacles):
            raise ConfigurationError(
                f"obstacles must be Obstacles, got {type(obstacles).__name__}")
        if grid is not None and not isinstance(grid, GridMap):
            raise ConfigurationError(f"grid must be a GridMap or None, got {grid!r}")
        if not self.active or self._goal is None:
            self._cmd = (0.0, 0.0)
            return 0.0, 0.0, self.state
        p = self.params
        if self._t0 is None:
            self._t0 = now
            self._t_best = now
        gx, gy, gyaw = self._goal
        d_goal = math.hypot(gx - x, gy - y)
        if p.timeout > 0.0 and self._elapsed(now) > p.timeout:
            return self._finish("failed", f"timeout: goal not reached in {p.timeout:g} s", now,
                                d_goal)
        # a new map at most every grid_period s (each costs an inflation)
        if (grid is not None and self._grid is not None and grid is not self._grid
                and now - self._grid_t < p.grid_period):
            grid = self._grid
        elif grid is not None and grid is not self._grid:
            self._grid_t = now
        # global plan
        seg = 0
        if self.path is not None:
            _, seg, _ = carrot_on_path(self.path, x, y, 0.0)
        need = (self.path is None or now - self._last_plan >= p.replan_period
                or self._blocked_ahead(grid, seg))
        replanned = False
        if need and self._recovery is None:
            why = self._plan(now, (x, y, th), grid)
            if why and self.path is not None and why.startswith("start ("):
                # the robot is deep in the inflation band (it squeezed past something):
                # that says nothing about the goal; drive on along the last plan (the
                # local planner and the monitor check the real body)
                why = ""
            elif why:
                self._fails += 1
                if self.state.state == "planning" or self._fails >= p.replan_failures:
                    return self._finish("failed", why, now, d_goal)
            else:
                self._fails = 0
                replanned = True
        assert self.path is not None
        _, seg, remain = carrot_on_path(self.path, x, y, 0.0)
        nx, ny = self._nearest(x, y)
        remaining = remain + math.hypot(x - nx, y - ny)
        if replanned and remaining > self._best + p.progress_distance:
            # the map showed the way is longer than thought: progress counts from here
            self._best, self._t_best = remaining, now
        # reached?
        if d_goal <= p.goal_tolerance:
            if gyaw is None:
                return self._finish("reached", "", now, d_goal)
            err = math.atan2(math.sin(gyaw - th), math.cos(gyaw - th))
            if abs(err) <= p.yaw_tolerance:
                return self._finish("reached", "", now, d_goal)
            # progress of the turn: the yaw error shrinking by 0.05 rad
            if self._yaw_best is None or abs(err) < self._yaw_best[0] - 0.05:
                self._yaw_best = (abs(err), now)
            elif now - self._yaw_best[1] > p.progress_timeout:
                return self._finish(
                    "failed", f"at the goal but the turn to its yaw is blocked ({abs(err):.2f} "
                    f"rad off for {p.progress_timeout:g} s)", now, d_goal)
            w = math.copysign(min(p.local.max_turn_rate, max(0.2, 1.5 * abs(err))), err)
            return self._emit(0.0, w, "turning to the goal's yaw", now, remaining)
        # progress and recovery
        if remaining < self._best - p.progress_distance:
            self._best = remaining
            self._t_best = now
        if self._recovery is not None:
            return self._recover(now, remaining, obstacles, (x, y, th))
        if now - self._t_best > p.progress_timeout:
            if self._recoveries >= p.recoveries:
                return self._finish(
                    "failed", f"no progress for {p.progress_timeout:g} s after "
                    f"{self._recoveries} recoveries ({remaining:.2f} m from the goal)", now,
                    remaining)
            self._recoveries += 1
            pts = obstacles.points
            left = int((pts[:, 1] > 0).sum()) if len(obstacles) else 0
            sign = -1.0 if left > len(obstacles) - left else 1.0
            self._recovery = ("turn", now + p.recovery_turn / p.recovery_turn_rate, sign)
            return self._recover(now, remaining, obstacles, (x, y, th))
        vel = self._cmd if velocity is None else (check_finite(velocity[0], "velocity v"),
                                                  check_finite(velocity[1], "velocity omega"))
        lp = self.local.compute((x, y, th), vel, self.path, obstacles, goal_distance=remaining)
        why = "" if lp.ok else "blocked: no safe command"
        return self._emit(lp.v, lp.omega, why, now, remaining)

    def _nearest(self, x: float, y: float) -> FloatArray:
        assert self.path is not None
        p = self.path
        if p.shape[0] == 1:
            return np.asarray(p[0])
        a, b = p[:-1], p[1:]
        e = b - a
        ll = np.maximum((e * e).sum(axis=1), 1e-18)
        t = np.clip(((x - a[:, 0]) * e[:, 0] + (y - a[:, 1]) * e[:, 1]) / ll, 0.0, 1.0)
        q = a + t[:, None] * e
        out: FloatArray = q[int(np.argmin(((q - (x, y)) ** 2).sum(axis=1)))]
        return out

    def _behind_seen_free(self, pose: tuple[float, float, float]) -> bool:
        """True when the map has seen free every cell the body would sweep backing off
        ``backoff_distance`` from ``pose`` (or there is no map): what no sensor has seen
        behind the robot (the laser looks forward, the rear sonars' cones miss a post
        behind a corner) is not backed into."""
        g = self._grid
        if g is None:
            return True
        p = self.params
        poly = np.asarray(p.footprint)
        step = 0.5 * g.resolution
        back = float(poly[:, 0].min())
        bx = np.arange(back - p.backoff_distance - 0.05, back + 1e-9, step)
        by = np.arange(float(poly[:, 1].min()), float(poly[:, 1].max()) + 1e-9, step)
        gx, gy = np.meshgrid(bx, by)
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        wx = x + c * gx - s * gy
        wy = y + s * gx + c * gy
        cols = np.floor((wx - g.origin[0]) / g.resolution).astype(np.int64)
        rows = np.floor((wy - g.origin[1]) / g.resolution).astype(np.int64)
        if (cols < 0).any() or (rows < 0).any() or (cols >= g.width).any() or (
                rows >= g.height).any():
            return False
        v = np.asarray(g.data)[rows, cols]
        return bool(((v >= 0) & (v < p.occupied_threshold)).all())

    def _recover(self, now: float, remaining: float, obstacles: Obstacles,
                 pose: tuple[float, float, float]) -> tuple[float, float, NavState]:
        assert self._recovery is not None
        p = self.params
        phase, until, sign = self._recovery
        if phase == "turn":
            if now < until:
                return self._emit(0.0, sign * p.recovery_turn_rate,
                                  f"recovery {self._recoveries}: turning in place", now,
                                  remaining)
            # back off only into what the map has seen free
            phase = "back" if self._behind_seen_free(pose) else "replan"
            until = now + p.backoff_distance / p.backoff_speed
            self._recovery = (phase, until, sign)
        if phase == "back" and now < until:
            return self._emit(-p.backoff_speed, 0.0,
                              f"recovery {self._recoveries}: backing off", now, remaining)
        # replan and carry on
        self._recovery = None
        self._t_best = now
        self._best = remaining
        self._last_plan = -math.inf
        self._grid = None
        return self._emit(0.0, 0.0, f"recovery {self._recoveries}: replanning", now, remaining)

    def _emit(self, v: float, w: float, reason: str, now: float, remaining: float
              ) -> tuple[float, float, NavState]:
        self._cmd = (v, w)
        self.state = NavState("driving", reason, self._goal, remaining, self._elapsed(now),
                              path_length(self.path) if self.path is not None else 0.0,
                              self._recoveries, self._replans)
        return v, w, self.state
