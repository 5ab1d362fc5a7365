"""Numba kernels of the local planner (:mod:`mssr.control.local_planner`): one cache unit.

The dynamic window: every (v, omega) sample is simulated forward (exact arcs) against the
obstacle points in ``base_link`` and scored. No kernel here calls a jitted function of
another file; inputs are trusted (the wrapper checks them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["I_CLEAR", "I_COST", "I_END_X", "I_END_Y", "I_V", "I_W", "evaluate"]

FloatArray = NDArray[np.float64]

# columns of the result rows
I_V = 0
I_W = 1
I_COST = 2
I_CLEAR = 3
I_END_X = 4
I_END_Y = 5

# weights vector layout
W_GOAL = 0
W_PATH = 1
W_HEADING = 2
W_CLEAR = 3
W_SPEED = 4
CLEAR_CAP = 5  # clearance above this counts as this, m
SAFETY = 6  # a trajectory nearer than this to a point is inadmissible, m


@njit(cache=True)
def _sd(px: float, py: float, poly: FloatArray) -> float:
    """Signed distance of (px, py) from the polygon (negative inside), m."""
    k = poly.shape[0]
    best = math.inf
    inside = False
    for i in range(k):
        ax = poly[i, 0]
        ay = poly[i, 1]
        j = i + 1 if i + 1 < k else 0
        bx = poly[j, 0]
        by = poly[j, 1]
        ex = bx - ax
        ey = by - ay
        ll = ex * ex + ey * ey
        t = ((px - ax) * ex + (py - ay) * ey) / ll if ll > 0.0 else 0.0
        t = min(max(t, 0.0), 1.0)
        dx = px - (ax + t * ex)
        dy = py - (ay + t * ey)
        best = min(best, dx * dx + dy * dy)
        if (ay > py) != (by > py):
            xc = ax + (py - ay) * ex / ey
            if px < xc:
                inside = not inside
    d = math.sqrt(best)
    return -d if inside else d


@njit(cache=True)
def _dist_to_path(x: float, y: float, path: FloatArray) -> float:
    m = path.shape[0]
    if m == 1:
        return math.hypot(x - path[0, 0], y - path[0, 1])
    best = math.inf
    for i in range(m - 1):
        ax = path[i, 0]
        ay = path[i, 1]
        ex = path[i + 1, 0] - ax
        ey = path[i + 1, 1] - ay
        ll = ex * ex + ey * ey
        t = ((x - ax) * ex + (y - ay) * ey) / ll if ll > 0.0 else 0.0
        t = min(max(t, 0.0), 1.0)
        best = min(best, math.hypot(x - ax - t * ex, y - ay - t * ey))
    return best


@njit(cache=True)
def evaluate(
    pts: FloatArray,
    poly: FloatArray,
    radius: float,
    vs: FloatArray,
    ws: FloatArray,
    dt: float,
    steps: int,
    path: FloatArray,
    carrot_x: float,
    carrot_y: float,
    v_max: float,
    weights: FloatArray,
    out: FloatArray,
) -> int:
    """Score every (vs[i], ws[j]) over ``steps`` x ``dt`` s; write one row per sample to
    ``out`` (v, w, cost, clearance, end x, end y; cost inf: it would come nearer than
    ``weights[SAFETY]`` to an obstacle point, or, when the robot is already nearer than
    that, nearer than it is now) and return the index of the best row.

    Cost = W_GOAL * |end - carrot| + W_PATH * distance(end, path) + W_HEADING * |heading
    error to the carrot at the end| + W_CLEAR * (CLEAR_CAP - min(clearance, CLEAR_CAP))
    + W_SPEED * (v_max - v) / v_max. Obstacle points are in base_link, the path and the
    carrot too; ``radius`` is the footprint's circumscribed radius (m), used to skip
    points that cannot matter."""
    cap = weights[CLEAR_CAP]
    safety = weights[SAFETY]
    n = pts.shape[0]
    # the points that can matter: within the reach of any trajectory plus the cap
    reach = v_max * dt * steps + radius + cap
    r2 = reach * reach
    near = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        if pts[i, 0] * pts[i, 0] + pts[i, 1] * pts[i, 1] <= r2:
            near[m] = i
            m += 1
    # the clearance now: a robot already nearer than the safety margin (it drove close to
    # something, or something came close) may take any trajectory that gets no closer, so
    # it can turn away, back out or slide along instead of freezing
    clear0 = cap
    for q in range(m):
        i = near[q]
        d = _sd(pts[i, 0], pts[i, 1], poly)
        if d < clear0:
            clear0 = d
    limit = min(safety, clear0 - 1e-6)  # as the collision monitor judges "closer"
    best = -1
    best_cost = math.inf
    still = -1
    row = 0
    for a in range(vs.shape[0]):
        v = vs[a]
        for b in range(ws.shape[0]):
            w = ws[b]
            clear = cap
            x = 0.0
            y = 0.0
            th = 0.0
            ok = True
            for k in range(1, steps + 1):
                t = k * dt
                th = w * t
                if abs(w) > 1e-9:
                    x = v / w * math.sin(th)
                    y = v / w * (1.0 - math.cos(th))
                else:
                    x = v * t
                    y = 0.0
                c = math.cos(th)
                s = math.sin(th)
                for q in range(m):
                    i = near[q]
                    dx = pts[i, 0] - x
                    dy = pts[i, 1] - y
                    dc = math.sqrt(dx * dx + dy * dy)
                    if dc - radius >= clear:
                        continue  # cannot lower the clearance
                    d = _sd(c * dx + s * dy, -s * dx + c * dy, poly)
                    if d < clear:
                        clear = d
                if clear < limit:
                    ok = False
                    break
            out[row, 0] = v
            out[row, 1] = w
            out[row, 3] = clear
            out[row, 4] = x
            out[row, 5] = y
            if not ok:
                out[row, 2] = math.inf
            else:
                gd = math.hypot(carrot_x - x, carrot_y - y)
                pd = _dist_to_path(x, y, path)
                he = math.atan2(carrot_y - y, carrot_x - x) - th
                he = abs(math.atan2(math.sin(he), math.cos(he)))
                cost = (weights[W_GOAL] * gd + weights[W_PATH] * pd + weights[W_HEADING] * he
                        + weights[W_CLEAR] * (cap - clear)
                        + weights[W_SPEED] * (v_max - v) / v_max)
                out[row, 2] = cost
                if abs(v) < 1e-9 and abs(w) < 1e-9:
                    # standing still: only when nothing else is admissible (it makes no
                    # progress; a robot that cannot turn towards its path must turn the
                    # other way first)
                    if still < 0:
                        still = row
                elif cost < best_cost:
                    best_cost = cost
                    best = row
            row += 1
    return best if best >= 0 else still
