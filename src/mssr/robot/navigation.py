"""The runtime's eyes and its collision monitor: what the laser, the 3D sweep and the sonars
say, turned into obstacle points for :class:`~mssr.control.monitor.CollisionMonitor` (which
filters every command, whatever its source) and into the occupancy grid (``/map``), with
the object boundaries of each scan (``/obstacles``).

:class:`RuntimePerception` is one per :class:`~mssr.robot.loop.Runtime`. Each cycle the
loop hands it the newest scan, 3D sweep and sonar sweep with the EKF pose
(:meth:`RuntimePerception.perceive`); a scan's and a sweep's points are kept in the world
frame and re-placed around the robot every cycle until a newer one comes (or they are
``stale_after`` s old), so the monitor judges the robot's pose now, not the scan's.

Units: m, s, rad; poses (x, y, yaw) in the world frame (REP-105 ``map``: the EKF's frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr.control.monitor import CollisionMonitor, MonitorParams, MonitorState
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
    sonar_obstacles,
)
from mssr.robot.config import RobotConfig

__all__ = ["RuntimePerception", "monitor_params"]

FloatArray = npt.NDArray[np.float64]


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
        stale_after: laser and 3D points older than this no longer count, s.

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
            self.grid = OccupancyGridMap(w, h, nav.resolution, (x0 - w / 2.0, y0 - h / 2.0))
        lms = config.lms
        self.lms_mount = lms.mount if lms is not None else None
        self.stale_after = float(stale_after)
        self.boundaries: Boundaries | None = None
        self._held: list[_Held] = []
        self._sonar: Obstacles | None = None
        self._sonar_counter: int | None = None
        self.has_sensors = (config.board is not None and config.monitor.sonar) or (
            lms is not None and config.monitor.laser)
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
        if scan is not None:
            sp = scan_points(scan, self.lms_mount, pose)
            self.grid.add_scan(sp)
            self.boundaries = extract_boundaries(sp, world=True)
            if mon.laser and sp.world is not None:
                self._hold(_Held(np.array(sp.world), int(ObstacleSource.LASER), t))
        if cloud is not None:
            pts = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
            self.grid.add_points3d(pts, pose, floor=mon.min_height, height=mon.max_height)
            if mon.laser:
                obs = cloud_obstacles(pts, floor=mon.min_height, height=mon.max_height)
                self._hold(_Held(_to_world(obs.points, pose), int(ObstacleSource.POINTS3D), t))
        if sonar is not None and mon.sonar:
            self._sonar = sonar_obstacles(sonar, SONAR_MOUNTS)
            if sonar.sweep_counter != self._sonar_counter and not sonar.stale:
                self._sonar_counter = sonar.sweep_counter
                self.grid.add_sonar(sonar, SONAR_MOUNTS, pose)
        elif mon.sonar and self.config.board is not None:
            self._sonar = None  # the sensor board is silent: no sonar data this cycle

    def _hold(self, held: _Held) -> None:
        self._held = [h for h in self._held if h.source != held.source] + [held]

    def obstacles(self, t: float, pose: tuple[float, float, float]) -> Obstacles | None:
        """Every sensor's obstacle points around ``pose`` now, in ``base_link``; None when
        there is no obstacle data at all (the monitor then blocks forward motion)."""
        parts: list[Obstacles] = []
        self._held = [h for h in self._held if t - h.t <= self.stale_after]
        for h in self._held:
            base = _to_base(h.world, pose)
            parts.append(Obstacles(base, np.full(base.shape[0], h.source, dtype=np.uint8)))
        if self._sonar is not None:
            parts.append(self._sonar)
        if not parts:
            return None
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
