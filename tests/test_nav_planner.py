"""mssr.control.planner: A* on the inflated grid, checked against a plain Dijkstra."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from mssr.control.planner import GridPlanner, path_length, plan_path
from mssr.errors import ConfigurationError
from mssr.perception import GridMap

RES = 0.1


def _dijkstra(occ: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> float:
    """Shortest 8-connected path (cells) without cutting an occupied cell's corner."""
    h, w = occ.shape
    dist = np.full((h, w), np.inf)
    dist[s] = 0.0
    pq = [(0.0, s)]
    while pq:
        d, (r, c) = heapq.heappop(pq)
        if d > dist[r, c]:
            continue
        if (r, c) == g:
            return d
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr == dc == 0) or not (0 <= rr < h and 0 <= cc < w) or occ[rr, cc]:
                    continue
                if dr and dc and (occ[r, cc] or occ[rr, c]):
                    continue
                nd = d + (math.sqrt(2.0) if dr and dc else 1.0)
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(pq, (nd, (rr, cc)))
    return math.inf


def _cells_touched(points: np.ndarray, res: float) -> set[tuple[int, int]]:
    u = np.linspace(0.0, 1.0, 400)[:, None, None]
    p, q = points[:-1][None], points[1:][None]
    xy = np.floor((p + (q - p) * u) / res).astype(int).reshape(-1, 2)
    return {(int(r), int(c)) for c, r in np.unique(xy, axis=0)}


def test_plans_match_dijkstra_and_never_enter_an_occupied_cell() -> None:
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(80):
        occ = rng.random((16, 20)) < 0.3
        grid = GridMap(np.where(occ, 100, 0).astype(np.int8), RES)
        free = np.argwhere(~occ)
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        # anywhere in the cells (the centres every other time)
        fa, fb = (rng.uniform(0.01, 0.99, 2), rng.uniform(0.01, 0.99, 2)) if _ % 2 else (
            np.full(2, 0.5), np.full(2, 0.5))
        start = ((a[1] + fa[0]) * RES, (a[0] + fa[1]) * RES)
        goal = ((b[1] + fb[0]) * RES, (b[0] + fb[1]) * RES)
        res = plan_path(grid, start, goal)
        # the shortest 8-connected path between the cells' centres, joined to the points
        ends = math.hypot(*(fa - 0.5)) * RES + math.hypot(*(fb - 0.5)) * RES
        best = _dijkstra(occ, (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))) * RES + ends
        assert res.ok == math.isfinite(best), res.reason
        if not res.ok:
            assert "unreachable" in res.reason
            continue
        found += 1
        assert res.length_m <= best + 1e-9
        assert tuple(res.points[0]) == start
        assert tuple(res.points[-1]) == goal
        assert res.length_m == pytest.approx(path_length(res.points))
        assert not any(occ[r, c] for r, c in _cells_touched(res.points, RES))
    assert found > 20


def test_exact_off_centre_end_points_and_any_angle_shortcut() -> None:
    grid = GridMap(np.zeros((30, 40), dtype=np.int8), 0.05, (-1.0, -0.5))
    res = plan_path(grid, (-0.93, -0.41), (0.87, 0.93))
    # open space: one straight segment between the exact points
    assert res.points.tolist() == [[-0.93, -0.41], [0.87, 0.93]]
    assert res.length_m == pytest.approx(math.hypot(1.8, 1.34))


def test_inflation_keeps_the_robot_off_the_wall() -> None:
    data = np.zeros((40, 60), dtype=np.int8)
    data[0:28, 30] = 100  # a wall with a 1.1 m gap at the top (rows 28..38)
    data[39, :] = 100  # and the top wall
    grid = GridMap(data, RES)
    p = GridPlanner(grid, radius=0.45)
    res = p.plan((1.0, 1.0), (5.0, 1.0))
    assert res.ok
    wall_x = 3.0
    # every path point's disc of 0.45 m clears the wall cells
    for x, y in res.points:
        assert not (abs(x - (wall_x + 0.05)) < 0.45 + 0.05 and y < 2.8 + 0.45)
    assert all(p.segment_free(a, b) for a, b in zip(res.points[:-1], res.points[1:],
                                                    strict=True))
    # a gap narrower than the robot: unreachable, with the reason
    narrow = GridPlanner(grid, radius=0.65).plan((1.0, 1.0), (5.0, 1.0))
    assert not narrow.ok
    assert "unreachable" in narrow.reason
    assert "0.65 m" in narrow.reason


def test_no_path_reasons() -> None:
    data = np.zeros((20, 20), dtype=np.int8)
    data[10, 10] = 100
    grid = GridMap(data, RES, (0.0, 0.0))
    assert "outside the map" in plan_path(grid, (-1.0, 0.5), (1.5, 1.5)).reason
    assert "goal (5, 1) is outside" in plan_path(grid, (0.5, 0.5), (5.0, 1.0)).reason
    assert "occupied cell" in plan_path(grid, (1.05, 1.05), (0.5, 0.5)).reason
    assert "within 0.3 m" in plan_path(grid, (0.5, 0.5), (1.2, 1.05), radius=0.3).reason
    start_near = plan_path(grid, (1.2, 1.05), (0.5, 0.5), radius=0.3)
    assert "start" in start_near.reason
    # escaping a start inside the inflation band: the first move leaves it
    esc = plan_path(grid, (1.2, 1.05), (1.9, 1.9), radius=0.3, escape_start=True)
    assert esc.ok
    assert tuple(esc.points[0]) == (1.2, 1.05)
    res = plan_path(grid, (0.5, 0.5), (0.5, 0.5))
    assert res.ok
    assert res.length_m == 0.0
    with pytest.raises(ConfigurationError, match="start"):
        plan_path(grid, (0.5,), (0.5, 0.5))  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="radius"):
        GridPlanner(grid, radius=-1.0)


def test_unknown_cells() -> None:
    data = np.full((10, 30), -1, dtype=np.int8)
    grid = GridMap(data, RES)
    assert plan_path(grid, (0.5, 0.5), (2.5, 0.5)).ok
    assert not plan_path(grid, (0.5, 0.5), (2.5, 0.5), unknown_is_free=False).ok


@pytest.mark.kernel
def test_line_of_sight_kernel_corner_rule() -> None:
    from mssr.control.planner_kernels import line_of_sight

    blocked = np.zeros(9, dtype=np.uint8)
    blocked[1] = 1  # cell (0, 1) of a 3 x 3 grid
    # the diagonal from (0.5, 0.5)-ish through the corner (1, 1) touches cell (0, 1)
    assert not line_of_sight(blocked, 3, 3, 0.5, 0.5, 1.5, 1.5)
    assert line_of_sight(blocked, 3, 3, 0.5, 0.5, 0.5, 2.5)
    assert not line_of_sight(blocked, 3, 3, 0.5, 0.5, 2.5, 0.5)


# -- the local planner and the navigator, on a kinematic robot ---------------------------


def _drive(world: object, start: tuple[float, float, float], goal: tuple[float, float],
           *, prior: GridMap | None = None, max_t: float = 60.0
           ) -> tuple[object, int, float]:
    """Run Navigator + CollisionMonitor on a kinematic robot with a simulated 2D laser in
    ``world`` (a mssr.sim.world.World); returns (final NavState, contacts, time s)."""
    from mssr.control.monitor import MSSR_FOOTPRINT, CollisionMonitor
    from mssr.control.navigator import Navigator
    from mssr.messages import Header, LaserScan
    from mssr.perception import Obstacles, OccupancyGridMap, scan_points

    ang = np.radians(np.arange(-90.0, 90.5, 2.0))
    fp = np.array(MSSR_FOOTPRINT)
    nav, mon = Navigator(), CollisionMonitor()
    xmin, ymin, xmax, ymax = world.bounds  # type: ignore[attr-defined]
    grid = (OccupancyGridMap.like(prior) if prior is not None else
            OccupancyGridMap(xmax - xmin + 1.0, ymax - ymin + 1.0, 0.05,
                             (xmin - 0.5, ymin - 0.5)))
    x, y, th = start
    nav.set_goal(*goal)
    snap, contacts, t, k = None, 0, 0.0, 0
    st = nav.state
    while t < max_t:
        r = world.raycast(x, y, th + ang, 8.0)  # type: ignore[attr-defined]
        scan = LaserScan(Header(0, "laser"), ang[0], ang[-1], ang[1] - ang[0], 0.0, 0.1, 0.05,
                         8.0, r.astype(np.float32))
        sp = scan_points(scan, None, (x, y, th))
        obs = Obstacles(sp.base, np.zeros(len(sp), dtype=np.uint8))
        grid.add_scan(sp)
        if k % 10 == 0:
            snap = grid.snapshot()
        v, w, st = nav.step(t, (x, y, th), obs, snap)
        if st.state in ("reached", "failed"):
            break
        v, w, _ = mon.filter(v, w, obs)
        dt = 0.1
        if abs(w) > 1e-9:
            nx = x + v / w * (math.sin(th + w * dt) - math.sin(th))
            ny = y - v / w * (math.cos(th + w * dt) - math.cos(th))
        else:
            nx, ny = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
        if world.contact(fp, (nx, ny, th + w * dt)) is not None:  # type: ignore[attr-defined]
            contacts += 1
        else:
            x, y = nx, ny
        th += w * dt
        t += dt
        k += 1
    return st, contacts, t


def test_navigator_reaches_a_goal_around_clutter() -> None:
    from mssr.sim.world import Box, Cylinder, World

    world = World.rectangle(7.0, 4.0).with_obstacles(
        [Box(3.5, 2.0, 0.8, 1.2, 1.0), Cylinder(5.2, 1.2, 0.25, 1.0),
         Box(1.8, 0.6, 0.4, 0.4, 0.2)])
    st, contacts, t = _drive(world, (1.0, 2.0, 0.0), (6.2, 2.0))
    assert st.state == "reached", st  # type: ignore[attr-defined]
    assert contacts == 0
    assert st.path_length_m > 0  # type: ignore[attr-defined]
    assert t < 45.0


def test_navigator_unreachable_goal_fails_quickly_with_a_reason() -> None:
    from mssr.control.navigator import Navigator
    from mssr.perception import Obstacles

    data = np.zeros((40, 60), dtype=np.int8)
    data[:, 30] = 100  # a wall across the whole map
    prior = GridMap(data, RES)
    nav = Navigator()
    nav.set_goal(5.0, 2.0)
    v, w, st = nav.step(0.0, (1.0, 2.0, 0.0), Obstacles.empty(), prior)
    assert (v, w, st.state) == (0.0, 0.0, "failed")
    assert "unreachable" in st.reason
    nav.set_goal(3.02, 2.0)  # in the wall
    _, _, st = nav.step(0.0, (1.0, 2.0, 0.0), Obstacles.empty(), prior)
    assert st.state == "failed"
    assert "occupied" in st.reason
    nav.set_goal(2.0, 2.0, 1.0)
    nav.cancel()
    assert nav.step(0.1, (1.0, 2.0, 0.0), Obstacles.empty(), prior)[2].state == "idle"


def test_navigator_dead_end_learnt_from_the_laser_fails_with_a_reason() -> None:
    from mssr.sim.world import World

    # a closed room: the goal lies outside its walls, the live map learns it is unreachable
    world = World.rectangle(4.0, 3.0)
    prior = GridMap(np.full((50, 80), -1, dtype=np.int8), RES, (-1.0, -1.0))
    st, contacts, t = _drive(world, (1.0, 1.5, 0.0), (6.0, 1.5), prior=prior, max_t=30.0)
    assert st.state == "failed"  # type: ignore[attr-defined]
    assert "unreachable" in st.reason  # type: ignore[attr-defined]
    assert contacts == 0
    assert t < 10.0


def test_goal_inside_the_inflation_band_is_joined_by_the_shortest_way() -> None:
    data = np.zeros((20, 30), dtype=np.int8)
    data[:, 20] = 100
    grid = GridMap(data, RES)
    near = (1.85, 1.0)  # 0.15 m from the wall, inside a 0.3 m band
    assert "within 0.3 m" in plan_path(grid, (0.5, 1.0), near, radius=0.3).reason
    res = plan_path(grid, (0.5, 1.0), near, radius=0.3, escape_goal=True)
    assert res.ok
    assert tuple(res.points[-1]) == near
    assert 1.35 <= res.length_m <= 1.35 * 1.1


def test_navigator_turns_to_the_goal_yaw_and_fails_when_the_turn_is_blocked() -> None:
    from mssr.control.navigator import Navigator
    from mssr.perception import Obstacles

    grid = GridMap(np.zeros((40, 40), dtype=np.int8), RES)
    nav = Navigator()
    nav.set_goal(2.0, 2.0, math.pi / 2)
    v, w, st = nav.step(0.0, (2.05, 2.0, 0.0), Obstacles.empty(), grid)
    assert (v, st.state, st.reason) == (0.0, "driving", "turning to the goal's yaw")
    assert w > 0.0
    assert nav.step(0.1, (2.05, 2.0, 1.5), Obstacles.empty(), grid)[2].state == "reached"
    # the robot never turns (a monitor stops it): failed, with the reason
    nav.set_goal(2.0, 2.0, math.pi / 2)
    t = 0.0
    while nav.active and t < 20.0:
        st = nav.step(t, (2.05, 2.0, 0.0), Obstacles.empty(), grid)[2]
        t += 0.1
    assert st.state == "failed"
    assert "yaw" in st.reason


def test_navigator_takes_a_new_grid_at_most_every_grid_period() -> None:
    from mssr.control.navigator import Navigator
    from mssr.perception import Obstacles

    data = np.zeros((40, 40), dtype=np.int8)
    nav = Navigator()
    nav.set_goal(3.5, 3.5)
    for k in range(20):  # a fresh snapshot every 100 ms cycle, for 2 s
        nav.step(0.1 * k, (0.5, 0.5, 0.0), Obstacles.empty(), GridMap(data, RES))
    assert 4 <= nav.grid_updates <= 6  # one per 0.5 s


def test_max_escape_refuses_a_long_way_through_the_band() -> None:
    data = np.full((20, 60), 100, dtype=np.int8)
    data[8:12, 1:59] = 0  # a 0.4 m corridor: all of it inside a 0.3 m band
    data[2:18, 50:59] = 0  # opening into a room at its far end
    grid = GridMap(data, RES)
    start, goal = (0.5, 1.0), (5.45, 1.0)
    far = plan_path(grid, start, goal, radius=0.3, escape_start=True)
    assert far.ok  # along the whole corridor inside the band
    near = plan_path(grid, start, goal, radius=0.3, escape_start=True, max_escape=0.3)
    assert not near.ok
    assert "more than 0.3 m into the inflation band" in near.reason
