"""Navigation benchmarks: the navigator in seeded random worlds, and the global planner.

Measured in one run:

* **worlds**: ``--worlds`` (default 50) seeded random 8 m x 6 m rooms with 4-9 boxes and
  cylinders (:meth:`mssr.sim.world.World.with_clutter`: a third of them lower than the
  laser's 0.4 m scan plane) and a random start and goal at least 3 m apart. The robot is
  kinematic (exact arcs, 100 ms cycles) with the MSSR's body: a move that would make its
  footprint touch anything is refused and counted as a collision (a bumper). It sees with a
  simulated 2D laser (181 beams, 0.4 m above the floor: it misses the low obstacles) and the
  eight sonars (30 degree cones, 0.2 m above the floor, 4 m); perception builds the obstacle
  points and the occupancy grid from them, the :class:`~mssr.control.navigator.Navigator`
  plans and drives, the :class:`~mssr.control.monitor.CollisionMonitor` filters every
  command. Each world's true map (the obstacles rasterised at 5 cm) gives the shortest
  path for the footprint (the planner on the true map, radius = the footprint's
  circumscribed radius): a world counts when that path exists. Reported: success rate,
  collisions, time, path length over the shortest, and the per-cycle host cost of
  perception + local planning (p50/p99; the cycles with a global replan apart).
* **global plan**: A* over a 400 x 400-cell (20 m at 5 cm) cluttered map between far
  corners, against scipy's C Dijkstra (``scipy.sparse.csgraph``, when installed) on the
  same 8-connected graph in the same run.

Targets (issue 22, this 2-core machine): success >= 95 % of the worlds with a path, 0
collisions, path <= 1.3 x the shortest in every world reached (the verdict counts the
worlds over it, not the mean), perception + local planning p99 <= 10 ms per cycle in CPU
time and in wall time, a global plan over 400 x 400 cells <= 50 ms.

Run: ``python benchmarks/bench_nav.py [--json] [--quick] [--worlds N]`` or
``mssr bench nav``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from mssr.control.monitor import MSSR_FOOTPRINT, CollisionMonitor, footprint_radius
from mssr.control.navigator import Navigator, NavigatorParams
from mssr.control.planner import GridPlanner, plan_path
from mssr.messages import Header, LaserScan, RadiationType, Range
from mssr.perception import (
    GridMap,
    Obstacles,
    ObstacleSource,
    OccupancyGridMap,
    PointMemory,
    cloud_obstacles,
    grid_obstacles,
    scan_points,
    sonar_obstacles,
)
from mssr.sim.world import World

AREA = "nav"
DT = 0.1
ROOM = (8.0, 6.0)
LASER = (0.2, 0.0, 0.0)  # x, y, yaw on base_link
LASER_Z = 0.4
SONAR_Z = 0.2
SONAR_FOV = math.radians(30.0)
SONAR_MAX = 4.0
ANGLES = np.radians(np.arange(-90.0, 90.5, 1.0))
#: the pitching 3D scanner's nod: one scan per cycle at each of these pitches (down), rad
PITCHES = np.radians([-6.0, -10.0, -14.0, -18.0, -22.0, -26.0, -22.0, -18.0, -14.0, -10.0])
FLOOR, TOP = 0.05, 0.8  # 3D points between these heights are obstacles, m
TARGETS = {"success": 0.95, "collisions": 0, "path_ratio": 1.3, "cycle_p99_ms": 10.0,
           "plan_400_ms": 50.0}


class _Mount:
    def __init__(self, x: float, y: float, yaw: float, index: int = 0) -> None:
        self.x, self.y, self.yaw, self.index = x, y, yaw, index


def _sonar_mounts() -> list[_Mount]:
    h, p = 0.35, 0.15
    spec = [(h, p, 0.0), (h, -p, 0.0), (p, h, math.pi / 2), (-p, h, math.pi / 2),
            (-h, p, math.pi), (-h, -p, math.pi), (-p, -h, -math.pi / 2), (p, -h, -math.pi / 2)]
    return [_Mount(x, y, yaw, i) for i, (x, y, yaw) in enumerate(spec)]


SONARS = _sonar_mounts()
LASER_MOUNT = _Mount(*LASER)


def true_map(world: World, resolution: float = 0.05) -> GridMap:
    """The world's obstacles and walls rasterised: a cell is occupied when anything
    touches its square."""
    xmin, ymin, xmax, ymax = world.bounds
    nx = math.ceil((xmax - xmin) / resolution)
    ny = math.ceil((ymax - ymin) / resolution)
    h = 0.5 * resolution
    cell = np.array([[h, h], [-h, h], [-h, -h], [h, -h]])
    data = np.zeros((ny, nx), dtype=np.int8)
    for r in range(ny):
        cy = ymin + (r + 0.5) * resolution
        for c in range(nx):
            if world.contact(cell, (xmin + (c + 0.5) * resolution, cy, 0.0)) is not None:
                data[r, c] = 100
    return GridMap(data, resolution, (xmin, ymin))


def make_world(seed: int) -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    """A seeded room with clutter, a start pose and a goal clear of it."""
    rng = np.random.default_rng(seed)
    w, h = ROOM
    m = 0.8
    while True:
        sx, sy = rng.uniform(m, w - m), rng.uniform(m, h - m)
        gx, gy = rng.uniform(m, w - m), rng.uniform(m, h - m)
        if math.hypot(gx - sx, gy - sy) >= 3.0:
            break
    world = World.rectangle(w, h).with_clutter(
        int(rng.integers(4, 10)), seed=seed, keep_clear=[(sx, sy, 0.8), (gx, gy, 0.8)])
    return world, (sx, sy, float(rng.uniform(-math.pi, math.pi))), (gx, gy)


def _sweep(world: World, pose: tuple[float, float, float], k: int) -> np.ndarray:
    """One pitched scan of the nodding 3D laser: (N, 3) points in base_link (z up from the
    floor), the floor hits at z = 0."""
    x, y, th = pose
    lx, ly = x + math.cos(th) * LASER[0], y + math.sin(th) * LASER[0]
    slope = math.tan(float(PITCHES[k % len(PITCHES)]))
    d = world.raycast(lx, ly, th + ANGLES, 8.0, z=LASER_Z, slopes=slope)
    floor = LASER_Z / -slope
    d = np.minimum(d, floor)
    z = np.maximum(LASER_Z + slope * d, 0.0)
    return np.column_stack([LASER[0] + d * np.cos(ANGLES), d * np.sin(ANGLES), z])


def _sense(world: World, pose: tuple[float, float, float]) -> tuple[LaserScan, list[Range]]:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    lx, ly = x + c * LASER[0], y + s * LASER[0]
    r = world.raycast(lx, ly, th + ANGLES, 8.0, z=LASER_Z)
    scan = LaserScan(Header(0, "laser"), float(ANGLES[0]), float(ANGLES[-1]),
                     float(ANGLES[1] - ANGLES[0]), 0.0, DT, 0.05, 8.0, r.astype(np.float32))
    across = np.linspace(-SONAR_FOV / 2, SONAR_FOV / 2, 5)
    ranges = []
    for m in SONARS:
        ox, oy = x + c * m.x - s * m.y, y + s * m.x + c * m.y
        d = float(world.raycast(ox, oy, th + m.yaw + across, SONAR_MAX, z=SONAR_Z).min())
        ranges.append(Range(Header(0, "sonar"), RadiationType.ULTRASOUND, SONAR_FOV, 0.04,
                            SONAR_MAX, d))
    return scan, ranges


def run_episode(world: World, start: tuple[float, float, float], goal: tuple[float, float],
                *, max_t: float = 150.0, trace: bool = False) -> dict[str, Any]:
    """One navigation: the robot, the sensors, perception, navigator and monitor."""
    fp = np.array(MSSR_FOOTPRINT)
    nav, mon = Navigator(NavigatorParams()), CollisionMonitor()
    xmin, ymin, xmax, ymax = world.bounds
    grid = OccupancyGridMap(xmax - xmin + 1.0, ymax - ymin + 1.0, 0.05,
                            (xmin - 0.5, ymin - 0.5))
    x, y, th = start
    nav.set_goal(*goal)
    snap: GridMap | None = None
    memory = PointMemory(keep=1.2)  # a whole nod and a bit
    collisions = 0
    touching = False
    blocked_cycles = 0
    travelled = 0.0
    local_ms: list[float] = []  # CPU time of the cycles without global work
    replan_ms: list[float] = []  # ... of the cycles with a replan or a new map's inflation
    wall_ms: list[float] = []  # wall time of the cycles without global work
    t, k = 0.0, 0
    st = nav.state
    while t < max_t:
        scan, sonar = _sense(world, (x, y, th))
        cloud = _sweep(world, (x, y, th), k)
        c0, w0 = time.thread_time(), time.perf_counter()
        pose = (x, y, th)
        sp = scan_points(scan, LASER_MOUNT, pose)
        memory.add(t, cloud_obstacles(cloud, floor=FLOOR, height=TOP), pose)
        grid.add_scan(sp)
        grid.add_points3d(cloud, pose, floor=FLOOR, height=TOP)
        # the sonars feed the local obstacles, not the grid: their 30 degree arcs would
        # widen every obstacle in the map (narrow passages close; see docs/navigation.md)
        if k % 10 == 0:
            snap = grid.snapshot()
        assert snap is not None
        obs = Obstacles.concat([
            Obstacles(sp.base, np.full(len(sp), ObstacleSource.LASER, dtype=np.uint8)),
            sonar_obstacles(sonar, SONARS), memory.obstacles(t, pose),
            grid_obstacles(snap, pose, 1.5)]).within(3.0).thinned()
        replans, updates = nav.state.replans, nav.grid_updates
        v, w, st = nav.step(t, (x, y, th), obs, snap)
        v, w, ms = mon.filter(v, w, obs)
        cost = (time.thread_time() - c0) * 1e3
        if st.replans != replans or nav.grid_updates != updates:
            replan_ms.append(cost)
        else:
            local_ms.append(cost)
            wall_ms.append((time.perf_counter() - w0) * 1e3)
        if st.state in ("reached", "failed"):
            break
        if abs(w) > 1e-9:
            nx = x + v / w * (math.sin(th + w * DT) - math.sin(th))
            ny = y - v / w * (math.cos(th + w * DT) - math.cos(th))
        else:
            nx, ny = x + v * DT * math.cos(th), y + v * DT * math.sin(th)
        nth = th + w * DT
        if world.contact(fp, (nx, ny, nth)) is not None:
            blocked_cycles += 1  # the bumper: the robot stays where it was
            collisions += 0 if touching else 1
            if trace and not touching:
                print(f"contact t={t:.1f} pose=({x:.2f}, {y:.2f}, {th:.2f}) cmd=({v:.2f}, "
                      f"{w:.2f}) {world.contact(fp, (nx, ny, nth))} monitor={ms} nav={st}")
            touching = True
        else:
            touching = False
            travelled += math.hypot(nx - x, ny - y)
            x, y, th = nx, ny, nth
        t += DT
        k += 1
    return {"state": st.state if st.state in ("reached", "failed") else "timeout",
            "reason": st.reason, "time_s": t, "travelled_m": travelled,
            "collisions": collisions, "blocked_cycles": blocked_cycles, "local_ms": local_ms,
            "replan_ms": replan_ms, "wall_ms": wall_ms,
            "recoveries": st.recoveries}


def q(a: Sequence[float], p: float) -> float:
    """The ``p``-th percentile of ``a`` (NaN when empty)."""
    return float(np.percentile(a, p)) if len(a) else math.nan


def measure_worlds(n: int) -> dict[str, Any]:
    """The navigator in ``n`` seeded worlds."""
    radius = footprint_radius(MSSR_FOOTPRINT)
    rows = []
    local: list[float] = []
    replan: list[float] = []
    wall: list[float] = []
    w0, s0, g0 = make_world(10_000)  # warm-up: compile every kernel outside the figures
    run_episode(w0, s0, g0, max_t=3.0)
    for seed in range(n):
        world, start, goal = make_world(seed)
        truth = plan_path(true_map(world), start[:2], goal, radius=radius, escape_start=True)
        ep = run_episode(world, start, goal)
        local += ep.pop("local_ms")
        replan += ep.pop("replan_ms")
        wall += ep.pop("wall_ms")
        ep.update(seed=seed, path_exists=truth.ok,
                  shortest_m=truth.length_m if truth.ok else None,
                  ratio=ep["travelled_m"] / truth.length_m if truth.ok and ep["state"] ==
                  "reached" else None)
        rows.append(ep)
    with_path = [r for r in rows if r["path_exists"]]
    ok = [r for r in with_path if r["state"] == "reached"]
    ratios = [r["ratio"] for r in ok if r["ratio"] is not None]
    return {
        "worlds": n, "with_path": len(with_path), "reached": len(ok),
        "success": len(ok) / len(with_path) if with_path else math.nan,
        "collisions": int(sum(r["collisions"] for r in rows)),
        "blocked_cycles": int(sum(r["blocked_cycles"] for r in rows)),
        "path_ratio": {"mean": float(np.mean(ratios)) if ratios else math.nan,
                       "p50": q(ratios, 50), "max": max(ratios) if ratios else math.nan,
                       "over_1_3": sum(1 for r in ratios if r > TARGETS["path_ratio"]),
                       "worst": [(r["seed"], r["ratio"]) for r in sorted(
                           (r for r in ok if r["ratio"] is not None
                            and r["ratio"] > TARGETS["path_ratio"]),
                           key=lambda r: -r["ratio"])]},
        "time_s": {"mean": float(np.mean([r["time_s"] for r in ok])) if ok else math.nan},
        "cycle_ms": {"p50": q(local, 50), "p99": q(local, 99), "max": max(local)},
        "cycle_wall_ms": {"p50": q(wall, 50), "p99": q(wall, 99), "max": max(wall)},
        "replan_cycle_ms": {"p50": q(replan, 50), "p99": q(replan, 99),
                            "max": max(replan) if replan else math.nan},
        "failures": [{k: r[k] for k in ("seed", "state", "reason", "path_exists")}
                     for r in rows if r["state"] != "reached"],
        "no_path_reached": sum(1 for r in rows if not r["path_exists"]
                               and r["state"] == "reached"),
    }


def _cluttered_400(seed: int = 3) -> GridMap:
    rng = np.random.default_rng(seed)
    occ = np.zeros((400, 400), dtype=bool)
    for _ in range(60):
        r, c = rng.integers(0, 400, 2)
        occ[r:r + rng.integers(3, 30), c:c + rng.integers(3, 30)] = True
    occ[:40, :40] = False
    occ[-40:, -40:] = False
    return GridMap(np.where(occ, 100, 0).astype(np.int8), 0.05)


def _scipy_dijkstra(blocked: np.ndarray, s: int, g: int) -> float | None:
    try:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra
    except ImportError:
        return None
    h, w = blocked.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    free = ~blocked
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = free[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)]
        r0, c0 = max(0, -dr), max(0, -dc)
        b = free[r0 + dr:r0 + dr + a.shape[0], c0 + dc:c0 + dc + a.shape[1]]
        ok = a & b
        if dr and dc:  # no corner cutting
            ok &= free[r0 + dr:r0 + dr + a.shape[0], c0:c0 + a.shape[1]]
            ok &= free[r0:r0 + a.shape[0], c0 + dc:c0 + dc + a.shape[1]]
        src = idx[r0:r0 + a.shape[0], c0:c0 + a.shape[1]][ok]
        dst = idx[r0 + dr:r0 + dr + a.shape[0], c0 + dc:c0 + dc + a.shape[1]][ok]
        rows += [src, dst]
        cols += [dst, src]
        vals += [np.full(src.size, math.hypot(dr, dc))] * 2
    graph = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(h * w, h * w)).tocsr()
    t0 = time.perf_counter()
    dijkstra(graph, indices=s, min_only=True)
    return (time.perf_counter() - t0) * 1e3


def measure_plan(repeats: int) -> dict[str, Any]:
    """A* over 400 x 400 cells, corner to corner, and scipy's Dijkstra on the same graph."""
    grid = _cluttered_400()
    radius = footprint_radius(MSSR_FOOTPRINT) + 0.1
    start, goal = (0.5, 0.5), (19.5, 19.5)
    GridPlanner(grid, radius=radius).plan(start, goal)  # compile every kernel
    t0 = time.perf_counter()
    planner = GridPlanner(grid, radius=radius)
    inflate_ms = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    planner.plan(start, goal)  # the first plan on a map also labels its free regions
    first_ms = (time.perf_counter() - t0) * 1e3
    times = []
    res = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = planner.plan(start, goal)
        times.append((time.perf_counter() - t0) * 1e3)
    assert res is not None
    # unreachable: the goal walled off (a new map: inflation not timed, labels + the check)
    walled = np.array(grid.data)
    walled[360:, 340:342] = 100
    walled[358:360, 340:] = 100
    p2 = GridPlanner(GridMap(walled, 0.05), radius=radius)
    t0 = time.perf_counter()
    r2 = p2.plan(start, goal)
    unreachable_ms = (time.perf_counter() - t0) * 1e3
    cells = planner.blocked
    s = planner.grid.cell_of(*start)
    g = planner.grid.cell_of(*goal)
    assert s is not None
    assert g is not None
    base = _scipy_dijkstra(cells, s[0] * 400 + s[1], g[0] * 400 + g[1])
    best = min(times)
    return {"cells": 160_000, "ok": res.ok, "length_m": res.length_m,
            "expansions": res.expansions, "astar_ms": {"best": best,
                                                       "p50": float(np.median(times))},
            "inflate_ms": inflate_ms, "first_plan_ms": first_ms,
            "unreachable_ms": unreachable_ms,
            "unreachable_reason": r2.reason, "scipy_dijkstra_ms": base,
            "astar_vs_scipy": best / base if base else None}


# -- independent map worlds (--maps): nobody tuned for these -------------------------------


class _Canvas:
    """An occupancy raster being drawn (row 0 the lowest y), m."""

    def __init__(self, w: float, h: float, res: float) -> None:
        self.res = res
        self.occ = np.zeros((round(h / res), round(w / res)), dtype=bool)

    def rect(self, x0: float, y0: float, x1: float, y1: float, v: bool = True) -> None:
        r = self.res
        self.occ[max(0, round(y0 / r)):round(y1 / r), max(0, round(x0 / r)):round(x1 / r)] = v

    def border(self, t: float) -> None:
        h, w = self.occ.shape[0] * self.res, self.occ.shape[1] * self.res
        self.rect(0, 0, w, t)
        self.rect(0, h - t, w, h)
        self.rect(0, 0, t, h)
        self.rect(w - t, 0, w, h)

    def disc(self, cx: float, cy: float, rad: float) -> None:
        yy, xx = np.mgrid[0:self.occ.shape[0], 0:self.occ.shape[1]]
        d2 = ((xx + 0.5) * self.res - cx) ** 2 + ((yy + 0.5) * self.res - cy) ** 2
        self.occ |= d2 <= rad * rad


MapWorld = tuple[str, np.ndarray, float, tuple[float, float], tuple[float, float]]


def _maze(res: float, cw: float, nx: int, ny: int, seed: int, t: float = 0.15) -> MapWorld:
    rng = np.random.default_rng(seed)
    pitch = cw + t
    c = _Canvas(nx * pitch + t, ny * pitch + t, res)
    wv = np.ones((ny, nx + 1), dtype=bool)
    wh = np.ones((ny + 1, nx), dtype=bool)
    seen = np.zeros((ny, nx), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:  # a depth-first maze: every cell reachable
        i, j = stack[-1]
        nb = [(i + a, j + b) for a, b in ((0, 1), (0, -1), (1, 0), (-1, 0))
              if 0 <= i + a < ny and 0 <= j + b < nx and not seen[i + a, j + b]]
        if not nb:
            stack.pop()
            continue
        a, b = nb[int(rng.integers(len(nb)))]
        if a == i:
            wv[i, max(j, b)] = False
        else:
            wh[max(i, a), j] = False
        seen[a, b] = True
        stack.append((a, b))
    for i in range(ny):
        for j in range(nx + 1):
            if wv[i, j]:
                c.rect(j * pitch, i * pitch, j * pitch + t, (i + 1) * pitch + t)
    for i in range(ny + 1):
        for j in range(nx):
            if wh[i, j]:
                c.rect(j * pitch, i * pitch, (j + 1) * pitch + t, i * pitch + t)

    def centre(i: int, j: int) -> tuple[float, float]:
        return j * pitch + t + cw / 2, i * pitch + t + cw / 2

    return f"maze {nx}x{ny}, {cw:g} m", c.occ, res, centre(0, 0), centre(ny - 1, nx - 1)


def _office(res: float, seed: int, doors: tuple[float, float] = (1.0, 1.4)) -> MapWorld:
    rng = np.random.default_rng(seed)
    t, w, h = 0.15, 16.0, 10.0
    c = _Canvas(w, h, res)
    c.border(t)
    y0, y1 = 4.2, 5.8  # the corridor; four rooms each side, each with a door and a desk
    c.rect(0, y0 - t, w, y0)
    c.rect(0, y1, w, y1 + t)
    for x in (4.0, 8.0, 12.0):
        c.rect(x, 0, x + t, y0)
        c.rect(x, y1, x + t, h)
    for k in range(4):
        for lower in (True, False):
            d = float(rng.uniform(*doors))
            x0 = k * 4 + float(rng.uniform(0.5, 3.5 - d))
            c.rect(x0, *((y0 - t, x0 + d, y0) if lower else (y1, x0 + d, y1 + t)), v=False)
        c.rect(k * 4 + 1.0, 1.0, k * 4 + 2.2, 1.6)
        c.rect(k * 4 + 1.5, 8.2, k * 4 + 3.0, 8.8)
    return f"office, doors {doors[0]:g}-{doors[1]:g} m", c.occ, res, (2.0, 2.6), (14.0, 7.5)


def _cylinders(res: float, seed: int, n: int = 24, gap: float = 1.0) -> MapWorld:
    rng = np.random.default_rng(seed)
    c = _Canvas(12.0, 7.0, res)
    c.border(0.1)
    placed: list[tuple[float, float, float]] = []
    while len(placed) < n:
        x, y, r = float(rng.uniform(2, 10)), float(rng.uniform(0.4, 6.6)), float(
            rng.uniform(0.1, 0.25))
        if all(math.hypot(x - a, y - b) > r + q + gap for a, b, q in placed):
            placed.append((x, y, r))
    for x, y, r in placed:
        c.disc(x, y, r)
    return "cylinder field", c.occ, res, (1.0, 3.5), (11.0, float(rng.uniform(1.5, 5.5)))


def _uturns(res: float, cw: float, legs: int = 4, length: float = 10.0) -> MapWorld:
    t = 0.15
    h, w = legs * (cw + t) + t, length + 2 * t + cw
    c = _Canvas(w, h, res)
    c.border(t)
    for k in range(1, legs):
        y = k * (cw + t)
        if k % 2:
            c.rect(t, y, w - t - cw, y + t)
        else:
            c.rect(t + cw, y, w - t, y + t)
    gy = (legs - 1) * (cw + t) + t + cw / 2
    gx = t + cw / 2 + 0.3 if legs % 2 == 0 else w - t - cw / 2 - 0.3
    return f"U-turns {cw:g} m", c.occ, res, (t + 0.6, t + cw / 2), (gx, gy)


def _pocket(res: float, pw: float = 1.2, depth: float = 1.6) -> MapWorld:
    t = 0.15
    c = _Canvas(10.0, 7.0, res)
    c.border(t)
    c.rect(4.0, 0, 4.15, 4.0)
    px, py = 7.5, 4.5
    c.rect(px, py - pw / 2 - t, px + depth + t, py - pw / 2)
    c.rect(px, py + pw / 2, px + depth + t, py + pw / 2 + t)
    c.rect(px + depth, py - pw / 2 - t, px + depth + t, py + pw / 2 + t)
    return f"dead-end pocket {pw:g} m", c.occ, res, (1.5, 1.5), (px + depth - 0.5, py)


def _enclosed(res: float) -> MapWorld:
    c = _Canvas(10.0, 7.0, res)
    c.border(0.15)
    c.rect(6.0, 2.0, 9.0, 2.15)
    c.rect(6.0, 5.0, 9.0, 5.15)
    c.rect(6.0, 2.0, 6.15, 5.15)
    c.rect(8.85, 2.0, 9.0, 5.15)
    return "enclosed goal", c.occ, res, (1.5, 3.5), (7.5, 3.5)


def map_worlds() -> list[MapWorld]:
    """The independent map worlds, at 0.05 and 0.1 m a cell (seeded)."""
    out: list[MapWorld] = []
    for res in (0.05, 0.1):
        out += [_maze(res, 1.2, 6, 4, 1), _maze(res, 1.6, 6, 4, 2), _maze(res, 2.0, 6, 4, 3),
                _maze(res, 1.6, 12, 8, 7), _office(res, 11), _office(res, 12),
                _office(res, 13, (1.0, 1.0)), _cylinders(res, 21), _cylinders(res, 22),
                _cylinders(res, 23), _uturns(res, 1.2), _uturns(res, 1.5), _pocket(res),
                _enclosed(res)]
    return out


def measure_maps(max_t: float = 300.0) -> dict[str, Any]:
    """The navigator in :func:`map_worlds`; the shortest path for the footprint is the
    planner's on the true map at the navigator's tightest radius (the inscribed one + 2
    cm: the square body fits going straight), from the start to the goal."""
    from mssr.control.navigator import NavigatorParams
    from mssr.sim.world import ObstacleGrid

    radius = NavigatorParams().tight_radii[-1]
    rows = []
    for name, occ, res, start, goal in map_worlds():
        world = World(np.zeros((0, 4)), (), grid=ObstacleGrid(occ, res))
        truth = plan_path(GridMap(np.where(occ, 100, 0).astype(np.int8), res), start, goal,
                          radius=radius)
        yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
        ep = run_episode(world, (start[0], start[1], yaw), goal, max_t=max_t)
        ratio = ep["travelled_m"] / truth.length_m if truth.ok and ep["state"] == "reached" \
            else None
        rows.append({"world": f"{name} @ {res:g} m", "path_exists": truth.ok,
                     "state": ep["state"], "reason": ep["reason"], "time_s": ep["time_s"],
                     "collisions": ep["collisions"], "recoveries": ep["recoveries"],
                     "shortest_m": truth.length_m if truth.ok else None, "ratio": ratio})
    with_path = [r for r in rows if r["path_exists"]]
    ok = [r for r in with_path if r["state"] == "reached"]
    return {"worlds": len(rows), "with_path": len(with_path), "reached": len(ok),
            "success": len(ok) / len(with_path) if with_path else math.nan,
            "collisions": int(sum(r["collisions"] for r in rows)),
            "over_1_3": sum(1 for r in ok if r["ratio"] > TARGETS["path_ratio"]),
            "rows": rows}


def main(argv: Sequence[str] | None = None) -> int:
    """Print the tables (or JSON with ``--json``); returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--quick", action="store_true", help="5 worlds, 3 plan repeats")
    ap.add_argument("--worlds", type=int, default=50, help="random worlds (default 50)")
    ap.add_argument("--maps", action="store_true",
                    help="only the independent map worlds (mazes, offices, cylinder fields, "
                         "U-turns, a pocket, an enclosed goal; 0.05 and 0.1 m cells)")
    args = ap.parse_args(argv)
    if args.maps:
        m = measure_maps()
        if args.json:
            print(json.dumps({"area": AREA, "maps": m}))
            return 0
        for r in m["rows"]:
            ratio = f"x{r['ratio']:.2f}" if r["ratio"] is not None else "-"
            print(f"{r['world']:34s} {r['state']:8s} {r['time_s']:6.1f} s  {ratio:6s} "
                  f"collisions {r['collisions']}  recoveries {r['recoveries']}"
                  f"{'' if r['path_exists'] else '  (no path)'}  {r['reason']}")
        print(f"reached {m['reached']} of {m['with_path']} worlds with a path "
              f"({100 * m['success']:.0f} %), collisions {m['collisions']}, "
              f"{m['over_1_3']} over 1.3x the shortest")
        return 0
    n = 5 if args.quick else max(1, args.worlds)
    plan = measure_plan(3 if args.quick else 10)
    worlds = measure_worlds(n)
    # honest verdicts: the path ratio of every world (not the mean) within the target, and
    # the cycle's cost within it both in CPU time and in wall time (a loaded machine's
    # wall time is what the 100 ms cycle has)
    verdict = {
        "success": worlds["success"] >= TARGETS["success"],
        "collisions": worlds["collisions"] == TARGETS["collisions"],
        "path_ratio": worlds["path_ratio"]["over_1_3"] == 0,
        "cycle_p99_ms": worlds["cycle_ms"]["p99"] <= TARGETS["cycle_p99_ms"],
        "cycle_wall_p99_ms": worlds["cycle_wall_ms"]["p99"] <= TARGETS["cycle_p99_ms"],
        "plan_400_ms": plan["astar_ms"]["best"] <= TARGETS["plan_400_ms"],
    }
    if args.json:
        print(json.dumps({"area": AREA, "python": platform.python_version(), "plan": plan,
                          "worlds": worlds, "targets": verdict}))
        return 0
    w = worlds
    print(f"Navigation in {w['worlds']} seeded worlds ({w['with_path']} with a path for the "
          f"footprint): reached {w['reached']} = {100 * w['success']:.1f} %, "
          f"collisions {w['collisions']}, mean time {w['time_s']['mean']:.1f} s")
    pr = w["path_ratio"]
    print(f"path / shortest: mean {pr['mean']:.3f}, p50 {pr['p50']:.3f}, max {pr['max']:.3f} "
          f"({pr['over_1_3']} of {w['reached']} worlds over 1.3: "
          f"{', '.join(f'seed {k} x{r:.2f}' for k, r in pr['worst']) or 'none'}); "
          f"{w['blocked_cycles']} cycles with the body against something")
    c, rc, cw = w["cycle_ms"], w["replan_cycle_ms"], w["cycle_wall_ms"]
    print(f"perception + local planning + monitor per cycle (CPU time): p50 {c['p50']:.2f} "
          f"ms, p99 {c['p99']:.2f} ms, max {c['max']:.2f} ms (wall time p50 {cw['p50']:.2f}, "
          f"p99 {cw['p99']:.2f} ms); cycles with a global replan or a new map: p50 "
          f"{rc['p50']:.2f} ms, p99 {rc['p99']:.2f} ms")
    for f in w["failures"]:
        print(f"  seed {f['seed']}: {f['state']} ({f['reason']}); path exists: "
              f"{f['path_exists']}")
    b = plan["scipy_dijkstra_ms"]
    print(f"global plan, 400 x 400 cells: A* best {plan['astar_ms']['best']:.1f} ms "
          f"(p50 {plan['astar_ms']['p50']:.1f}, {plan['expansions']} expansions, "
          f"{plan['length_m']:.2f} m), inflation {plan['inflate_ms']:.1f} ms, first plan on "
          f"the map {plan['first_plan_ms']:.1f} ms, unreachable goal (new map) "
          f"{plan['unreachable_ms']:.1f} ms; scipy "
          f"Dijkstra " + (f"{b:.1f} ms (A* x{plan['astar_vs_scipy']:.2f})" if b else "n/a"))
    print("targets: " + ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in verdict.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
