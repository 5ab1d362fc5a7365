"""Numba kernels of the global planner (:mod:`mssr.control.planner`): one cache unit.

Grids are flat uint8 arrays of H x W cells, row-major, row 0 the lowest y (1 = blocked).
Coordinates inside kernels are in cell units: cell (r, c) covers x in [c, c + 1),
y in [r, r + 1). No kernel here calls a jitted function of another file; inputs are trusted
(the planner's wrapper checks them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["astar", "components", "distance", "escape", "inflate", "line_of_sight", "smooth",
           "smooth_cost"]

U8Array = NDArray[np.uint8]
IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

_SQRT2 = math.sqrt(2.0)


@njit(cache=True)
def inflate(blocked: U8Array, h: int, w: int, radius: float, out: U8Array) -> None:
    """``out``: every cell whose centre is nearer than ``radius`` (cells) to a blocked
    cell's square (the blocked cells themselves included)."""
    n = h * w
    for i in range(n):
        out[i] = blocked[i]
    if radius <= 0.0:
        return
    k = math.ceil(radius + 0.5)
    r2 = radius * radius
    # the disc of offsets: the nearest point of the square (dr, dc) from the centre
    offr = np.empty((2 * k + 1) * (2 * k + 1), dtype=np.int64)
    offc = np.empty_like(offr)
    m = 0
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            ex = max(abs(dc) - 0.5, 0.0)
            ey = max(abs(dr) - 0.5, 0.0)
            if ex * ex + ey * ey < r2:
                offr[m] = dr
                offc[m] = dc
                m += 1
    for r in range(h):
        for c in range(w):
            i = r * w + c
            if blocked[i] == 0:
                continue
            # interior blocked cells stamp nothing new
            edge = r == 0 or r == h - 1 or c == 0 or c == w - 1
            if not edge:
                edge = (blocked[i - 1] == 0 or blocked[i + 1] == 0 or blocked[i - w] == 0
                        or blocked[i + w] == 0)
            if not edge:
                continue
            for j in range(m):
                rr = r + offr[j]
                cc = c + offc[j]
                if 0 <= rr < h and 0 <= cc < w:
                    out[rr * w + cc] = 1


@njit(cache=True)
def _swap(heap_f: FloatArray, heap_i: IntArray, pos: IntArray, p: int, q: int) -> None:
    """Swap heap slots ``p`` and ``q`` and keep ``pos`` (node -> slot) right."""
    tf = heap_f[q]
    ti = heap_i[q]
    heap_f[q] = heap_f[p]
    heap_i[q] = heap_i[p]
    heap_f[p] = tf
    heap_i[p] = ti
    pos[heap_i[p]] = p
    pos[heap_i[q]] = q


@njit(cache=True)
def _push(heap_f: FloatArray, heap_i: IntArray, pos: IntArray, size: int, f: float,
          node: int) -> int:
    """Insert or decrease ``node`` to key ``f`` in the indexed binary heap; returns size."""
    p = pos[node]
    if p < 0:
        p = size
        size += 1
    elif heap_f[p] <= f:
        return size
    heap_f[p] = f
    heap_i[p] = node
    pos[node] = p
    while p > 0:
        q = (p - 1) >> 1
        if heap_f[q] <= heap_f[p]:
            break
        _swap(heap_f, heap_i, pos, p, q)
        p = q
    return size


@njit(cache=True)
def _pop(heap_f: FloatArray, heap_i: IntArray, pos: IntArray, size: int) -> tuple[int, int]:
    """Remove the smallest; returns (node, new size)."""
    top = heap_i[0]
    pos[top] = -2  # closed
    size -= 1
    if size > 0:
        heap_f[0] = heap_f[size]
        heap_i[0] = heap_i[size]
        pos[heap_i[0]] = 0
        p = 0
        while True:
            a = 2 * p + 1
            if a >= size:
                break
            b = a + 1
            s = a if (b >= size or heap_f[a] <= heap_f[b]) else b
            if heap_f[p] <= heap_f[s]:
                break
            _swap(heap_f, heap_i, pos, p, s)
            p = s
    return top, size


@njit(cache=True)
def astar(blocked: U8Array, h: int, w: int, start: int, goal: int, came: IntArray,
          g: FloatArray, penalty: FloatArray) -> int:
    """A* over the 8-connected grid from cell ``start`` to ``goal`` (flat indices), moves
    of length 1 and sqrt 2, a diagonal only when both cells beside it are free (no corner
    cutting), each move costing its length times 1 + ``penalty`` of the cell it enters
    (all 0: lengths only); the octile heuristic (admissible and consistent: the path is a
    cheapest one, with zero penalties a shortest one).

    Writes each reached cell's predecessor to ``came`` (-1: none) and its cost to ``g``;
    returns the number of expansions, negative when the goal was not reached."""
    n = h * w
    pos = np.full(n, -1, dtype=np.int64)
    heap_f = np.empty(n)
    heap_i = np.empty(n, dtype=np.int64)
    for i in range(n):
        g[i] = math.inf
        came[i] = -1
    gr = goal // w
    gc = goal % w
    g[start] = 0.0
    size = _push(heap_f, heap_i, pos, 0, 0.0, start)
    expansions = 0
    while size > 0:
        node, size = _pop(heap_f, heap_i, pos, size)
        expansions += 1
        if node == goal:
            return expansions
        r = node // w
        c = node % w
        gn = g[node]
        for dr in range(-1, 2):
            rr = r + dr
            if rr < 0 or rr >= h:
                continue
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                cc = c + dc
                if cc < 0 or cc >= w:
                    continue
                nb = rr * w + cc
                if blocked[nb] != 0 or pos[nb] == -2:
                    continue
                if dr != 0 and dc != 0:
                    if blocked[r * w + cc] != 0 or blocked[rr * w + c] != 0:
                        continue
                    step = _SQRT2
                else:
                    step = 1.0
                ng = gn + step * (1.0 + penalty[nb])
                if ng < g[nb]:
                    g[nb] = ng
                    came[nb] = node
                    ddr = abs(rr - gr)
                    ddc = abs(cc - gc)
                    hh = (ddr + ddc) + (_SQRT2 - 2.0) * min(ddr, ddc)
                    size = _push(heap_f, heap_i, pos, size, ng + hh, nb)
    return -expansions


@njit(cache=True)
def escape(lethal: U8Array, inflated: U8Array, h: int, w: int, start: int,
           came: IntArray) -> int:
    """Breadth-first search from ``start`` through cells that are not ``lethal`` (8-connected,
    no corner cutting) to the nearest cell that is not ``inflated``; returns it (-1: none),
    predecessors in ``came``."""
    n = h * w
    for i in range(n):
        came[i] = -2
    queue = np.empty(n, dtype=np.int64)
    head = 0
    tail = 0
    queue[tail] = start
    tail += 1
    came[start] = -1
    while head < tail:
        node: int = queue[head]
        head += 1
        if inflated[node] == 0:
            return node
        r = node // w
        c = node % w
        for dr in range(-1, 2):
            rr = r + dr
            if rr < 0 or rr >= h:
                continue
            for dc in range(-1, 2):
                cc = c + dc
                if (dr == 0 and dc == 0) or cc < 0 or cc >= w:
                    continue
                nb = rr * w + cc
                if lethal[nb] != 0 or came[nb] != -2:
                    continue
                if dr != 0 and dc != 0 and (lethal[r * w + cc] != 0 or lethal[rr * w + c] != 0):
                    continue
                came[nb] = node
                queue[tail] = nb
                tail += 1
    return -1


@njit(cache=True)
def line_of_sight(blocked: U8Array, h: int, w: int, x0: float, y0: float, x1: float,
                  y1: float) -> bool:
    """True when the segment (cell units) touches no blocked cell: every cell it passes
    through, and at an exact corner crossing all four cells around the corner, is free
    (a supercover traversal)."""
    c = math.floor(x0)
    r = math.floor(y0)
    ce = math.floor(x1)
    re = math.floor(y1)
    if not (0 <= c < w and 0 <= r < h and 0 <= ce < w and 0 <= re < h):
        return False
    if blocked[r * w + c] != 0:
        return False
    dx = x1 - x0
    dy = y1 - y0
    sc = 1 if dx > 0 else -1
    sr = 1 if dy > 0 else -1
    if dx != 0.0:
        tmc = ((c + (1 if dx > 0 else 0)) - x0) / dx
        tdc = abs(1.0 / dx)
    else:
        tmc = math.inf
        tdc = math.inf
    if dy != 0.0:
        tmr = ((r + (1 if dy > 0 else 0)) - y0) / dy
        tdr = abs(1.0 / dy)
    else:
        tmr = math.inf
        tdr = math.inf
    for _ in range(2 * (h + w) + 4):
        if c == ce and r == re:
            return True
        if min(tmc, tmr) > 1.0:
            return True
        if abs(tmc - tmr) < 1e-12:
            # through a corner: the two side cells count too
            if not (0 <= c + sc < w) or blocked[r * w + c + sc] != 0:
                return False
            if not (0 <= r + sr < h) or blocked[(r + sr) * w + c] != 0:
                return False
            c += sc
            r += sr
            tmc += tdc
            tmr += tdr
        elif tmc < tmr:
            c += sc
            tmc += tdc
        else:
            r += sr
            tmr += tdr
        if not (0 <= c < w and 0 <= r < h):
            return False
        if blocked[r * w + c] != 0:
            return False
    return True


@njit(cache=True)
def smooth(blocked: U8Array, h: int, w: int, pts: FloatArray, keep: NDArray[np.bool_]) -> int:
    """Greedy line-of-sight shortcuts of the polyline ``pts`` (N, 2, cell units): from each
    kept point, the farthest later point it sees directly is the next kept one. Marks
    ``keep`` and returns how many points are kept (the first and last always)."""
    n = pts.shape[0]
    for i in range(n):
        keep[i] = False
    keep[0] = True
    keep[n - 1] = True
    count = 2 if n > 1 else 1
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n and line_of_sight(blocked, h, w, pts[i, 0], pts[i, 1], pts[j + 1, 0],
                                          pts[j + 1, 1]):
            j += 1
        if j < n - 1:
            keep[j] = True
            count += 1
        i = j
    return count


@njit(cache=True)
def components(blocked: U8Array, h: int, w: int, labels: IntArray) -> int:
    """Label the connected free regions under A*'s moves (8-connected, a diagonal only
    between two free side cells; reachability is symmetric): ``labels[i]`` is the region of
    cell i (-1 blocked). Returns the number of regions. One flood fill, O(cells)."""
    n = h * w
    for i in range(n):
        labels[i] = -1
    queue = np.empty(n, dtype=np.int64)
    count = 0
    for seed in range(n):
        if blocked[seed] != 0 or labels[seed] >= 0:
            continue
        labels[seed] = count
        head = 0
        tail = 1
        queue[0] = seed
        while head < tail:
            node = queue[head]
            head += 1
            r = node // w
            c = node % w
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= h:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if (dr == 0 and dc == 0) or cc < 0 or cc >= w:
                        continue
                    nb = rr * w + cc
                    if blocked[nb] != 0 or labels[nb] >= 0:
                        continue
                    if dr != 0 and dc != 0 and (blocked[r * w + cc] != 0
                                                or blocked[rr * w + c] != 0):
                        continue
                    labels[nb] = count
                    queue[tail] = nb
                    tail += 1
        count += 1
    return count


@njit(cache=True)
def distance(lethal: U8Array, h: int, w: int, out: FloatArray) -> None:
    """``out``: each cell's distance (cells, centre to centre) to the nearest lethal cell,
    by a two-pass chamfer transform with steps 1 and sqrt 2 (at most ~8 % over the
    Euclidean distance); inf when there is none."""
    for i in range(h * w):
        out[i] = 0.0 if lethal[i] != 0 else math.inf
    for r in range(h):
        for c in range(w):
            i = r * w + c
            d = out[i]
            if c > 0:
                d = min(d, out[i - 1] + 1.0)
            if r > 0:
                d = min(d, out[i - w] + 1.0)
                if c > 0:
                    d = min(d, out[i - w - 1] + _SQRT2)
                if c < w - 1:
                    d = min(d, out[i - w + 1] + _SQRT2)
            out[i] = d
    for r in range(h - 1, -1, -1):
        for c in range(w - 1, -1, -1):
            i = r * w + c
            d = out[i]
            if c < w - 1:
                d = min(d, out[i + 1] + 1.0)
            if r < h - 1:
                d = min(d, out[i + w] + 1.0)
                if c < w - 1:
                    d = min(d, out[i + w + 1] + _SQRT2)
                if c > 0:
                    d = min(d, out[i + w - 1] + _SQRT2)
            out[i] = d


@njit(cache=True)
def _segment_cost(penalty: FloatArray, w: int, x0: float, y0: float, x1: float,
                  y1: float) -> float:
    """The integral of 1 + ``penalty`` along the segment (cell units), sampled at most a
    quarter cell apart (the cost A* gives a path through those cells)."""
    d = math.hypot(x1 - x0, y1 - y0)
    n = max(1, math.ceil(d / 0.25))
    total = 0.0
    for k in range(n):
        f = (k + 0.5) / n
        total += 1.0 + penalty[math.floor(y0 + f * (y1 - y0)) * w + math.floor(x0 + f * (x1 - x0))]
    return total * d / n


@njit(cache=True)
def smooth_cost(blocked: U8Array, penalty: FloatArray, h: int, w: int, pts: FloatArray,
                keep: NDArray[np.bool_]) -> int:
    """:func:`smooth` that never makes the path costlier: a shortcut from point i to point
    j is taken only when it is in line of sight and its cost (the integral of 1 +
    ``penalty`` along it) is no more than that of the points i..j it replaces, so the
    path stays as far from obstacles as A* put it. Marks ``keep`` and returns how many
    points are kept."""
    n = pts.shape[0]
    cum = np.zeros(n)
    for k in range(1, n):
        cum[k] = cum[k - 1] + _segment_cost(penalty, w, pts[k - 1, 0], pts[k - 1, 1],
                                            pts[k, 0], pts[k, 1])
    for i in range(n):
        keep[i] = False
    keep[0] = True
    keep[n - 1] = True
    count = 2 if n > 1 else 1
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n:
            a = pts[i]
            b = pts[j + 1]
            if not line_of_sight(blocked, h, w, a[0], a[1], b[0], b[1]):
                break
            if _segment_cost(penalty, w, a[0], a[1], b[0], b[1]) > cum[j + 1] - cum[i] + 1e-9:
                break
            j += 1
        if j < n - 1:
            keep[j] = True
            count += 1
        i = j
    return count
