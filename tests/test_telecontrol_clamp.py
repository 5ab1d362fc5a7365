"""No command can end the run (issue 23, item 1): every finite velocity command, however
large, tiny or subnormal, maps to clamped finite wheel speeds; the runtime's one path from a
:class:`VelocityCommand` to the wheels goes through :func:`command_wheel_speeds`."""

from __future__ import annotations

import math
import random
import struct
import sys
import threading
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from tests.test_telecontrol_link import (
    free_port,
    operator_cfg,
    robot_cfg,
    wait_for,
    zconfig,
    zenoh_runtime,
)

from mssr.control.commands import VelocityCommand, clamp_wheel_speeds, command_wheel_speeds
from mssr.robot.config import paper_config
from mssr.robot.loop import Runtime
from mssr.robot.outputs import CycleRecord
from mssr.telecontrol import RobotLink

__all__ = ["zenoh_runtime"]  # the fixture, used by this module too

LIMITS = {"max_wheel_speed": 0.5, "max_speed": 0.3, "max_turn_rate": 1.0}
WHEELBASE = 0.43
EXTREMES = [0.0, -0.0, 5e-324, -5e-324, sys.float_info.min, 1e-300, 1.0, -1.0, 1e300,
            -1e300, 1.5e308, -1.5e308, sys.float_info.max, -sys.float_info.max]
finite = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.sampled_from(EXTREMES))


def _within(vr: float, vl: float) -> None:
    assert math.isfinite(vr)
    assert math.isfinite(vl)
    assert abs(vr) <= LIMITS["max_wheel_speed"] * (1 + 1e-12)
    assert abs(vl) <= LIMITS["max_wheel_speed"] * (1 + 1e-12)
    assert abs(0.5 * (vr + vl)) <= LIMITS["max_speed"] * (1 + 1e-12)
    assert abs((vr - vl) / WHEELBASE) <= LIMITS["max_turn_rate"] * (1 + 1e-12)


@settings(max_examples=400, deadline=None)
@given(finite, finite)
def test_every_finite_command_maps_to_clamped_finite_wheel_speeds(v: float, w: float) -> None:
    vr, vl = command_wheel_speeds(VelocityCommand(v, w), wheelbase=WHEELBASE, **LIMITS)
    _within(vr, vl)
    # the direction is kept: forward stays forward, a left turn stays left
    if abs(v) > 1e-6 and abs(w) < 1e-12:
        assert math.copysign(1.0, vr + vl) == math.copysign(1.0, v)
    if abs(w) > 1e-6 and abs(v) < 1e-12:
        assert math.copysign(1.0, vr - vl) == math.copysign(1.0, w)


@settings(max_examples=400, deadline=None)
@given(finite, finite)
def test_the_wheel_clamp_never_overflows(vr: float, vl: float) -> None:
    out = clamp_wheel_speeds(vr, vl, wheelbase=WHEELBASE, **LIMITS)
    _within(*out)
    for before, after in zip((vr, vl), out, strict=True):  # no wheel reverses
        assert after == 0 or math.copysign(1.0, after) == math.copysign(1.0, before)
    if 1e-6 < max(abs(vr), abs(vl)) < 1e6 and min(abs(vr), abs(vl)) > 1e-6:
        assert math.isclose(out[0] / out[1], vr / vl, rel_tol=1e-9)  # the curvature kept


def test_a_huge_command_does_not_end_the_run() -> None:
    """The issue's reproduction: linear.x = angular.z = 1.5e308 used to become an infinite
    wheel speed, and the clamp's check raised inside the cycle (the run aborted)."""

    class Huge:
        def command(self, now: float) -> VelocityCommand:
            return VelocityCommand(1.5e308, 1.5e308)

    with Runtime(paper_config().all_simulated(), commands=Huge(),
                 simulated_clock=True) as rt:
        summary = rt.run(1.0)
    assert summary.stop_reason == "duration"
    assert summary.cycles >= 9


def _fuzz_twists(n: int, seed: int) -> list[bytes]:
    """``n`` Twist CDR payloads: huge, tiny, subnormal, ordinary, mixed signs, and one in
    five with a NaN or an infinity somewhere."""
    rng = random.Random(seed)
    finite_pool = [*EXTREMES, 0.3, 2.0, 1e-9, 1e9]
    out = []
    for _ in range(n):
        vals = [rng.choice(finite_pool) * rng.choice((1.0, -1.0)) if rng.random() < 0.7
                else rng.uniform(-1e3, 1e3) for _ in range(6)]
        if rng.random() < 0.2:
            vals[rng.randrange(6)] = rng.choice((math.nan, math.inf, -math.inf))
        out.append(b"\x00\x01\x00\x00" + struct.pack("<6d", *vals))
    return out


def test_a_flood_of_extreme_twists_through_zenoh(zenoh_runtime: None) -> None:
    """10^5 random and extreme Twists from one peer session into a running robot (the
    runtime on a simulated clock paced at real time, RobotLink in this process): none ends
    the run, every one is counted (obeyed or malformed), the wheels stay within the limits,
    and the loop keeps its deadlines (a loose bound: the flood shares the VM's cores)."""
    import zenoh

    n = 100_000
    payloads = _fuzz_twists(n, seed=23)
    port = free_port()
    cfg = paper_config().all_simulated()
    lim = cfg.limits
    targets: list[tuple[float, float]] = []
    summary: list[Any] = []
    with RobotLink(zconfig(robot_cfg(port, robot="fz"))) as link, \
            Runtime(cfg, commands=link.commands, simulated_clock=True, pace=1.0) as rt, \
            zenoh.open(zconfig(operator_cfg(port))) as session:
        rt.publishers.append(link.publisher(rt))

        def keep(rec: CycleRecord) -> None:
            targets.append(rec.wheel_target)

        rt.publishers.append(keep)
        pub = session.declare_publisher(link.settings.key("cmd_vel"),
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        try:
            # the robot's subscriber is known to this session once one command got through
            zero = b"\x00\x01\x00\x00" + bytes(48)
            wait_for(lambda: (pub.put(zero), link.commands.stats.accepted)[1] or None,
                     "a first command")
            counted0 = link.commands.stats
            base = counted0.accepted + counted0.malformed + counted0.refused
            runner = threading.Thread(target=lambda: summary.append(rt.run(3.0)),
                                      name="test-fuzz-runtime")
            runner.start()
            try:
                for data in payloads:
                    pub.put(data)

                def all_counted() -> bool | None:
                    s = link.commands.stats
                    return s.accepted + s.malformed + s.refused - base >= n or None

                wait_for(all_counted, "every command counted", 30.0)
            finally:
                runner.join(30.0)
        finally:
            pub.undeclare()  # type: ignore[no-untyped-call]
    st_ = link.commands.stats
    # every one counted (a warm-up command may still have been on its way at the base)
    assert 0 <= st_.accepted + st_.malformed - (counted0.accepted + counted0.malformed) - n <= 3
    assert st_.malformed > n // 10  # the NaN/inf ones, refused and counted
    assert summary, "the run did not end"
    s = summary[0]
    assert s.stop_reason == "duration"  # not an error
    assert s.cycles >= 0.8 * 3.0 / rt.period
    assert s.deadline_misses <= 0.1 * s.cycles
    assert any(t != (0.0, 0.0) for t in targets)  # the extreme commands were obeyed...
    for vr, vl in targets:  # ...within the limits
        assert math.isfinite(vr)
        assert math.isfinite(vl)
        assert max(abs(vr), abs(vl)) <= lim.max_wheel_speed * (1 + 1e-9)
