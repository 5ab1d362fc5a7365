"""Issue 12 and 17 for the board area: the sensor API of MssrBoard, frozen stats, the
register map without the MODBUS I/O stack, byte-count checks, drive safety, a dead device
on the multi-drop line, and the ``mssr board`` command's error rule."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from mssr.cli import main as cli_main
from mssr.drivers.board import regmap as rm
from mssr.drivers.board.drivers import DifferentialDrive, MssrBoard, WheelEncoders
from mssr.drivers.modbus import ModbusExceptionError, ModbusRtuMaster
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrTimeoutError
from mssr.messages import BoardPoll, SonarSweep
from mssr.sensor import Sensor
from mssr.sim.board import SimulatedBoard
from mssr.sim.robot import SimulatedRobot
from mssr.timing import poll_until
from mssr.transport import VirtualSerialPair, virtual_serial_pair
from support import ScriptedDevice, rtu


@pytest.fixture
def pair() -> Iterator[VirtualSerialPair]:
    with virtual_serial_pair() as p:
        yield p


@pytest.fixture
def line(pair: VirtualSerialPair) -> Iterator[tuple[SimulatedBoard, ModbusRtuMaster]]:
    with (
        SimulatedBoard(pair.a, SimulatedRobot(pose=(2.0, 3.0, 0.0)), seed=5) as sim,
        ModbusRtuMaster(pair.b, timeout=0.05, retries=1) as master,
    ):
        yield sim, master


# -- issue 17 item 6: byte counts ---------------------------------------------------------


@pytest.mark.parametrize(
    ("request_hex", "reply_hex", "call"),
    [
        # read_coils(3) answered with byte count 0xFF and 255 bytes: a valid frame for the
        # framer, three bools for a master that does not look
        ("11 01 00 00 00 03", "11 01 FF " + "05 " * 255, "coils"),
        # a register reply with an odd byte count
        ("11 03 00 00 00 01", "11 03 03 12 34 56", "registers"),
        # a register reply with more registers than asked for
        ("11 04 00 00 00 01", "11 04 04 12 34 56 78", "input"),
        # a coil reply with no byte at all
        ("11 01 00 00 00 03", "11 01 00", "coils"),
    ],
)
def test_a_reply_with_a_wrong_byte_count_is_a_frame_error(
    pair: VirtualSerialPair, request_hex: str, reply_hex: str, call: str
) -> None:
    dev = ScriptedDevice(pair.a, [(rtu(request_hex), rtu(reply_hex))], only_on_match=True)
    master = ModbusRtuMaster(pair.b, timeout=0.5, retries=0)
    reads: dict[str, Callable[[], object]] = {
        "coils": lambda: master.read_coils(0x11, 0, 3),
        "registers": lambda: master.read_holding_registers(0x11, 0, 1),
        "input": lambda: master.read_input_registers(0x11, 0, 1),
    }
    read = reads[call]
    try:
        with pytest.raises(FrameError, match="byte count"):
            read()
    finally:
        master.close()
        dev.close()
    assert master.stats.errors == 1
    assert master.stats.messages == 0


def test_a_right_byte_count_passes(pair: VirtualSerialPair) -> None:
    script = [(rtu("11 01 00 00 00 0A"), rtu("11 01 02 CD 01"))]
    dev = ScriptedDevice(pair.a, script, only_on_match=True)
    master = ModbusRtuMaster(pair.b, timeout=0.5, retries=0)
    try:
        bits = master.read_coils(0x11, 0, 10)
    finally:
        master.close()
        dev.close()
    assert bits == [True, False, True, True, False, False, True, True, True, False]
    assert master.stats.messages == 1


# -- issue 12: frozen stats, messages, the sensor API --------------------------------------


def test_serial_kwargs_reach_the_port(pair: VirtualSerialPair) -> None:
    # exclusive=True is the master's default (one master per line); serial_kwargs wins.
    with (
        ModbusRtuMaster(pair.b, serial_kwargs={"exclusive": False}) as one,
        ModbusRtuMaster(pair.b, serial_kwargs={"exclusive": False}) as two,
    ):
        assert not one.closed
        assert not two.closed
    with pytest.raises(ConfigurationError, match="no_such_setting"):
        ModbusRtuMaster(pair.b, serial_kwargs={"no_such_setting": 1})
    with pytest.raises(ConfigurationError, match="serial_kwargs"):
        ModbusRtuMaster(pair.b, serial_kwargs=[("exclusive", False)])  # type: ignore[arg-type]


def test_master_stats_is_a_frozen_snapshot(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    _, m = line
    before = m.stats
    m.read_input_registers(1, 0, 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        before.transactions = 5  # type: ignore[misc]
    assert before.transactions == 0
    after = m.stats
    assert (after.transactions, after.messages, after.errors) == (1, 1, 0)


def test_mssr_board_is_a_sensor_of_board_polls(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    sim, m = line
    with MssrBoard(m, watchdog=None, enable_drive=False) as board:
        assert isinstance(board, Sensor)
        assert board.latest() is None
        sim.advance(0.3)
        first = board.read()
        assert isinstance(first, BoardPoll)
        assert isinstance(first.sonar, SonarSweep)
        assert board.latest() is first
        with pytest.raises(dataclasses.FrozenInstanceError):
            first.heading = None  # type: ignore[misc]
        got = []
        for poll in board:  # iteration: every read is a new poll
            got.append(poll)
            if len(got) == 3:
                break
        assert [p.ticks.header.stamp_ns > first.ticks.header.stamp_ns for p in got] == [True] * 3
        assert board.stats.messages == 4
        assert board.stats.errors == 0
    assert board.closed
    assert board.drive.closed
    assert board.sonars.closed
    assert not m.closed  # a shared master is not closed


def test_the_register_map_loads_no_modbus_io_stack() -> None:
    code = (
        "import sys, mssr.drivers.board.regmap, mssr.drivers.board; "
        "print('pymodbus' in sys.modules, 'mssr.drivers.modbus' in sys.modules, "
        "'numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False"]


# -- issue 17 item 9: drive safety ---------------------------------------------------------


def test_the_watchdog_cannot_be_switched_off_without_the_opt_out(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    _, m = line
    with pytest.raises(ConfigurationError, match="unsafe_no_watchdog"):
        DifferentialDrive(m, watchdog=0)
    with pytest.raises(ConfigurationError, match="watchdog"):
        DifferentialDrive(m, watchdog=0.005)
    with DifferentialDrive(m, watchdog=0, unsafe_no_watchdog=True) as drive:
        assert m.read_holding_registers(1, rm.MotorHolding.WATCHDOG_MS, 1) == [0]
        drive.set_wheel_speeds(0.1, 0.1)  # the documented opt-out drives without it


def test_a_board_with_its_watchdog_off_gets_no_motion_command(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    sim, m = line
    m.write_register(2, rm.MotorHolding.WATCHDOG_MS, 0)  # someone switched it off
    with DifferentialDrive(m, watchdog=None) as drive:  # None keeps the boards' setting
        assert drive.watchdog_ms == {1: 500, 2: 0}
        drive.set_wheel_speeds(0.0, 0.0)  # standing still needs no watchdog
        with pytest.raises(DeviceError, match=r"watchdog of device\(s\) \[2\] is off"):
            drive.set_wheel_speeds(0.2, 0.2)
        assert sim.motor_state(1)[0] == sim.motor_state(2)[0] == 0.0
        assert drive.command == (0.0, 0.0)


def test_limits_are_checked_against_the_boards_at_construction(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    _, m = line
    # MAX_SPEED 20 rad/s at r = 0.05 m: 1 m/s. 5 m/s would be refused by the boards later.
    with pytest.raises(ConfigurationError, match=r"max_wheel_speed 5 m/s .* device 1"):
        DifferentialDrive(m, max_wheel_speed=5)
    with pytest.raises(ConfigurationError, match="max_wheel_speed"):
        DifferentialDrive(m, max_wheel_speed=1.2)
    with DifferentialDrive(m, max_wheel_speed=1.0) as drive:
        assert drive.set_wheel_speeds(2.0, 0.0) == (1.0, 0.0)  # 20 rad/s, accepted


@pytest.mark.parametrize("bad", [10**400, math.nan, "0.1", np.array([0.1, 0.2]), True])
def test_a_refused_command_stops_the_wheels(
    line: tuple[SimulatedBoard, ModbusRtuMaster], bad: object
) -> None:
    sim, m = line
    with DifferentialDrive(m) as drive:
        drive.set_wheel_speeds(0.3, 0.3)
        assert sim.motor_state(1)[0] == pytest.approx(6.0)
        with pytest.raises(ConfigurationError, match="v_right"):
            drive.set_wheel_speeds(bad, 0.0)  # type: ignore[arg-type]
        assert sim.motor_state(1)[0] == sim.motor_state(2)[0] == 0.0  # not the old speed
        assert drive.command == (0.0, 0.0)
        drive.set_wheel_speeds(0.3, 0.3)
        with pytest.raises(ConfigurationError, match="omega"):
            drive.set_twist(0.1, bad)  # type: ignore[arg-type]
        assert sim.motor_state(1)[0] == 0.0
        assert drive.stats.stops == 2


def test_a_command_the_board_refuses_stops_both_wheels(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    sim, m = line
    with DifferentialDrive(m, max_wheel_speed=0.5) as drive:
        drive.set_wheel_speeds(0.3, 0.3)
        m.write_register(2, rm.MotorHolding.MAX_SPEED, 7000)  # the left board lowered: 7 rad/s
        with pytest.raises(ModbusExceptionError) as info:
            drive.set_wheel_speeds(0.4, 0.4)  # 8 rad/s: the right board takes it, the left not
        assert info.value.device_id == 2
        assert sim.motor_state(1)[0] == sim.motor_state(2)[0] == 0.0


def test_numpy_scalars_are_ordinary_speeds(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    sim, m = line
    with DifferentialDrive(m) as drive:
        sent = drive.set_wheel_speeds(np.float32(0.2), np.int64(0))  # type: ignore[arg-type]
        assert sent == pytest.approx((0.2, 0.0))
        assert type(sent[0]) is float
        assert sim.motor_state(1)[0] == pytest.approx(4.0)
        drive.set_twist(np.float64(0.0), np.float32(0.5))  # type: ignore[arg-type]
        assert sim.motor_state(1)[0] == pytest.approx(3.0)


def test_closing_the_master_first_stops_the_drive(pair: VirtualSerialPair) -> None:
    with SimulatedBoard(pair.a, SimulatedRobot()) as sim:
        master = ModbusRtuMaster(pair.b, timeout=0.05)
        drive = DifferentialDrive(master)
        drive.set_wheel_speeds(0.3, -0.3)
        assert sim.motor_state(2)[0] == pytest.approx(-6.0)
        master.close()  # before the drive
        assert sim.motor_state(1)[0] == sim.motor_state(2)[0] == 0.0
        assert drive.closed
        with pytest.raises(DeviceError, match="closed"):
            drive.set_wheel_speeds(0.1, 0.1)
        drive.close()  # nothing left to do


def test_a_drive_closed_first_is_forgotten_by_the_master(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    _, m = line
    with DifferentialDrive(m):
        pass
    sent = m.stats.bytes_sent
    m.close()
    assert m.stats.bytes_sent == sent  # no second stop from a drive already closed


def test_a_board_set_that_owns_its_master_stops_the_drive_before_closing_it(
    pair: VirtualSerialPair,
) -> None:
    with SimulatedBoard(pair.a, SimulatedRobot()) as sim:
        board = MssrBoard(pair.b, timeout=0.05)
        board.drive.set_wheel_speeds(0.2, 0.2)
        assert sim.motor_state(1)[0] == pytest.approx(4.0)
        board.close()
        assert sim.motor_state(1)[0] == sim.motor_state(2)[0] == 0.0
        assert board.master.closed
        assert board.drive.closed


def test_a_drive_dropped_open_warns_and_stops(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    import gc

    sim, m = line

    def forget() -> None:
        DifferentialDrive(m).set_wheel_speeds(0.2, 0.2)  # dropped without close()
        gc.collect()

    with pytest.warns(ResourceWarning, match="DifferentialDrive was never closed"):
        forget()
    assert sim.motor_state(1)[0] == 0.0  # collected: closed, so stopped


# -- issue 17 item 11: a dead device on the line -------------------------------------------


def test_a_dead_device_is_backed_off_while_the_live_ones_are_polled(
    pair: VirtualSerialPair,
) -> None:
    with (
        SimulatedBoard(pair.a, SimulatedRobot()) as sim,
        ModbusRtuMaster(pair.b, timeout=0.05, retries=1, backoff=30.0, backoff_max=30.0) as m,
    ):
        for _ in range(20):  # a poll loop over the live boards and a dead id 9
            assert m.read_input_registers(1, 0, 1) == [rm.FIRMWARE_ID_MOTOR]
            with pytest.raises(MssrTimeoutError, match="device 9"):
                m.read_input_registers(9, 0, 1)
        stats = m.stats
        # One transaction (two attempts) waited for device 9; the 19 others cost no line time.
        assert stats.timeouts == 2
        assert stats.skipped == 19
        assert stats.down == (9,)
        assert sim.requests_ignored == 2
        assert stats.messages == 20
        with pytest.raises(MssrTimeoutError, match="skipped, next try in"):
            m.read_input_registers(9, 0, 1)


def test_a_backed_off_device_is_probed_once_and_recovers(pair: VirtualSerialPair) -> None:
    with (
        SimulatedBoard(pair.a, SimulatedRobot()) as sim,
        ModbusRtuMaster(pair.b, timeout=0.05, retries=2, backoff=0.05, backoff_max=0.2) as m,
    ):
        sim.set_present(3, False)
        with pytest.raises(MssrTimeoutError, match="did not answer"):
            m.read_input_registers(3, 0, 1)
        assert m.stats.timeouts == 3  # all attempts

        def probed() -> bool | None:
            try:
                m.read_input_registers(3, 0, 1)
            except MssrTimeoutError as exc:
                return True if "did not answer" in str(exc) else None
            return None

        assert poll_until(probed, 5.0, 0.01)
        assert m.stats.timeouts == 4  # a probe is one attempt, not retries + 1
        sim.set_present(3, True)

        def answered() -> list[int] | None:
            try:
                return m.read_input_registers(3, 0, 1)
            except MssrTimeoutError:
                return None

        assert poll_until(answered, 5.0, 0.01) == [rm.FIRMWARE_ID_SENSOR]
        assert m.stats.down == ()


def test_a_dead_sensor_board_costs_the_encoders_nothing(pair: VirtualSerialPair) -> None:
    # a back-off longer than the five polls can take on any machine (the default 0.1 s let
    # a slow run probe the dead board again: skipped 3, not 4)
    with (
        SimulatedBoard(pair.a, SimulatedRobot(pose=(2.0, 3.0, 0.0)), seed=5) as sim,
        ModbusRtuMaster(pair.b, timeout=0.05, retries=1, backoff=60.0, backoff_max=60.0) as m,
        MssrBoard(m, watchdog=None, enable_drive=False) as board,
    ):
        sim.advance(0.3)
        assert board.read().sonar is not None
        sim.set_present(3, False)
        polls = [board.read() for _ in range(5)]  # never raises for the sensor board
        assert all(p.sonar is None and p.heading is None for p in polls)
        assert [p.ticks.right for p in polls] == [polls[0].ticks.right] * 5
        assert board.stats.sonar_missing == 5
        assert m.stats.skipped == 4  # only the first poll waited for the dead board
        with WheelEncoders(m, right_id=3) as enc, pytest.raises(MssrTimeoutError):
            enc.read()  # a dead motor controller does fail a read


# -- the simulators ------------------------------------------------------------------------


def test_a_failing_realtime_thread_is_kept_and_raised_at_close(pair: VirtualSerialPair) -> None:
    sim = SimulatedBoard(pair.a, SimulatedRobot())
    try:
        def broken(dt: float) -> None:
            raise RuntimeError("simulated fault")

        sim.advance = broken  # type: ignore[method-assign]
        sim.start_realtime(0.01)
        assert poll_until(lambda: sim.failure, 5.0, 0.005) is not None
        with pytest.raises(DeviceError, match="simulated fault"):
            sim.check()
    finally:
        with pytest.raises(DeviceError, match="simulated MSSR board failed"):
            sim.close()
    assert sim.closed


def test_simulated_cmps03_measures_on_its_clock() -> None:
    from mssr.drivers.cmps03 import Cmps03
    from mssr.drivers.i2c import RegisterFileBus
    from mssr.sim.cmps03 import SimulatedCmps03

    robot = SimulatedRobot(pose=(0.0, 0.0, 0.0))
    sim = SimulatedCmps03(robot, noise_std_deg=0.0, update_period=0.1)
    with RegisterFileBus({0x60: sim}) as bus, Cmps03(bus) as compass:
        assert compass.bearing_deg() == pytest.approx(90.0)
        robot.set_wheel_rates(1.0, -1.0)
        robot.advance(0.5)  # the robot turns; the module has not measured since
        assert compass.bearing_deg() == pytest.approx(90.0)
        sim.advance(0.05)
        assert compass.bearing_deg() == pytest.approx(90.0)  # not due yet
        sim.advance(0.05)
        assert compass.bearing_deg() == pytest.approx(
            math.degrees(math.pi / 2 - robot.pose[2]) % 360.0, abs=0.06
        )
        with pytest.raises(ConfigurationError, match="dt"):
            sim.advance(-1.0)


# -- the command ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--baudrate", "0"], "--baudrate"),
        (["--timeout", "nan"], "--timeout"),
        (["--timeout", "-1"], "--timeout"),
        (["--timeout", "1e9"], "--timeout"),
        (["--retries", "-1"], "--retries"),
        (["--right-id", "300"], "--right-id"),
        (["--sensor-id", "1"], "--sensor-id"),
    ],
)
def test_cli_bad_options_are_one_line_errors_before_any_port_opens(
    capsys: pytest.CaptureFixture[str], argv: list[str], option: str
) -> None:
    assert cli_main(["board", "--port", "/dev/no-such-line", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("mssr board: error: ")
    assert option in err
    assert "/dev/no-such-line" not in err  # refused before the port was tried


def test_cli_missing_port_is_one_line_exit_1(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["board", "--port", "/dev/no-such-line"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "/dev/no-such-line" in err
    assert "Traceback" not in err


def test_cli_output_into_a_closed_pipe_ends_quietly() -> None:
    proc = subprocess.Popen(
        # (a reply timeout a loaded machine cannot miss: this test is about the pipe)
        [sys.executable, "-m", "mssr", "board", "--sim", "--timeout", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().startswith(b"MSSR boards on ")
    proc.stdout.close()  # like `| head -1`
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert err == b""
