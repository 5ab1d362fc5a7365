"""Board drivers against the simulated MSSR board over a virtual serial pair, in simulated time."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from mssr.commands import board as board_cmd
from mssr.drivers.board import regmap as rm
from mssr.drivers.board.drivers import (
    BoardCompass,
    DifferentialDrive,
    IdentityError,
    MssrBoard,
    Srf05Array,
    WheelEncoders,
)
from mssr.drivers.modbus import ModbusExceptionError, ModbusRtuMaster
from mssr.errors import ConfigurationError, DeviceError, MssrTimeoutError
from mssr.kinematics import DiffDriveGeometry
from mssr.messages import Heading, WheelTicks
from mssr.sensor import Sensor
from mssr.sim.board import MotorModel, SimulatedBoard
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World
from mssr.transport import VirtualSerialPair, virtual_serial_pair
from support import rtu

GEOM = DiffDriveGeometry()


@dataclass
class Rig:
    pair: VirtualSerialPair
    robot: SimulatedRobot
    sim: SimulatedBoard
    master: ModbusRtuMaster

    def run(self, seconds: float, drive: DifferentialDrive | None = None, dt: float = 0.1) -> None:
        """Advance simulated time, feeding the drive's watchdog every ``dt`` like a control loop."""
        for _ in range(round(seconds / dt)):
            self.sim.advance(dt)
            if drive is not None:
                drive.feed()


def make_rig(pair: VirtualSerialPair, pose: tuple[float, float, float], **sim_kw: object) -> Rig:
    robot = SimulatedRobot(World.rectangle(8.0, 6.0), pose=pose)
    sim = SimulatedBoard(pair.a, robot, seed=7, **sim_kw)  # type: ignore[arg-type]
    try:
        master = ModbusRtuMaster(pair.b, timeout=0.1, retries=1)
    except BaseException:
        sim.close()
        raise
    return Rig(pair, robot, sim, master)


@pytest.fixture
def rig() -> Iterator[Rig]:
    with virtual_serial_pair() as pair:
        r = make_rig(pair, (2.0, 3.0, 0.0))
        try:
            yield r
        finally:
            r.master.close()
            r.sim.close()


# -- connecting ---------------------------------------------------------------------------


def test_mssr_board_checks_identity_and_polls_in_three_transactions(rig: Rig) -> None:
    with MssrBoard(rig.master) as board:
        assert {d: i.kind for d, i in board.identities.items()} == {
            1: "motor controller",
            2: "motor controller",
            3: "sensor board",
        }
        rig.run(0.3)
        before = rig.master.stats.transactions
        poll = board.read()
        assert rig.master.stats.transactions - before == 3
        assert isinstance(poll.ticks, WheelTicks)
        assert poll.ticks.bits == 32
        assert len(poll.sonar) == 8
        assert poll.heading is not None
        assert poll.heading.yaw == pytest.approx(0.0, abs=1e-3)
    assert not rig.master.closed  # a shared master is not closed by the board


def test_frame_id_reaches_every_part_of_the_poll(rig: Rig) -> None:
    # a tf prefix (multi-robot) must reach the encoders, the compass heading and the sweep
    with MssrBoard(rig.master, frame_id="robot1/base_link") as board:
        rig.run(0.3)
        poll = board.read()
        assert poll.ticks.header.frame_id == "robot1/base_link"
        assert poll.heading is not None
        assert poll.heading.header.frame_id == "robot1/base_link"
        assert poll.sonar is not None
        assert poll.sonar.header.frame_id == "robot1/base_link"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"timeout": 5.0}, r"^timeout=5\.0: a given ModbusRtuMaster keeps its own line settings"),
        ({"baudrate": 9600, "retries": 3}, r"^baudrate=9600, retries=3: a given ModbusRtuMaster"),
        ({"serial_kwargs": {"rtscts": True}}, r"^serial_kwargs=\{'rtscts': True\}: a given"),
        ({"right_id": 0}, r"^right_id \(a device id\) must be an int in 1\.\.247, got 0$"),
        ({"right_id": 2}, r"^right_id and left_id must differ .* got 2 for both$"),
        ({"sensor_id": 1}, r"^sensor_id must differ from the motor controllers' ids .* got 1$"),
        ({"geometry": "x"}, r"^geometry must be a DiffDriveGeometry or None, got 'x'$"),
    ],
)
def test_board_arguments_are_checked_before_the_line_is_used(
    rig: Rig, kwargs: dict[str, object], match: str
) -> None:
    before = rig.master.stats.transactions
    with pytest.raises(ConfigurationError, match=match):
        MssrBoard(rig.master, **kwargs)  # type: ignore[arg-type]
    assert rig.master.stats.transactions == before  # nothing was sent


def test_board_drivers_refuse_what_is_not_a_master_or_a_geometry(rig: Rig) -> None:
    for cls in (WheelEncoders, DifferentialDrive, Srf05Array, BoardCompass):
        with pytest.raises(ConfigurationError, match=r"^master must be a ModbusRtuMaster"):
            cls("/dev/ttyUSB0")  # type: ignore[arg-type]
    for cls in (WheelEncoders, DifferentialDrive):
        with pytest.raises(ConfigurationError, match="geometry must be a DiffDriveGeometry"):
            cls(rig.master, geometry="x")  # type: ignore[arg-type]
        with pytest.raises(ConfigurationError, match="right_id and left_id must differ"):
            cls(rig.master, right_id=1, left_id=1)
    with pytest.raises(ConfigurationError, match=r"^mounts must be a sequence of 8 SonarMount"):
        Srf05Array(rig.master, mounts=None)  # type: ignore[arg-type]
    with WheelEncoders(rig.master, timeout=2.0) as enc:
        assert enc.default_timeout == 2.0  # the same keyword as the other board sensors


def test_line_defaults_match_the_signature() -> None:
    import inspect

    from mssr.drivers.board.drivers import _LINE_DEFAULTS

    params = inspect.signature(MssrBoard).parameters
    assert {k: params[k].default for k in _LINE_DEFAULTS} == _LINE_DEFAULTS


def test_identity_mismatch_is_a_clear_error(rig: Rig) -> None:
    with pytest.raises(IdentityError, match=r"device 3 .* is a sensor board, expected a motor"):
        MssrBoard(rig.master, right_id=3, sensor_id=1)


def test_map_version_mismatch() -> None:
    with virtual_serial_pair() as pair:
        r = make_rig(pair, (2.0, 3.0, 0.0), map_version=0x0200)
        try:
            with pytest.raises(IdentityError, match=r"register map 2\.0"):
                MssrBoard(r.master)
        finally:
            r.master.close()
            r.sim.close()


def test_missing_board_times_out_and_releases_everything() -> None:
    with virtual_serial_pair() as pair:
        r = make_rig(pair, (2.0, 3.0, 0.0))
        r.master.close()
        try:
            with pytest.raises(MssrTimeoutError, match="device 4"):
                MssrBoard(pair.b, timeout=0.05, sensor_id=4)
        finally:
            r.sim.close()


def test_drivers_satisfy_the_sensor_protocol(rig: Rig) -> None:
    for cls in (WheelEncoders, Srf05Array, BoardCompass):
        with cls(rig.master) as sensor:
            assert isinstance(sensor, Sensor)


# -- drive and encoders -------------------------------------------------------------------


def test_drive_commands_round_trip_into_encoder_motion(rig: Rig) -> None:
    with WheelEncoders(rig.master) as enc, DifferentialDrive(rig.master, geometry=GEOM) as drive:
        t0 = enc.read()
        drive.set_wheel_speeds(0.3, 0.3)
        rig.run(2.0, drive)
        t1 = enc.read()
        d_right, d_left = GEOM.increments(t0.left, t0.right, t1.left, t1.right, bits=32)
        # 2 s at 0.3 m/s minus the spin-up (time constant ~0.1 s)
        assert d_right == pytest.approx(0.57, rel=0.05)
        assert d_left == pytest.approx(d_right, rel=0.03)
        x, _y, theta = rig.robot.pose
        assert x - 2.0 == pytest.approx((d_right + d_left) / 2, rel=0.02)
        assert abs(theta) < 0.05
        right, _left = drive.status()
        assert right.speed == pytest.approx(6.0, rel=0.05)  # 0.3 m/s / 0.05 m
        assert rm.MotorStatus.MOVING in right.status
    # close() stopped both motors
    assert rig.sim.motor_state(1)[0] == 0.0
    assert rig.sim.motor_state(2)[0] == 0.0


def test_speed_holds_within_five_percent(rig: Rig) -> None:
    with DifferentialDrive(rig.master) as drive:
        drive.set_wheel_speeds(0.3, 0.05)  # the paper's turning speeds
        rig.run(0.5, drive)
        speeds = []
        for _ in range(30):
            rig.run(0.1, drive)
            right, left = drive.status()
            speeds.append((right.speed, left.speed))
    arr = np.array(speeds)
    assert np.all(np.abs(arr[:, 0] / 6.0 - 1.0) <= 0.05)
    assert np.all(np.abs(arr[:, 1] / 1.0 - 1.0) <= 0.05)


def test_twist_turns_counter_clockwise(rig: Rig) -> None:
    with DifferentialDrive(rig.master) as drive:
        v_r, v_l = drive.set_twist(0.0, 0.5)
        assert v_r == pytest.approx(0.15)
        assert v_l == pytest.approx(-0.15)
        rig.run(1.0, drive)
    assert rig.robot.pose[2] > 0.35


def test_limits_scale_both_wheels_and_reject_non_finite(rig: Rig) -> None:
    with DifferentialDrive(rig.master, max_wheel_speed=0.5) as drive:
        assert drive.set_wheel_speeds(2.0, 1.0) == (0.5, 0.25)
        assert rig.sim.motor_state(1)[0] == pytest.approx(10.0)
        assert rig.sim.motor_state(2)[0] == pytest.approx(5.0)
        sent = rig.master.stats.transactions
        for bad in (math.nan, math.inf, -math.inf):
            with pytest.raises(ConfigurationError, match="v_left"):
                drive.set_wheel_speeds(0.1, bad)
            with pytest.raises(ConfigurationError, match="omega"):
                drive.set_twist(0.1, bad)
        # Issue 17 (drive safety): a refused command is not sent, and it stops the wheels
        # instead of leaving the previous speed running: two zero setpoints per refusal.
        assert rig.master.stats.transactions == sent + 2 * 6
        assert drive.command == (0.0, 0.0)
        assert rig.sim.motor_state(1)[0] == rig.sim.motor_state(2)[0] == 0.0
        assert drive.stats.stops == drive.stats.errors == 6
    with pytest.raises(ConfigurationError, match="max_wheel_speed"):
        DifferentialDrive(rig.master, max_wheel_speed=0.0)


def test_watchdog_stops_motors_when_commands_stop(rig: Rig) -> None:
    with DifferentialDrive(rig.master, watchdog=0.3) as drive:
        drive.set_wheel_speeds(0.2, 0.2)
        rig.run(1.0, drive)  # fed: keeps driving
        right, _ = drive.status()
        assert right.speed == pytest.approx(4.0, rel=0.05)
        rig.run(1.0)  # no more commands
        right, left = drive.status()
        assert rm.MotorStatus.WATCHDOG_TRIPPED in right.status
        assert rm.MotorFault.WATCHDOG in left.faults
        assert abs(right.speed) < 0.05
        assert abs(left.speed) < 0.05
        drive.set_wheel_speeds(0.1, 0.1)  # a new command re-arms it
        right, _ = drive.status()
        assert rm.MotorStatus.WATCHDOG_TRIPPED not in right.status
        drive.clear_faults()
        assert not drive.status()[1].faults


def test_error_while_commanding_stops_both_motors(rig: Rig) -> None:
    with DifferentialDrive(rig.master) as drive:
        drive.set_wheel_speeds(0.2, 0.2)
        rig.run(0.5, drive)
        rig.sim.set_motor_fault(2, rm.MotorFault.OVERCURRENT)
        with pytest.raises(ModbusExceptionError) as info:
            drive.set_wheel_speeds(0.3, 0.3)
        assert info.value.code == 4
        assert rig.sim.motor_state(1)[0] == 0.0  # the right motor was stopped too
        assert drive.command == (0.0, 0.0)
        with pytest.raises(ModbusExceptionError):
            drive.enable(True)  # refused while the fault is latched
        drive.clear_faults()
        drive.enable(True)
        drive.set_wheel_speeds(0.1, 0.1)


def test_gains_and_closed_drive(rig: Rig) -> None:
    drive = DifferentialDrive(rig.master)
    drive.set_gains(0.1, 2.0, 0.001)
    assert drive.gains("left") == pytest.approx((0.1, 2.0, 0.001))
    with pytest.raises(ConfigurationError, match="side"):
        drive.gains("middle")
    drive.close()
    drive.close()
    with pytest.raises(DeviceError, match="closed"):
        drive.set_wheel_speeds(0.1, 0.1)


def test_encoder_counters_wrap_at_32_bits() -> None:
    start = (2**32 - 300, 2**32 - 300)
    with virtual_serial_pair() as pair:
        r = make_rig(pair, (2.0, 3.0, 0.0), encoder_start=start)
        try:
            with WheelEncoders(r.master) as enc, DifferentialDrive(r.master) as drive:
                t0 = enc.read()
                assert t0.right == start[0]
                drive.set_wheel_speeds(0.2, 0.2)
                r.run(1.0, drive)
                t1 = enc.read()
                assert t1.right < 1000  # wrapped past 2**32 - 1
                d_right, d_left = enc.increments(t0, t1)
                assert (d_right, d_left) == GEOM.increments(
                    t0.left, t0.right, t1.left, t1.right, bits=32
                )
                assert d_right == pytest.approx(0.18, rel=0.1)
                assert d_left > 0
                phi = r.robot.state.phi_right
                assert GEOM.tick_delta(t0.right, t1.right, 32) == pytest.approx(
                    phi / (2 * math.pi) * 500, abs=1.0
                )
        finally:
            r.master.close()
            r.sim.close()


# -- sonars and compass -------------------------------------------------------------------


def test_sonar_ranges_match_the_ray_cast_truth(rig: Rig) -> None:
    # Robot at (2, 3) facing +x in an 8 x 6 room: front walls 5.65 m away (no echo),
    # left/right walls 2.65 m, rear wall 1.65 m.
    with Srf05Array(rig.master) as sonars:
        rig.run(0.2)
        sweep = sonars.read()
        assert not sweep.stale
        for i, r in enumerate(sweep.ranges):
            truth = rig.sim.sonar_truth(i)
            assert r.header.frame_id == rm.SONAR_MOUNTS[i].name
            if math.isinf(truth) or truth > rm.SONAR_MAX_RANGE:
                assert r.range == math.inf
                assert not r.valid
            else:
                assert r.range == pytest.approx(truth, abs=0.02)  # 5 mm noise, 4 sigma
                assert r.valid
        # Independently: the beam axis from each mount, ray-cast in the world (walls are
        # perpendicular to every axis here, so the axis is the nearest ray of the cone).
        x, y, th = rig.robot.pose
        for m in rm.SONAR_MOUNTS:
            sx = x + math.cos(th) * m.x - math.sin(th) * m.y
            sy = y + math.sin(th) * m.x + math.cos(th) * m.y
            axis = float(rig.robot.world.raycast(sx, sy, [th + m.yaw])[0])
            got = sweep.distances[m.index]
            if axis > rm.SONAR_MAX_RANGE:
                assert got == math.inf
            else:
                assert got == pytest.approx(axis, abs=0.02)
        assert sweep.distances[4] == pytest.approx(1.65, abs=0.02)
        assert sweep.distances[2] == pytest.approx(2.65, abs=0.02)
        assert sweep.distances[0] == math.inf


def test_firing_schedule_two_at_a_time_50_ms_apart(rig: Rig) -> None:
    with Srf05Array(rig.master) as sonars:
        measured = []
        for _ in range(4):
            rig.sim.advance(0.05)
            sweep = sonars.poll()
            measured.append({i for i, r in enumerate(sweep.ranges) if not math.isnan(r.range)})
        assert measured[0] == set(rm.FIRING_SLOTS[0])
        assert measured[1] == set(rm.FIRING_SLOTS[0]) | set(rm.FIRING_SLOTS[1])
        assert measured[3] == set(range(8))
        assert sweep.sweep_counter == 1


def test_stale_sweeps_are_detected(rig: Rig) -> None:
    with Srf05Array(rig.master) as sonars:
        rig.run(0.2)
        first = sonars.read()
        again = sonars.poll()
        assert again.stale
        assert again.sweep_counter == first.sweep_counter
        with pytest.raises(MssrTimeoutError, match="stale"):
            sonars.read(timeout=0.05)  # simulated time stands still: no new sweep
        with pytest.raises(MssrTimeoutError, match="stuck"):
            sonars.wait_for_sweep(timeout=0.05)
        rig.run(0.2)
        assert not sonars.read().stale
        with pytest.raises(ConfigurationError, match="8"):
            sonars.read_sensor(8)
        rig.run(0.2)
        assert sonars.read_sensor(4).range == pytest.approx(1.65, abs=0.02)


def test_too_close_reading_is_flagged() -> None:
    with virtual_serial_pair() as pair:
        # Rear sonars 0.35 m behind the robot centre, wall 0.37 m behind it: 2 cm range.
        r = make_rig(pair, (0.37, 3.0, 0.0), sonar_noise=0.0)
        try:
            with Srf05Array(r.master) as sonars:
                r.run(0.2)
                sweep = sonars.read()
                rear = sweep.ranges[4]
                assert rear.range == pytest.approx(0.02, abs=0.001)
                assert not rear.valid  # below the SRF05's 4 cm minimum
                assert sweep.ranges[2].valid
        finally:
            r.master.close()
            r.sim.close()


def test_compass_relay_gives_rep103_yaw() -> None:
    decl = math.radians(5.0)
    with virtual_serial_pair() as pair:
        r = make_rig(pair, (2.0, 3.0, 2.5), compass_declination=decl)
        try:
            with BoardCompass(r.master, declination=decl) as compass:
                h = compass.read()
                assert isinstance(h, Heading)
                assert h.yaw == pytest.approx(2.5, abs=math.radians(0.06))
                assert h.variance == pytest.approx(math.radians(1.0) ** 2)
                assert compass.last_bearing == rm.yaw_to_bearing_tenths(2.5, decl)
                with pytest.raises(MssrTimeoutError, match="compass counter"):
                    compass.read(timeout=0.05)  # no new reading in frozen simulated time
                r.run(0.2)
                assert compass.read().yaw == pytest.approx(2.5, abs=1e-3)
            with BoardCompass(r.master) as raw:  # without the declination correction
                assert raw.poll().yaw == pytest.approx(2.5 + decl, abs=1e-3)
        finally:
            r.master.close()
            r.sim.close()


def test_missing_compass_is_a_device_error() -> None:
    with virtual_serial_pair() as pair:
        r = make_rig(pair, (2.0, 3.0, 0.0), compass_present=False)
        try:
            with BoardCompass(r.master) as compass, pytest.raises(DeviceError, match="CMPS03"):
                compass.poll()
            with MssrBoard(r.master) as board:
                assert board.read().heading is None
        finally:
            r.master.close()
            r.sim.close()


# -- simulator odds and ends --------------------------------------------------------------


def test_sim_rejects_bad_settings(rig: Rig) -> None:
    m = rig.master
    with pytest.raises(ModbusExceptionError) as info:
        m.write_register(3, rm.SensorHolding.SONAR_ENABLE, 0x1FF)
    assert info.value.code == 3
    with pytest.raises(ModbusExceptionError):
        m.write_register(1, rm.MotorHolding.WATCHDOG_MS, 5)
    with pytest.raises(ModbusExceptionError) as info:
        m.write_coil(1, 5, True)
    assert info.value.code == 2
    with pytest.raises(ConfigurationError, match="device ids"):
        SimulatedBoard(rig.pair.a, rig.robot, right_id=1, left_id=1)
    with pytest.raises(ConfigurationError, match="encoder_start"):
        SimulatedBoard(rig.pair.a, rig.robot, encoder_start=(-1, 0))
    with pytest.raises(ConfigurationError, match="fault"):
        rig.sim.inject_fault("explode")  # type: ignore[arg-type]


def test_disabled_sonars_are_not_fired(rig: Rig) -> None:
    rig.master.write_register(3, rm.SensorHolding.SONAR_ENABLE, 0b0001_0000)
    with Srf05Array(rig.master) as sonars:
        rig.run(0.2)
        sweep = sonars.read()
        fired = [i for i, r in enumerate(sweep.ranges) if not math.isnan(r.range)]
        assert fired == [4]


def test_realtime_thread_and_close_are_clean(rig: Rig) -> None:
    rig.sim.start_realtime(0.01, realtime_factor=20.0)
    with Srf05Array(rig.master) as sonars:
        sonars.wait_for_sweep(timeout=2.0)
    with pytest.raises(DeviceError, match="already"):
        rig.sim.start_realtime()
    rig.sim.close()
    rig.sim.close()
    assert rig.sim.closed
    with pytest.raises(DeviceError):
        rig.sim.advance(0.1)


def test_motor_model_is_configurable(rig: Rig) -> None:
    model = MotorModel(max_speed=5.0)
    assert model.max_speed == 5.0
    assert rig.master.read_holding_registers(1, rm.MotorHolding.MAX_SPEED, 1) == [20000]


# -- the command ------------------------------------------------------------------------


def _run_cli(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    board_cmd.register(parser.add_subparsers())
    args = parser.parse_args(["board", *argv])
    return int(args.func(args))


def test_cli_sim_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run_cli("--sim", "--json") == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["identity"]["3"]["kind"] == "sensor board"
    assert rep["encoders"]["bits"] == 32
    assert len(rep["sonar"]["ranges_m"]) == 8
    assert rep["sonar"]["sweep"] >= 1
    assert {e["state"] for e in rep["sonar"]["ranges_m"]} <= {"ok", "no echo", "out of range"}
    assert rep["compass"]["yaw_rad"] == pytest.approx(0.4, abs=1e-3)
    assert rep["transactions"] >= 6


def test_cli_port_text(rig: Rig, capsys: pytest.CaptureFixture[str]) -> None:
    rig.sim.start_realtime(0.01, realtime_factor=5.0)
    rig.master.close()
    assert _run_cli("--port", rig.pair.b, "--timeout", "0.2") == 0
    out = capsys.readouterr().out
    assert "device 1: motor controller, map 1.0" in out
    assert "sonar_rear_left" in out
    assert "compass: bearing 90.0 deg" in out


def test_benchmark_runs_and_reports_json(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_board.py"
    spec = importlib.util.spec_from_file_location("bench_board", path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--json", "--quick"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["area"] == "board"
    assert rep["transactions_per_poll"] == 3
    assert rep["bytes_per_poll"] == 87
    cases = {row["case"]: row for row in rep["rows"]}
    assert cases["pymodbus bare"]["vs_bare_pymodbus"] == 1.0
    assert cases["wire limit 115200 Bd (bits + t3.5 gaps)"]["ms_per_poll"] == pytest.approx(
        18.05, abs=0.01
    )
    assert all(row["polls_per_s"] > 0 for row in rep["rows"])


def test_cli_bad_port_is_a_device_error() -> None:
    with pytest.raises(DeviceError, match="/dev/no-such-line"):
        _run_cli("--port", "/dev/no-such-line")


def test_sim_on_a_missing_port_is_a_device_error() -> None:
    with pytest.raises(DeviceError, match="/dev/no-such-line"):
        SimulatedBoard("/dev/no-such-line", SimulatedRobot())


def test_sonar_cone_sees_an_off_axis_pole() -> None:
    from mssr.sim.world import Landmark

    # Sonar 0 sits at (2.35, 3.15) facing +x; a thin pole 1 m ahead and 0.2 m to the left
    # (11 degrees off the axis, inside the 30 degree cone) echoes; the axis ray misses it.
    world = World.rectangle(8.0, 6.0, landmarks=[Landmark(1, 3.35, 3.35, radius=0.05)])
    robot = SimulatedRobot(world, pose=(2.0, 3.0, 0.0))
    assert float(world.raycast(2.35, 3.15, [0.0])[0]) == pytest.approx(5.65)
    with (
        virtual_serial_pair() as pair,
        SimulatedBoard(pair.a, robot, sonar_noise=0.0) as sim,
        ModbusRtuMaster(pair.b, timeout=0.1) as master,
        Srf05Array(master) as sonars,
    ):
        sim.advance(0.2)
        front_left = sonars.read().ranges[0]
    assert front_left.range == pytest.approx(math.hypot(1.0, 0.2) - 0.05, abs=0.01)
    assert front_left.valid


def test_sim_replies_are_byte_exact_and_unknown_ids_silent() -> None:
    from mssr.transport import open_serial

    with (
        virtual_serial_pair() as pair,
        SimulatedBoard(pair.a, SimulatedRobot()) as sim,
    ):
        link = open_serial(pair.b, baudrate=115200, timeout=0.3)
        try:
            for request in (rtu("01 05 00 01 FF 00"), rtu("02 06 00 01 01 F4")):
                link.write(request)
                assert link.read(len(request)) == request  # writes are echoed exactly
            link.write(rtu("03 04 00 00 00 01"))
            assert link.read(7) == rtu("03 04 02 53 42")  # firmware id "SB"
            link.write(rtu("01 01 00 00 00 02"))
            assert link.read(6) == rtu("01 01 01 01")  # DRIVE_ENABLE on, FAULT_RESET 0
            link.write(rtu("03 01 00 00 00 01"))
            assert link.read(5) == rtu("03 81 01")  # no coils on the sensor board
            link.write(rtu("09 03 00 00 00 01"))
            assert link.read(5) == b""  # not on this line: silence, not exception 4
            assert sim.requests_ignored == 1
        finally:
            link.close()


def test_a_given_master_accepts_its_own_settings_and_empty_serial_kwargs(rig: Rig) -> None:
    m = rig.master
    with MssrBoard(m, serial_kwargs={}, timeout=m.timeout, retries=m.retries,
                   baudrate=m.baudrate, watchdog=None, enable_drive=False) as board:
        assert board.master is m
