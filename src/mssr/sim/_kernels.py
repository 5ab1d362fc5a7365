"""numba kernels of the simulated world: ray casting against walls, cylinders, boxes and an
occupancy raster with heights, and the robot body's contact test.

The typed wrappers in :mod:`mssr.sim.world` check shapes and dtypes before calling them.
Run with ``NUMBA_DISABLE_JIT=1`` to execute them as plain Python (for coverage).

Cache rule: every jitted function that another one calls lives in this file, and no kernel
here calls a jitted function of another file.

Array layouts (float64, C-contiguous unless said otherwise):

* ``walls`` (M, 4): segments ``x1, y1, x2, y2``, m, infinitely tall;
* ``circles`` (K, 4): ``x, y, radius, height`` (m; height may be +inf);
* ``boxes`` (B, 7): ``cx, cy, half_length, half_width, cos(yaw), sin(yaw), height``;
* ``grid`` (H, W) uint8: 1 for an occupied cell, row 0 at the grid origin's y;
  ``meta`` (6,): ``origin x, origin y, cos(yaw), sin(yaw), resolution, height``.

A ray leaves ``(x, y)`` at height ``z`` along the world angle ``a`` and climbs ``slope`` m
per m of horizontal travel; ranges are horizontal distances, m. A solid of height ``h``
stands on the floor (z = 0): the ray meets its side where it enters at a height within
[0, h], or its top where it comes down through z = h inside it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

INF = math.inf


@njit(cache=True)
def _interval_hit(t_in: float, t_out: float, z: float, slope: float, h: float) -> float:
    """Where a ray inside a solid's footprint for t in [t_in, t_out] meets the solid of
    height ``h``, m (+inf: it passes over or under)."""
    if t_out < 0.0 or t_in > t_out:
        return INF
    t0 = t_in if t_in > 0.0 else 0.0
    z0 = z + slope * t0
    if 0.0 <= z0 <= h:
        return t0
    if z0 > h and slope < 0.0:
        t_top = (h - z) / slope
        if t_top <= t_out:
            return t_top
    return INF


@njit(cache=True)
def _cast_one(
    x: float, y: float, z: float, a: float, slope: float, t_max: float,
    walls: np.ndarray, circles: np.ndarray, boxes: np.ndarray,
    grid: np.ndarray, meta: np.ndarray, out: np.ndarray, i: int, heights: np.ndarray,
) -> None:
    dx = math.cos(a)
    dy = math.sin(a)
    best = INF
    best_h = INF
    for k in range(walls.shape[0]):
        px = walls[k, 0] - x
        py = walls[k, 1] - y
        ex = walls[k, 2] - walls[k, 0]
        ey = walls[k, 3] - walls[k, 1]
        den = dx * ey - dy * ex
        if abs(den) <= 1e-12:
            continue
        r = (px * ey - py * ex) / den
        u = (px * dy - py * dx) / den
        if r >= 0.0 and 0.0 <= u <= 1.0 and r < best and z + slope * r >= 0.0:
            best = r
            best_h = INF
    for k in range(circles.shape[0]):
        cx = circles[k, 0] - x
        cy = circles[k, 1] - y
        rad = circles[k, 2]
        proj = dx * cx + dy * cy
        d2 = cx * cx + cy * cy - proj * proj
        if d2 > rad * rad:
            continue
        half = math.sqrt(rad * rad - d2)
        t = _interval_hit(proj - half, proj + half, z, slope, circles[k, 3])
        if t < best:
            best = t
            best_h = circles[k, 3]
    for k in range(boxes.shape[0]):
        c = boxes[k, 4]
        s = boxes[k, 5]
        lx = (x - boxes[k, 0]) * c + (y - boxes[k, 1]) * s
        ly = -(x - boxes[k, 0]) * s + (y - boxes[k, 1]) * c
        ldx = dx * c + dy * s
        ldy = -dx * s + dy * c
        t0 = -INF
        t1 = INF
        ok = True
        for axis in range(2):
            p = lx if axis == 0 else ly
            d = ldx if axis == 0 else ldy
            e = boxes[k, 2 + axis]
            if abs(d) < 1e-15:
                if p < -e or p > e:
                    ok = False
                    break
            else:
                ta = (-e - p) / d
                tb = (e - p) / d
                if ta > tb:
                    ta, tb = tb, ta
                t0 = max(t0, ta)
                t1 = min(t1, tb)
        if not ok:
            continue
        t = _interval_hit(t0, t1, z, slope, boxes[k, 6])
        if t < best:
            best = t
            best_h = boxes[k, 6]
    limit = min(best, t_max)
    if grid.shape[0] > 0 and grid.shape[1] > 0 and limit > 0.0:
        t = _cast_grid(x, y, z, dx, dy, slope, limit, grid, meta)
        if t < best:
            best = t
            best_h = meta[5]
    out[i] = best
    heights[i] = best_h


@njit(cache=True)
def _cast_grid(
    x: float, y: float, z: float, dx: float, dy: float, slope: float, limit: float,
    grid: np.ndarray, meta: np.ndarray,
) -> float:
    """Amanatides-Woo traversal of the occupancy raster up to ``limit`` m."""
    c = meta[2]
    s = meta[3]
    res = meta[4]
    hgt = meta[5]
    nrow = grid.shape[0]
    ncol = grid.shape[1]
    px = ((x - meta[0]) * c + (y - meta[1]) * s) / res
    py = (-(x - meta[0]) * s + (y - meta[1]) * c) / res
    gx = dx * c + dy * s
    gy = -dx * s + dy * c
    t0 = 0.0
    t1 = limit / res if math.isfinite(limit) else INF
    for axis in range(2):
        p = px if axis == 0 else py
        d = gx if axis == 0 else gy
        n = float(ncol if axis == 0 else nrow)
        if abs(d) < 1e-15:
            if p < 0.0 or p > n:
                return INF
        else:
            ta = (0.0 - p) / d
            tb = (n - p) / d
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
    if t0 > t1:
        return INF
    ex = px + gx * t0
    ey = py + gy * t0
    ix = min(max(math.floor(ex), 0), ncol - 1)
    iy = min(max(math.floor(ey), 0), nrow - 1)
    step_x = 1 if gx > 0.0 else -1
    step_y = 1 if gy > 0.0 else -1
    if abs(gx) < 1e-15:
        tmx = INF
        tdx = INF
    else:
        tdx = 1.0 / abs(gx)
        tmx = ((ix + 1) - px) / gx if gx > 0.0 else (ix - px) / gx
    if abs(gy) < 1e-15:
        tmy = INF
        tdy = INF
    else:
        tdy = 1.0 / abs(gy)
        tmy = ((iy + 1) - py) / gy if gy > 0.0 else (iy - py) / gy
    t_enter = t0
    while t_enter <= t1:
        t_exit = min(tmx, tmy)
        if grid[iy, ix] != 0:
            t = _interval_hit(t_enter * res, t_exit * res, z, slope, hgt)
            if t < INF:
                return t
        if tmx < tmy:
            ix += step_x
            t_enter = tmx
            tmx += tdx
            if ix < 0 or ix >= ncol:
                break
        else:
            iy += step_y
            t_enter = tmy
            tmy += tdy
            if iy < 0 or iy >= nrow:
                break
    return INF


@njit(cache=True)
def cast(
    x: float, y: float, z: float, angles: np.ndarray, slopes: np.ndarray, t_max: float,
    walls: np.ndarray, circles: np.ndarray, boxes: np.ndarray,
    grid: np.ndarray, meta: np.ndarray, out: np.ndarray, heights: np.ndarray,
) -> None:
    """Cast one ray per ``angles[i]`` (rad) climbing ``slopes[i]`` (m/m) from ``(x, y, z)``:
    ``out[i]`` the horizontal distance to the first thing met, m (+inf: none within
    ``t_max``), ``heights[i]`` that thing's height, m (+inf for a wall)."""
    for i in range(angles.shape[0]):
        _cast_one(x, y, z, angles[i], slopes[i], t_max, walls, circles, boxes, grid, meta,
                  out, i, heights)
        if out[i] > t_max:
            out[i] = INF


# -- contact -------------------------------------------------------------------------------


@njit(cache=True)
def _segments_cross(
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float,
) -> bool:
    """True when segments ab and cd share a point (touching counts)."""
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and (
        (d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0)
    ):
        return True
    eps = 1e-12
    if abs(d1) <= eps and _on_segment(ax, ay, bx, by, cx, cy):
        return True
    if abs(d2) <= eps and _on_segment(ax, ay, bx, by, dx, dy):
        return True
    if abs(d3) <= eps and _on_segment(cx, cy, dx, dy, ax, ay):
        return True
    return abs(d4) <= eps and _on_segment(cx, cy, dx, dy, bx, by)


@njit(cache=True)
def _on_segment(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> bool:
    return min(ax, bx) - 1e-12 <= px <= max(ax, bx) + 1e-12 and (
        min(ay, by) - 1e-12 <= py <= max(ay, by) + 1e-12
    )


@njit(cache=True)
def _inside(poly: np.ndarray, n: int, px: float, py: float) -> bool:
    """Point in polygon (even-odd rule) for the first ``n`` vertices of ``poly``."""
    inside = False
    j = n - 1
    for i in range(n):
        xi = poly[i, 0]
        yi = poly[i, 1]
        xj = poly[j, 0]
        yj = poly[j, 1]
        if (yi > py) != (yj > py) and px < (xj - xi) * (py - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


@njit(cache=True)
def _seg_dist2(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> float:
    ex = bx - ax
    ey = by - ay
    l2 = ex * ex + ey * ey
    t = 0.0 if l2 <= 0.0 else ((px - ax) * ex + (py - ay) * ey) / l2
    t = min(max(t, 0.0), 1.0)
    qx = ax + t * ex - px
    qy = ay + t * ey - py
    return qx * qx + qy * qy


@njit(cache=True)
def _polys_touch(a: np.ndarray, na: int, b: np.ndarray, nb: int) -> bool:
    for i in range(na):
        i2 = (i + 1) % na
        for j in range(nb):
            j2 = (j + 1) % nb
            if _segments_cross(a[i, 0], a[i, 1], a[i2, 0], a[i2, 1],
                               b[j, 0], b[j, 1], b[j2, 0], b[j2, 1]):
                return True
    return _inside(b, nb, a[0, 0], a[0, 1]) or _inside(a, na, b[0, 0], b[0, 1])


@njit(cache=True)
def contact(
    body: np.ndarray, x: float, y: float, theta: float, poly: np.ndarray, quad: np.ndarray,
    walls: np.ndarray, circles: np.ndarray, boxes: np.ndarray,
    grid: np.ndarray, meta: np.ndarray,
) -> int:
    """What the robot's body polygon (``body`` (P, 2), base_link, m) touches at pose
    ``(x, y, theta)``: 0 nothing, 1 a wall, 2 a cylinder, 3 a box, 4 an occupied cell.

    ``poly`` (P, 2) and ``quad`` (4, 2) are scratch buffers."""
    n = body.shape[0]
    c = math.cos(theta)
    s = math.sin(theta)
    xmin = INF
    xmax = -INF
    ymin = INF
    ymax = -INF
    for i in range(n):
        px = x + c * body[i, 0] - s * body[i, 1]
        py = y + s * body[i, 0] + c * body[i, 1]
        poly[i, 0] = px
        poly[i, 1] = py
        xmin = min(xmin, px)
        xmax = max(xmax, px)
        ymin = min(ymin, py)
        ymax = max(ymax, py)
    for k in range(walls.shape[0]):
        ax = walls[k, 0]
        ay = walls[k, 1]
        bx = walls[k, 2]
        by = walls[k, 3]
        if max(ax, bx) < xmin or min(ax, bx) > xmax or max(ay, by) < ymin or min(ay, by) > ymax:
            continue
        if _inside(poly, n, ax, ay):
            return 1
        for i in range(n):
            i2 = (i + 1) % n
            if _segments_cross(poly[i, 0], poly[i, 1], poly[i2, 0], poly[i2, 1],
                               ax, ay, bx, by):
                return 1
    for k in range(circles.shape[0]):
        cx = circles[k, 0]
        cy = circles[k, 1]
        r = circles[k, 2]
        if cx + r < xmin or cx - r > xmax or cy + r < ymin or cy - r > ymax:
            continue
        if _inside(poly, n, cx, cy):
            return 2
        for i in range(n):
            i2 = (i + 1) % n
            if _seg_dist2(poly[i, 0], poly[i, 1], poly[i2, 0], poly[i2, 1], cx, cy) <= r * r:
                return 2
    for k in range(boxes.shape[0]):
        bc = boxes[k, 4]
        bs = boxes[k, 5]
        hl = boxes[k, 2]
        hw = boxes[k, 3]
        reach = hl + hw
        if (boxes[k, 0] + reach < xmin or boxes[k, 0] - reach > xmax
                or boxes[k, 1] + reach < ymin or boxes[k, 1] - reach > ymax):
            continue
        for q in range(4):
            u = hl if q == 0 or q == 3 else -hl
            v = hw if q < 2 else -hw
            quad[q, 0] = boxes[k, 0] + bc * u - bs * v
            quad[q, 1] = boxes[k, 1] + bs * u + bc * v
        if _polys_touch(poly, n, quad, 4):
            return 3
    if grid.shape[0] > 0 and grid.shape[1] > 0:
        gc = meta[2]
        gs = meta[3]
        res = meta[4]
        # the body's bounding box in grid cells
        gxmin = INF
        gxmax = -INF
        gymin = INF
        gymax = -INF
        for i in range(n):
            gx = ((poly[i, 0] - meta[0]) * gc + (poly[i, 1] - meta[1]) * gs) / res
            gy = (-(poly[i, 0] - meta[0]) * gs + (poly[i, 1] - meta[1]) * gc) / res
            gxmin = min(gxmin, gx)
            gxmax = max(gxmax, gx)
            gymin = min(gymin, gy)
            gymax = max(gymax, gy)
        c0 = max(math.floor(gxmin), 0)
        c1 = min(math.floor(gxmax), grid.shape[1] - 1)
        r0 = max(math.floor(gymin), 0)
        r1 = min(math.floor(gymax), grid.shape[0] - 1)
        for row in range(r0, r1 + 1):
            for col in range(c0, c1 + 1):
                if grid[row, col] == 0:
                    continue
                for q in range(4):
                    u = float(col + (1 if q == 1 or q == 2 else 0)) * res
                    v = float(row + (1 if q >= 2 else 0)) * res
                    quad[q, 0] = meta[0] + gc * u - gs * v
                    quad[q, 1] = meta[1] + gs * u + gc * v
                if _polys_touch(poly, n, quad, 4):
                    return 4
    return 0
