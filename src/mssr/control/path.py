"""Paths for the experiments, and a path-following controller at the paper's wheel speeds.

A :class:`Path` is a polyline in the world frame (m), optionally closed (a loop). The paper's
experiments drive a rounded rectangle (:meth:`Path.rounded_rectangle`) and arbitrary curves
(:meth:`Path.from_csv`: a CSV of waypoints). :class:`PathFollower` steers along one by pure
pursuit, with the paper's wheel speeds: both wheels at 0.3 m/s on straights; in the tightest
turn the inner wheel slows to 0.05 m/s while the outer stays at 0.3 m/s.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError

__all__ = ["Path", "PathFollower", "min_turn_radius"]

FloatArray = npt.NDArray[np.float64]

#: The paper's wheel speeds, m/s: straight ahead, and the inner wheel in a turn.
PAPER_CRUISE_SPEED = 0.3
PAPER_INNER_SPEED = 0.05


def min_turn_radius(
    wheelbase: float = 0.6,
    cruise_speed: float = PAPER_CRUISE_SPEED,
    inner_speed: float = PAPER_INNER_SPEED,
) -> float:
    """Radius of the robot centre's circle with wheel speeds (cruise, inner), m.

    With the paper's 0.3 and 0.05 m/s and a 0.6 m wheelbase this is 0.42 m.
    """
    if not (0 <= inner_speed < cruise_speed):
        raise ConfigurationError(
            f"inner_speed must be in [0, cruise_speed={cruise_speed!r}), got {inner_speed!r}"
        )
    return 0.5 * wheelbase * (cruise_speed + inner_speed) / (cruise_speed - inner_speed)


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
        r = min_turn_radius() if corner_radius is None else float(corner_radius)
        if not (r > 0 and 2 * r < min(width, height)):
            raise ConfigurationError(
                f"corner_radius must be in (0, {min(width, height) / 2!r}), got {r!r}"
            )
        if not (spacing > 0 and math.isfinite(spacing)):
            raise ConfigurationError(f"spacing must be positive, got {spacing!r}")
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
        if len(rows) < 2:
            raise ConfigurationError(f"path file {os.fspath(file)!r} holds fewer than 2 waypoints")
        return cls(np.array(rows), closed=closed, name=os.path.basename(os.fspath(file)))

    @property
    def length(self) -> float:
        """Length of one traversal (one lap for a closed path), m."""
        return float(self._cumulative(self._loop_points())[-1])

    @property
    def start_pose(self) -> tuple[float, float, float]:
        """(x, y, theta) at the first waypoint, facing the second: m, m, rad."""
        (x0, y0), (x1, y1) = self.points[0], self.points[1]
        return float(x0), float(y0), math.atan2(y1 - y0, x1 - x0)

    def _loop_points(self) -> FloatArray:
        if self.closed:
            return np.vstack([self.points, self.points[:1]])
        return self.points

    @staticmethod
    def _cumulative(p: FloatArray) -> FloatArray:
        return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])

    def repeated(self, laps: int) -> Path:
        """An open path running a closed path ``laps`` times (an open path: itself, once)."""
        if not isinstance(laps, int) or laps < 1:
            raise ConfigurationError(f"laps must be a positive integer, got {laps!r}")
        if not self.closed:
            return self
        p = np.vstack([np.tile(self.points, (laps, 1)), self.points[:1]])
        return Path(p, closed=False, name=self.name)

    def resampled(self, spacing: float) -> Path:
        """The same path with waypoints every ``spacing`` metres along it."""
        p = self._loop_points()
        s = self._cumulative(p)
        n = max(2, math.ceil(s[-1] / spacing) + 1)
        si = np.linspace(0.0, s[-1], n)
        q = np.column_stack([np.interp(si, s, p[:, 0]), np.interp(si, s, p[:, 1])])
        if self.closed:
            q = q[:-1]
        return Path(q, closed=self.closed, name=self.name)


class PathFollower:
    """Pure-pursuit steering along an open :class:`Path` at the paper's wheel speeds.

    The robot aims at the point ``lookahead`` metres further along the path than its closest
    point; the commanded curvature is clipped to what (cruise, inner) wheel speeds allow.
    The outer wheel runs at ``cruise_speed`` and the inner wheel slows with the curvature, down
    to ``inner_speed`` in the tightest turn.

    Args:
        path: the path (a closed path is followed once; use :meth:`Path.repeated`).
        wheelbase: distance between the wheels, m.
        cruise_speed: outer wheel speed, m/s (paper: 0.3).
        inner_speed: slowest inner wheel speed, m/s (paper: 0.05).
        lookahead: pure-pursuit look-ahead distance, m.
        goal_tolerance: :attr:`done` once the closest point is this close to the end, m.
    """

    def __init__(
        self,
        path: Path,
        *,
        wheelbase: float = 0.6,
        cruise_speed: float = PAPER_CRUISE_SPEED,
        inner_speed: float = PAPER_INNER_SPEED,
        lookahead: float = 0.4,
        goal_tolerance: float = 0.05,
    ) -> None:
        if not (lookahead > 0 and math.isfinite(lookahead)):
            raise ConfigurationError(f"lookahead must be positive, got {lookahead!r}")
        self._p = path._loop_points().copy()
        self._s = Path._cumulative(self._p)
        self.wheelbase = float(wheelbase)
        self.cruise_speed = float(cruise_speed)
        self.inner_speed = float(inner_speed)
        r_min = min_turn_radius(wheelbase, cruise_speed, inner_speed)
        self.max_curvature = math.inf if r_min == 0 else 1.0 / r_min
        self.lookahead = float(lookahead)
        self.goal_tolerance = float(goal_tolerance)
        self.progress = 0.0  # arc length of the closest point, m
        self._seg = 0

    @property
    def length(self) -> float:
        """Total length to follow, m."""
        return float(self._s[-1])

    @property
    def done(self) -> bool:
        """True once the end of the path is reached."""
        return bool(self.progress >= self.length - self.goal_tolerance)

    def _point_at(self, s: float) -> tuple[float, float]:
        s = min(max(s, 0.0), self.length)
        x = float(np.interp(s, self._s, self._p[:, 0]))
        return x, float(np.interp(s, self._s, self._p[:, 1]))

    def _advance(self, x: float, y: float) -> None:
        """Move the progress to the closest point within the next metre of path."""
        best_d, best_s, best_i = math.inf, self.progress, self._seg
        i = self._seg
        n = len(self._p) - 1
        while i < n and self._s[i] <= self.progress + 1.0:
            ax, ay = self._p[i]
            bx, by = self._p[i + 1]
            ex, ey = bx - ax, by - ay
            seg_len2 = ex * ex + ey * ey
            f = min(max(((x - ax) * ex + (y - ay) * ey) / seg_len2, 0.0), 1.0)
            d = math.hypot(ax + f * ex - x, ay + f * ey - y)
            s = float(self._s[i]) + f * math.sqrt(seg_len2)
            if d < best_d and s >= self.progress:
                best_d, best_s, best_i = d, s, i
            i += 1
        self.progress, self._seg = best_s, best_i

    def command(self, pose: Sequence[float]) -> tuple[float, float]:
        """Wheel speeds (v_right, v_left) in m/s for the estimated ``pose`` (x, y, theta).

        Returns (0, 0) once :attr:`done`.
        """
        x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
        self._advance(x, y)
        if self.done:
            return 0.0, 0.0
        tx, ty = self._point_at(self.progress + self.lookahead)
        dx, dy = tx - x, ty - y
        # Target in the robot frame (REP-103: x forward, y left).
        lx = math.cos(theta) * dx + math.sin(theta) * dy
        ly = -math.sin(theta) * dx + math.cos(theta) * dy
        d2 = lx * lx + ly * ly
        kappa = 0.0 if d2 == 0 else 2.0 * ly / d2
        kappa = max(-self.max_curvature, min(self.max_curvature, kappa))
        half = 0.5 * abs(kappa) * self.wheelbase
        outer = self.cruise_speed
        inner = outer * (1.0 - half) / (1.0 + half)
        return (outer, inner) if kappa >= 0 else (inner, outer)
