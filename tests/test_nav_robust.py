"""Navigation in tight places (issue 22's independent worlds): fast, small cases."""

from __future__ import annotations

import numpy as np

from mssr.control.local_planner import DwaParams, DwaPlanner
from mssr.control.monitor import CollisionMonitor
from mssr.perception import Obstacles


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
