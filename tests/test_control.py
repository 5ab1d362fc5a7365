"""mssr.control: the clock and the driver source a real robot's loop uses."""

from __future__ import annotations

import math
import subprocess
import sys
from typing import Any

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


class _RigTime:
    """Simulated time for a board, a streaming LMS and a GPS: each tick advances the
    simulators and waits until each driver has what its simulator sent (deterministic)."""

    def __init__(self, board: Any, lms: Any, gps: Any, lms_drv: Any, gps_drv: Any) -> None:
        self.sims = (board, lms, gps)
        self.drivers = (lms_drv, gps_drv)
        self._clock = SimClock(0.1)
        self.laser_on = True

    @property
    def dt(self) -> float:
        return self._clock.dt

    @property
    def now(self) -> float:
        return self._clock.now

    def tick(self) -> float:
        board, lms, gps = self.sims
        lms_drv, gps_drv = self.drivers
        board.advance(self.dt)
        scans, epochs = lms.scans_sent, gps.epochs_sent
        if self.laser_on:
            lms.advance(self.dt)
        gps.advance(self.dt)
        if lms.scans_sent > scans:
            lms_drv.read(timeout=2.0)
        if gps.epochs_sent > epochs:
            gps_drv.read(timeout=2.0)
        return self._clock.tick()


def test_driver_source_takes_only_new_scans_and_fixes() -> None:
    from mssr.drivers.gps import GpsReceiver
    from mssr.drivers.sick_lms import Lms2xx
    from mssr.sim.gps import SimulatedGps
    from mssr.sim.lms import SimulatedLms

    datum = (48.1371, 11.5754, 520.0)
    geo = DiffDriveGeometry()
    world = World.rectangle()
    robot = SimulatedRobot(world, pose=(2.0, 3.0, 0.0))
    with (
        virtual_serial_pair() as bpair,
        virtual_serial_pair() as lpair,
        virtual_serial_pair() as gpair,
        SimulatedBoard(bpair.a, robot, geometry=geo) as board_sim,
        MssrBoard(bpair.b, geometry=geo) as board,
        SimulatedLms(lpair.a, robot, world, seed=1, clock_driven=True) as lms_sim,
        Lms2xx(lpair.b, baudrate=38400, variant=(180, 1.0), stream=True,
               baud_settle=0.02) as lms,
        SimulatedGps(gpair.a, robot, datum=datum, seed=2, clock_driven=True,
                     noise_std=0.5) as gps_sim,
        GpsReceiver(gpair.b, datum=datum, epoch_gap=0.01) as gps,
    ):
        assert lms.streaming
        lms_sim.advance(0.05)  # the first scan: the source reads its beam angles from it
        time_ = _RigTime(board_sim, lms_sim, gps_sim, lms, gps)
        src = DriverSource(board, clock=time_, compass=None, gps=gps, lms=lms)
        assert src.laser_angles is not None
        assert src.laser_angles.shape == (181,)
        r1 = src.step(0.3, 0.3)
        assert r1.laser is not None  # new scans arrived during the step
        assert r1.laser.shape == (181,)
        time_.laser_on = False  # the scanner sends nothing for a step ...
        r2 = src.step(0.3, 0.3)
        assert r2.laser is None  # ... and the old scan is not taken again
        time_.laser_on = True
        rest = [src.step(0.3, 0.3) for _ in range(20)]
        fixes = [r.gps_xy for r in [r1, r2, *rest]]
        # 1 Hz: the epochs of t = 0, 1 and 2 s (sent by the steps ending at 0.1, 1.0 and
        # 2.0 s), each taken once.
        assert [k for k, xy in enumerate(fixes) if xy is not None] == [0, 9, 19]
        last = fixes[19]
        assert last is not None
        x, y, _ = robot.pose
        assert math.hypot(last[0] - x, last[1] - y) < 3.0  # world frame (ENU), m
        st = src.stats
        assert st.gps_fixes == 3
        assert st.laser_scans == 21
        src.close()
