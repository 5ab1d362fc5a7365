"""mssr.control: the clock and the driver source a real robot's loop uses."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from mssr.control import Clock, DriverSource, MeasurementSource, PeriodicClock
from mssr.drivers.board import MssrBoard
from mssr.errors import ConfigurationError
from mssr.kinematics import DiffDriveGeometry
from mssr.sim.board import SimulatedBoard
from mssr.sim.robot import SimClock, SimulatedRobot
from mssr.sim.world import World
from mssr.transport import virtual_serial_pair


def test_control_and_the_pipeline_import_no_simulator_and_no_driver() -> None:
    code = (
        "import sys, mssr.control, mssr.fusion.pipeline; "
        "print(sorted(m for m in sys.modules if m.startswith(('mssr.sim', 'mssr.drivers', "
        "'pymodbus', 'cv2'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


class _FakeTime:
    """A monotonic clock that moves only when slept on (or pushed by the test)."""

    def __init__(self) -> None:
        self.t = 100.0
        self.slept: list[float] = []

    def monotonic(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.t += s


def test_periodic_clock_keeps_to_its_grid_and_counts_overruns() -> None:
    ft = _FakeTime()
    c = PeriodicClock(0.1, monotonic=ft.monotonic, sleep=ft.sleep)
    assert isinstance(c, Clock)
    assert c.dt == 0.1
    ft.t += 0.03  # the loop's work took 30 ms
    assert c.tick() == pytest.approx(0.1)
    assert ft.slept == [pytest.approx(0.07)]
    ft.t += 0.15  # 50 ms late for the second period's end: no sleep, one overrun
    assert c.tick() == pytest.approx(0.25)
    assert c.overruns == 1
    assert len(ft.slept) == 1
    ft.t += 0.01  # the third period still ends on the grid, at 0.3 s
    c.tick()
    assert c.now == pytest.approx(0.3)
    ft.t += 0.5  # a whole period behind: the schedule restarts from here
    c.tick()
    assert c.overruns == 2
    ft.t += 0.02
    c.tick()
    assert c.now == pytest.approx(0.9)  # 0.8 (restart) + one period
    with pytest.raises(ConfigurationError, match="dt"):
        PeriodicClock(0.0)


class _BoardTime:
    """Simulated time that moves the board simulator (and so the robot) at each tick."""

    def __init__(self, sim: SimulatedBoard, dt: float) -> None:
        self._sim = sim
        self._clock = SimClock(dt)

    @property
    def dt(self) -> float:
        return self._clock.dt

    @property
    def now(self) -> float:
        return self._clock.now

    def tick(self) -> float:
        self._sim.advance(self._clock.dt)
        return self._clock.tick()


def test_driver_source_on_open_drivers() -> None:
    geo = DiffDriveGeometry()
    robot = SimulatedRobot(World.rectangle(), pose=(2.0, 3.0, 0.0))
    with (
        virtual_serial_pair() as pair,
        SimulatedBoard(pair.a, robot, geometry=geo) as sim,
        MssrBoard(pair.b, geometry=geo) as board,
    ):
        with pytest.raises(ConfigurationError, match="laser_every"):
            DriverSource(board, clock=_BoardTime(sim, 0.1), laser_every=0)
        src = DriverSource(board, clock=_BoardTime(sim, 0.1))
        assert isinstance(src, MeasurementSource)
        assert src.laser_angles is None
        r0 = src.reset()
        assert r0.truth is None  # a real robot's source knows no truth
        assert r0.gps_xy is None
        assert r0.laser is None
        assert r0.sonar is not None
        assert len(r0.sonar) == 8
        for _ in range(10):
            r = src.step(0.3, 0.3)
        assert r.t == pytest.approx(1.0)
        # About 1 s at 0.3 m/s on 5 cm wheels (after the PID's spin-up): ~ 0.95 rev.
        assert 300 < r.ticks_right - r0.ticks_right < 520
        assert abs(r.compass_yaw) < math.radians(3.0)  # the board's relayed bearing: east
        assert robot.pose[0] > 2.2
        st = src.stats
        assert st.steps == 10
        assert st.compass_missing == 0
        assert 3 <= st.commands_sent <= 5  # deadband: re-sent only to feed the watchdog
        src.close()
        assert not board.closed  # the drivers stay the caller's
        src.close()  # idempotent
        for _ in range(10):
            sim.advance(0.1)
        moved = robot.pose[0]
        sim.advance(0.5)
        assert robot.pose[0] == pytest.approx(moved, abs=1e-3)  # stopped
