"""mssr.control.monitor: stop / slowdown / approach against obstacle points in base_link."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mssr.control.monitor import (
    MSSR_FOOTPRINT,
    CollisionMonitor,
    MonitorParams,
    footprint_radius,
)
from mssr.errors import ConfigurationError
from mssr.perception import Obstacles, ObstacleSource

WALL_X = 2.0


def _wall(x_robot: float, source: ObstacleSource = ObstacleSource.LASER) -> Obstacles:
    """A wall across the robot's way at x = 2 m, seen from the robot at (x_robot, 0, 0)."""
    pts = np.column_stack([np.full(81, WALL_X - x_robot), np.linspace(-2.0, 2.0, 81)])
    return Obstacles(pts, np.full(81, source, dtype=np.uint8))


def _drive_at_wall(mon: CollisionMonitor, v_cmd: float, cycles: int = 120) -> tuple[float, list]:
    x, states = 0.0, []
    for _ in range(cycles):
        v, _, st = mon.filter(v_cmd, 0.0, _wall(x))
        x += v * 0.1  # 100 ms cycles
        states.append(st)
    return x, states


def test_full_speed_at_a_wall_stops_before_contact() -> None:
    mon = CollisionMonitor()
    x, states = _drive_at_wall(mon, 0.3)
    gap = WALL_X - (x + 0.35)  # the footprint's front edge
    assert 0.0 < gap <= 0.06
    assert states[-1].action == "stop"
    assert states[-1].sensor == "laser"
    assert states[-1].nearest_m == pytest.approx(gap)
    assert mon.stops == 1
    # it slowed on the way (approach), not only at the end
    assert any(s.action == "slow" and s.reason.startswith("approach") for s in states)


def test_approach_never_reaches_the_obstacle_for_any_speed() -> None:
    for v_cmd in (0.05, 0.3, 1.0, 3.0):
        x, _ = _drive_at_wall(CollisionMonitor(), v_cmd, cycles=150)
        assert x + 0.35 < WALL_X


def test_slowdown_zone_slows() -> None:
    mon = CollisionMonitor(MonitorParams(slowdown_margin=0.5, slowdown_ratio=0.4,
                                         time_before_collision=0.0))
    # obstacle 0.3 m from the front edge: in the slowdown zone, outside the stop zone
    v, w, st = mon.filter(0.3, 0.2, _wall(WALL_X - 0.65, ObstacleSource.SONAR))
    assert (v, w) == pytest.approx((0.12, 0.08))
    assert st.action == "slow"
    assert st.sensor == "sonar"
    assert st.reason.startswith("slowdown zone")
    # moving away from it is not slowed
    v, _, st = mon.filter(-0.3, 0.0, _wall(WALL_X - 0.65))
    assert (v, st.action) == (-0.3, "free")
    # far away: free
    v, _, st = mon.filter(0.3, 0.0, _wall(0.0))
    assert (v, st.action) == (0.3, "free")


def test_reversing_out_and_turning_away_stay_possible() -> None:
    mon = CollisionMonitor()
    x, _ = _drive_at_wall(mon, 0.3)
    near = _wall(x)
    assert mon.filter(0.3, 0.0, near)[:2] == (0.0, 0.0)
    v, w, st = mon.filter(-0.2, 0.0, near)  # reversing out
    assert v < 0.0
    assert st.action == "slow"
    v, w, _ = mon.filter(-0.2, 0.3, near)  # backing off while turning away
    assert v < 0.0
    assert w > 0.0
    # an obstacle at the front-left corner: turning right (away) while driving on passes
    side = Obstacles(np.array([[0.3, 0.38], [0.34, 0.38]]), np.zeros(2, dtype=np.uint8))
    v, w, _ = mon.filter(0.2, -0.5, side)
    assert v > 0.0
    assert w < 0.0
    # turning in place towards it (the square's corner would sweep into it): stopped
    assert mon.filter(0.0, 1.0, side)[:2] == (0.0, 0.0)


def test_no_data_blocks_forward_only_and_bad_input() -> None:
    mon = CollisionMonitor()
    assert mon.filter(0.3, 0.5, None)[:2] == (0.0, 0.5)
    assert mon.filter(-0.3, 0.5, None)[:2] == (-0.3, 0.5)
    v, w, st = mon.filter(0.3, 0.0, Obstacles.empty())
    assert (v, w, st.action) == (0.3, 0.0, "free")
    assert st.as_dict()["nearest_m"] is None
    with pytest.raises(ConfigurationError, match="v"):
        mon.filter(math.nan, 0.0, None)
    with pytest.raises(ConfigurationError, match="Obstacles"):
        mon.filter(0.1, 0.0, np.zeros((3, 2)))  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="base_link"):
        MonitorParams(footprint=((1.0, 1.0), (2.0, 1.0), (2.0, 2.0)))
    with pytest.raises(ConfigurationError, match="slowdown_margin"):
        MonitorParams(stop_margin=0.3, slowdown_margin=0.1)
    assert footprint_radius(MSSR_FOOTPRINT) == pytest.approx(0.35 * math.sqrt(2))


@pytest.mark.kernel
def test_signed_distance_kernel() -> None:
    from mssr.control.monitor_kernels import signed_distance

    sq = np.array(MSSR_FOOTPRINT)
    assert signed_distance(0.0, 0.0, sq) == pytest.approx(-0.35)
    assert signed_distance(0.45, 0.0, sq) == pytest.approx(0.1)
    assert signed_distance(0.45, 0.45, sq) == pytest.approx(0.1 * math.sqrt(2))


def test_min_points_rejects_a_lone_point() -> None:
    one = Obstacles(np.array([[0.5, 0.0]]), np.zeros(1, dtype=np.uint8))
    mon = CollisionMonitor(MonitorParams(min_points=3, time_before_collision=0.0))
    v, _, st = mon.filter(0.3, 0.0, one)  # one noisy point 0.15 m ahead: ignored
    assert (v, st.action) == (0.3, "free")
    three = Obstacles(np.array([[0.5, 0.0], [0.5, 0.05], [0.5, -0.05]]),
                      np.zeros(3, dtype=np.uint8))
    v, _, st = mon.filter(0.3, 0.0, three)
    assert st.action == "slow"
    assert v == pytest.approx(0.15)
