"""Navigation in tight places (issue 22's independent worlds): fast, small cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mssr.control.local_planner import DwaParams, DwaPlanner
from mssr.control.monitor import CollisionMonitor
from mssr.control.navigator import Navigator, NavigatorParams
from mssr.control.planner import GridPlanner, path_length, plan_path
from mssr.perception import GridMap, Obstacles


def _wall(y: float, x0: float = -1.0, x1: float = 2.0, step: float = 0.05) -> np.ndarray:
    xs = np.arange(x0, x1 + 1e-9, step)
    return np.column_stack([xs, np.full(xs.shape, y)])


def test_dwa_inside_its_safety_margin_moves_on_without_getting_closer() -> None:
    # the body's right side 4 cm from a wall (nearer than the 6 cm safety margin): the
    # planner must still find a command (slide along, turn away), and the monitor must
    # let it pass (it does not bring the body closer)
    wall = _wall(-0.39)
    obs = Obstacles(wall, np.zeros(wall.shape[0], dtype=np.uint8))
    dwa = DwaPlanner(DwaParams())
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    lp = dwa.compute((0.0, 0.0, 0.0), (0.2, 0.0), path, obs)
    assert lp.ok
    assert lp.v > 0.0
    assert lp.clearance_m >= 0.04 - 1e-6
    v, _, st = CollisionMonitor().filter(lp.v, lp.omega, obs)
    assert st.action != "stop"
    assert v > 0.0


def _grid(w: float, h: float, res: float = 0.05) -> np.ndarray:
    return np.zeros((round(h / res), round(w / res)), dtype=np.int8)


def _fill(data: np.ndarray, x0: float, y0: float, x1: float, y1: float,
          res: float = 0.05) -> None:
    data[round(y0 / res):round(y1 / res), round(x0 / res):round(x1 / res)] = 100


@pytest.mark.kernel  # the distance transform, the costly A* and smoothing, also without JIT
def test_cost_gradient_keeps_the_path_in_the_middle_of_a_corridor() -> None:
    # a 1.2 m corridor (y 0.5 .. 1.7): the straight line from an off-centre start to an
    # off-centre goal is a shortest path; with the cost gradient the path keeps the middle
    data = _grid(5.0, 2.2)
    _fill(data, 0.0, 0.0, 5.0, 0.5)
    _fill(data, 0.0, 1.7, 5.0, 2.2)
    grid = GridMap(data, 0.05)
    start, goal = (0.6, 0.98), (4.4, 0.98)
    plain = plan_path(grid, start, goal, radius=0.45)
    assert plain.ok
    assert plain.points.shape[0] == 2  # the straight line, 2 cm from the band's edge
    costly = plan_path(grid, start, goal, radius=0.45, cost_radius=0.9)
    assert costly.ok
    pts = costly.points
    xs = np.linspace(1.5, 3.5, 9)
    assert np.all(np.abs(np.interp(xs, pts[:, 0], pts[:, 1]) - 1.1) <= 0.05)
    planner = GridPlanner(grid, radius=0.45)
    assert all(planner.segment_free(a, b) for a, b in itertools.pairwise(pts))
    assert costly.length_m <= 1.05 * plain.length_m


def test_navigator_takes_a_one_metre_door_not_the_long_way_round() -> None:
    # a wall across the room with a 1.0 m door (closed to the planning radius, 0.6 m, and
    # to the circumscribed one, 0.5 m; open to the inscribed one + 10 cm) near the
    # straight line and a 2 m gap at its far end: the door is the way
    data = _grid(8.0, 6.0)
    _fill(data, 3.9, 0.0, 4.1, 1.0)
    _fill(data, 3.9, 2.0, 4.1, 4.0)
    grid = GridMap(data, 0.05)
    nav = Navigator()
    nav.set_goal(6.0, 1.5)
    _, _, st = nav.step(0.0, (2.0, 1.5, 0.0), Obstacles.empty(), grid)
    assert st.state == "driving"
    assert nav.path is not None
    assert path_length(nav.path) < 4.5  # through the door (4 m), not round (8.4 m)
    planner = GridPlanner(grid, radius=0.35)
    p = nav.path
    assert all(planner.segment_free(a, b) for a, b in itertools.pairwise(p))


def test_a_replan_from_deep_in_the_inflation_band_keeps_the_last_plan() -> None:
    # the robot squeezed between two boxes 0.74 m apart (its body fits going straight):
    # its position is deep in every radius's band, which says nothing about the goal
    data = _grid(8.0, 6.0)
    _fill(data, 3.0, 0.5, 5.0, 1.63)
    _fill(data, 3.0, 2.37, 5.0, 3.5)
    grid = GridMap(data, 0.05)
    nav = Navigator()
    nav.set_goal(7.0, 2.0)
    _, _, st = nav.step(0.0, (2.0, 2.0, 0.0), Obstacles.empty(), grid)
    assert st.state == "driving"
    for k in range(1, 5):
        _, _, st = nav.step(1.1 * k, (4.0, 2.0, 0.0), Obstacles.empty(), grid)
        assert st.state == "driving", st.reason


def _stuck_commands(data: np.ndarray) -> list[float]:
    """The navigator's speeds for a robot that never moves (a recovery follows)."""
    nav = Navigator(NavigatorParams(progress_timeout=1.0))
    nav.set_goal(4.0, 2.0)
    grid = GridMap(data, 0.05)
    out = []
    for k in range(80):
        v, _, _ = nav.step(0.1 * k, (2.0, 2.0, 0.0), Obstacles.empty(), grid)
        out.append(v)
    return out


def test_a_recovery_backs_off_only_into_what_the_map_has_seen_free() -> None:
    seen = _grid(6.0, 4.0)
    assert min(_stuck_commands(seen)) < 0.0  # the back-off, behind is seen free
    unseen = seen.copy()
    unseen[:, :round(1.7 / 0.05)] = -1  # nothing seen behind the body (x < 1.7 m)
    speeds = _stuck_commands(unseen)
    assert min(speeds) >= 0.0
    assert max(speeds) > 0.0
