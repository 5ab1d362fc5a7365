"""Numba kernels of the collision monitor (:mod:`mssr.control.monitor`): one cache unit.

No kernel here calls a jitted function of another file. Inputs are trusted (the monitor's
wrapper checks them): float64 C-contiguous arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["count_within", "signed_distance", "sweep"]

FloatArray = NDArray[np.float64]


@njit(cache=True)
def signed_distance(px: float, py: float, poly: FloatArray) -> float:
    """Distance of (px, py) from the polygon's boundary, negative inside (m)."""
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
        d = dx * dx + dy * dy
        best = min(best, d)
        if (ay > py) != (by > py):
            xc = ax + (py - ay) * ex / ey
            if px < xc:
                inside = not inside
    d = math.sqrt(best)
    return -d if inside else d


@njit(cache=True)
def sweep(
    pts: FloatArray,
    poly: FloatArray,
    reach: float,
    v: float,
    w: float,
    dt: float,
    steps: int,
    threshold: float,
    out: FloatArray,
) -> int:
    """The command (v m/s, w rad/s) simulated forward ``steps`` x ``dt`` s (exact arcs)
    against fixed obstacle points ``pts`` (N, 2) in today's ``base_link``.

    Points farther than ``reach`` m from ``base_link`` are skipped. Writes
    ``out[0]`` = the smallest signed distance (m) of a point from the footprint ``poly`` now,
    ``out[1]`` = the same after the first step, ``out[2]`` = the first time (s) at which
    the smallest signed distance falls below ``threshold`` (inf: never within the horizon),
    and returns the index of the nearest point now (-1: none within reach).
    """
    n = pts.shape[0]
    d0 = math.inf
    i0 = -1
    r2 = reach * reach
    for i in range(n):
        x = pts[i, 0]
        y = pts[i, 1]
        if x * x + y * y > r2:
            continue
        d = signed_distance(x, y, poly)
        if d < d0:
            d0 = d
            i0 = i
    out[0] = d0
    out[1] = d0
    out[2] = math.inf
    if i0 < 0 or (v == 0.0 and w == 0.0):
        return i0
    for k in range(1, steps + 1):
        t = k * dt
        th = w * t
        if abs(w) > 1e-9:
            rx = v / w * math.sin(th)
            ry = v / w * (1.0 - math.cos(th))
        else:
            rx = v * t
            ry = 0.0
        c = math.cos(th)
        s = math.sin(th)
        dmin = math.inf
        for i in range(n):
            x = pts[i, 0]
            y = pts[i, 1]
            if x * x + y * y > r2:
                continue
            # the point in the robot's frame at time t
            qx = c * (x - rx) + s * (y - ry)
            qy = -s * (x - rx) + c * (y - ry)
            d = signed_distance(qx, qy, poly)
            dmin = min(dmin, d)
        if k == 1:
            out[1] = dmin
        if dmin < threshold:
            out[2] = t
            break
    return i0


@njit(cache=True)
def count_within(pts: FloatArray, poly: FloatArray, reach: float, margin: float) -> int:
    """How many points (within ``reach`` m of base_link) lie nearer than ``margin`` m to
    the polygon (inside it included)."""
    r2 = reach * reach
    k = 0
    for i in range(pts.shape[0]):
        x = pts[i, 0]
        y = pts[i, 1]
        if x * x + y * y <= r2 and signed_distance(x, y, poly) < margin:
            k += 1
    return k
