"""Simulated world benchmark: ray casting for the laser and sonar simulators, and the body's
contact test, beside numpy versions of the same work measured in the same run.

* ``laser, room``: one 361-beam level scan (180 deg at 0.5 deg) in an 8 m x 6 m room with
  four landmark poles and 12 seeded boxes and cylinders (:meth:`mssr.sim.world.World.raycast`,
  one numba kernel call); the baseline is the vectorised numpy ray/segment and ray/circle
  intersection the simulators used before obstacles had heights (walls and poles only: it
  does less work). Budget: the LMS simulator casts up to 75 scans/s.
* ``laser, map``: the same scan in a 400 x 400 cell map (20 m x 20 m at 0.05 m, 5 % of
  the cells occupied at random): a grid traversal per beam; the baseline is numpy
  ray marching at a quarter cell.
* ``sonar cone``: the 25 rays of one SRF05 cone (30 deg, across and up and down).
* ``contact``: the MSSR's 0.7 m square body against everything in the room, once per 5 ms
  step of the simulated board; baseline: numpy distance from 64 points along the body's
  outline to every wall, pole and obstacle outline.

Run: ``python benchmarks/bench_sim.py [--json] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mssr.sim.world import ObstacleGrid, World

AREA = "sim"
BODY = np.array([[0.35, 0.35], [-0.35, 0.35], [-0.35, -0.35], [0.35, -0.35]])


def _best(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best time per call over ``repeat`` rounds of ``number`` calls, seconds."""
    fn()  # warm up (and compile)
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def room() -> World:
    marks = World.default_landmarks(8.0, 6.0)
    return World.rectangle(8.0, 6.0, landmarks=marks).with_clutter(
        12, seed=1, keep_clear=[(1.0, 3.0, 0.8)])


def raycast_numpy(world: World, x: float, y: float, angles: np.ndarray) -> np.ndarray:
    """Walls and poles only, vectorised (the simulators' ray casting before obstacles)."""
    a = angles.reshape(-1, 1)
    dx, dy = np.cos(a), np.sin(a)
    w = world.walls
    px, py = w[:, 0] - x, w[:, 1] - y
    ex, ey = w[:, 2] - w[:, 0], w[:, 3] - w[:, 1]
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (px * ey - py * ex) / den
        u = (px * dy - py * dx) / den
    hit = (np.abs(den) > 1e-12) & (r >= 0) & (u >= 0) & (u <= 1)
    best = np.where(hit, r, np.inf).min(axis=1)
    circles = [(lm.x, lm.y, lm.radius) for lm in world.landmarks] + [
        (o.x, o.y, o.radius) for o in world.obstacles]
    c = np.array(circles)
    cx, cy, rad = c[:, 0] - x, c[:, 1] - y, c[:, 2]
    proj = dx * cx + dy * cy
    d2 = cx * cx + cy * cy - proj * proj
    with np.errstate(invalid="ignore"):
        t = proj - np.sqrt(rad * rad - d2)
    best = np.minimum(best, np.where((d2 <= rad * rad) & (t >= 0), t, np.inf).min(axis=1))
    return best


def march_numpy(occ: np.ndarray, res: float, x: float, y: float, angles: np.ndarray,
                max_range: float) -> np.ndarray:
    """Ray marching at a quarter cell through an occupancy raster, vectorised."""
    steps = np.arange(0.0, max_range, res / 4.0)
    px = x + np.cos(angles)[:, None] * steps
    py = y + np.sin(angles)[:, None] * steps
    col = np.floor(px / res).astype(np.intp)
    row = np.floor(py / res).astype(np.intp)
    inside = (col >= 0) & (col < occ.shape[1]) & (row >= 0) & (row < occ.shape[0])
    hit = np.zeros(px.shape, dtype=bool)
    hit[inside] = occ[row[inside], col[inside]]
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
    return np.where(first >= 0, steps[np.maximum(first, 0)], np.inf)


def contact_numpy(world: World, pose: tuple[float, float, float]) -> bool:
    """64 points along the body's outline against every outline (walls, poles, obstacles)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    t = np.linspace(0.0, 1.0, 16, endpoint=False)[:, None]
    body = np.concatenate([BODY[i] + t * (BODY[(i + 1) % 4] - BODY[i]) for i in range(4)])
    pts = np.column_stack([x + c * body[:, 0] - s * body[:, 1],
                           y + s * body[:, 0] + c * body[:, 1]])
    w = world.walls
    a, e = w[:, :2], w[:, 2:] - w[:, :2]
    rel = pts[:, None, :] - a[None]
    u = np.clip((rel * e).sum(-1) / (e * e).sum(-1), 0, 1)
    d = np.hypot(*(rel - u[..., None] * e).transpose(2, 0, 1))
    if d.min() < 0.01:
        return True
    for ob in (*world.obstacles, *world.landmarks):
        r = ob.radius
        if np.hypot(pts[:, 0] - ob.x, pts[:, 1] - ob.y).min() <= r:
            return True
    return False


def run(repeat: int) -> dict[str, Any]:
    w = room()
    beams = np.deg2rad(np.arange(-90.0, 90.25, 0.5))
    ref = raycast_numpy(World(w.walls, w.landmarks), 1.0, 3.0, beams)
    got = World(w.walls, w.landmarks).raycast(1.0, 3.0, beams)
    assert np.allclose(ref, got), "the kernel and numpy disagree on walls and poles"
    rows: list[dict[str, Any]] = []

    def row(name: str, impl: str, seconds: float, base: float) -> None:
        rows.append({"measurement": name, "implementation": impl,
                     "us": round(seconds * 1e6, 2), "ratio": round(base / seconds, 2)})

    base = _best(lambda: raycast_numpy(w, 1.0, 3.0, beams), 200, repeat)
    row("laser 361 beams, room + 12 obstacles", "numpy (walls and circles only)", base, base)
    row("laser 361 beams, room + 12 obstacles", "mssr World.raycast (numba, heights)",
        _best(lambda: w.raycast(1.0, 3.0, beams, 81.0, z=0.4), 200, repeat), base)
    rng = np.random.default_rng(0)
    occ = rng.random((400, 400)) < 0.05
    occ[195:205, 195:205] = False
    m = World([], grid=ObstacleGrid(occ, 0.05))
    base = _best(lambda: march_numpy(occ, 0.05, 10.0, 10.0, beams, 10.0), 5, repeat)
    row("laser 361 beams, 400x400 map", "numpy ray marching (1/4 cell)", base, base)
    row("laser 361 beams, 400x400 map", "mssr World.raycast (numba grid traversal)",
        _best(lambda: m.raycast(10.0, 10.0, beams, 81.0, z=0.4), 200, repeat), base)
    cone = np.linspace(-0.26, 0.26, 25)
    slopes = np.tile(np.tan(np.linspace(-0.26, 0.26, 5)), 5)
    base = _best(lambda: raycast_numpy(w, 1.35, 3.15, cone), 1000, repeat)
    row("sonar cone, 25 rays", "numpy (walls and circles only, level)", base, base)
    row("sonar cone, 25 rays", "mssr World.raycast (numba, up and down)",
        _best(lambda: w.raycast(1.35, 3.15, cone, z=0.2, slopes=slopes), 1000, repeat), base)
    pose = (1.0, 3.0, 0.3)
    base = _best(lambda: contact_numpy(w, pose), 500, repeat)
    row("body contact test", "numpy (64 outline points)", base, base)
    row("body contact test", "mssr World.contact (numba polygons)",
        _best(lambda: w.contact(BODY, pose), 2000, repeat), base)
    return {"area": AREA, "python": platform.python_version(), "rows": rows}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--repeat", type=int, default=7, help="rounds per measurement (best kept)")
    args = p.parse_args(argv)
    res = run(max(1, args.repeat))
    if args.json:
        print(json.dumps(res))
        return 0
    for r in res["rows"]:
        print(f"{r['measurement']:<40} {r['implementation']:<45} {r['us']:>10.2f} us "
              f"{r['ratio']:>7.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
