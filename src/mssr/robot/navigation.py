"""The runtime's eyes, its collision monitor and its navigation to a goal: what the laser,
the 3D sweep and the sonars say, turned into obstacle points for
:class:`~mssr.control.monitor.CollisionMonitor` (which filters every command, whatever its
source) and into the occupancy grid (``/map``), with the object boundaries of each scan
(``/obstacles``); and :class:`GoalNavigation`, the runtime's
:class:`~mssr.control.navigator.Navigator` (a goal -> ``/plan`` -> commands -> reached or
failed), fed with those obstacles and that grid.

:class:`RuntimePerception` is one per :class:`~mssr.robot.loop.Runtime`. Each cycle the
loop hands it the newest scan, 3D sweep and sonar sweep with the EKF pose
(:meth:`RuntimePerception.perceive`); a scan's and a sweep's points are kept in the world
frame and re-placed around the robot every cycle until a newer one comes (or they are
``stale_after`` s old), so the monitor judges the robot's pose now, not the scan's.

Units: m, s, rad; poses (x, y, yaw) in the world frame (REP-105 ``map``: the EKF's frame).
"""

from __future__ import annotations

import collections
import math
import threading
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr.control.local_planner import DwaParams
from mssr.control.monitor import CollisionMonitor, MonitorParams, MonitorState
from mssr.control.navigator import Navigator, NavigatorParams, NavState
from mssr.drivers.board.regmap import SONAR_MOUNTS
from mssr.messages import Header, LaserScan, RadiationType, Range, SonarSweep
from mssr.perception import (
    Boundaries,
    GridMap,
    Obstacles,
    ObstacleSource,
    OccupancyGridMap,
    cloud_obstacles,
    extract_boundaries,
    load_map,
    scan_points,
    sonar_arc,
    sonar_obstacles,
)
from mssr.robot.config import RobotConfig

__all__ = ["GoalNavigation", "RuntimePerception", "monitor_params", "navigator_params"]

FloatArray = npt.NDArray[np.float64]

#: the navigation grid spans a simulated map world up to this many cells a side
_MAX_SPAN_CELLS = 1000

#: the middle of each sonar cone that enters the grid, rad (the monitor takes the whole
#: cone: the whole 30 degree arc of an echo off a wall or a door post closes 1.2 m
#: corridors in the map)
_GRID_SONAR_FOV = math.radians(10.0)

#: a grid cell with more log-odds than this (p > 0.65) is an obstacle
_OCCUPIED_LOGODDS = math.log(0.65 / 0.35)


def monitor_params(config: RobotConfig) -> MonitorParams:
    """The collision monitor's parameters of ``config`` (``[robot] footprint``,
    ``[monitor]``)."""
    m = config.monitor
    return MonitorParams(
        footprint=config.robot.footprint, stop_margin=m.stop_margin,
        slowdown_margin=m.slowdown_margin, slowdown_ratio=m.slowdown_ratio,
        time_before_collision=m.time_before_collision, simulation_dt=m.simulation_dt,
        min_points=m.min_points,
    )


def navigator_params(config: RobotConfig) -> NavigatorParams:
    """The navigator's parameters of ``config`` (``[navigation]``, the footprint, and the
    robot's ``[limits]`` and loop period for the local planner)."""
    nav = config.navigation
    lim = config.limits
    local = DwaParams(
        footprint=config.robot.footprint, max_speed=min(lim.max_speed, lim.max_wheel_speed),
        max_turn_rate=lim.max_turn_rate, period=config.loop.period, horizon=nav.horizon,
    )
    return NavigatorParams(
        footprint=config.robot.footprint, inflation=nav.inflation,
        replan_period=nav.replan_period, goal_tolerance=nav.goal_tolerance,
        yaw_tolerance=nav.yaw_tolerance, progress_timeout=nav.progress_timeout,
        progress_distance=nav.progress_distance, recoveries=nav.recoveries,
        timeout=nav.timeout, local=local,
    )


#: sonar data older than this (s) no longer counts (the board is polled every cycle: a
#: poll or two without the sensor board's answer is not yet blindness)
_SONAR_STALE_S = 0.5


@dataclass
class _Held:
    """Obstacle points in the world frame from one scan or sweep, and when they came."""

    world: FloatArray
    source: int
    t: float


def _to_base(world: FloatArray, pose: tuple[float, float, float]) -> FloatArray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx = world[:, 0] - x
    dy = world[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def _to_world(base: FloatArray, pose: tuple[float, float, float]) -> FloatArray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.column_stack([x + c * base[:, 0] - s * base[:, 1],
                            y + s * base[:, 0] + c * base[:, 1]])


class RuntimePerception:
    """Obstacles for the monitor, the occupancy grid and the boundaries of one runtime.

    Args:
        config: the runtime's config (``[robot] footprint``, ``[monitor]``,
            ``[navigation]``: the grid's resolution and extent, a prior map; the LMS mount).
        stale_after: laser points older than this no longer count, s (3D points: the
            pitching scanner's ``period``, in which two whole sweeps come, or this).

    Attributes:
        monitor: the collision monitor (its ``state``, ``stops``).
        grid: the occupancy grid mapping (from the EKF pose).
        boundaries: the newest scan's object boundaries in the world frame, or None.
        prior: the prior map (``navigation.map``), or None.
    """

    def __init__(self, config: RobotConfig, *, stale_after: float = 1.0) -> None:
        self.config = config
        self.monitor = CollisionMonitor(monitor_params(config))
        nav = config.navigation
        self.prior: GridMap | None = load_map(nav.map) if nav.map else None
        if self.prior is not None:
            self.grid = OccupancyGridMap.like(self.prior)
        else:
            x0, y0, _ = config.robot.initial_pose
            w, h = nav.size
            xmin, ymin, xmax, ymax = x0 - w / 2.0, y0 - h / 2.0, x0 + w / 2.0, y0 + h / 2.0
            if config.sim.world and config.simulated:
                # a simulated map world: the grid spans it too (its extent, not its content)
                world = load_map(config.sim.world)
                wx0, wy0, wx1, wy1 = world.extent
                xmin, ymin = min(xmin, wx0), min(ymin, wy0)
                xmax, ymax = max(xmax, wx1), max(ymax, wy1)
                # at most _MAX_SPAN_CELLS cells a side around the start: the grid is mapped,
                # snapshot and inflated every second
                half = 0.5 * _MAX_SPAN_CELLS * nav.resolution
                xmin, xmax = max(xmin, x0 - half), min(xmax, x0 + half)
                ymin, ymax = max(ymin, y0 - half), min(ymax, y0 + half)
            self.grid = OccupancyGridMap(xmax - xmin, ymax - ymin, nav.resolution,
                                         (xmin, ymin))
        lms = config.lms
        self.lms_mount = lms.mount if lms is not None else None
        self.stale_after = float(stale_after)
        pitching = config.device("lms_pitching")
        period = getattr(pitching, "period", 0.0)
        self._stale = {int(ObstacleSource.LASER): self.stale_after,
                       int(ObstacleSource.POINTS3D): max(self.stale_after, float(period))}
        #: s a whole sweep takes (half the pitching period): a sweep is placed with the
        #: pose of its first scan, so that driving on during it never makes its points
        #: look farther away than they are
        self._sweep_time = 0.5 * float(period)
        self._poses: collections.deque[tuple[float, tuple[float, float, float]]] = (
            collections.deque())
        self.boundaries: Boundaries | None = None
        self._held: list[_Held] = []
        self._sonar: Obstacles | None = None
        self._sonar_counter: int | None = None
        #: per configured obstacle source: when its newest data came (loop time, s) and
        #: the intervals between its last few, s (Nav2's source_timeout: a configured source
        #: whose data is late blocks forward motion; see :meth:`blind`)
        self._seen: dict[int, float] = {}
        self._gaps: dict[int, collections.deque[float]] = {}
        self._timeout: dict[int, float] = {}  # from the gaps (_saw), s
        self._sources: list[int] = []
        if (lms is not None) and config.monitor.laser:
            self._sources.append(int(ObstacleSource.LASER))
        if pitching is not None and config.monitor.laser:
            self._sources.append(int(ObstacleSource.POINTS3D))
        if config.board is not None and config.monitor.sonar:
            self._sources.append(int(ObstacleSource.SONAR))
        self._stale[int(ObstacleSource.SONAR)] = _SONAR_STALE_S
        self._arcs: dict[int, tuple[tuple[float, bool, float], FloatArray]] = {}
        #: the obstacles of the last (t, pose) asked for, until new data comes
        self._cached: tuple[tuple[float, tuple[float, float, float]], Obstacles | None] | None = (
            None)
        self.has_sensors = (config.board is not None and config.monitor.sonar) or (
            (lms is not None or pitching is not None) and config.monitor.laser)
        self._warm_up()

    def _warm_up(self) -> None:
        """Run every perception step once on throwaway data, so that compiling the numba
        kernels (seconds from a cold cache) happens now, not in the first cycles."""
        n = 19
        scan = LaserScan(Header(0, "laser"), -math.pi / 2, math.pi / 2, math.pi / (n - 1),
                         0.0, 0.2, 0.1, 8.0,
                         np.array([1.0, 2.0, np.inf, np.nan] * 4 + [1.5, 1.6, 1.7],
                                  dtype=np.float32))
        echo = Range(Header(0, "sonar"), RadiationType.ULTRASOUND, 0.5, 0.03, 4.0, 1.0)
        sweep = SonarSweep(Header(0, "base_link"), (echo,) * len(SONAR_MOUNTS), 1, False)
        grid = OccupancyGridMap(2.0, 2.0, 0.1, (-1.0, -1.0))
        sp = scan_points(scan, self.lms_mount, (0.0, 0.0, 0.0))
        grid.add_scan(sp)
        grid.add_sonar(sweep, SONAR_MOUNTS, (0.0, 0.0, 0.0))
        grid.add_points3d(np.array([[0.5, 0.0, 0.3], [0.6, 0.1, 0.01]]), (0.0, 0.0, 0.0))
        grid.snapshot()
        extract_boundaries(sp, world=True)
        obs = Obstacles.concat([sonar_obstacles(sweep, SONAR_MOUNTS),
                                cloud_obstacles(np.array([[0.5, 0.0, 0.3]]))])
        CollisionMonitor(self.monitor.params).filter(0.3, 0.1, obs)

    def perceive(self, t: float, pose: tuple[float, float, float], *,
                 scan: LaserScan | None = None, sonar: SonarSweep | None = None,
                 cloud: npt.ArrayLike | None = None) -> None:
        """Take this cycle's new data at the EKF ``pose`` (any may be None): a scan and a 3D
        sweep (points (N, 3) in ``base_link``) replace the points held from their sensor
        and enter the grid; a sonar sweep replaces the sonar obstacles (and enters the grid
        when its counter moved on)."""
        mon = self.config.monitor
        self._cached = None  # new data: the obstacles around the robot change
        self._poses.append((t, pose))
        while self._poses and self._poses[0][0] < t - self._sweep_time - 1.0:
            self._poses.popleft()
        if scan is not None:
            self._saw(int(ObstacleSource.LASER), t)
            sp = scan_points(scan, self.lms_mount, pose)
            self.grid.add_scan(sp)
            self.boundaries = extract_boundaries(sp, world=True)
            if mon.laser and sp.world is not None:
                self._hold(_Held(np.array(sp.world), int(ObstacleSource.LASER), t))
        if cloud is not None:
            self._saw(int(ObstacleSource.POINTS3D), t)
            pts = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
            at = self._pose_at(t - self._sweep_time)
            self.grid.add_points3d(pts, at, floor=mon.min_height, height=mon.max_height)
            if mon.laser:
                obs = cloud_obstacles(pts, floor=mon.min_height, height=mon.max_height)
                self._hold(_Held(_to_world(obs.points, at), int(ObstacleSource.POINTS3D), t))
        if sonar is not None and mon.sonar and not all(
                math.isnan(r.range) for r in sonar.ranges):  # (all NaN: nothing measured yet)
            self._saw(int(ObstacleSource.SONAR), t)
            self._sonar = self._sonar_arcs(sonar)
            if sonar.sweep_counter != self._sonar_counter and not sonar.stale:
                self._sonar_counter = sonar.sweep_counter
                self.grid.add_sonar(self._near(sonar), SONAR_MOUNTS, pose)
        elif mon.sonar and self.config.board is not None and self._late(
                int(ObstacleSource.SONAR), t):
            self._sonar = None  # the sensor board is silent: no sonar data

    def _remembered_3d(self, pose: tuple[float, float, float], reach: float = 2.0
                       ) -> Obstacles:
        """The grid's 3D-sweep obstacles within ``reach`` m (cell centres, source ``3d``):
        a pitching scanner's sweep cannot see a low box once the robot is close to it (it
        is below the lowest beam), so what earlier sweeps put in the map still counts."""
        g = self.grid
        res = g.resolution
        layer = g.layer("points3d")
        x, y, _ = pose
        c0 = max(0, math.floor((x - reach - g.origin[0]) / res))
        c1 = min(layer.shape[1], math.ceil((x + reach - g.origin[0]) / res))
        r0 = max(0, math.floor((y - reach - g.origin[1]) / res))
        r1 = min(layer.shape[0], math.ceil((y + reach - g.origin[1]) / res))
        if c0 >= c1 or r0 >= r1:
            return Obstacles.empty()
        rows, cols = np.nonzero(layer[r0:r1, c0:c1] > _OCCUPIED_LOGODDS)
        world = np.column_stack([g.origin[0] + (cols + c0 + 0.5) * res,
                                 g.origin[1] + (rows + r0 + 0.5) * res])
        base = _to_base(world, pose)
        return Obstacles(base, np.full(base.shape[0], ObstacleSource.POINTS3D, dtype=np.uint8))

    def _pose_at(self, t: float) -> tuple[float, float, float]:
        """The newest pose taken at or before ``t`` (the oldest kept, if none)."""
        best = self._poses[0][1]
        for tp, p in self._poses:
            if tp > t:
                break
            best = p
        return best

    def _sonar_arcs(self, sonar: SonarSweep) -> Obstacles:
        """:func:`mssr.perception.sonar_obstacles` of the sweep, each sonar's arc computed
        again only when its reading changed (two of the eight change per 50 ms slot)."""
        parts = []
        changed = self._sonar is None
        for i, (r, m) in enumerate(zip(sonar.ranges, SONAR_MOUNTS, strict=False)):
            key = (r.range, r.valid, r.max_range)
            got = self._arcs.get(i)
            if got is None or got[0] != key:
                pts, hit = sonar_arc(r, m)
                got = (key, pts if hit else np.zeros((0, 2)))
                self._arcs[i] = got
                changed = True
            if got[1].shape[0]:
                parts.append(got[1])
        if not changed and self._sonar is not None:
            return self._sonar  # no reading changed: the same arcs
        xy = np.concatenate(parts) if parts else np.zeros((0, 2))
        return Obstacles(xy, np.full(xy.shape[0], ObstacleSource.SONAR, dtype=np.uint8))

    def _near(self, sonar: SonarSweep) -> list[Range]:
        """The sweep as the map takes it: an echo beyond ``navigation.sonar_range`` is
        left out (its cone is too wide there to place it: it would paint an arc across a
        doorway), and no cone clears beyond that range either."""
        reach = self.config.navigation.sonar_range
        out = []
        for r in sonar.ranges:
            if r.max_range > reach:
                far = not math.isnan(r.range) and r.range > reach
                r = replace(r, max_range=max(reach, r.min_range),
                            range=math.inf if far else r.range)
            if r.field_of_view > _GRID_SONAR_FOV:
                r = replace(r, field_of_view=_GRID_SONAR_FOV)
            out.append(r)
        return out

    def _saw(self, source: int, t: float) -> None:
        """Data from ``source`` came at loop time ``t`` s (its timeout follows its pace:
        its own stale time, or three of its recent intervals when it delivers slower than
        that (a loaded link, a simulated clock running faster than the line); twice its
        stale time while fewer than two intervals are known)."""
        last = self._seen.get(source)
        if last is not None and t > last:
            gaps = self._gaps.setdefault(source, collections.deque(maxlen=8))
            gaps.append(t - last)
            if len(gaps) >= 2:
                self._timeout[source] = max(self._stale[source],
                                            3.0 * float(np.median(np.asarray(gaps))))
        self._seen[source] = t

    def _late(self, source: int, t: float) -> bool:
        """Whether ``source``'s newest data is older than its timeout at ``t`` s."""
        last = self._seen.get(source)
        if last is None:
            return True
        timeout = self._timeout.get(source)
        return t - last > (2.0 * self._stale[source] if timeout is None else timeout)

    def blind(self, t: float) -> str | None:
        """The configured obstacle source (``laser``, ``3d``, ``sonar``) whose data is late
        at loop time ``t`` s, or None: with one, :meth:`obstacles` is None and the monitor
        blocks forward motion (Nav2 collision_monitor's ``source_timeout``), whatever the
        other sources see."""
        for source in self._sources:
            if self._late(source, t):
                return ObstacleSource(source).label
        return None

    def _hold(self, held: _Held) -> None:
        self._held = [h for h in self._held if h.source != held.source] + [held]

    def obstacles(self, t: float, pose: tuple[float, float, float]) -> Obstacles | None:
        """Every sensor's obstacle points around ``pose`` now, in ``base_link``; None when
        there is no obstacle data at all, or a configured source's data is late
        (:meth:`blind`; the monitor then blocks forward motion)."""
        key = (t, pose)
        if self._cached is not None and self._cached[0] == key:
            return self._cached[1]  # the navigator's and the monitor's, in one cycle
        out = self._obstacles(t, pose)
        self._cached = (key, out)
        return out

    def _obstacles(self, t: float, pose: tuple[float, float, float]) -> Obstacles | None:
        parts: list[Obstacles] = []
        self._held = [h for h in self._held if not self._late(h.source, t)]
        if self.blind(t) is not None:
            return None
        for h in self._held:
            base = _to_base(h.world, pose)
            parts.append(Obstacles(base, np.full(base.shape[0], h.source, dtype=np.uint8)))
        if self._sonar is not None:
            parts.append(self._sonar)
        if not parts:  # no live sensor data: what the map remembers is not enough
            return None
        if self._sweep_time > 0 and self.config.monitor.laser:
            parts.append(self._remembered_3d(pose))
        return Obstacles.concat(parts)

    def filter(self, v: float, omega: float, t: float,
               pose: tuple[float, float, float]) -> tuple[float, float, MonitorState]:
        """The command (v m/s, omega rad/s) through the collision monitor against the
        obstacles around ``pose``."""
        if not self.has_sensors:  # nothing to see with (no board, no laser): nothing to do
            return self.monitor.filter(v, omega, Obstacles.empty())
        return self.monitor.filter(v, omega, self.obstacles(t, pose))

    def snapshot(self) -> GridMap:
        """The occupancy grid now (frame ``map``)."""
        return self.grid.snapshot()

    def status(self) -> dict[str, Any]:
        """The monitor's state for a status line or JSON."""
        return self.monitor.state.as_dict()


class GoalNavigation:
    """The runtime's navigation to a goal (thread-safe requests, applied in the loop).

    :meth:`go_to` and :meth:`cancel` may be called from any thread (the CLI before the run,
    Zenoh's callback threads, a script); the loop applies the newest request at the start
    of its next cycle (:meth:`apply`) and then steps the navigator (:meth:`step`).

    Attributes:
        navigator: the :class:`~mssr.control.navigator.Navigator`.
        state: the last :class:`~mssr.control.navigator.NavState`.
        ever: a goal was given during this run.
        end_run: the run ends when the current goal is reached or fails (``--goal``).
    """

    def __init__(self, config: RobotConfig) -> None:
        params = navigator_params(config)
        self._warm_up(params)
        self.navigator = Navigator(params)
        self.state: NavState = self.navigator.state
        self.ever = False
        self.end_run = False
        self._lock = threading.Lock()
        self._request: tuple[str, tuple[float, float, float | None], bool] | None = None
        self._path: FloatArray | None = None
        #: distance driven (EKF pose) since the current goal was given, m
        self.driven_m = 0.0
        self._last_xy: tuple[float, float] | None = None

    @staticmethod
    def _warm_up(params: NavigatorParams) -> None:
        """Plan and drive once on a throwaway map, so that compiling the planner's and the
        local planner's kernels (seconds from a cold cache) happens now, not mid-run."""
        data = np.zeros((40, 40), dtype=np.int8)
        data[10:30, 20] = 100
        nav = Navigator(params)
        nav.set_goal(1.6, 1.0)
        obs = Obstacles(np.array([[1.0, 0.2]]), np.zeros(1, dtype=np.uint8))
        for k in range(2):
            nav.step(0.1 * k, (0.4, 1.0, 0.0), obs, GridMap(data, 0.05, (0.0, 0.0)))

    def go_to(self, x: float, y: float, yaw: float | None = None, *,
              end_run: bool = False) -> None:
        """Drive to (x m, y m) in the map frame (and turn to ``yaw`` rad, if given); a new
        goal replaces the old. ``end_run``: the run ends when it is reached or fails.

        Raises:
            ConfigurationError: a coordinate that is not a finite number.
        """
        from mssr._validate import check_finite

        goal = (check_finite(x, "goal x (m)"), check_finite(y, "goal y (m)"),
                None if yaw is None else check_finite(yaw, "goal yaw (rad)"))
        with self._lock:
            self._request = ("goal", goal, bool(end_run))

    def cancel(self) -> None:
        """Stop navigating (the robot stands still until the next command or goal)."""
        with self._lock:
            self._request = ("cancel", (0.0, 0.0, None), False)

    def apply(self) -> str | None:
        """Take the newest request (in the loop): ``"goal"``, ``"cancel"`` or None."""
        with self._lock:
            req, self._request = self._request, None
        if req is None:
            return None
        kind, (x, y, yaw), end_run = req
        if kind == "goal":
            self.navigator.set_goal(x, y, yaw)
            self.ever = True
            self.end_run = end_run or self.end_run  # a goal replacing --goal's ends it too
            self.driven_m = 0.0
            self._last_xy = None
        else:
            self.navigator.cancel()
            self.end_run = False
        self.state = self.navigator.state
        return kind

    @property
    def active(self) -> bool:
        """True while planning or driving to a goal."""
        return self.navigator.active

    def step(self, now: float, pose: tuple[float, float, float], obstacles: Obstacles | None,
             grid: GridMap | None, velocity: tuple[float, float]
             ) -> tuple[float, float, NavState, FloatArray | None]:
        """One cycle of the navigator: (v m/s, omega rad/s, state, the new plan or None)."""
        if self._last_xy is not None:
            self.driven_m += math.hypot(pose[0] - self._last_xy[0], pose[1] - self._last_xy[1])
        self._last_xy = (pose[0], pose[1])
        v, omega, st = self.navigator.step(
            now, pose, obstacles if obstacles is not None else Obstacles.empty(), grid,
            velocity=velocity)
        self.state = st
        path = self.navigator.path
        new_plan = None
        if path is not None and path is not self._path:
            self._path = path
            new_plan = path
        return v, omega, st, new_plan

    def summary(self) -> dict[str, Any] | None:
        """The run summary's ``navigation`` (None when no goal was given): the navigator's
        state, and ``driven_m``, the distance driven for the last goal (m)."""
        if not self.ever:
            return None
        return {**self.state.as_dict(), "driven_m": round(self.driven_m, 3)}
