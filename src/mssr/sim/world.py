"""A world for the simulators: walls, landmarks, obstacles with heights, ray casting and the
robot body's contact test.

The world frame is REP-103 ENU-like: x east, y north, angles counter-clockwise from +x, z up
from the floor. What is in it:

* walls: line segments, infinitely tall (the room);
* landmarks: coloured poles (circles) that also block rays when their radius is positive;
* obstacles: :class:`Box` and :class:`Cylinder` solids standing on the floor, each with its
  height, so a box lower than the laser's scan plane is invisible to the level scan and seen
  by the sonars' cones or a pitched scan (:meth:`World.with_clutter` scatters seeded ones);
* a raster of occupied cells (:class:`ObstacleGrid`), e.g. a map_server map
  (:meth:`World.from_map`): each occupied cell is a solid of the raster's height.

Every range simulator (laser, sonar) and the omnidirectional camera simulator use this one
model, so they all see the same room. Rays are cast by numba kernels
(:mod:`mssr.sim._kernels`) from a height ``z`` with a slope, and :meth:`World.contact` says
what a robot's footprint polygon touches (the simulated bumper).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_int, check_nonnegative, check_positive
from mssr.errors import ConfigurationError
from mssr.sim import _kernels as kn

__all__ = ["Box", "Cylinder", "Landmark", "ObstacleGrid", "World", "footprint_array"]

FloatArray = npt.NDArray[np.float64]

#: what :meth:`World.contact` reports, by the kernel's code
_CONTACT = {1: "wall", 2: "cylinder", 3: "box", 4: "occupied cell"}


@dataclass(frozen=True, slots=True)
class Landmark:
    """A known landmark: a vertical coloured pole.

    Attributes:
        id: identifier (a barcode number, say).
        x: east position, m.
        y: north position, m.
        radius: pole radius, m (0 for a point that blocks no ray).
        color: display colour as (B, G, R) bytes, for the camera simulator.
    """

    id: int
    x: float
    y: float
    radius: float = 0.05
    color: tuple[int, int, int] = (0, 0, 255)


@dataclass(frozen=True, slots=True)
class Box:
    """A rectangular solid standing on the floor.

    Attributes:
        x, y: centre, m.
        length: extent along its ``yaw`` axis, m (> 0).
        width: extent across it, m (> 0).
        height: m (> 0; +inf reaches the ceiling).
        yaw: rotation, rad, counter-clockwise from +x.
    """

    x: float
    y: float
    length: float
    width: float
    height: float = math.inf
    yaw: float = 0.0

    def __post_init__(self) -> None:
        check_finite(self.x, "box x")
        check_finite(self.y, "box y")
        check_finite(self.yaw, "box yaw")
        for name in ("length", "width"):
            v = getattr(self, name)
            if not (check_finite(v, f"box {name}") > 0):
                raise ConfigurationError(f"box {name} must be > 0 m, got {v!r}")
        _check_height(self.height, "box height")

    @property
    def radius(self) -> float:
        """Half the diagonal: the radius of the circle around it, m."""
        return 0.5 * math.hypot(self.length, self.width)


@dataclass(frozen=True, slots=True)
class Cylinder:
    """A vertical cylinder standing on the floor.

    Attributes:
        x, y: axis, m.
        radius: m (> 0).
        height: m (> 0; +inf reaches the ceiling).
    """

    x: float
    y: float
    radius: float
    height: float = math.inf

    def __post_init__(self) -> None:
        check_finite(self.x, "cylinder x")
        check_finite(self.y, "cylinder y")
        if not (check_finite(self.radius, "cylinder radius") > 0):
            raise ConfigurationError(f"cylinder radius must be > 0 m, got {self.radius!r}")
        _check_height(self.height, "cylinder height")


Obstacle = Box | Cylinder


def _check_height(h: object, name: str) -> None:
    if isinstance(h, bool) or not isinstance(h, int | float) or math.isnan(h) or not h > 0:
        raise ConfigurationError(f"{name} must be a number of metres > 0 (or inf), got {h!r}")


class ObstacleGrid:
    """A raster of occupied cells, each a solid ``height`` m tall (a map's walls).

    Args:
        occupied: (rows, cols) array-like of bools; row 0, column 0 is the cell at the
            origin (the ROS ``nav_msgs/OccupancyGrid`` layout: rows go up in y).
        resolution: cell side, m.
        origin: (x m, y m, yaw rad) of the lower-left corner of cell (0, 0) in the world.
        height: of every occupied cell, m (+inf: as tall as the walls).
    """

    def __init__(
        self,
        occupied: npt.ArrayLike,
        resolution: float,
        origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
        *,
        height: float = math.inf,
    ) -> None:
        occ = np.asarray(occupied)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise ConfigurationError(f"occupied must be a 2-D array of cells, got {occ.shape}")
        self.occupied = np.ascontiguousarray(occ.astype(bool))
        self.occupied.setflags(write=False)
        self.resolution = check_positive(resolution, "resolution (m)")
        if len(origin) != 3:
            raise ConfigurationError(f"origin must be (x m, y m, yaw rad), got {origin!r}")
        self.origin = tuple(check_finite(v, "origin") for v in origin)
        _check_height(height, "grid height")
        self.height = float(height)
        self._cells = np.ascontiguousarray(self.occupied.astype(np.uint8))
        ox, oy, yaw = self.origin
        self._meta = np.array([ox, oy, math.cos(yaw), math.sin(yaw), self.resolution,
                               self.height])

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return (int(self.occupied.shape[0]), int(self.occupied.shape[1]))

    def corners(self) -> FloatArray:
        """The raster's four corners in the world frame, (4, 2) m."""
        rows, cols = self.shape
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        uv = np.array([[0.0, 0.0], [cols, 0.0], [cols, rows], [0.0, rows]]) * self.resolution
        return np.column_stack([ox + c * uv[:, 0] - s * uv[:, 1], oy + s * uv[:, 0] + c * uv[:, 1]])

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(row, col) of the cell containing world point (x, y), or None outside."""
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        u = ((x - ox) * c + (y - oy) * s) / self.resolution
        v = (-(x - ox) * s + (y - oy) * c) / self.resolution
        col, row = math.floor(u), math.floor(v)
        rows, cols = self.shape
        return (row, col) if 0 <= row < rows and 0 <= col < cols else None


def footprint_array(polygon: npt.ArrayLike, name: str = "footprint") -> FloatArray:
    """A robot footprint polygon as a (P, 2) float64 array (m, base_link), checked: at least
    three finite vertices enclosing a positive area."""
    p = np.array(polygon, dtype=np.float64, order="C")
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ConfigurationError(f"{name} must be a polygon of >= 3 [x, y] points (m), "
                                 f"got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ConfigurationError(f"{name} vertices must be finite, got {p.tolist()!r}")
    x, y = p[:, 0], p[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    if not area > 1e-9:
        raise ConfigurationError(f"{name} encloses no area: {p.tolist()!r}")
    p.setflags(write=False)
    return p


_EMPTY2 = np.zeros((0, 0), dtype=np.uint8)
_NOMETA = np.zeros(6)


class World:
    """Walls, landmarks, obstacles and an occupancy raster (see the module docstring).

    Args:
        walls: (M, 4) array-like of segments ``[x1, y1, x2, y2]`` in metres (M may be 0
            when ``grid`` or ``obstacles`` bound the world).
        landmarks: known landmarks.
        obstacles: boxes and cylinders on the floor.
        grid: occupied cells (a map), or None.
    """

    def __init__(
        self,
        walls: npt.ArrayLike,
        landmarks: Iterable[Landmark] = (),
        *,
        obstacles: Iterable[Obstacle] = (),
        grid: ObstacleGrid | None = None,
    ) -> None:
        w = np.array(walls, dtype=np.float64, order="C")
        if w.size == 0:
            w = np.zeros((0, 4))
        if w.ndim != 2 or w.shape[1] != 4:
            raise ConfigurationError(f"walls must have shape (M, 4), got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ConfigurationError("walls must be finite")
        w.setflags(write=False)
        self.walls: FloatArray = w
        self.landmarks: tuple[Landmark, ...] = tuple(landmarks)
        for lm in self.landmarks:
            if not (math.isfinite(lm.x) and math.isfinite(lm.y) and lm.radius >= 0):
                raise ConfigurationError(f"bad landmark {lm!r}")
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        for ob in self.obstacles:
            if not isinstance(ob, Box | Cylinder):
                raise ConfigurationError(f"an obstacle must be a Box or a Cylinder, got {ob!r}")
        if grid is not None and not isinstance(grid, ObstacleGrid):
            raise ConfigurationError(f"grid must be an ObstacleGrid, got {grid!r}")
        self.grid = grid
        circles = [(lm.x, lm.y, lm.radius, math.inf) for lm in self.landmarks if lm.radius > 0]
        circles += [(o.x, o.y, o.radius, o.height) for o in self.obstacles
                    if isinstance(o, Cylinder)]
        self._circles = np.array(circles, dtype=np.float64).reshape(-1, 4)
        self._boxes = np.array(
            [(o.x, o.y, 0.5 * o.length, 0.5 * o.width, math.cos(o.yaw), math.sin(o.yaw),
              o.height) for o in self.obstacles if isinstance(o, Box)],
            dtype=np.float64).reshape(-1, 7)
        self._cells = grid._cells if grid is not None else _EMPTY2
        self._meta = grid._meta if grid is not None else _NOMETA
        self._quad = np.zeros((4, 2))

    @classmethod
    def rectangle(
        cls,
        width: float = 8.0,
        height: float = 6.0,
        *,
        origin: tuple[float, float] = (0.0, 0.0),
        landmarks: Iterable[Landmark] = (),
    ) -> World:
        """A rectangular flat-walled room from ``origin`` to ``origin + (width, height)``, m."""
        if not (width > 0 and height > 0 and math.isfinite(width) and math.isfinite(height)):
            raise ConfigurationError(
                f"room size must be positive and finite, got {width!r} x {height!r}"
            )
        x0, y0 = origin
        x1, y1 = x0 + width, y0 + height
        walls = [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]
        return cls(walls, landmarks)

    @classmethod
    def from_map(
        cls, path: str, *, height: float = math.inf, landmarks: Iterable[Landmark] = ()
    ) -> World:
        """The world of a map_server map (YAML + PGM, :func:`mssr.perception.load_map`): each
        occupied cell (value 100: Nav2's lethal threshold) is a solid ``height`` m tall;
        free and unknown cells are free space. No walls: the map is the whole world.

        Raises:
            ConfigurationError, FrameError: the map file or its image is bad (naming it).
        """
        from mssr.perception.mapfile import load_map

        grid = load_map(path)
        return cls(
            np.zeros((0, 4)), landmarks,
            grid=ObstacleGrid(grid.data >= 100, grid.resolution,
                              (grid.origin[0], grid.origin[1], 0.0), height=height),
        )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of everything in the world (walls, landmarks, obstacles,
        the grid's corners), m."""
        px: list[FloatArray] = [self.walls[:, [0, 2]].ravel()]
        py: list[FloatArray] = [self.walls[:, [1, 3]].ravel()]
        for lm in self.landmarks:
            px.append(np.array([lm.x - lm.radius, lm.x + lm.radius]))
            py.append(np.array([lm.y - lm.radius, lm.y + lm.radius]))
        for ob in self.obstacles:
            r = ob.radius
            px.append(np.array([ob.x - r, ob.x + r]))
            py.append(np.array([ob.y - r, ob.y + r]))
        if self.grid is not None:
            c = self.grid.corners()
            px.append(c[:, 0])
            py.append(c[:, 1])
        allx, ally = np.concatenate(px), np.concatenate(py)
        if allx.size == 0:
            raise ConfigurationError("an empty world has no bounds")
        return float(allx.min()), float(ally.min()), float(allx.max()), float(ally.max())

    def raycast(
        self,
        x: float,
        y: float,
        angles: npt.ArrayLike,
        max_range: float = math.inf,
        *,
        z: float = 0.0,
        slopes: npt.ArrayLike = 0.0,
    ) -> FloatArray:
        """Horizontal distance from (x, y) to the first thing each ray meets.

        Args:
            x, y: ray origin, m.
            angles: world-frame ray angles, rad (counter-clockwise from +x).
            max_range: rays longer than this return +inf, m.
            z: height of the origin above the floor, m: a level ray meets walls, landmarks
                and obstacles at least that tall (0: every obstacle).
            slopes: each ray's climb per metre of horizontal travel (broadcast against
                ``angles``; negative points down). The floor and a ceiling are the
                caller's (a ray through z = 0 still sees walls).

        Returns:
            float64 ranges in metres, the shape of ``angles``, +inf where nothing is hit
            within ``max_range``.
        """
        return self.raycast_heights(x, y, angles, max_range, z=z, slopes=slopes)[0]

    def raycast_heights(
        self,
        x: float,
        y: float,
        angles: npt.ArrayLike,
        max_range: float = math.inf,
        *,
        z: float = 0.0,
        slopes: npt.ArrayLike = 0.0,
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`raycast`, and the height of what each ray met (m; +inf for a wall, a
        landmark pole or a full-height obstacle; +inf where nothing was hit)."""
        a = np.asarray(angles, dtype=np.float64)
        shape = a.shape
        flat = np.ascontiguousarray(a.reshape(-1))
        sl = np.ascontiguousarray(np.broadcast_to(np.asarray(slopes, dtype=np.float64),
                                                  shape).reshape(-1))
        if not (np.all(np.isfinite(flat)) and np.all(np.isfinite(sl))):
            raise ConfigurationError("ray angles and slopes must be finite")
        zz = check_nonnegative(z, "z (m)")
        limit = float(max_range)
        if math.isnan(limit) or limit < 0:
            raise ConfigurationError(f"max_range must be >= 0 m, got {max_range!r}")
        out = np.empty(flat.size)
        heights = np.empty(flat.size)
        kn.cast(float(x), float(y), zz, flat, sl, limit, self.walls, self._circles,
                self._boxes, self._cells, self._meta, out, heights)
        return out.reshape(shape), heights.reshape(shape)

    def contact(self, footprint: npt.ArrayLike, pose: tuple[float, float, float]) -> str | None:
        """What a robot body touches at ``pose``: ``"wall"``, ``"cylinder"`` (a landmark
        pole or a cylinder), ``"box"``, ``"occupied cell"``, or None when it is free.

        Args:
            footprint: (P, 2) polygon in base_link, m (:func:`footprint_array`).
            pose: (x m, y m, theta rad) of base_link in the world.
        """
        body = footprint if isinstance(footprint, np.ndarray) and footprint.dtype == np.float64 \
            and footprint.flags.c_contiguous and footprint.ndim == 2 \
            and footprint.shape[1] == 2 else footprint_array(footprint)
        return self._contact(body, pose)

    def _contact(self, body: FloatArray, pose: tuple[float, float, float]) -> str | None:
        scratch = np.empty_like(body)
        code = kn.contact(body, float(pose[0]), float(pose[1]), float(pose[2]), scratch,
                          self._quad, self.walls, self._circles, self._boxes, self._cells,
                          self._meta)
        return _CONTACT.get(code)

    def without_landmarks(self) -> World:
        """This world without its landmark poles (what the camera shades as scenery)."""
        return World(self.walls, obstacles=self.obstacles, grid=self.grid)

    def with_obstacles(self, obstacles: Iterable[Obstacle]) -> World:
        """This world with ``obstacles`` added."""
        return World(self.walls, self.landmarks, obstacles=(*self.obstacles, *obstacles),
                     grid=self.grid)

    def with_clutter(
        self,
        count: int,
        *,
        seed: int = 0,
        keep_clear: Sequence[tuple[float, float, float]] = (),
        size: tuple[float, float] = (0.2, 0.7),
        low_height: tuple[float, float] = (0.12, 0.3),
        tall_height: tuple[float, float] = (0.6, 1.5),
        low_fraction: float = 1.0 / 3.0,
        gap: float = 0.2,
    ) -> World:
        """This world with ``count`` seeded random boxes and cylinders added.

        Obstacles are placed inside :attr:`bounds`, ``gap`` m clear of the walls, the
        landmarks, the grid's occupied cells and each other, and outside every
        ``keep_clear`` disk (x m, y m, radius m: the robot's start pose, say). Each is a
        box (random yaw) or a cylinder of a size (its largest extent) drawn from ``size``
        m; a share ``low_fraction`` of them are low (a height from ``low_height`` m,
        below a laser's scan plane), the others tall (``tall_height``).

        Raises:
            ConfigurationError: a bad argument, or the obstacles do not fit (after many
                random tries).
        """
        n = check_int(count, "count", min=0)
        lo, hi = (check_positive(v, "size") for v in size)
        if hi < lo:
            raise ConfigurationError(f"size must be (smallest, largest) m, got {size!r}")
        for name, (a, b) in (("low_height", low_height), ("tall_height", tall_height)):
            if not (check_positive(a, name) <= check_positive(b, name)):
                raise ConfigurationError(f"{name} must be (lowest, highest) m, got {(a, b)!r}")
        share = check_finite(low_fraction, "low_fraction", min=0.0, max=1.0)
        gap = check_nonnegative(gap, "gap (m)")
        clear = [tuple(check_finite(v, "keep_clear") for v in k) for k in keep_clear]
        rng = np.random.default_rng(check_int(seed, "seed", min=0))
        xmin, ymin, xmax, ymax = self.bounds
        placed: list[Obstacle] = []
        world = self
        tries = 0
        while len(placed) < n:
            tries += 1
            if tries > 500 * max(n, 1):
                raise ConfigurationError(
                    f"only {len(placed)} of {n} obstacles fit in the world "
                    f"({xmax - xmin:.1f} x {ymax - ymin:.1f} m) clear of each other, the "
                    "walls and the kept-clear areas"
                )
            extent = float(rng.uniform(lo, hi))
            low = bool(rng.random() < share)
            h = float(rng.uniform(*(low_height if low else tall_height)))
            margin = 0.5 * extent + gap
            if xmax - xmin <= 2 * margin or ymax - ymin <= 2 * margin:
                continue
            x = float(rng.uniform(xmin + margin, xmax - margin))
            y = float(rng.uniform(ymin + margin, ymax - margin))
            ob: Obstacle
            if rng.random() < 0.5:
                ob = Cylinder(x, y, 0.5 * extent, h)
            else:
                ratio = float(rng.uniform(0.4, 1.0))
                side = extent / math.hypot(1.0, ratio)
                ob = Box(x, y, side, side * ratio, h, float(rng.uniform(-math.pi, math.pi)))
            if any(math.hypot(x - cx, y - cy) < r + ob.radius for cx, cy, r in clear):
                continue
            if not world.is_inside(x, y):
                continue
            ring = _circle_polygon(ob.radius + gap)
            if world.contact(ring, (x, y, 0.0)) is not None:
                continue
            placed.append(ob)
            world = world.with_obstacles([ob])
        return world

    def is_inside(self, x: float, y: float) -> bool:
        """True when (x, y) is enclosed by the walls (a ray in each of four directions meets
        one) or lies on the grid; for a world without either, within :attr:`bounds`."""
        if self.grid is not None and self.grid.cell_of(x, y) is not None:
            return True
        if self.walls.shape[0]:
            r = self.raycast(x, y, [0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi], z=1e9)
            return bool(np.all(np.isfinite(r)))
        return self.contains(x, y)

    def contains(self, x: float, y: float) -> bool:
        """True when (x, y) lies within :attr:`bounds`."""
        xmin, ymin, xmax, ymax = self.bounds
        return xmin <= x <= xmax and ymin <= y <= ymax

    def landmark_by_id(self, ident: int) -> Landmark:
        """The landmark with this id (ConfigurationError when absent)."""
        for lm in self.landmarks:
            if lm.id == ident:
                return lm
        raise ConfigurationError(f"no landmark with id {ident!r}")

    @staticmethod
    def default_landmarks(width: float, height: float) -> Sequence[Landmark]:
        """Four coloured poles 0.5 m in from the corners of a ``width`` x ``height`` room."""
        m = 0.5
        return (
            Landmark(1, m, m, color=(0, 0, 255)),
            Landmark(2, width - m, m, color=(0, 255, 0)),
            Landmark(3, width - m, height - m, color=(255, 0, 0)),
            Landmark(4, m, height - m, color=(0, 255, 255)),
        )


def _circle_polygon(radius: float, n: int = 12) -> FloatArray:
    """A regular ``n``-gon around a circle of ``radius`` m (it encloses the circle)."""
    a = np.arange(n) * (2.0 * math.pi / n)
    r = radius / math.cos(math.pi / n)
    return np.ascontiguousarray(np.column_stack([r * np.cos(a), r * np.sin(a)]))
