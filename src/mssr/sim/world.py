"""A planar world for the simulators: wall segments, landmarks, and ray casting.

The world frame is REP-103 ENU-like: x east, y north, angles counter-clockwise from +x.
Walls are line segments; landmarks are coloured poles (circles) that also block rays when
their radius is positive. Every range simulator (laser, sonar) and the omnidirectional
camera simulator use this one model, so they all see the same room.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError

__all__ = ["Landmark", "World"]

FloatArray = npt.NDArray[np.float64]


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


class World:
    """Wall segments plus landmarks.

    Args:
        walls: (M, 4) array-like of segments ``[x1, y1, x2, y2]`` in metres.
        landmarks: known landmarks.
    """

    def __init__(self, walls: npt.ArrayLike, landmarks: Iterable[Landmark] = ()) -> None:
        w = np.array(walls, dtype=np.float64, order="C")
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

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the walls, m."""
        xs = self.walls[:, [0, 2]]
        ys = self.walls[:, [1, 3]]
        return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())

    def raycast(
        self,
        x: float,
        y: float,
        angles: npt.ArrayLike,
        max_range: float = math.inf,
    ) -> FloatArray:
        """Distance from (x, y) to the first wall or landmark along each angle.

        Args:
            x, y: ray origin, m.
            angles: world-frame ray angles, rad (counter-clockwise from +x).
            max_range: rays longer than this return +inf, m.

        Returns:
            float64 ranges in metres, +inf where nothing is hit within ``max_range``.
        """
        a = np.asarray(angles, dtype=np.float64)
        shape = a.shape
        a = a.reshape(-1, 1)
        dx, dy = np.cos(a), np.sin(a)
        best = np.full(a.shape[0], np.inf)
        if self.walls.shape[0]:
            px = self.walls[:, 0] - x
            py = self.walls[:, 1] - y
            ex = self.walls[:, 2] - self.walls[:, 0]
            ey = self.walls[:, 3] - self.walls[:, 1]
            denom = dx * ey - dy * ex
            with np.errstate(divide="ignore", invalid="ignore"):
                r = (px * ey - py * ex) / denom
                u = (px * dy - py * dx) / denom
            hit = (np.abs(denom) > 1e-12) & (r >= 0.0) & (u >= 0.0) & (u <= 1.0)
            r = np.where(hit, r, np.inf)
            best = np.minimum(best, r.min(axis=1))
        poles = [lm for lm in self.landmarks if lm.radius > 0]
        if poles:
            cx = np.array([lm.x - x for lm in poles])
            cy = np.array([lm.y - y for lm in poles])
            rad = np.array([lm.radius for lm in poles])
            proj = dx * cx + dy * cy
            d2 = cx * cx + cy * cy - proj * proj
            with np.errstate(invalid="ignore"):
                half = np.sqrt(rad * rad - d2)
            t = proj - half
            ok = (d2 <= rad * rad) & (t >= 0.0)
            best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
        best[best > max_range] = np.inf
        return best.reshape(shape)

    def contains(self, x: float, y: float) -> bool:
        """True when (x, y) lies within the walls' bounding box."""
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
