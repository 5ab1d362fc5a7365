"""Laser scans, 3D points and sonar ranges as obstacle points in ``base_link`` and world.

:func:`scan_points` turns a :class:`~mssr.messages.LaserScan` into the points where its
beams hit something, in ``base_link`` (the laser's mount applied) and, given the robot's
pose, in the world frame; beams with no return (+inf) or at ``range_max`` mean "free out
to ``range_max``" and are kept apart as free end points (never obstacles); NaN (erroneous)
and ranges below ``range_min`` are dropped; -inf (too close, REP-117) is an obstacle at
``range_min`` (its direction is known, and it is the nearest there is).

:class:`Obstacles` is what the collision monitor and the local planner take: (N, 2) points
in ``base_link`` with the :class:`ObstacleSource` each came from. Build it with
:func:`scan_obstacles`, :func:`cloud_obstacles` (3D points between a floor margin and the
robot's height), :func:`sonar_obstacles` (an arc across each sonar's beam at its range) and
:meth:`Obstacles.concat`.

Units: m, rad; REP-103 frames (x forward, y left, yaw counter-clockwise).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_nonnegative, check_positive
from mssr.errors import ConfigurationError
from mssr.kinematics.arrays import check_array
from mssr.messages import LaserScan, Range
from mssr.perception import kernels as _k

__all__ = [
    "MountLike",
    "ObstacleSource",
    "Obstacles",
    "PointMemory",
    "ScanPoints",
    "SonarMountLike",
    "check_pose",
    "cloud_obstacles",
    "scan_obstacles",
    "scan_points",
    "sonar_arc",
    "sonar_obstacles",
    "to_world",
]

FloatArray = npt.NDArray[np.float64]


class MountLike(Protocol):
    """A sensor's planar pose on the robot (``mssr.robot.config.Mount`` is one): x, y in m,
    yaw in rad, all in ``base_link``."""

    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def yaw(self) -> float: ...


class SonarMountLike(MountLike, Protocol):
    """A sonar's placement (``mssr.drivers.board.regmap.SonarMount`` is one)."""

    @property
    def index(self) -> int: ...


class ObstacleSource(IntEnum):
    """Which sensor an obstacle point came from."""

    LASER = 0
    POINTS3D = 1
    SONAR = 2
    MAP = 3  #: an occupied cell of the occupancy grid (what was seen before)

    @property
    def label(self) -> str:
        """``"laser"``, ``"3d"``, ``"sonar"`` or ``"map"``."""
        return ("laser", "3d", "sonar", "map")[int(self)]


def check_pose(pose: Any, name: str = "pose") -> tuple[float, float, float]:
    """A planar pose (x m, y m, yaw rad) as three finite floats."""
    try:
        vals: tuple[Any, ...] = tuple(pose)
    except TypeError:
        vals = ()
    if len(vals) != 3 or isinstance(pose, (str, bytes)):
        raise ConfigurationError(f"{name} must be (x m, y m, yaw rad), got {pose!r}")
    return (check_finite(vals[0], f"{name} x (m)"), check_finite(vals[1], f"{name} y (m)"),
            check_finite(vals[2], f"{name} yaw (rad)"))


def _mount(mount: MountLike | None) -> tuple[float, float, float]:
    if mount is None:
        return 0.0, 0.0, 0.0
    return (check_finite(mount.x, "mount x (m)"), check_finite(mount.y, "mount y (m)"),
            check_finite(mount.yaw, "mount yaw (rad)"))


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def to_world(points: npt.ArrayLike, pose: Sequence[float]) -> FloatArray:
    """(N, 2) ``base_link`` points in the world frame of the robot at ``pose`` (x, y, yaw)."""
    pts = check_array(points, "points", ((None, 2),), finite=True)
    x, y, th = check_pose(pose)
    out = np.empty_like(pts)
    _k.transform_points(pts, x, y, th, out)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class ScanPoints:
    """One scan's beams as points (read-only arrays).

    Attributes:
        base: (N, 2) hit points in ``base_link``, m, in beam order.
        beam: (N,) index of the beam of each hit.
        free: (M, 2) end points (in ``base_link``, at ``range_max``) of the beams that
            returned nothing: free space out to there, m.
        origin: the laser's position in ``base_link`` (x, y), m.
        world: (N, 2) the hits in the world frame (None when no pose was given), m.
        world_free: (M, 2) the free end points in the world frame (None without a pose), m.
        world_origin: the laser's position in the world (None without a pose), m.
        angle_increment: the scan's beam spacing, rad.
    """

    base: FloatArray
    beam: npt.NDArray[np.int64]
    free: FloatArray
    origin: tuple[float, float]
    world: FloatArray | None
    world_free: FloatArray | None
    world_origin: tuple[float, float] | None
    angle_increment: float

    def __len__(self) -> int:
        return int(self.base.shape[0])


def scan_points(
    scan: LaserScan, mount: MountLike | None = None, pose: Sequence[float] | None = None
) -> ScanPoints:
    """The hits and free beams of ``scan`` in ``base_link`` (and the world, given ``pose``).

    Args:
        scan: the scan (ranges in m, REP-117 values).
        mount: the laser's pose on the robot (x, y m, yaw rad; None: at ``base_link``).
        pose: the robot's pose (x m, y m, yaw rad) in the world frame, or None.
    """
    if not isinstance(scan, LaserScan):
        raise ConfigurationError(f"scan must be a LaserScan, got {type(scan).__name__}")
    mx, my, myaw = _mount(mount)
    rmin = check_nonnegative(scan.range_min, "scan.range_min (m)")
    rmax = check_positive(scan.range_max, "scan.range_max (m)")
    ranges = np.ascontiguousarray(scan.ranges, dtype=np.float64)
    n = ranges.shape[0]
    hits = np.empty((n, 2))
    beam = np.empty(n, dtype=np.int64)
    free = np.empty((n, 2))
    nh, nf = _k.beams_to_points(ranges, float(scan.angle_min), float(scan.angle_increment),
                                rmin, rmax, mx, my, myaw, hits, beam, free)
    base, beam, free = hits[:nh].copy(), beam[:nh].copy(), free[:nf].copy()
    world = world_free = None
    world_origin = None
    if pose is not None:
        x, y, th = check_pose(pose)
        world = np.empty_like(base)
        _k.transform_points(base, x, y, th, world)
        world_free = np.empty_like(free)
        _k.transform_points(free, x, y, th, world_free)
        c, s = math.cos(th), math.sin(th)
        world_origin = (x + c * mx - s * my, y + s * mx + c * my)
        _readonly(world)
        _readonly(world_free)
    beam.setflags(write=False)
    return ScanPoints(_readonly(base), beam, _readonly(free), (mx, my), world, world_free,
                      world_origin, float(scan.angle_increment))


@dataclass(frozen=True, slots=True, eq=False)
class Obstacles:
    """Obstacle points in ``base_link`` with the sensor each came from (read-only).

    Attributes:
        points: (N, 2) float64 x, y in ``base_link``, m.
        sources: (N,) uint8 :class:`ObstacleSource` values.
    """

    points: FloatArray
    sources: npt.NDArray[np.uint8]

    def __post_init__(self) -> None:
        pts = np.array(check_array(self.points, "points", ((None, 2),)), order="C")
        src = np.array(self.sources, dtype=np.uint8, order="C").reshape(-1)
        if src.shape[0] != pts.shape[0]:
            raise ConfigurationError(
                f"sources has {src.shape[0]} values but points has {pts.shape[0]}")
        if src.size and int(src.max()) > max(ObstacleSource):
            raise ConfigurationError(f"sources must be ObstacleSource values, got {src.max()}")
        keep = np.all(np.isfinite(pts), axis=1)
        if not keep.all():
            pts, src = pts[keep], src[keep]
        pts.setflags(write=False)
        src.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "sources", src)

    @classmethod
    def empty(cls) -> Obstacles:
        """No obstacle points."""
        return cls(np.zeros((0, 2)), np.zeros(0, dtype=np.uint8))

    @classmethod
    def concat(cls, parts: Iterable[Obstacles]) -> Obstacles:
        """All points of ``parts`` in one set."""
        ps = list(parts)
        if not ps:
            return cls.empty()
        return cls(np.concatenate([p.points for p in ps]),
                   np.concatenate([p.sources for p in ps]))

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def thinned(self, cell: float = 0.05) -> Obstacles:
        """One point per ``cell`` m square (the first in each; a voxel filter): what the
        local planner and the monitor need from a dense cloud, at a fraction of the cost."""
        c = check_positive(cell, "cell (m)")
        if len(self) < 2:
            return self
        keys = np.floor(self.points / c).astype(np.int64)
        _, first = np.unique(keys, axis=0, return_index=True)
        first.sort()
        return Obstacles(self.points[first], self.sources[first])

    def within(self, radius: float) -> Obstacles:
        """The points within ``radius`` m of ``base_link``."""
        r = check_positive(radius, "radius (m)")
        keep = np.einsum("ij,ij->i", self.points, self.points) <= r * r
        return Obstacles(self.points[keep], self.sources[keep])


def scan_obstacles(scan: LaserScan, mount: MountLike | None = None) -> Obstacles:
    """The hits of ``scan`` as :class:`Obstacles` (source LASER) in ``base_link``."""
    sp = scan_points(scan, mount)
    return Obstacles(sp.base, np.full(len(sp), ObstacleSource.LASER, dtype=np.uint8))


def cloud_obstacles(
    points: npt.ArrayLike, *, floor: float = 0.05, height: float = 0.8
) -> Obstacles:
    """3D points (N, 3) in ``base_link`` (z up from the floor under it) that lie between
    ``floor`` m (above: not the floor itself) and ``height`` m (below: the robot would hit
    them) as :class:`Obstacles` (source POINTS3D). Non-finite points are dropped."""
    pts = check_array(points, "points", ((None, 3),))
    lo = check_finite(floor, "floor (m)")
    hi = check_finite(height, "height (m)")
    if hi <= lo:
        raise ConfigurationError(f"height {height!r} m must be above floor {floor!r} m")
    with np.errstate(invalid="ignore"):
        keep = (pts[:, 2] > lo) & (pts[:, 2] < hi) & np.isfinite(pts[:, 0]) & np.isfinite(
            pts[:, 1])
    xy = np.ascontiguousarray(pts[keep, :2])
    return Obstacles(xy, np.full(xy.shape[0], ObstacleSource.POINTS3D, dtype=np.uint8))


def sonar_arc(
    r: Range, mount: MountLike, spacing: float = 0.05
) -> tuple[FloatArray, bool]:
    """The arc of one sonar reading in ``base_link``: points across the beam's
    ``field_of_view`` at its range (hit True), or at ``max_range`` for no echo / beyond its
    limits (hit False: free out to there). NaN (not measured) gives no points; -inf (too
    close, REP-117) and a finite echo below ``min_range`` are a hit at ``min_range``: an
    echo came back, from something nearer than the sonar measures (a wall at the bumper
    reads so, and must not vanish from the monitor)."""
    mx, my, myaw = _mount(mount)
    rng = float(r.range)
    if math.isnan(rng):
        return np.zeros((0, 2)), False  # not measured: nothing
    hit = bool(r.valid) or rng == -math.inf or (math.isfinite(rng) and rng < float(r.min_range))
    dist = max(float(r.min_range), rng) if hit else float(r.max_range)
    fov = max(float(r.field_of_view), 0.0)
    n = max(1, math.ceil(fov * dist / spacing) + 1)
    a = myaw + (np.linspace(-0.5 * fov, 0.5 * fov, n) if n > 1 else np.zeros(1))
    pts = np.column_stack([mx + dist * np.cos(a), my + dist * np.sin(a)])
    return pts, hit


def sonar_obstacles(
    ranges: Iterable[Range], mounts: Sequence[MountLike], *, spacing: float = 0.05
) -> Obstacles:
    """Sonar echoes as :class:`Obstacles` (source SONAR): each valid echo is an arc of
    points across its beam at its range (spaced ``spacing`` m), since a sonar cannot tell
    where in its cone the echo came from. No echo (+inf) or NaN gives no points.

    Args:
        ranges: one :class:`~mssr.messages.Range` per sonar (a ``SonarSweep`` iterates so).
        mounts: the sonars' placement, in the same order.
        spacing: arc point spacing, m.
    """
    sp = check_positive(spacing, "spacing (m)")
    rs = list(ranges)
    if len(mounts) < len(rs):
        raise ConfigurationError(f"{len(rs)} sonar ranges but only {len(mounts)} mounts")
    parts = []
    for r, m in zip(rs, mounts, strict=False):
        pts, hit = sonar_arc(r, m, sp)
        if hit and pts.shape[0]:
            parts.append(pts)
    xy = np.concatenate(parts) if parts else np.zeros((0, 2))
    return Obstacles(xy, np.full(xy.shape[0], ObstacleSource.SONAR, dtype=np.uint8))


class PointMemory:
    """Obstacle points remembered in the world frame for ``keep`` s, handed out in the
    robot's current ``base_link``: for a sensor that sees one slice at a time (the pitching
    3D sweep, a sonar fired in turn), so that what it saw a moment ago still counts.

    Args:
        keep: how long a point is remembered, s.
        max_points: the most points kept (the oldest go first).
    """

    def __init__(self, keep: float = 1.0, max_points: int = 20000) -> None:
        self.keep = check_positive(keep, "keep (s)")
        self.max_points = int(check_positive(max_points, "max_points"))
        self._parts: list[tuple[float, FloatArray, npt.NDArray[np.uint8]]] = []

    def add(self, now: float, obstacles: Obstacles, pose: Sequence[float]) -> None:
        """Remember ``obstacles`` (base_link of the robot at ``pose``) seen at ``now`` s."""
        t = check_finite(now, "now (s)")
        if len(obstacles):
            self._parts.append((t, to_world(obstacles.points, pose),
                                np.array(obstacles.sources)))
        self._trim(t)

    def _trim(self, now: float) -> None:
        self._parts = [p for p in self._parts if now - p[0] <= self.keep]
        while len(self._parts) > 1 and sum(p[1].shape[0] for p in self._parts) > self.max_points:
            self._parts.pop(0)

    def obstacles(self, now: float, pose: Sequence[float]) -> Obstacles:
        """The remembered points (not older than ``keep`` at ``now``) in base_link at
        ``pose``."""
        self._trim(check_finite(now, "now (s)"))
        if not self._parts:
            return Obstacles.empty()
        x, y, th = check_pose(pose)
        w = np.concatenate([p[1] for p in self._parts])
        c, s = math.cos(th), math.sin(th)
        dx, dy = w[:, 0] - x, w[:, 1] - y
        base = np.column_stack([c * dx + s * dy, -s * dx + c * dy])
        return Obstacles(base, np.concatenate([p[2] for p in self._parts]))
