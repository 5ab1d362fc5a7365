"""Numba kernels of :mod:`mssr.perception`: beams to points, scan segmentation, grid rays.

This file is the package's one numba cache unit: every jitted function of mssr.perception
lives here and none calls a jitted function of another file (numba keys a function's disk
cache on its own source file only). The typed wrappers in :mod:`mssr.perception.scan`,
:mod:`mssr.perception.boundaries` and :mod:`mssr.perception.grid` check every input; the
kernels trust theirs (float64 C-contiguous arrays, shapes as documented).

Grid convention (nav_msgs/OccupancyGrid): cell (row, col) covers x in [ox + col r,
ox + (col + 1) r), y in [oy + row r, oy + (row + 1) r); row 0 is the lowest y.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "beams_to_points",
    "cluster_breaks",
    "mark_cells",
    "split_segments",
    "trace_rays",
    "transform_points",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True)
def beams_to_points(
    ranges: FloatArray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    mx: float,
    my: float,
    myaw: float,
    hits: FloatArray,
    hit_beam: IntArray,
    free: FloatArray,
) -> tuple[int, int]:
    """Beams of one scan to points in the frame of the mount (x, y, yaw: the laser in it).

    A range in [range_min, range_max) is a hit; -inf (too close, REP-117) is a hit at
    ``range_min``; +inf or >= range_max is "free to range_max" (its end point goes to
    ``free``); NaN and finite ranges below ``range_min`` are dropped.

    Returns (hits written, free end points written) into ``hits`` (N, 2), ``hit_beam`` (N,)
    and ``free`` (N, 2).
    """
    n = ranges.shape[0]
    nh = 0
    nf = 0
    for i in range(n):
        r = ranges[i]
        if math.isnan(r):
            continue
        is_hit = True
        if r == -math.inf:
            r = range_min
        elif r >= range_max:
            r = range_max
            is_hit = False
        elif r < range_min:
            continue
        a = myaw + angle_min + angle_increment * i
        x = mx + r * math.cos(a)
        y = my + r * math.sin(a)
        if is_hit:
            hits[nh, 0] = x
            hits[nh, 1] = y
            hit_beam[nh] = i
            nh += 1
        else:
            free[nf, 0] = x
            free[nf, 1] = y
            nf += 1
    return nh, nf


@njit(cache=True)
def transform_points(pts: FloatArray, x: float, y: float, yaw: float, out: FloatArray) -> None:
    """``out = R(yaw) pts + (x, y)`` for (N, 2) points (a frame change to the parent)."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    for i in range(pts.shape[0]):
        px = pts[i, 0]
        py = pts[i, 1]
        out[i, 0] = x + c * px - s * py
        out[i, 1] = y + s * px + c * py


@njit(cache=True)
def cluster_breaks(
    pts: FloatArray, beam: IntArray, gap: float, gap_ratio: float, angle_increment: float,
    lx: float, ly: float, starts: IntArray,
) -> int:
    """Split ordered scan points into clusters: a new cluster starts where two consecutive
    points are farther apart than ``gap + gap_ratio * range * beam gap * angle_increment``
    (the adaptive breakpoint rule; range from the laser at (lx, ly)).

    Writes the start index of every cluster to ``starts`` and returns the count; cluster k
    is ``starts[k]:starts[k + 1]`` (the last one ends at len(pts)).
    """
    n = pts.shape[0]
    if n == 0:
        return 0
    starts[0] = 0
    k = 1
    for i in range(1, n):
        dx = pts[i, 0] - pts[i - 1, 0]
        dy = pts[i, 1] - pts[i - 1, 1]
        d = math.sqrt(dx * dx + dy * dy)
        rx = pts[i - 1, 0] - lx
        ry = pts[i - 1, 1] - ly
        r = math.sqrt(rx * rx + ry * ry)
        db = beam[i] - beam[i - 1]
        thr = gap + gap_ratio * r * abs(angle_increment) * db
        if d > thr:
            starts[k] = i
            k += 1
    return k


@njit(cache=True)
def _max_deviation(pts: FloatArray, a: int, b: int) -> tuple[float, int]:
    """Largest distance of pts[a..b] from the line through pts[a] and pts[b], and where."""
    x0 = pts[a, 0]
    y0 = pts[a, 1]
    dx = pts[b, 0] - x0
    dy = pts[b, 1] - y0
    norm = math.sqrt(dx * dx + dy * dy)
    best = 0.0
    at = a
    for i in range(a + 1, b):
        ex = pts[i, 0] - x0
        ey = pts[i, 1] - y0
        d = abs(dx * ey - dy * ex) / norm if norm > 0.0 else math.sqrt(ex * ex + ey * ey)
        if d > best:
            best = d
            at = i
    return best, at


@njit(cache=True)
def split_segments(
    pts: FloatArray, starts: IntArray, n_clusters: int, tol: float, min_points: int,
    seg: IntArray, stack: IntArray,
) -> int:
    """Split-and-merge line extraction within each cluster.

    Split: a run of points whose farthest point from the chord through its ends is more
    than ``tol`` away is split there, recursively (an explicit stack, no recursion).
    Merge: neighbouring segments of one cluster are joined when the joined run is within
    ``tol`` of its chord. Segments with fewer than ``min_points`` points are dropped.

    Writes (first, last) point indices (inclusive) of each segment to ``seg`` (M, 2), in
    scan order, and returns M. ``stack`` needs 2 * len(pts) entries.
    """
    n = pts.shape[0]
    m = 0
    for c in range(n_clusters):
        a0 = starts[c]
        b0 = (starts[c + 1] if c + 1 < n_clusters else n) - 1
        if b0 - a0 + 1 < max(min_points, 2):
            continue
        first = m
        sp = 0
        stack[0] = a0
        stack[1] = b0
        sp = 2
        while sp > 0:
            b = stack[sp - 1]
            a = stack[sp - 2]
            sp -= 2
            dev, at = _max_deviation(pts, a, b)
            if dev > tol and at > a and at < b:
                # right half first on the stack so the left half is popped (emitted) first
                stack[sp] = at
                stack[sp + 1] = b
                stack[sp + 2] = a
                stack[sp + 3] = at
                sp += 4
            else:
                seg[m, 0] = a
                seg[m, 1] = b
                m += 1
        # merge neighbours (they share their split point)
        w = first
        for k in range(first + 1, m):
            dev, _ = _max_deviation(pts, seg[w, 0], seg[k, 1])
            if dev <= tol:
                seg[w, 1] = seg[k, 1]
            else:
                w += 1
                seg[w, 0] = seg[k, 0]
                seg[w, 1] = seg[k, 1]
        m = w + 1 if m > first else first
        # drop short ones
        w = first
        for k in range(first, m):
            if seg[k, 1] - seg[k, 0] + 1 >= min_points:
                seg[w, 0] = seg[k, 0]
                seg[w, 1] = seg[k, 1]
                w += 1
        m = w
    return m


@njit(cache=True)
def _clip(ox: float, oy: float, w: float, h: float, x0: float, y0: float, dx: float,
          dy: float) -> tuple[float, float]:
    """Liang-Barsky: the parameter range [t0, t1] of x0 + t dx within the box (t in [0, 1]);
    t0 > t1 when the segment misses it."""
    t0 = 0.0
    t1 = 1.0
    for k in range(4):
        if k == 0:
            p = -dx
            q = x0 - ox
        elif k == 1:
            p = dx
            q = ox + w - x0
        elif k == 2:
            p = -dy
            q = y0 - oy
        else:
            p = dy
            q = oy + h - y0
        if p == 0.0:
            if q < 0.0:
                return 1.0, 0.0
        else:
            t = q / p
            if p < 0.0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
    return t0, t1


@njit(cache=True)
def trace_rays(
    logodds: FloatArray,
    ox: float,
    oy: float,
    res: float,
    x0: float,
    y0: float,
    ends: FloatArray,
    hit: NDArray[np.bool_],
    l_miss: float,
    l_hit: float,
    l_min: float,
    l_max: float,
) -> None:
    """Log-odds update of every ray from (x0, y0) to ``ends[i]`` (world m): the cells it
    crosses before its end cell get ``l_miss``; the end cell gets ``l_hit`` when ``hit[i]``
    (else ``l_miss`` too). Values are clamped to [l_min, l_max]. Rays are clipped to the
    grid (Amanatides-Woo traversal, one visit per cell)."""
    nrows = logodds.shape[0]
    ncols = logodds.shape[1]
    gw = ncols * res
    gh = nrows * res
    for i in range(ends.shape[0]):
        ex = ends[i, 0]
        ey = ends[i, 1]
        dx = ex - x0
        dy = ey - y0
        t0, t1 = _clip(ox, oy, gw, gh, x0, y0, dx, dy)
        if t0 > t1:
            continue
        # start and end in cell units
        sx = (x0 + t0 * dx - ox) / res
        sy = (y0 + t0 * dy - oy) / res
        col = min(max(math.floor(sx), 0), ncols - 1)
        row = min(max(math.floor(sy), 0), nrows - 1)
        end_in = t1 >= 1.0
        step_c = 1 if dx > 0 else -1
        step_r = 1 if dy > 0 else -1
        # parametric crossings in the whole ray's units: t = (X - X0) / DX in cells
        if dx != 0.0:
            ddx = dx / res
            tmax_c = (col + (1 if dx > 0 else 0) - (x0 - ox) / res) / ddx
            tdelta_c = abs(1.0 / ddx)
        else:
            tmax_c = math.inf
            tdelta_c = math.inf
        if dy != 0.0:
            ddy = dy / res
            tmax_r = (row + (1 if dy > 0 else 0) - (y0 - oy) / res) / ddy
            tdelta_r = abs(1.0 / ddy)
        else:
            tmax_r = math.inf
            tdelta_r = math.inf
        for _ in range(nrows + ncols + 2):
            t_next = min(tmax_c, tmax_r)
            last = t_next > t1
            delta = l_hit if (last and end_in and hit[i]) else l_miss
            v = logodds[row, col] + delta
            logodds[row, col] = min(max(v, l_min), l_max)
            if last:
                break
            if tmax_c < tmax_r:
                col += step_c
                tmax_c += tdelta_c
            else:
                row += step_r
                tmax_r += tdelta_r
            if col < 0 or col >= ncols or row < 0 or row >= nrows:
                break


@njit(cache=True)
def mark_cells(
    logodds: FloatArray, ox: float, oy: float, res: float, pts: FloatArray, delta: float,
    l_min: float, l_max: float,
) -> int:
    """Add ``delta`` to the cell of every (N, 2) world point inside the grid (clamped);
    returns how many were inside."""
    nrows = logodds.shape[0]
    ncols = logodds.shape[1]
    k = 0
    for i in range(pts.shape[0]):
        c = math.floor((pts[i, 0] - ox) / res)
        r = math.floor((pts[i, 1] - oy) / res)
        if 0 <= c < ncols and 0 <= r < nrows:
            v = logodds[r, c] + delta
            logodds[r, c] = min(max(v, l_min), l_max)
            k += 1
    return k
