"""mssr.control's command sources, the sonar guard's hysteresis and the limits."""

from __future__ import annotations

import math

import pytest

from mssr.control import (
    LatestCommand,
    ScriptedCommands,
    SonarGuard,
    VelocityCommand,
    clamp_wheel_speeds,
)
from mssr.drivers.board.regmap import SONAR_MOUNTS
from mssr.errors import ConfigurationError
from mssr.messages import Header, RadiationType, Range, SonarSweep


def sweep(front: float, others: float = math.inf) -> SonarSweep:
    ranges = tuple(
        Range(Header(0, m.name), RadiationType.ULTRASOUND, 0.5, 0.04, 4.0,
              front if abs(m.yaw) < 0.1 else others)
        for m in SONAR_MOUNTS
    )
    return SonarSweep(Header(0, "base_link"), ranges, 1, False)


def test_guard_stops_forward_motion_with_hysteresis() -> None:
    g = SonarGuard(0.3, 0.4)
    assert g.ahead == (0, 1)  # the two front sonars
    assert not g.update(sweep(1.0))
    assert g.apply(0.2, 0.1) == (0.2, 0.1)
    assert g.update(sweep(0.29))  # nearer than stop_distance: blocked
    assert g.apply(0.2, 0.1) == (0.0, 0.1)  # turning stays allowed
    assert g.apply(-0.1, 0.0) == (-0.1, 0.0)  # so does reversing
    assert g.update(sweep(0.35))  # between the thresholds: still blocked
    assert g.update(sweep(0.40))
    assert not g.update(sweep(0.41))  # past clear_distance: free
    assert not g.update(sweep(0.35))  # between the thresholds: still free
    assert g.stops == 1
    assert g.update(sweep(0.1))
    assert g.stops == 2


def test_guard_ignores_obstacles_behind_and_fails_safe_without_data() -> None:
    g = SonarGuard(0.3, 0.4)
    assert not g.update(sweep(math.inf, others=0.05))  # close walls beside and behind
    assert g.update(None)  # the sensor board is silent: blocked
    assert math.isnan(g.nearest)
    assert not g.update(sweep(math.inf))  # no echo ahead: free
    assert g.update(sweep(math.nan))  # not measured yet counts as no data: blocked
    off = SonarGuard(0.0, 0.0)
    assert not off.enabled
    assert not off.update(None)


def test_guard_refuses_clear_below_stop() -> None:
    with pytest.raises(ConfigurationError, match="clear_distance"):
        SonarGuard(0.5, 0.4)


def test_clamp_keeps_the_curvature() -> None:
    kw = {"wheelbase": 0.6, "max_wheel_speed": 0.5, "max_speed": 0.3, "max_turn_rate": 1.0}
    assert clamp_wheel_speeds(0.2, 0.1, **kw) == (0.2, 0.1)
    vr, vl = clamp_wheel_speeds(0.6, 0.6, **kw)  # too fast: max_speed
    assert (vr, vl) == pytest.approx((0.3, 0.3))
    vr, vl = clamp_wheel_speeds(0.6, -0.6, **kw)  # spinning: turn rate 2 rad/s -> 1
    assert (vr - vl) / 0.6 == pytest.approx(1.0)
    assert vr == pytest.approx(-vl)
    vr, vl = clamp_wheel_speeds(0.8, 0.4, **kw)
    assert vr / vl == pytest.approx(2.0)
    assert max(vr, vl) <= 0.5
    with pytest.raises(ConfigurationError, match="v_right"):
        clamp_wheel_speeds(math.nan, 0.0, **kw)


def test_scripted_commands_play_from_the_first_call() -> None:
    s = ScriptedCommands([(1.0, 0.2, 0.0), (0.5, 0.0, 0.5)])
    assert s.command(10.0) == VelocityCommand(0.2, 0.0)
    assert s.command(10.99) == VelocityCommand(0.2, 0.0)
    assert s.command(11.2) == VelocityCommand(0.0, 0.5)
    assert s.command(11.5) is None
    with pytest.raises(ConfigurationError, match="duration"):
        ScriptedCommands([(0.0, 0.1, 0.0)])


def test_latest_command_expires_after_hold() -> None:
    now = [100.0]
    c = LatestCommand(hold=0.5, clock=lambda: now[0])
    assert c.command(100.0) is None
    c.push(0.1, -0.2)
    assert c.command(100.4) == VelocityCommand(0.1, -0.2)
    assert c.command(100.6) is None  # the commander fell silent: stand still
    c.push(0.1, 0.0)
    c.stop()
    assert c.command(100.0) is None
    with pytest.raises(ConfigurationError, match="v"):
        c.push(math.inf, 0.0)
