from __future__ import annotations

import math

import pytest

from mssr.errors import ConfigurationError
from mssr.sim.robot import SimClock, SimulatedRobot


def test_straight_line_travel_matches_wheel_rotation() -> None:
    r = SimulatedRobot(pose=(1.0, 2.0, 0.0))
    r.set_wheel_rates(6.0, 6.0)  # 6 rad/s * 0.05 m = 0.3 m/s
    for _ in range(10):
        s = r.advance(0.1)
    assert s.x == pytest.approx(1.3)
    assert s.y == pytest.approx(2.0)
    assert s.phi_right == pytest.approx(6.0)


def test_turn_in_place_and_circle_closure() -> None:
    r = SimulatedRobot(pose=(0.0, 0.0, 0.0))
    # v_R = 0.3, v_L = 0.05 m/s: omega = 0.25/0.6 rad/s, radius = v/omega
    r.set_wheel_rates(6.0, 1.0)
    omega = 0.25 / 0.6
    period = 2 * math.pi / omega
    n = 1000
    for _ in range(n):
        s = r.advance(period / n)
    assert s.x == pytest.approx(0.0, abs=1e-9)
    assert s.y == pytest.approx(0.0, abs=1e-9)
    assert s.theta == pytest.approx(0.0, abs=1e-9)


def test_radius_mismatch_curves_a_straight_command() -> None:
    r = SimulatedRobot(radius_scale=(1.0, 0.99))
    r.set_wheel_rates(6.0, 6.0)
    for _ in range(50):
        s = r.advance(0.1)
    assert s.theta > 0.0  # the smaller left wheel turns the robot to the left


def test_slip_is_seeded() -> None:
    a = SimulatedRobot(slip_std=0.05, seed=3)
    b = SimulatedRobot(slip_std=0.05, seed=3)
    for r in (a, b):
        r.set_wheel_rates(6.0, 5.0)
        for _ in range(20):
            r.advance(0.1)
    assert a.pose == b.pose


def test_bad_arguments() -> None:
    with pytest.raises(ConfigurationError, match="wheel_radius"):
        SimulatedRobot(wheel_radius=0.0)
    r = SimulatedRobot()
    with pytest.raises(ConfigurationError, match="nan"):
        r.set_wheel_rates(math.nan, 0.0)
    with pytest.raises(ConfigurationError, match="dt"):
        SimClock(dt=0.0)


def test_clock_runs_faster_than_real_time() -> None:
    c = SimClock(0.1)
    for _ in range(100):
        c.tick()
    assert c.now == pytest.approx(10.0)
    assert c.now_ns == 10_000_000_000
