"""Occupancy grid mapping: log-odds layers fed by the laser, 3D points and sonars.

:class:`OccupancyGridMap` keeps one log-odds layer per source (after Nav2's layered
costmap, each layer one job):

* ``laser``: every beam clears the cells it crosses (``l_miss``) and marks its end cell
  (``l_hit``); a beam with no return clears out to ``range_max`` and marks nothing;
* ``points3d``: 3D points between the floor margin and the robot's height mark their cell;
  points on the floor clear theirs (the floor is visible there), so an obstacle below or
  above the scan plane stays in the map although the 2D beams pass it;
* ``sonar``: each echo clears its cone out to the range and marks the arc at the range
  across the beam; no echo clears the cone out to ``max_range``;
* ``prior``: a given map (:class:`GridMap`, e.g. loaded with
  :func:`mssr.perception.mapfile.load_map`), never changed.

:meth:`OccupancyGridMap.snapshot` combines them into a :class:`GridMap` (values -1 unknown,
0..100 occupancy probability in percent, like nav_msgs/OccupancyGrid): per cell the most
pessimistic layer that has seen it. Ray traversal and cell updates are numba kernels
(:mod:`mssr.perception.kernels`).

Cells: row 0 is the lowest y; cell (row, col) covers ``origin + (col, row) * resolution``
to one resolution more (REP-105 ``map`` frame, nav_msgs/OccupancyGrid layout). Units: m.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_positive
from mssr.errors import ConfigurationError
from mssr.kinematics.arrays import check_array
from mssr.messages import LaserScan, Range
from mssr.perception import kernels as _k
from mssr.perception.scan import (
    MountLike,
    Obstacles,
    ObstacleSource,
    ScanPoints,
    check_pose,
    scan_points,
    sonar_arc,
)

__all__ = ["LAYERS", "GridMap", "GridParams", "OccupancyGridMap", "grid_obstacles"]

FloatArray = npt.NDArray[np.float64]

#: the layers of an :class:`OccupancyGridMap`, in storage order
LAYERS = ("laser", "points3d", "sonar", "prior")

#: the largest grid accepted, cells (a 50 km^2 map at 5 cm; bigger is a unit mistake)
MAX_CELLS = 20_000_000


@dataclass(frozen=True, slots=True, eq=False)
class GridMap:
    """An occupancy grid (nav_msgs/OccupancyGrid): what planners take and map files hold.

    Attributes:
        data: (H, W) int8, -1 unknown, 0 free .. 100 occupied (read-only); row 0 lowest y.
        resolution: cell size, m.
        origin: (x, y) of the lower-left corner of cell (0, 0) in the map frame, m.
        frame_id: the frame (REP-105 ``map``).
    """

    data: npt.NDArray[np.int8]
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    frame_id: str = "map"

    def __post_init__(self) -> None:
        raw = np.asarray(self.data)
        if raw.ndim != 2 or raw.shape[0] < 1 or raw.shape[1] < 1:
            raise ConfigurationError(f"grid data must be a non-empty 2-D array, got {raw.shape}")
        if raw.size > MAX_CELLS:
            raise ConfigurationError(f"grid of {raw.shape} cells exceeds {MAX_CELLS} cells")
        if raw.dtype.kind not in "iu":
            raise ConfigurationError(f"grid data must be integers, got dtype {raw.dtype}")
        if raw.size and (int(raw.min()) < -1 or int(raw.max()) > 100):
            raise ConfigurationError(
                f"grid values must be -1 or 0..100, got {int(raw.min())}..{int(raw.max())}")
        d = np.array(raw, dtype=np.int8, order="C")
        d.setflags(write=False)
        object.__setattr__(self, "data", d)
        object.__setattr__(self, "resolution", check_positive(self.resolution,
                                                              "resolution (m)"))
        ox, oy = (check_finite(v, "origin (m)") for v in self.origin)
        object.__setattr__(self, "origin", (ox, oy))

    @property
    def height(self) -> int:
        """Rows."""
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        """Columns."""
        return int(self.data.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid, m."""
        ox, oy = self.origin
        return ox, oy, ox + self.width * self.resolution, oy + self.height * self.resolution

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(row, col) of the cell containing (x, y) m, or None outside the grid."""
        c = math.floor((x - self.origin[0]) / self.resolution)
        r = math.floor((y - self.origin[1]) / self.resolution)
        if 0 <= r < self.height and 0 <= c < self.width:
            return int(r), int(c)
        return None

    def cell_center(self, row: int, col: int) -> tuple[float, float]:
        """The centre (x, y) of cell (row, col), m."""
        return (self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (row + 0.5) * self.resolution)

    def occupied(self, threshold: int = 65, *, unknown: bool = False) -> npt.NDArray[np.bool_]:
        """Cells at or above ``threshold`` percent (and the unknown ones with ``unknown``)."""
        mask = self.data >= threshold
        if unknown:
            mask |= self.data < 0
        return mask


@dataclass(frozen=True, slots=True)
class GridParams:
    """Log-odds increments of :class:`OccupancyGridMap` (ln(p / (1 - p))).

    Attributes:
        l_hit, l_miss: laser end cell and crossed cells (default p = 0.7 and 0.4).
        l_point: a 3D point's cell; l_floor: a floor point's cell.
        l_sonar_hit, l_sonar_miss: sonar arc and cone interior (weaker: a wide beam).
        l_min, l_max: clamps (how fast a cell can change its mind).
    """

    l_hit: float = 0.85
    l_miss: float = -0.4
    l_point: float = 0.85
    l_floor: float = -0.4
    l_sonar_hit: float = 0.4
    l_sonar_miss: float = -0.2
    l_min: float = -2.0
    l_max: float = 3.5

    def __post_init__(self) -> None:
        for name in ("l_hit", "l_point", "l_sonar_hit", "l_max"):
            check_positive(getattr(self, name), name)
        for name in ("l_miss", "l_floor", "l_sonar_miss", "l_min"):
            if not check_finite(getattr(self, name), name) < 0:
                raise ConfigurationError(f"{name} must be < 0, got {getattr(self, name)!r}")


class OccupancyGridMap:
    """A log-odds occupancy grid over a fixed extent of the map frame.

    Args:
        width, height: extent, m (cells: ``ceil(width / resolution)`` etc.).
        resolution: cell size, m.
        origin: (x, y) of the lower-left corner, m.
        params: log-odds increments (:class:`GridParams`).
        prior: a map whose occupancy seeds the ``prior`` layer (same resolution; it is
            placed by its origin, cells outside the extent ignored).
    """

    def __init__(
        self,
        width: float,
        height: float,
        resolution: float = 0.05,
        origin: Sequence[float] = (0.0, 0.0),
        *,
        params: GridParams | None = None,
        prior: GridMap | None = None,
    ) -> None:
        self.resolution = check_positive(resolution, "resolution (m)")
        w = check_positive(width, "width (m)")
        h = check_positive(height, "height (m)")
        if len(origin) != 2:
            raise ConfigurationError(f"origin must be (x m, y m), got {origin!r}")
        self.origin = (check_finite(origin[0], "origin x (m)"),
                       check_finite(origin[1], "origin y (m)"))
        nx, ny = math.ceil(w / self.resolution - 1e-9), math.ceil(h / self.resolution - 1e-9)
        if nx * ny > MAX_CELLS:
            raise ConfigurationError(
                f"a {width!r} x {height!r} m grid at {resolution!r} m is {nx * ny} cells "
                f"(at most {MAX_CELLS})")
        self.params = params if params is not None else GridParams()
        self._l = np.zeros((len(LAYERS), ny, nx))
        if prior is not None:
            self.set_prior(prior)

    @classmethod
    def like(cls, grid: GridMap, *, params: GridParams | None = None,
             prior: bool = True) -> OccupancyGridMap:
        """A map with the extent, resolution and origin of ``grid`` (as its prior when
        ``prior``)."""
        return cls(grid.width * grid.resolution, grid.height * grid.resolution,
                   grid.resolution, grid.origin, params=params,
                   prior=grid if prior else None)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return int(self._l.shape[1]), int(self._l.shape[2])

    def layer(self, name: str) -> FloatArray:
        """A read-only view of one layer's log-odds (see :data:`LAYERS`)."""
        if name not in LAYERS:
            raise ConfigurationError(f"layer must be one of {LAYERS}, got {name!r}")
        v: FloatArray = self._l[LAYERS.index(name)].view()
        v.setflags(write=False)
        return v

    def clear(self, layer: str | None = None) -> None:
        """Forget what one layer (or every layer but the prior) has seen."""
        if layer is None:
            self._l[:3] = 0.0
        else:
            self.layer(layer)
            self._l[LAYERS.index(layer)] = 0.0

    def set_prior(self, prior: GridMap) -> None:
        """Seed the ``prior`` layer from a map of the same resolution."""
        if abs(prior.resolution - self.resolution) > 1e-9 * self.resolution:
            raise ConfigurationError(
                f"prior map resolution {prior.resolution!r} m differs from the grid's "
                f"{self.resolution!r} m")
        p = self.params
        d = prior.data.astype(np.float64)
        lo = np.where(d < 0, 0.0, np.where(d >= 65, p.l_max, np.where(d <= 19, p.l_min, 0.0)))
        layer = self._l[3]
        layer[:] = 0.0
        dc = round((prior.origin[0] - self.origin[0]) / self.resolution)
        dr = round((prior.origin[1] - self.origin[1]) / self.resolution)
        ny, nx = self.shape
        r0, c0 = max(0, dr), max(0, dc)
        r1, c1 = min(ny, dr + prior.height), min(nx, dc + prior.width)
        if r1 > r0 and c1 > c0:
            layer[r0:r1, c0:c1] = lo[r0 - dr:r1 - dr, c0 - dc:c1 - dc]

    # -- updates --------------------------------------------------------------------------

    def _rays(self, layer: int, x0: float, y0: float, ends: FloatArray,
              hit: npt.NDArray[np.bool_], l_miss: float, l_hit: float) -> None:
        p = self.params
        _k.trace_rays(self._l[layer], self.origin[0], self.origin[1], self.resolution, x0, y0,
                      np.ascontiguousarray(ends, dtype=np.float64), hit, l_miss, l_hit,
                      p.l_min, p.l_max)

    def add_scan(self, scan: LaserScan | ScanPoints, pose: Sequence[float] | None = None,
                 mount: MountLike | None = None) -> None:
        """Trace one laser scan taken at ``pose`` (x, y, yaw of base_link in the map frame)
        from the laser at ``mount``; or a :class:`ScanPoints` already placed with a pose."""
        if isinstance(scan, LaserScan):
            if pose is None:
                raise ConfigurationError("add_scan needs the robot's pose for a LaserScan")
            sp = scan_points(scan, mount, pose)
        elif isinstance(scan, ScanPoints):
            sp = scan
        else:
            raise ConfigurationError(f"scan must be a LaserScan or ScanPoints, got {scan!r}")
        if sp.world is None or sp.world_free is None or sp.world_origin is None:
            raise ConfigurationError("add_scan needs scan points placed with a pose")
        ends = np.concatenate([sp.world, sp.world_free])
        hit = np.zeros(ends.shape[0], dtype=np.bool_)
        hit[:len(sp)] = True
        x0, y0 = sp.world_origin
        self._rays(0, x0, y0, ends, hit, self.params.l_miss, self.params.l_hit)

    def add_points3d(
        self,
        points: npt.ArrayLike,
        pose: Sequence[float],
        *,
        floor: float = 0.05,
        height: float = 0.8,
    ) -> int:
        """Enter (N, 3) points in ``base_link`` (z above the floor under the robot) seen at
        ``pose``: those between ``floor`` and ``height`` m mark their cells occupied, those
        below ``floor`` (the floor itself) clear theirs; higher ones are ignored (the robot
        passes under them). Returns the number of obstacle points."""
        pts = check_array(points, "points", ((None, 3),))
        lo, hi = check_finite(floor, "floor (m)"), check_finite(height, "height (m)")
        if hi <= lo:
            raise ConfigurationError(f"height {height!r} m must be above floor {floor!r} m")
        x, y, th = check_pose(pose)
        ok = np.all(np.isfinite(pts), axis=1)
        z = pts[:, 2]
        obst = ok & (z > lo) & (z < hi)
        flo = ok & (z <= lo)
        p = self.params
        n_obst = int(obst.sum())
        for mask, delta in ((flo, p.l_floor), (obst, p.l_point)):
            if mask.any():
                xy = np.ascontiguousarray(pts[mask, :2])
                w = np.empty_like(xy)
                _k.transform_points(xy, x, y, th, w)
                _k.mark_cells(self._l[1], self.origin[0], self.origin[1], self.resolution, w,
                              delta, p.l_min, p.l_max)
        return n_obst

    def add_sonar(self, ranges: Iterable[Range], mounts: Sequence[MountLike],
                  pose: Sequence[float]) -> None:
        """Enter one sweep of sonar ranges (one :class:`~mssr.messages.Range` per mount)
        taken at ``pose``: each cone's inside is cleared; a valid echo marks the arc at its
        range across the beam; no echo (+inf, beyond max_range) clears out to max_range;
        NaN (not measured) does nothing."""
        x, y, th = check_pose(pose)
        rs = list(ranges)
        if len(mounts) < len(rs):
            raise ConfigurationError(f"{len(rs)} sonar ranges but only {len(mounts)} mounts")
        c, s = math.cos(th), math.sin(th)
        p = self.params
        for r, m in zip(rs, mounts, strict=False):
            arc, hit = sonar_arc(r, m, 0.5 * self.resolution)
            if not arc.shape[0]:
                continue
            w = np.empty_like(arc)
            _k.transform_points(arc, x, y, th, w)
            # one ray per cell of the arc: an echo counts once per cell and sweep
            cells = np.floor((w - self.origin) / self.resolution).astype(np.int64)
            # (a 1-D key: np.unique(axis=0) costs ~50 us a sonar, 8 sonars a sweep)
            _, first = np.unique(cells[:, 1] * (1 << 32) + cells[:, 0], return_index=True)
            w = np.ascontiguousarray(w[np.sort(first)])
            mx, my = float(m.x), float(m.y)
            x0, y0 = x + c * mx - s * my, y + s * mx + c * my
            hits = np.full(w.shape[0], hit, dtype=np.bool_)
            self._rays(2, x0, y0, w, hits, p.l_sonar_miss, p.l_sonar_hit)

    # -- output ---------------------------------------------------------------------------

    def logodds(self) -> FloatArray:
        """(H, W) combined log-odds: per cell the largest of the layers that saw it (0 where
        none did)."""
        seen = self._l != 0.0
        comb = np.where(seen, self._l, -np.inf).max(axis=0)
        comb[~seen.any(axis=0)] = 0.0
        out: FloatArray = comb
        return out

    def snapshot(self, frame_id: str = "map") -> GridMap:
        """The combined map: -1 where no layer saw a cell, else round(100 p)."""
        lo = self.logodds()
        prob = 1.0 / (1.0 + np.exp(-lo))
        data = np.rint(prob * 100.0).astype(np.int8)
        data[lo == 0.0] = -1
        return GridMap(data, self.resolution, self.origin, frame_id)


def grid_obstacles(grid: GridMap, pose: Sequence[float], radius: float = 2.0, *,
                   threshold: int = 65) -> Obstacles:
    """The occupied cells of ``grid`` within ``radius`` m of the robot at ``pose``, as
    obstacle points (cell centres, source MAP) in its ``base_link``: what the robot saw
    before and no sensor sees now (a low box beside it, below the scan plane and the
    sonars), for the local planner and the collision monitor."""
    if not isinstance(grid, GridMap):
        raise ConfigurationError(f"grid must be a GridMap, got {type(grid).__name__}")
    x, y, th = check_pose(pose)
    r = check_positive(radius, "radius (m)")
    res = grid.resolution
    ox, oy = grid.origin
    c0 = max(0, math.floor((x - r - ox) / res))
    c1 = min(grid.width, math.ceil((x + r - ox) / res) + 1)
    r0 = max(0, math.floor((y - r - oy) / res))
    r1 = min(grid.height, math.ceil((y + r - oy) / res) + 1)
    if c1 <= c0 or r1 <= r0:
        return Obstacles.empty()
    rows, cols = np.nonzero(grid.data[r0:r1, c0:c1] >= threshold)
    wx = ox + (cols + c0 + 0.5) * res
    wy = oy + (rows + r0 + 0.5) * res
    dx, dy = wx - x, wy - y
    keep = dx * dx + dy * dy <= r * r
    c, s = math.cos(th), math.sin(th)
    pts = np.column_stack([c * dx[keep] + s * dy[keep], -s * dx[keep] + c * dy[keep]])
    return Obstacles(pts, np.full(pts.shape[0], ObstacleSource.MAP, dtype=np.uint8))
