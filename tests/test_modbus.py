"""ModbusRtuMaster: wire format against hand-built frames, and every method and error path
against the simulated board (a real pymodbus RTU server) over a virtual serial pair."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mssr.drivers.board import regmap as rm
from mssr.drivers.modbus import ModbusExceptionError, ModbusRtuMaster
from mssr.errors import (
    ConfigurationError,
    DeviceError,
    FrameError,
    MssrError,
    MssrTimeoutError,
)
from mssr.sim.board import SimulatedBoard
from mssr.sim.robot import SimulatedRobot
from mssr.transport import VirtualSerialPair, open_serial, virtual_serial_pair
from mssr.units import from_s16, from_s32, from_u32, to_s16, to_s32, to_u32
from support import ScriptedDevice, crc16_modbus, rtu

# -- an independent CRC and a scripted raw device ----------------------------------------


def test_crc_reference_vector() -> None:
    assert crc16_modbus(bytes.fromhex("01 03 00 00 00 0A")) == bytes.fromhex("C5 CD")


@pytest.fixture
def pair() -> Iterator[VirtualSerialPair]:
    with virtual_serial_pair() as p:
        yield p


def run_script(
    pair: VirtualSerialPair, script: list[tuple[bytes, bytes]], **kw: float
) -> tuple[ScriptedDevice, ModbusRtuMaster]:
    dev = ScriptedDevice(pair.a, script)
    master = ModbusRtuMaster(pair.b, timeout=kw.get("timeout", 0.5), retries=0)
    return dev, master


def test_wire_format_of_every_function_code(pair: VirtualSerialPair) -> None:
    script = [
        (rtu("11 03 00 6B 00 03"), rtu("11 03 06 AE 41 56 52 43 40")),
        (rtu("11 04 00 08 00 01"), rtu("11 04 02 00 0A")),
        (rtu("11 01 00 13 00 0A"), rtu("11 01 02 CD 01")),
        (rtu("11 05 00 AC FF 00"), rtu("11 05 00 AC FF 00")),
        (rtu("11 06 00 01 00 03"), rtu("11 06 00 01 00 03")),
        (rtu("11 0F 00 13 00 0A 02 CD 01"), rtu("11 0F 00 13 00 0A")),
        (rtu("11 10 00 01 00 02 04 00 0A 01 02"), rtu("11 10 00 01 00 02")),
    ]
    dev, master = run_script(pair, script)
    try:
        assert master.read_holding_registers(0x11, 0x6B, 3) == [0xAE41, 0x5652, 0x4340]
        assert master.read_input_registers(0x11, 8, 1) == [10]
        bits = [True, False, True, True, False, False, True, True, True, False]
        assert master.read_coils(0x11, 0x13, 10) == bits
        master.write_coil(0x11, 0xAC, True)
        master.write_register(0x11, 1, 3)
        master.write_coils(0x11, 0x13, bits)
        master.write_registers(0x11, 1, [0x000A, 0x0102])
    finally:
        master.close()
        dev.close()
    assert dev.received == [req for req, _ in script]
    assert master.stats.transactions == 7
    assert master.stats.bytes_sent == sum(len(req) for req, _ in script)
    assert master.stats.bytes_received == sum(len(rep) for _, rep in script)
    assert master.stats.retries == master.stats.timeouts == master.stats.crc_errors == 0


def test_reply_arriving_byte_by_byte_is_assembled(pair: VirtualSerialPair) -> None:
    # The master hands pymodbus each byte as it arrives (no waiting for the line to go
    # quiet); the framer knows the reply's length and asks for more until it is whole.
    request, reply = rtu("11 03 00 6B 00 03"), rtu("11 03 06 AE 41 56 52 43 40")
    link = open_serial(pair.a, baudrate=115200, timeout=2.0)

    def slow_device() -> None:
        assert link.read(len(request)) == request
        for i in range(len(reply)):
            link.write(reply[i : i + 1])
            link.flush()
            time.sleep(0.003)  # the device's own pace: about 3 ms per byte

    thread = threading.Thread(target=slow_device, name="slow-device")
    thread.start()
    master = ModbusRtuMaster(pair.b, timeout=0.5, retries=0)
    try:
        assert master.read_holding_registers(0x11, 0x6B, 3) == [0xAE41, 0x5652, 0x4340]
    finally:
        thread.join(5.0)
        master.close()
        link.close()
    assert master.stats.bytes_received == len(reply)
    assert master.stats.timeouts == master.stats.short_frames == master.stats.retries == 0


def test_corrupted_reply_is_drained_before_the_repeat(pair: VirtualSerialPair) -> None:
    # A reply whose byte count was hit by noise: the framer sees a bad frame after a few
    # bytes while the device is still sending the rest (paced as on a 9600 Bd line). The
    # master must wait for the line to go silent before it repeats the request, else the
    # tail meets the repeat's reply (and on RS-485 collides with it).
    regs = list(range(60))
    good = rtu("11 03 78 " + " ".join(f"{v:04X}" for v in regs))
    bad = bytes([good[0], good[1], 0x08]) + good[3:]  # byte count 0x78 -> 0x08
    request = rtu("11 03 00 6B 00 3C")
    link = open_serial(pair.a, baudrate=115200, timeout=2.0)

    def device() -> None:
        for reply in (bad, good):
            assert link.read(len(request)) == request
            for i in range(len(reply)):  # about 1 ms per byte, as at 9600 Bd
                link.write(reply[i : i + 1])
                link.flush()
                time.sleep(0.001)

    thread = threading.Thread(target=device, name="noisy-device")
    thread.start()
    master = ModbusRtuMaster(pair.b, baudrate=9600, timeout=0.5, retries=1)
    try:
        assert master.read_holding_registers(0x11, 0x6B, 60) == regs
    finally:
        thread.join(5.0)
        master.close()
        link.close()
    assert master.stats.crc_errors == master.stats.retries == 1
    assert master.stats.failures == 0
    assert master.stats.discarded > 0  # the corrupted reply's tail, drained
    assert master.stats.bytes_received == len(bad) + len(good)


def test_bytes_during_the_silence_before_a_request_are_discarded_and_counted(
    pair: VirtualSerialPair,
) -> None:
    # A late reply to a timed-out request arrives before the next request goes out: the
    # master reads it away while it waits for silence, and the next reply is clean.
    first, late = rtu("11 03 00 00 00 01"), rtu("11 03 02 00 07")
    second, reply = rtu("11 03 00 01 00 01"), rtu("11 03 02 00 09")
    link = open_serial(pair.a, baudrate=115200, timeout=2.0)
    answered = threading.Event()

    def device() -> None:
        assert link.read(len(first)) == first
        answered.wait(5.0)  # the master has timed out: the reply comes late
        link.write(late)
        link.flush()
        assert link.read(len(second)) == second
        link.write(reply)

    thread = threading.Thread(target=device, name="late-device")
    thread.start()
    master = ModbusRtuMaster(pair.b, timeout=0.1, retries=0, backoff=0)  # ask again at once
    try:
        with pytest.raises(MssrTimeoutError):
            master.read_holding_registers(0x11, 0, 1)
        answered.set()
        give_up = time.monotonic() + 5.0
        while pair.bytes_relayed["a->b"] < len(late):  # the late reply is on the master's side
            assert time.monotonic() < give_up
            time.sleep(0.001)
        assert master.read_holding_registers(0x11, 1, 1) == [9]
    finally:
        answered.set()
        thread.join(5.0)
        master.close()
        link.close()
    assert master.stats.discarded == len(late)
    assert master.stats.timeouts == 1


@pytest.mark.parametrize("local_echo", [True, False])
def test_local_echo_of_an_rs485_adapter(pair: VirtualSerialPair, local_echo: bool) -> None:
    # The adapter hears its own request before the device's reply.
    request, reply = rtu("11 03 00 6B 00 03"), rtu("11 03 06 AE 41 56 52 43 40")
    script = [(request, request + reply), (request, request + reply)]  # echo, then reply
    dev = ScriptedDevice(pair.a, script)
    master = ModbusRtuMaster(pair.b, timeout=0.2, retries=1, local_echo=local_echo)
    try:
        if local_echo:
            assert master.read_holding_registers(0x11, 0x6B, 3) == [0xAE41, 0x5652, 0x4340]
            assert master.stats.retries == 0
        else:  # the echo is not a reply to anything: no valid reply is seen
            with pytest.raises(MssrError):
                master.read_holding_registers(0x11, 0x6B, 3)
    finally:
        master.close()
        dev.close()


def test_exception_response_from_raw_device(pair: VirtualSerialPair) -> None:
    dev, master = run_script(pair, [(rtu("05 03 00 10 00 01"), rtu("05 83 02"))])
    try:
        with pytest.raises(ModbusExceptionError) as info:
            master.read_holding_registers(5, 0x10, 1)
    finally:
        master.close()
        dev.close()
    assert info.value.code == 2
    assert info.value.function_code == 0x03
    assert info.value.device_id == 5
    assert "illegal data address" in str(info.value)
    assert isinstance(info.value, DeviceError)
    assert master.stats.exceptions == 1


def test_reply_from_another_device_is_not_taken(pair: VirtualSerialPair) -> None:
    # Device 6 answers a request addressed to device 5: the master must not accept it.
    dev, master = run_script(pair, [(rtu("05 03 00 00 00 01"), rtu("06 03 02 12 34"))])
    try:
        with pytest.raises(MssrTimeoutError):
            master.read_holding_registers(5, 0, 1)
    finally:
        master.close()
        dev.close()


def test_reply_with_another_function_code_is_a_frame_error(pair: VirtualSerialPair) -> None:
    dev, master = run_script(pair, [(rtu("05 03 00 00 00 01"), rtu("05 04 02 12 34"))])
    try:
        with pytest.raises(FrameError, match="function 0x04 to a request of function 0x03"):
            master.read_holding_registers(5, 0, 1)
    finally:
        master.close()
        dev.close()


def test_wrong_register_count_is_a_frame_error(pair: VirtualSerialPair) -> None:
    dev, master = run_script(pair, [(rtu("05 03 00 00 00 02"), rtu("05 03 02 12 34"))])
    try:
        with pytest.raises(FrameError, match="returned 1 registers"):
            master.read_holding_registers(5, 0, 2)
    finally:
        master.close()
        dev.close()


def test_master_on_a_socket_url() -> None:
    """Any pyserial URL works: here socket://, against a scripted device behind TCP."""
    import socket

    request = rtu("02 04 00 03 00 06")
    reply = rtu("02 04 0C 00 01 00 02 00 03 00 04 00 05 00 06")
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        received: list[bytes] = []

        def serve() -> None:
            conn, _ = server.accept()
            with conn:
                buf = b""
                while len(buf) < len(request):
                    chunk = conn.recv(64)
                    if not chunk:
                        return
                    buf += chunk
                received.append(buf)
                conn.sendall(reply)
                conn.recv(64)  # wait for the client to hang up

        thread = threading.Thread(target=serve, name="tcp-device")
        thread.start()
        try:
            with ModbusRtuMaster(f"socket://127.0.0.1:{port}", timeout=1.0, retries=0) as m:
                assert m.read_input_registers(2, 3, 6) == [1, 2, 3, 4, 5, 6]
        finally:
            thread.join(5.0)
    assert received == [request]


# -- against the simulated board ---------------------------------------------------------


@pytest.fixture
def line(pair: VirtualSerialPair) -> Iterator[tuple[SimulatedBoard, ModbusRtuMaster]]:
    robot = SimulatedRobot()
    with (
        SimulatedBoard(pair.a, robot, seed=3) as board,
        ModbusRtuMaster(pair.b, timeout=0.05, retries=1) as master,
    ):
        yield board, master


def test_every_method_round_trips(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    _, m = line
    ident = m.read_input_registers(1, 0, 3)
    assert ident == [rm.FIRMWARE_ID_MOTOR, rm.MAP_VERSION, 0x0103]
    assert m.read_input_registers(3, 0, 1) == [rm.FIRMWARE_ID_SENSOR]
    m.write_register(1, rm.MotorHolding.WATCHDOG_MS, 750)
    m.write_registers(1, rm.MotorHolding.KP, [900, 12000, 5])
    assert m.read_holding_registers(1, rm.MotorHolding.WATCHDOG_MS, 4) == [750, 900, 12000, 5]
    assert m.read_coils(1, 0, 2) == [True, False]
    m.write_coil(1, rm.MotorCoil.DRIVE_ENABLE, False)
    assert m.read_coils(1, 0, 2) == [False, False]
    m.write_coils(1, 0, [True, True])  # enable + fault reset (which reads back 0)
    assert m.read_coils(1, 0, 2) == [True, False]
    assert m.stats.transactions == 10
    assert m.stats.failures == 0


def test_multiple_writes_take_sequences_only(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    import numpy as np

    _, m = line
    m.write_registers(1, rm.MotorHolding.KP, np.array([900, 12000, 5], dtype=np.uint16))
    assert m.read_holding_registers(1, rm.MotorHolding.KP, 3) == [900, 12000, 5]
    before = m.stats.transactions
    for bad in (None, 5, "ab", {1: 2}):
        with pytest.raises(ConfigurationError, match=r"^register values must be a sequence"):
            m.write_registers(1, 0, bad)  # type: ignore[arg-type]
        with pytest.raises(ConfigurationError, match=r"^coil values must be a sequence"):
            m.write_coils(1, 0, bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match=r"^close callback must be callable, got 5"):
        m.add_close_callback(5)  # type: ignore[arg-type]
    assert m.stats.transactions == before


def test_exception_codes_1_to_4(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    board, m = line
    cases = [
        (1, lambda: m.read_coils(3, 0, 1)),  # the sensor board has no coils
        (2, lambda: m.read_input_registers(1, 0, 20)),  # past the end of the map
        (3, lambda: m.write_register(1, rm.MotorHolding.SETPOINT, 30000)),  # > MAX_SPEED
    ]
    for code, call in cases:
        with pytest.raises(ModbusExceptionError) as info:
            call()
        assert info.value.code == code
    board.set_motor_fault(2, rm.MotorFault.OVERCURRENT)
    with pytest.raises(ModbusExceptionError) as info:
        m.write_register(2, rm.MotorHolding.SETPOINT, 1000)
    assert info.value.code == 4
    assert m.stats.exceptions == 4
    assert m.stats.retries == 0  # an answer is not retried
    # the line is fine afterwards
    assert m.read_input_registers(2, 0, 1) == [rm.FIRMWARE_ID_MOTOR]


def test_silent_device_times_out_after_all_attempts(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    board, m = line
    t0 = time.monotonic()
    with pytest.raises(MssrTimeoutError, match="device 9 did not answer"):
        m.read_holding_registers(9, 0, 1)
    elapsed = time.monotonic() - t0
    assert elapsed >= 0.9 * m.timeout * (m.retries + 1)
    assert elapsed < m.timeout * (m.retries + 1) + 2.0  # bounded: never hangs
    assert board.requests_ignored == 2  # the request reached the board, which stayed silent
    assert m.stats.timeouts == 2
    assert m.stats.retries == 1
    assert m.read_input_registers(1, 0, 1) == [rm.FIRMWARE_ID_MOTOR]


def test_bad_crc_is_retried_and_never_returned(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    board, m = line
    board.inject_fault("bad_crc", device_id=1)
    assert m.read_input_registers(1, 0, 3)[0] == rm.FIRMWARE_ID_MOTOR
    assert m.stats.crc_errors == 1
    assert m.stats.retries == 1


def test_bad_crc_on_every_attempt_raises_frame_error(
    line: tuple[SimulatedBoard, ModbusRtuMaster],
) -> None:
    board, m = line
    board.inject_fault("bad_crc", count=2)
    with pytest.raises(FrameError, match="2 failed the CRC check"):
        m.read_holding_registers(1, 0, 6)
    assert m.stats.crc_errors == 2
    assert m.read_input_registers(1, 0, 1) == [rm.FIRMWARE_ID_MOTOR]


def test_reply_cut_short(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    board, m = line
    board.inject_fault("truncate", count=2)
    with pytest.raises(FrameError, match="2 cut short"):
        m.read_input_registers(3, 3, 12)
    assert m.stats.short_frames == 2
    board.inject_fault("truncate", count=1)
    assert len(m.read_input_registers(3, 3, 12)) == 12  # retried successfully
    assert m.stats.short_frames == 3


def test_lost_reply_is_retried(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    board, m = line
    board.inject_fault("silence")
    m.write_register(1, rm.MotorHolding.WATCHDOG_MS, 1000)
    assert m.read_holding_registers(1, rm.MotorHolding.WATCHDOG_MS, 1) == [1000]
    assert m.stats.timeouts == 1


def test_link_closed_mid_transaction(pair: VirtualSerialPair) -> None:
    robot = SimulatedRobot()
    with (
        SimulatedBoard(pair.a, robot) as board,
        ModbusRtuMaster(pair.b, timeout=0.05, retries=1) as m,
    ):
        assert m.read_input_registers(1, 0, 1) == [rm.FIRMWARE_ID_MOTOR]
        # The cable is pulled while the board is answering.
        board.inject_fault("truncate", on_fire=pair.close)
        t0 = time.monotonic()
        with pytest.raises(MssrError):
            m.read_input_registers(1, 0, 3)
        with pytest.raises((DeviceError, MssrTimeoutError)):
            m.read_input_registers(1, 0, 3)
        assert time.monotonic() - t0 < 5.0
    assert m.closed


def test_bus_usable_after_the_device_restarts(pair: VirtualSerialPair) -> None:
    robot = SimulatedRobot()
    with ModbusRtuMaster(pair.b, timeout=0.05, retries=0, backoff=0) as m:
        with SimulatedBoard(pair.a, robot):
            assert m.read_input_registers(3, 0, 1) == [rm.FIRMWARE_ID_SENSOR]
        with pytest.raises(MssrTimeoutError):
            m.read_input_registers(3, 0, 1)  # board powered off
        with SimulatedBoard(pair.a, robot):
            assert m.read_input_registers(3, 0, 1) == [rm.FIRMWARE_ID_SENSOR]


def test_one_transaction_at_a_time(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    _, m = line
    results: dict[int, list[list[int]]] = {1: [], 2: [], 3: []}
    errors: list[BaseException] = []

    def hammer(dev: int) -> None:
        try:
            for _ in range(15):
                results[dev].append(m.read_input_registers(dev, 0, 2))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=hammer, args=(d,)) for d in (1, 2, 3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30.0)
    assert not errors
    assert results[1] == results[2] == [[rm.FIRMWARE_ID_MOTOR, rm.MAP_VERSION]] * 15
    assert results[3] == [[rm.FIRMWARE_ID_SENSOR, rm.MAP_VERSION]] * 15
    assert m.stats.transactions == 45
    assert m.stats.retries == 0


# -- arguments and lifetime --------------------------------------------------------------


def test_bad_arguments_name_the_value(line: tuple[SimulatedBoard, ModbusRtuMaster]) -> None:
    _, m = line
    with pytest.raises(ConfigurationError, match="device_id"):
        m.read_holding_registers(0, 0, 1)
    with pytest.raises(ConfigurationError, match="248"):
        m.read_holding_registers(248, 0, 1)
    with pytest.raises(ConfigurationError, match="count of registers"):
        m.read_input_registers(1, 0, 126)
    with pytest.raises(ConfigurationError, match="count of registers"):
        m.read_input_registers(1, 0, 0)
    with pytest.raises(ConfigurationError, match="65535"):
        m.read_input_registers(1, 65535, 2)
    with pytest.raises(ConfigurationError, match="70000"):
        m.write_register(1, 0, 70000)
    with pytest.raises(ConfigurationError, match=r"register value \[1\]"):
        m.write_registers(1, 0, [1, -1])
    with pytest.raises(ConfigurationError, match="bool"):
        m.write_coil(1, 0, 1)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="count of coils"):
        m.read_coils(1, 0, 2001)
    assert m.stats.transactions == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"timeout": 0}, "timeout"),
        ({"timeout": float("nan")}, "timeout"),
        ({"retries": -1}, "retries"),
        ({"parity": "X"}, "parity"),
        ({"stopbits": 3}, "stopbits"),
        ({"baudrate": 0}, "baudrate"),
        ({"local_echo": 1}, "local_echo"),
    ],
)
def test_bad_constructor_arguments(
    pair: VirtualSerialPair, kwargs: dict[str, object], match: str
) -> None:
    with pytest.raises(ConfigurationError, match=match):
        ModbusRtuMaster(pair.b, **kwargs)  # type: ignore[arg-type]


def test_missing_port_is_a_device_error() -> None:
    with pytest.raises(DeviceError, match="/dev/does-not-exist"):
        ModbusRtuMaster("/dev/does-not-exist")


def test_one_master_per_port(pair: VirtualSerialPair) -> None:
    with ModbusRtuMaster(pair.b), pytest.raises(DeviceError, match=pair.b):
        ModbusRtuMaster(pair.b)


def test_unclosed_master_warns(pair: VirtualSerialPair) -> None:
    import gc

    def forget() -> None:
        ModbusRtuMaster(pair.b)  # dropped without close()
        gc.collect()

    with pytest.warns(ResourceWarning, match="never closed"):
        forget()


def test_close_is_idempotent_and_final(pair: VirtualSerialPair) -> None:
    m = ModbusRtuMaster(pair.b)
    m.close()
    m.close()
    assert m.closed
    with pytest.raises(DeviceError, match="closed"):
        m.read_holding_registers(1, 0, 1)


def test_timing_constants(pair: VirtualSerialPair) -> None:
    with ModbusRtuMaster(pair.b, baudrate=9600, stopbits=2) as slow:
        assert slow.char_time == pytest.approx(11 / 9600)  # start + 8 data + 2 stop bits
        assert slow.frame_gap == pytest.approx(3.5 * 11 / 9600)
    with ModbusRtuMaster(pair.b, baudrate=115200) as fast:
        assert fast.frame_gap == pytest.approx(0.00175)  # fixed above 19200 Bd


# -- register helpers --------------------------------------------------------------------


@given(st.integers(-0x8000, 0x7FFF))
def test_s16_round_trip(v: int) -> None:
    assert 0 <= from_s16(v) <= 0xFFFF
    assert to_s16(from_s16(v)) == v


@given(st.integers(-0x8000_0000, 0x7FFF_FFFF))
def test_s32_round_trip(v: int) -> None:
    hi, lo = from_s32(v)
    assert to_s32(hi, lo) == v


@given(st.integers(0, 0xFFFF_FFFF))
def test_u32_round_trip_high_word_first(v: int) -> None:
    hi, lo = from_u32(v)
    assert hi == v >> 16
    assert lo == v & 0xFFFF
    assert to_u32(hi, lo) == v


def test_helper_values() -> None:
    assert to_s16(0xFFFF) == -1
    assert to_s16(0x8000) == -32768
    assert from_s16(-2) == 0xFFFE
    assert to_s32(0xFFFF, 0xFFFE) == -2
    assert from_u32(0x12345678) == [0x1234, 0x5678]
    with pytest.raises(ConfigurationError, match="40000"):
        from_s16(40000)
    with pytest.raises(ConfigurationError, match="65536"):
        to_s16(65536)
    with pytest.raises(ConfigurationError):
        from_u32(-1)


def test_write_timeout_is_a_pyserial_setting_and_sets_are_refused(
    line: tuple[SimulatedBoard, ModbusRtuMaster], pair: VirtualSerialPair
) -> None:
    _, m = line
    with pytest.raises(ConfigurationError, match=r"^register values must be a sequence"):
        m.write_registers(1, 0, {1, 2})  # type: ignore[arg-type]
    m.close()
    with ModbusRtuMaster(pair.b, serial_kwargs={"write_timeout": 2.5}) as other:
        assert other._client.socket.write_timeout == 2.5  # not overridden by the default
