"""The local planner: a dynamic window approach (DWA) that follows the global path.

Each control cycle :meth:`DwaPlanner.compute` samples the velocities reachable within one
cycle from the current ones (``max_accel``, ``max_turn_accel``, within ``max_speed`` and
``max_turn_rate``: the dynamic window), simulates each (v, omega) for ``horizon`` s as an
exact arc against the newest obstacle points in ``base_link`` (the footprint polygon's
signed distance to every point near enough to matter), drops those that would come nearer
than ``safety`` m to a point, and picks the cheapest of the rest:

    cost = w_goal * |end - carrot| + w_path * distance(end, path)
         + w_heading * |heading error to the carrot at the end|
         + w_clearance * (clearance_cap - min(clearance, clearance_cap))
         + w_speed * (max_speed - v) / max_speed

The carrot is the point ``lookahead`` m along the global path ahead of the robot's nearest
point on it (the goal when nearer). Near the goal the window's top speed is capped at
``sqrt(2 max_accel d)`` so the robot can stop there. No admissible sample: (0, 0) and
``ok`` False (the navigator then recovers).

Units: m, s, m/s, rad/s, m/s^2, rad/s^2; poses (x, y, yaw) in the map frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_int, check_nonnegative, check_positive
from mssr.control import dwa_kernels as _k
from mssr.control.monitor import MSSR_FOOTPRINT, check_footprint
from mssr.errors import ConfigurationError
from mssr.kinematics.arrays import check_array
from mssr.perception.scan import Obstacles, check_pose

__all__ = ["DwaParams", "DwaPlanner", "LocalPlan", "carrot_on_path"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class DwaParams:
    """Parameters of :class:`DwaPlanner` (robot limits first, then the scoring).

    Attributes:
        footprint: the body's outline in base_link, m.
        max_speed: forward speed limit, m/s; min_speed: lowest (0: never reverse), m/s.
        max_turn_rate: rad/s. max_accel: m/s^2. max_turn_accel: rad/s^2.
        period: the control cycle the window spans, s.
        horizon: how long each sample is simulated, s; sim_dt: its step, s.
        v_samples, w_samples: samples across the window.
        lookahead: carrot distance along the path, m.
        w_goal, w_path, w_heading, w_clearance, w_speed: cost weights.
        clearance_cap: clearance beyond this earns nothing more, m.
        safety: a sample nearer than this to an obstacle point is inadmissible, m (keep
            it above the collision monitor's ``stop_margin``, or the monitor stops what the
            planner chose).
    """

    footprint: tuple[tuple[float, float], ...] = MSSR_FOOTPRINT
    max_speed: float = 0.3
    min_speed: float = 0.0
    max_turn_rate: float = 1.0
    max_accel: float = 0.5
    max_turn_accel: float = 2.0
    period: float = 0.1
    horizon: float = 1.5
    sim_dt: float = 0.1
    v_samples: int = 7
    w_samples: int = 15
    lookahead: float = 1.0
    w_goal: float = 1.0
    w_path: float = 0.6
    w_heading: float = 0.25
    w_clearance: float = 1.0
    w_speed: float = 0.3
    clearance_cap: float = 0.25
    safety: float = 0.06

    def __post_init__(self) -> None:
        poly = check_footprint(self.footprint)
        object.__setattr__(self, "footprint", tuple((float(x), float(y)) for x, y in poly))
        for name in ("max_speed", "max_turn_rate", "max_accel", "max_turn_accel", "period",
                     "horizon", "sim_dt", "lookahead", "clearance_cap"):
            check_positive(getattr(self, name), name)
        for name in ("w_goal", "w_path", "w_heading", "w_clearance", "w_speed", "safety"):
            check_nonnegative(getattr(self, name), name)
        lo = check_finite(self.min_speed, "min_speed (m/s)")
        if lo > 0 or lo < -self.max_speed:
            raise ConfigurationError(
                f"min_speed must be in [-max_speed, 0] m/s, got {self.min_speed!r}")
        check_int(self.v_samples, "v_samples", min=2, max=100)
        check_int(self.w_samples, "w_samples", min=3, max=200)


@dataclass(frozen=True, slots=True)
class LocalPlan:
    """The local planner's choice for one cycle.

    Attributes:
        v, omega: the command, m/s and rad/s.
        ok: a sample was admissible (False: v = omega = 0, the way is blocked).
        clearance_m: the chosen trajectory's smallest distance to an obstacle point, m.
        cost: its cost (inf when not ok).
        carrot: the path point it steered for (x, y), map frame, m.
    """

    v: float
    omega: float
    ok: bool
    clearance_m: float
    cost: float
    carrot: tuple[float, float]


def carrot_on_path(path: FloatArray, x: float, y: float,
                   lookahead: float) -> tuple[tuple[float, float], int, float]:
    """The point ``lookahead`` m along ``path`` (N, 2) past the nearest point to (x, y);
    also the index of the segment of that nearest point and the path length remaining
    from it to the end, m."""
    if path.shape[0] == 1:
        return (float(path[0, 0]), float(path[0, 1])), 0, 0.0
    a, b = path[:-1], path[1:]
    e = b - a
    ll = np.maximum((e * e).sum(axis=1), 1e-18)
    t = np.clip(((x - a[:, 0]) * e[:, 0] + (y - a[:, 1]) * e[:, 1]) / ll, 0.0, 1.0)
    px, py = a[:, 0] + t * e[:, 0], a[:, 1] + t * e[:, 1]
    i = int(np.argmin((px - x) ** 2 + (py - y) ** 2))
    seg = np.sqrt(ll)
    remain = float((1.0 - t[i]) * seg[i] + seg[i + 1:].sum())
    need = lookahead
    cx, cy = float(px[i]), float(py[i])
    j = i
    while j < len(seg):
        left = math.hypot(path[j + 1, 0] - cx, path[j + 1, 1] - cy)
        if left >= need:
            f = need / left if left > 0 else 0.0
            return ((cx + f * (path[j + 1, 0] - cx), cy + f * (path[j + 1, 1] - cy)), i,
                    remain)
        need -= left
        cx, cy = float(path[j + 1, 0]), float(path[j + 1, 1])
        j += 1
    return (float(path[-1, 0]), float(path[-1, 1])), i, remain


class DwaPlanner:
    """Dynamic window local planner (see the module docstring)."""

    def __init__(self, params: DwaParams | None = None) -> None:
        self.params = params if params is not None else DwaParams()
        p = self.params
        self._poly = check_footprint(p.footprint)
        self._radius = float(np.sqrt((self._poly * self._poly).sum(axis=1)).max())
        self._steps = max(1, math.ceil(p.horizon / p.sim_dt - 1e-9))
        self._out = np.empty((p.v_samples * p.w_samples + 2, 6))
        self._weights = np.array([p.w_goal, p.w_path, p.w_heading, p.w_clearance, p.w_speed,
                                  p.clearance_cap, p.safety])

    def compute(
        self,
        pose: Sequence[float],
        velocity: Sequence[float],
        path: npt.ArrayLike,
        obstacles: Obstacles,
        *,
        goal_distance: float | None = None,
    ) -> LocalPlan:
        """The command for this cycle.

        Args:
            pose: the robot's (x, y, yaw) in the map frame, m, rad.
            velocity: the current (v, omega), m/s, rad/s (the last command will do).
            path: (N, 2) the global path in the map frame, m (N >= 1).
            obstacles: the newest obstacle points in base_link.
            goal_distance: the distance left to the goal along the path (None: the path's
                end from the nearest point), m; caps the speed so the robot can stop.
        """
        p = self.params
        x, y, th = check_pose(pose)
        v0 = check_finite(velocity[0], "velocity v (m/s)")
        w0 = check_finite(velocity[1], "velocity omega (rad/s)")
        pts = check_array(path, "path", ((None, 2),), finite=True)
        if pts.shape[0] < 1:
            raise ConfigurationError("path needs at least one point")
        if not isinstance(obstacles, Obstacles):
            raise ConfigurationError(
                f"obstacles must be Obstacles, got {type(obstacles).__name__}")
        carrot, i, remain = carrot_on_path(pts, x, y, p.lookahead)
        left = remain
        if goal_distance is not None:
            left = check_nonnegative(goal_distance, "goal_distance (m)")
        c, s = math.cos(th), math.sin(th)

        def local(px: FloatArray, py: FloatArray) -> tuple[FloatArray, FloatArray]:
            dx, dy = px - x, py - y
            return c * dx + s * dy, -s * dx + c * dy

        # the path near the robot, in base_link: from the nearest segment to past the carrot
        seg = pts[i:]
        lx, ly = local(seg[:, 0], seg[:, 1])
        keep = np.hypot(lx, ly) <= p.lookahead + 2.0 * self._radius + p.max_speed * p.horizon
        keep[0] = True
        lpath = np.ascontiguousarray(np.column_stack([lx[keep], ly[keep]]))
        cx, cy = local(np.array([carrot[0]]), np.array([carrot[1]]))
        # the dynamic window
        v_top = min(p.max_speed, math.sqrt(2.0 * p.max_accel * max(left, 0.0)) + 0.02)
        dv = p.max_accel * p.period
        dw = p.max_turn_accel * p.period
        v_lo = max(p.min_speed, v0 - dv)
        v_hi = max(min(v_top, v0 + dv), v_lo)
        w_lo = max(-p.max_turn_rate, w0 - dw)
        w_hi = min(p.max_turn_rate, w0 + dw)
        if w_hi < w_lo:  # the current turn rate is outside the limits: brake towards them
            w_lo = w_hi = max(-p.max_turn_rate, min(p.max_turn_rate, w0))
        vs = np.append(np.linspace(v_lo, v_hi, p.v_samples), 0.0 if v_lo <= 0.0 <= v_hi else v_lo)
        ws = np.append(np.linspace(w_lo, w_hi, p.w_samples), 0.0 if w_lo <= 0.0 <= w_hi else w_lo)
        vs[np.abs(vs) < 1e-9] = 0.0  # linspace's rounding: one sample of exactly 0
        ws[np.abs(ws) < 1e-9] = 0.0
        vs, ws = np.unique(vs), np.unique(ws)
        out = self._out
        if out.shape[0] < vs.shape[0] * ws.shape[0]:
            out = self._out = np.empty((vs.shape[0] * ws.shape[0], 6))
        best = _k.evaluate(obstacles.points, self._poly, self._radius, vs, ws, p.sim_dt,
                           self._steps, lpath, float(cx[0]), float(cy[0]), p.max_speed,
                           self._weights, out)
        if best < 0:
            return LocalPlan(0.0, 0.0, False, float(out[: vs.size * ws.size, 3].max()),
                             math.inf, carrot)
        r = out[best]
        return LocalPlan(float(r[0]), float(r[1]), True, float(r[3]), float(r[2]), carrot)
