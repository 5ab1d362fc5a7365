"""Path following at the paper's wheel speeds (pure pursuit).

The paper's robot drives both wheels at 0.3 m/s on straights; in its tightest turn the
inner wheel slows to 0.05 m/s while the outer stays at 0.3 m/s
(:data:`PAPER_CRUISE_SPEED`, :data:`PAPER_INNER_SPEED`, :func:`min_turn_radius`).
:class:`PathFollower` turns an estimated pose into the (right, left) wheel speeds, m/s,
that steer the robot along a :class:`~mssr.control.path.Path`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mssr._validate import check_positive
from mssr.control.path import Path, arc_lengths
from mssr.errors import ConfigurationError

__all__ = ["PAPER_CRUISE_SPEED", "PAPER_INNER_SPEED", "PathFollower", "min_turn_radius"]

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
        check_positive(lookahead, "lookahead")
        self._p = path.loop_points().copy()
        self._s = arc_lengths(self._p)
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
