"""The global planner: A* on the occupancy grid inflated by the robot's radius.

:class:`GridPlanner` takes a :class:`~mssr.perception.grid.GridMap`, marks the cells at or
above ``occupied_threshold`` (and, unless ``unknown_is_free``, the unknown ones) as
occupied, and inflates them by ``radius`` m (a cell is blocked when a disc of that radius at
its centre would overlap an occupied cell). :meth:`GridPlanner.plan` runs A* over the
8-connected free cells (moves 1 and sqrt 2 cells; a diagonal only when both cells beside it
are free: no corner cutting; octile heuristic, so the cell path is a shortest one), then
shortens it greedily by line of sight (a shortcut is taken only when every cell the segment
passes through is free), so the result is never longer than the shortest 8-connected path
and never enters a blocked cell. The points run from the start point to the goal point
exactly (world m).

No path gives a :class:`PlanResult` with ``ok`` False and the reason (start or goal outside
the map, in an occupied cell, within ``radius`` of an obstacle, or unreachable). With
``escape_start`` a start inside the inflation band (but not in an occupied cell: the robot
got close to something) first leaves it by the shortest way out, as a robot that drove near
a wall must.

Units: m; the map frame (REP-105 ``map``). The kernels are :mod:`mssr.control.planner_kernels`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr._validate import check_bool, check_finite, check_int, check_nonnegative
from mssr.control import planner_kernels as _k
from mssr.errors import ConfigurationError
from mssr.perception.grid import GridMap

__all__ = ["GridPlanner", "PlanResult", "path_length", "plan_path"]

FloatArray = npt.NDArray[np.float64]


def path_length(points: npt.ArrayLike) -> float:
    """Length of an (N, 2) polyline, m."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


@dataclass(frozen=True, slots=True, eq=False)
class PlanResult:
    """A global plan.

    Attributes:
        ok: True when a path was found.
        points: (N, 2) world points from the start to the goal exactly (empty when not ok),
            m, read-only.
        length_m: the path's length, m (inf when not ok).
        reason: why there is no path ("" when ok).
        expansions: A* expansions (a measure of the work).
    """

    ok: bool
    points: FloatArray
    length_m: float
    reason: str = ""
    expansions: int = 0

    def as_dict(self) -> dict[str, object]:
        """``{"length_m": L, "points": [[x, y], ...]}``, or ``{"reason": ...}``."""
        if not self.ok:
            return {"reason": self.reason}
        return {"length_m": self.length_m, "points": self.points.tolist()}


def _fail(reason: str, expansions: int = 0) -> PlanResult:
    empty = np.zeros((0, 2))
    empty.setflags(write=False)
    return PlanResult(False, empty, math.inf, reason, expansions)


class GridPlanner:
    """A* planning on one inflated grid (build once per map, plan many times).

    Args:
        grid: the map.
        radius: inflation radius, m (the robot's circumscribed radius plus a margin; 0:
            only the occupied cells are blocked).
        occupied_threshold: cells at or above this value (percent) are occupied.
        unknown_is_free: plan through unknown (-1) cells (Nav2's ``allow_unknown``).
        cost_radius: a free cell nearer than this to an occupied cell (centre to centre, m)
            costs more to cross, the more the nearer (0: off, the path is a shortest one):
            a move into it costs its length times 1 + ``cost_weight`` * f^2, f rising from
            0 at ``cost_radius`` to 1 at ``radius`` (Nav2's inflation cost gradient). The
            path then keeps to the middle of a corridor or door and swings wide round
            corners where there is room, and the shortcuts never bring it nearer to an
            obstacle than the cells they replace.
        cost_weight: the cost factor at ``radius`` (see ``cost_radius``).
    """

    def __init__(self, grid: GridMap, *, radius: float = 0.0, occupied_threshold: int = 65,
                 unknown_is_free: bool = True, cost_radius: float = 0.0,
                 cost_weight: float = 3.0) -> None:
        if not isinstance(grid, GridMap):
            raise ConfigurationError(f"grid must be a GridMap, got {type(grid).__name__}")
        self.grid = grid
        self.radius = check_nonnegative(radius, "radius (m)")
        span = math.hypot(grid.width, grid.height) * grid.resolution
        if self.radius > span:  # (1e300 overflowed the inflation kernel's cell count)
            raise ConfigurationError(f"radius {radius!r} m is larger than the map "
                                     f"({span:.6g} m across): nothing could move")
        thr = check_int(occupied_threshold, "occupied_threshold", min=1, max=100)
        self.unknown_is_free = check_bool(unknown_is_free, "unknown_is_free")
        h, w = grid.height, grid.width
        lethal = grid.occupied(thr, unknown=not self.unknown_is_free)
        self._lethal = np.ascontiguousarray(lethal.reshape(-1), dtype=np.uint8)
        self._blocked = np.empty_like(self._lethal)
        _k.inflate(self._lethal, h, w, self.radius / grid.resolution, self._blocked)
        self.cost_radius = check_nonnegative(cost_radius, "cost_radius (m)")
        self.cost_weight = check_nonnegative(cost_weight, "cost_weight")
        self._penalty = np.zeros(h * w)
        self._costly = self.cost_radius > self.radius and self.cost_weight > 0.0
        if self._costly:
            dist = np.empty(h * w)
            _k.distance(self._lethal, h, w, dist)
            f = np.clip((self.cost_radius - dist * grid.resolution)
                        / (self.cost_radius - self.radius), 0.0, 1.0)
            self._penalty = np.ascontiguousarray(self.cost_weight * f * f)
        self._came = np.empty(h * w, dtype=np.int64)
        self._g = np.empty(h * w)
        self._labels: npt.NDArray[np.int64] | None = None  # regions, made on first use

    @property
    def blocked(self) -> npt.NDArray[np.bool_]:
        """(H, W) cells the robot's centre may not enter (occupied or inflated)."""
        out: npt.NDArray[np.bool_] = self._blocked.reshape(self.grid.height,
                                                           self.grid.width).astype(bool)
        return out

    def is_free(self, x: float, y: float) -> bool:
        """True when the robot's centre may be at (x, y) m."""
        cell = self.grid.cell_of(x, y)
        return cell is not None and not self._blocked[cell[0] * self.grid.width + cell[1]]

    def segment_free(self, a: Sequence[float], b: Sequence[float]) -> bool:
        """True when the straight segment a -> b (m) crosses no blocked cell."""
        g = self.grid
        ox, oy = g.origin
        r = g.resolution
        return bool(_k.line_of_sight(self._blocked, g.height, g.width, (a[0] - ox) / r,
                                     (a[1] - oy) / r, (b[0] - ox) / r, (b[1] - oy) / r))

    def _cells_length(self, cells: list[int]) -> float:
        """Length of a path through cell centres (flat indices), m."""
        if len(cells) < 2:
            return 0.0
        a = np.asarray(cells, dtype=np.int64)
        w = self.grid.width
        return path_length(np.column_stack([a % w, a // w]).astype(np.float64)) * \
            self.grid.resolution

    def _where(self, name: str, p: Sequence[float]) -> tuple[float, float, int] | PlanResult:
        try:
            x, y = (check_finite(v, f"{name} (m)") for v in p)
        except (TypeError, ValueError):
            raise ConfigurationError(f"{name} must be (x m, y m), got {p!r}") from None
        cell = self.grid.cell_of(x, y)
        if cell is None:
            xmin, ymin, xmax, ymax = self.grid.extent
            return _fail(f"{name} ({x:g}, {y:g}) is outside the map "
                         f"[{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}] m")
        return x, y, cell[0] * self.grid.width + cell[1]

    def _escaped(self, name: str, x: float, y: float, i: int, allowed: bool,
                 max_escape: float | None) -> tuple[list[int], int] | PlanResult:
        """The shortest way from cell ``i`` (the ``name`` point at x, y m, inside the
        inflation band) to the first cell out of it: (its cells, that cell first and ``i``
        last; that cell), or why not (escaping not ``allowed``, enclosed, longer than
        ``max_escape`` m)."""
        where = f"{name} ({x:g}, {y:g})"
        if not allowed:
            return _fail(f"{where} is within {self.radius:g} m of an obstacle")
        g = self.grid
        out = int(_k.escape(self._lethal, self._blocked, g.height, g.width, i, self._came))
        if out < 0:
            how = "no way into it through" if name == "goal" else "no way out of"
            return _fail(f"{where} is enclosed: {how} the {self.radius:g} m inflation band")
        cells: list[int] = []
        k = out
        while k >= 0:
            cells.append(k)
            k = int(self._came[k])
        if max_escape is not None and self._cells_length(cells) > max_escape:
            return _fail(f"{where} is within {self.radius:g} m of an obstacle, more than "
                         f"{max_escape:g} m into the inflation band")
        return cells, out

    def plan(self, start: Sequence[float], goal: Sequence[float], *,
             escape_start: bool = False, escape_goal: bool = False,
             max_escape: float | None = None) -> PlanResult:
        """A path from ``start`` (x, y) to ``goal`` (x, y), world m (see the module).

        ``escape_start`` / ``escape_goal``: a start or goal inside the inflation band (but
        not in an occupied cell) is joined to the nearest free cell by the shortest way
        through the band instead of failing; ``max_escape`` (m, None: any) refuses a way
        through the band longer than that (in a corridor narrower than the band the way
        out leads far along it, maybe into the unknown)."""
        g = self.grid
        h, w = g.height, g.width
        s = self._where("start", start)
        if isinstance(s, PlanResult):
            return s
        e = self._where("goal", goal)
        if isinstance(e, PlanResult):
            return e
        sx, sy, si = s
        gx, gy, gi = e
        if max_escape is not None:
            max_escape = check_nonnegative(max_escape, "max_escape (m)")
        for name, (x, y, i) in (("start", s), ("goal", e)):
            if self._lethal[i]:
                return _fail(f"{name} ({x:g}, {y:g}) is in an occupied cell")
        suffix: list[int] = []
        if self._blocked[gi]:
            way = self._escaped("goal", gx, gy, gi, escape_goal, max_escape)
            if isinstance(way, PlanResult):
                return way
            suffix, gi = way  # out ... gi
        prefix: list[int] = []
        if self._blocked[si]:
            way = self._escaped("start", sx, sy, si, escape_start, max_escape)
            if isinstance(way, PlanResult):
                return way
            prefix, si = way[0][::-1], way[1]  # si ... out
        if self._labels is None:
            self._labels = np.empty(h * w, dtype=np.int64)
            _k.components(self._blocked, h, w, self._labels)
        if self._labels[si] != self._labels[gi]:  # known at once, without a search
            exp = -1
        else:
            exp = _k.astar(self._blocked, h, w, si, gi, self._came, self._g, self._penalty)
        if exp < 0:
            return _fail(f"goal ({gx:g}, {gy:g}) is unreachable from start ({sx:g}, {sy:g}) "
                         f"for a robot of radius {self.radius:g} m", max(0, -exp))
        cells = []
        k = gi
        while k >= 0:
            cells.append(int(k))
            k = int(self._came[k])
        cells.reverse()  # si ... gi
        res = g.resolution
        ox, oy = g.origin

        def centres(idx: list[int]) -> FloatArray:
            a = np.asarray(idx, dtype=np.int64)
            return np.column_stack([a % w + 0.5, a // w + 0.5]).astype(np.float64)

        start_c = ((sx - ox) / res, (sy - oy) / res)
        goal_c = ((gx - ox) / res, (gy - oy) / res)
        # the free part: from the first free cell (the start's, or the escape's end)
        mid = centres(cells)
        head = np.array([start_c]) if not prefix else centres(prefix[-1:])
        tail = np.array([goal_c]) if not suffix else centres(suffix[:1])
        poly = np.ascontiguousarray(np.vstack([head, mid[1:-1], tail])
                                    if len(cells) > 1 else np.vstack([head, tail]))
        keep = np.empty(poly.shape[0], dtype=np.bool_)
        if self._costly:
            _k.smooth_cost(self._blocked, self._penalty, h, w, poly, keep)
        else:
            _k.smooth(self._blocked, h, w, poly, keep)
        path = poly[keep]
        if prefix:
            esc = centres(prefix[:-1])
            path = np.vstack([[start_c], esc[1:] if len(esc) else esc, path])
        if suffix:
            esc = centres(suffix[1:])
            path = np.vstack([path, esc[:-1] if len(esc) else esc, [goal_c]])
        pts = np.column_stack([ox + path[:, 0] * res, oy + path[:, 1] * res])
        pts[0] = (sx, sy)
        pts[-1] = (gx, gy)
        # drop repeated points (start and goal in one cell)
        if pts.shape[0] > 2:
            d = np.hypot(*np.diff(pts, axis=0).T)
            pts = np.vstack([pts[:1], pts[1:][d > 0]]) if (d == 0).any() else pts
        pts.setflags(write=False)
        return PlanResult(True, pts, path_length(pts), "", int(exp))


def plan_path(grid: GridMap, start: Sequence[float], goal: Sequence[float], *,
              radius: float = 0.0, occupied_threshold: int = 65,
              unknown_is_free: bool = True, escape_start: bool = False,
              escape_goal: bool = False, max_escape: float | None = None,
              cost_radius: float = 0.0, cost_weight: float = 3.0) -> PlanResult:
    """One plan on ``grid`` (see :class:`GridPlanner`)."""
    planner = GridPlanner(grid, radius=radius, occupied_threshold=occupied_threshold,
                          unknown_is_free=unknown_is_free, cost_radius=cost_radius,
                          cost_weight=cost_weight)
    return planner.plan(start, goal, escape_start=escape_start, escape_goal=escape_goal,
                        max_escape=max_escape)
