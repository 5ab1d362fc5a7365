"""Paths to follow: polylines of waypoints in the world frame.

A :class:`Path` is a polyline in the world frame (m), optionally closed (a loop). The paper's
experiments drive a rounded rectangle (:meth:`Path.rounded_rectangle`) and arbitrary curves
(:meth:`Path.from_csv`: a CSV of waypoints). :class:`mssr.control.follower.PathFollower`
steers along one.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError

__all__ = ["MAX_EXTENT", "MAX_WAYPOINTS", "Path", "arc_lengths"]

FloatArray = npt.NDArray[np.float64]

#: How far from the origin a waypoint may be, m: the EKF's bound on distances (1e8 m, so a
#: UTM or ECEF map frame fits; beyond it a path is a unit error).
MAX_EXTENT = 1e8
#: The most waypoints a path may have (80 MB of them; a lap of the paper's path has 400).
MAX_WAYPOINTS = 10_000_000


def arc_lengths(points: FloatArray) -> FloatArray:
    """Cumulative length along the polyline ``points`` (M, 2) at each vertex, m (starts at 0)."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])

@dataclass(frozen=True)
class Path:
    """A polyline of waypoints in the world frame.

    Attributes:
        points: (M, 2) waypoints, m (read-only). For a closed path the last point is not a
            repeat of the first; the segment back to the start is implied.
        closed: whether the path is a loop.
        name: a label for tables and recordings.
    """

    points: FloatArray
    closed: bool = False
    name: str = "path"

    def __post_init__(self) -> None:
        p = np.array(self.points, dtype=np.float64, order="C")
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
            raise ConfigurationError(f"path points must have shape (M >= 2, 2), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ConfigurationError("path points must be finite")
        far = np.max(np.abs(p), axis=1)
        if far.max() > MAX_EXTENT:
            i = int(np.argmax(far))
            raise ConfigurationError(
                f"path waypoint {i} {p[i].tolist()} is more than {MAX_EXTENT:g} m from the origin"
            )
        if p.shape[0] > MAX_WAYPOINTS:
            raise ConfigurationError(
                f"a path may have at most {MAX_WAYPOINTS} waypoints, got {p.shape[0]}"
            )
        seg = np.hypot(*np.diff(p, axis=0).T)
        if np.any(seg <= 0):
            i = int(np.argmin(seg))
            raise ConfigurationError(f"path has a repeated waypoint at index {i + 1}: {p[i + 1]}")
        p.setflags(write=False)
        object.__setattr__(self, "points", p)

    @classmethod
    def rounded_rectangle(
        cls,
        width: float = 5.0,
        height: float = 3.5,
        *,
        corner_radius: float | None = None,
        center: tuple[float, float] = (4.0, 3.0),
        spacing: float = 0.05,
    ) -> Path:
        """A counter-clockwise rounded rectangle, starting mid-way along the bottom edge.

        Args:
            width, height: outer size of the rectangle, m.
            corner_radius: radius of the corner arcs, m (default: the paper's tightest
                turn, :func:`min_turn_radius` = 0.42 m, so turns run at 0.3 / 0.05 m/s).
            center: centre of the rectangle in the world, m.
            spacing: distance between generated waypoints, m.
        """
        from mssr.control.follower import min_turn_radius  # the follower imports this module

        r = min_turn_radius() if corner_radius is None else float(corner_radius)
        if not (r > 0 and 2 * r < min(width, height)):
            raise ConfigurationError(
                f"corner_radius must be in (0, {min(width, height) / 2!r}), got {r!r}"
            )
        if not (spacing > 0 and math.isfinite(spacing)):
            raise ConfigurationError(f"spacing must be positive, got {spacing!r}")
        for name, side in (("width", width), ("height", height)):
            if not side <= MAX_EXTENT:
                raise ConfigurationError(f"{name} must be at most {MAX_EXTENT:g} m, got {side!r}")
        if 2.0 * (width + height) / spacing > MAX_WAYPOINTS:  # before making them
            raise ConfigurationError(
                f"a {width!r} x {height!r} m rectangle at {spacing!r} m spacing has more than "
                f"{MAX_WAYPOINTS} waypoints"
            )
        cx, cy = center
        hx, hy = width / 2 - r, height / 2 - r
        pts: list[tuple[float, float]] = []

        def line(x0: float, y0: float, x1: float, y1: float) -> None:
            n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing))
            for i in range(n):
                f = i / n
                pts.append((x0 + f * (x1 - x0), y0 + f * (y1 - y0)))

        def arc(ax: float, ay: float, a0: float) -> None:
            n = max(2, math.ceil(0.5 * math.pi * r / spacing))
            for i in range(n):
                a = a0 + 0.5 * math.pi * i / n
                pts.append((ax + r * math.cos(a), ay + r * math.sin(a)))

        line(cx, cy - height / 2, cx + hx, cy - height / 2)
        arc(cx + hx, cy - hy, -0.5 * math.pi)
        line(cx + width / 2, cy - hy, cx + width / 2, cy + hy)
        arc(cx + hx, cy + hy, 0.0)
        line(cx + hx, cy + height / 2, cx - hx, cy + height / 2)
        arc(cx - hx, cy + hy, 0.5 * math.pi)
        line(cx - width / 2, cy + hy, cx - width / 2, cy - hy)
        arc(cx - hx, cy - hy, math.pi)
        line(cx - hx, cy - height / 2, cx, cy - height / 2)
        return cls(np.array(pts), closed=True, name="rounded-rectangle")

    @classmethod
    def from_csv(cls, file: str | os.PathLike[str], *, closed: bool = False) -> Path:
        """Waypoints from a CSV file: two columns x, y in metres, one waypoint per row.

        A header row (non-numeric) and lines starting with ``#`` are skipped; a third and
        further columns are ignored.
        """
        rows: list[tuple[float, float]] = []
        try:
            with open(file, newline="", encoding="utf-8") as fh:
                for lineno, row in enumerate(csv.reader(fh), start=1):
                    if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                        continue
                    if len(row) < 2:
                        raise ConfigurationError(
                            f"{os.fspath(file)!r} line {lineno}: need x,y, got {row!r}"
                        )
                    try:
                        rows.append((float(row[0]), float(row[1])))
                    except ValueError:
                        if rows:  # only the first row may be a header
                            raise ConfigurationError(
                                f"{os.fspath(file)!r} line {lineno}: not numbers: {row!r}"
                            ) from None
        except OSError as exc:
            raise ConfigurationError(f"cannot read path file {os.fspath(file)!r}: {exc}") from exc
        except (UnicodeDecodeError, csv.Error) as exc:  # a binary file, a NUL byte
            raise ConfigurationError(
                f"path file {os.fspath(file)!r} is not a CSV text file: {exc}"
            ) from exc
        if len(rows) < 2:
            raise ConfigurationError(f"path file {os.fspath(file)!r} holds fewer than 2 waypoints")
        return cls(np.array(rows), closed=closed, name=os.path.basename(os.fspath(file)))

    @property
    def length(self) -> float:
        """Length of one traversal (one lap for a closed path), m."""
        return float(arc_lengths(self.loop_points())[-1])

    @property
    def start_pose(self) -> tuple[float, float, float]:
        """(x, y, theta) at the first waypoint, facing the second: m, m, rad."""
        (x0, y0), (x1, y1) = self.points[0], self.points[1]
        return float(x0), float(y0), math.atan2(y1 - y0, x1 - x0)

    def loop_points(self) -> FloatArray:
        """The vertices of one traversal, m: a closed path ends with its first point again."""
        if self.closed:
            return np.vstack([self.points, self.points[:1]])
        return self.points

    def repeated(self, laps: int) -> Path:
        """An open path running a closed path ``laps`` times (an open path: itself, once)."""
        if not isinstance(laps, int) or laps < 1:
            raise ConfigurationError(f"laps must be a positive integer, got {laps!r}")
        if not self.closed:
            return self
        if laps * self.points.shape[0] > MAX_WAYPOINTS:
            raise ConfigurationError(
                f"laps: {laps} laps of a {self.points.shape[0]}-waypoint path are more than "
                f"{MAX_WAYPOINTS} waypoints"
            )
        p = np.vstack([np.tile(self.points, (laps, 1)), self.points[:1]])
        return Path(p, closed=False, name=self.name)

    def resampled(self, spacing: float) -> Path:
        """The same path with waypoints every ``spacing`` metres along it."""
        p = self.loop_points()
        s = arc_lengths(p)
        n = max(2, math.ceil(s[-1] / spacing) + 1)
        si = np.linspace(0.0, s[-1], n)
        q = np.column_stack([np.interp(si, s, p[:, 0]), np.interp(si, s, p[:, 1])])
        if self.closed:
            q = q[:-1]
        return Path(q, closed=self.closed, name=self.name)
