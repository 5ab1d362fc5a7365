"""Lms2xx driver against the simulated LMS 221 over a real virtual serial pair."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from typing import Any, cast

import numpy as np
import pytest
import serial

from mssr.drivers.sick_lms import (
    ACK,
    Lms2xx,
    Mode,
    ReplyCode,
    TelegramDecoder,
    Unit,
    baud_request,
    build_telegram,
    decode_telegram,
    encode_measured_values,
    mode_request,
    status_request,
)
from mssr.errors import ConfigurationError, DeviceError, MssrError, MssrTimeoutError
from mssr.messages import LaserScan
from mssr.sensor import BackgroundReader, Sensor
from mssr.sim.lms import Fault, SimulatedLms
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World
from mssr.transport import VirtualSerialPair, open_serial, virtual_serial_pair
from support import LMS_FAST, close_while_iterating, poll_read0


class Rig:
    """A pair, a simulated LMS on end a, and a factory for drivers on end b."""

    def __init__(self, stack: contextlib.ExitStack, **sim_kwargs: Any) -> None:
        self.stack = stack
        self.pair: VirtualSerialPair = stack.enter_context(virtual_serial_pair(match_speeds=True))
        world = World.rectangle(8.0, 6.0)
        self.robot = SimulatedRobot(world, pose=(4.0, 3.0, 0.0))
        self.sim: SimulatedLms = stack.enter_context(
            SimulatedLms(self.pair.a, self.robot, **sim_kwargs)
        )

    def driver(self, **kwargs: Any) -> Lms2xx:
        opts = {**LMS_FAST, **kwargs}
        return self.stack.enter_context(Lms2xx(self.pair.b, **opts))

    def sent(self, command: int) -> list[bytes]:
        return [t.raw for t in self.sim.requests if t.command == command]


def advance_one_scan(sim: SimulatedLms) -> int:
    """Move a clock-driven simulator on by one scan time; how many scans it sent."""
    before = sim.scans_sent
    sim.advance(sim.scan_time)
    return sim.scans_sent - before


@pytest.fixture
def rig() -> Iterator[Callable[..., Rig]]:
    with contextlib.ExitStack() as stack:
        yield lambda **kw: Rig(stack, **kw)
        # Driver first (entered last), then the simulator, then the pair.


def test_connects_at_9600_then_switches_and_reopens_at_38400(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(baudrate=38400, stream=False)
    assert isinstance(lms, Sensor)
    assert lms.baudrate == 38400
    assert r.sim.baudrate == 38400
    assert r.pair.line_speed("a") == r.pair.line_speed("b") == 38400
    first = r.sim.requests[0]
    assert first.raw == mode_request(Mode.ON_REQUEST)
    assert baud_request(38400) in r.sent(0x20)
    assert lms.status().operating_mode == Mode.ON_REQUEST
    assert r.sim.failure is None


def test_probes_the_other_rates_when_9600_is_silent(rig: Callable[..., Rig]) -> None:
    r = rig(baudrate=19200)  # left at 19200 by an earlier session
    lms = r.driver(baudrate=19200, stream=False)
    assert lms.baudrate == 19200
    assert r.pair.line_speed("b") == 19200
    assert r.pair.bytes_garbled > 0  # the 9600 Bd attempt reached the scanner as garbage
    assert baud_request(19200) not in r.sent(0x20)  # already there: no switch


def test_500k_on_rs422_and_refused_on_rs232(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(baudrate=500000, stream=False)
    assert r.pair.line_speed("a") == r.pair.line_speed("b") == 500000
    assert len(lms.request_scan()) == 361
    r2 = rig(rs422=False)
    with pytest.raises(DeviceError, match="500 kBd") as exc:
        r2.driver(baudrate=500000, stream=False)
    assert "02 00 02 00 20 48 58 08" in str(exc.value)


def test_set_variants_and_their_scans(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(variant=(100, 0.25), stream=False)
    scan = lms.request_scan()
    assert len(scan) == 401
    assert scan.angle_min == pytest.approx(math.radians(-50))
    assert scan.angle_increment == pytest.approx(math.radians(0.25))
    lms.set_variant(180, 1.0)
    assert lms.variant == (180, 1.0)
    assert (r.sim.angle_deg, r.sim.resolution_cdeg) == (180, 100)
    assert len(lms.request_scan()) == 181
    n_variant = len(r.sent(0x3B))
    with pytest.raises(ConfigurationError, match=r"0\.25 deg"):
        lms.set_variant(180, 0.25)
    assert len(r.sent(0x3B)) == n_variant  # refused before anything was sent
    with pytest.raises(ConfigurationError, match=r"0\.25 deg"):
        Lms2xx(r.pair.b, variant=(180, 0.25))


def test_variant_change_while_streaming_stops_and_restarts(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(stream=True)
    assert lms.streaming
    lms.set_variant(100, 0.5)
    assert lms.streaming
    assert r.sim.streaming
    assert len(lms.read()) == 201


def test_units_and_measuring_mode_through_installation_mode(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(units="cm", measuring_mode=0x0F, stream=False)
    assert lms.units is Unit.CM
    assert lms.measuring_mode == 0x0F
    assert r.sim.config.units == 0
    assert r.sim.measuring_mode == 0x0F
    installs = [t for t in r.sim.requests if t.command == 0x20 and t.data[:1] == b"\x00"]
    assert installs[0].data == b"\x00SICK_LMS"
    assert r.sim.operating_mode == Mode.ON_REQUEST  # left installation mode again
    scan = lms.request_scan()
    assert scan.ranges[180] == pytest.approx(4.0, abs=0.01)  # cm resolution
    assert scan.range_max == pytest.approx(65526 * 0.01)
    cfg = lms.configure(units="mm", measuring_mode=0)
    assert (cfg.units, cfg.measuring_mode) == (1, 0)
    assert lms.request_scan().ranges[180] == pytest.approx(4.0, abs=0.001)


def test_wrong_password_is_a_clear_device_error(rig: Callable[..., Rig]) -> None:
    r = rig(password="OTHER_PW")
    lms = r.driver(stream=False)
    with pytest.raises(DeviceError, match="wrong password"):
        lms.configure(units="cm")
    assert r.sim.config.units == 1


def test_streaming_scans_ray_cast_from_the_robot_pose(rig: Callable[..., Rig]) -> None:
    r = rig(mount=(0.5, 0.0, math.pi / 2))
    lms = r.driver(variant=(180, 0.5), units="mm")
    scans = [lms.read(timeout=1.0) for _ in range(3)]
    for scan in scans:
        assert isinstance(scan, LaserScan)
        assert scan.header.frame_id == "laser"
        # Laser at (4.5, 3) facing north in the 8 x 6 m room.
        assert scan.ranges[180] == pytest.approx(3.0, abs=0.002)  # ahead: the north wall
        assert scan.ranges[0] == pytest.approx(3.5, abs=0.002)  # right: the east wall
        assert scan.ranges[360] == pytest.approx(4.5, abs=0.002)  # left: the west wall
        assert scan.flags.shape == (361,)
    assert scans[0].header.stamp_ns < scans[2].header.stamp_ns
    lms.stop_streaming()
    assert not r.sim.streaming
    assert len(lms.request_scan()) == 361


def test_status_type_and_request_scan_rules(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(stream=True)
    assert lms.device_type() == "LMS221;30206;V02.10 "
    st = lms.status()
    assert st.software_version == "V02.10"
    assert st.operating_mode == Mode.STREAM
    assert (st.angle_deg, st.resolution_cdeg, st.units) == (180, 50, 1)
    with pytest.raises(ConfigurationError, match="streaming"):
        lms.request_scan()
    assert len(lms.read()) == 361  # scans that arrived during the requests were kept


def test_bad_crc_and_dropped_bytes_in_replies_are_retried(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(stream=False)
    r.sim.inject(Fault.BAD_CRC)
    assert lms.device_type().startswith("LMS221")
    r.sim.inject(Fault.DROP_BYTES)
    assert lms.status().software_version == "V02.10"
    assert lms.stats.crc_failures >= 1
    assert len(r.sent(0x3A)) == 2


def test_nak_causes_a_resend_and_only_naks_a_device_error(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(stream=False)
    r.sim.inject(Fault.NAK)
    assert len(lms.request_scan()) == 361
    assert len(r.sent(0x30)) == 2
    r.sim.inject(Fault.NAK, 3)
    with pytest.raises(DeviceError, match="NAK") as exc:
        lms.device_type()
    assert "02 00 01 00 3a" in str(exc.value).lower()


def test_silence_raises_a_timeout_naming_what_was_sent(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(stream=False, tries=2)
    r.sim.silent = True
    with pytest.raises(MssrTimeoutError, match="0x31") as exc:
        lms.status()
    msg = str(exc.value)
    assert status_request().hex(" ") in msg
    assert "2 tries" in msg
    with pytest.raises(MssrTimeoutError):
        lms.read(timeout=0.3)
    r.sim.silent = False
    assert len(lms.read()) == 361


def test_streamed_scan_faults_are_skipped(rig: Callable[..., Rig]) -> None:
    r = rig(clock_driven=True)
    lms = r.driver(stream=True)
    for fault in (Fault.BAD_CRC, Fault.DROP_BYTES, Fault.GARBAGE):
        r.sim.inject(fault)
        assert advance_one_scan(r.sim) == 1
    assert advance_one_scan(r.sim) == 1
    scan = lms.read(timeout=1.0)
    assert len(scan) == 361
    assert lms.stats.crc_failures >= 1
    assert lms.stats.bytes_skipped >= 16


def test_clock_driven_streaming_sends_one_scan_per_scan_time(rig: Callable[..., Rig]) -> None:
    r = rig(clock_driven=True)
    lms = r.driver(stream=True)
    with pytest.raises(MssrTimeoutError, match="streaming"):
        lms.read(timeout=0.15)
    r.robot.set_wheel_rates(2.0, 2.0)  # 0.1 m/s forward
    before = lms.status()
    assert before.operating_mode == Mode.STREAM
    assert advance_one_scan(r.sim) == 1
    a = lms.read(timeout=1.0)
    r.robot.advance(5.0)  # 0.5 m closer to the east wall
    assert advance_one_scan(r.sim) == 1
    b = lms.read(timeout=1.0)
    assert a.ranges[180] == pytest.approx(4.0, abs=0.002)
    assert b.ranges[180] == pytest.approx(3.5, abs=0.002)
    assert r.sim.scans_sent == 2
    lms.stop_streaming()
    assert advance_one_scan(r.sim) == 0


def test_no_scanner_at_any_rate(rig: Callable[..., Rig]) -> None:
    with virtual_serial_pair() as pair, open_serial(pair.a, baudrate=9600):
        with pytest.raises(MssrTimeoutError, match="9600 Bd, 19200 Bd, 38400 Bd, 500000 Bd") as exc:
            Lms2xx(pair.b, probe_timeout=0.05)
        assert "02 00 02 00 20 25 35 08" in str(exc.value)


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ConfigurationError, match="57600"):
        Lms2xx("/dev/null", baudrate=57600)
    with pytest.raises(ConfigurationError, match="units"):
        Lms2xx("/dev/null", units="inch")
    with pytest.raises(ConfigurationError, match="measuring mode"):
        Lms2xx("/dev/null", measuring_mode=8)
    with pytest.raises(ConfigurationError, match="tries"):
        Lms2xx("/dev/null", tries=0)
    with pytest.raises(ConfigurationError, match="password"):
        Lms2xx("/dev/null", password="x")
    with pytest.raises(ConfigurationError, match="timeout"):
        Lms2xx("/dev/null", timeout=0)
    with pytest.raises(DeviceError, match="/nonexistent"):
        Lms2xx("/nonexistent/tty")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"variant": 180}, r"^variant must be two finite numbers \(scan angle deg"),
        ({"variant": (180,)}, r"^variant must be two finite numbers"),
        ({"variant": (180, True)}, r"^variant must be two finite numbers .* got \(180, True\)$"),
        ({"password": 12345678}, r"^installation password must be 8 ASCII characters, got 1234"),
        ({"probe_rates": 9600}, r"^probe_rates must be a non-empty sequence of LMS rates"),
        ({"probe_rates": ()}, r"^probe_rates must be a non-empty sequence"),
        ({"probe_rates": (9600, 57600)}, r"^probe_rates\[1\] must be one of 9600, "),
        ({"measuring_mode": True}, r"^unknown measuring mode True"),
    ],
)
def test_bad_arguments_of_every_kind_are_configuration_errors(
    kwargs: dict[str, object], match: str
) -> None:
    # refused before the port is opened (/dev/null would otherwise time out the probe)
    with pytest.raises(ConfigurationError, match=match):
        Lms2xx("/dev/null", **kwargs)  # type: ignore[arg-type]


def test_set_variant_refuses_a_bool_resolution(rig: Callable[..., Rig]) -> None:
    lms = rig().driver(stream=False)
    with pytest.raises(ConfigurationError, match=r"resolution must be 1, 0\.5 or 0\.25 deg"):
        lms.set_variant(180, True)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="unknown measuring mode True"):
        lms.configure(measuring_mode=True)  # type: ignore[arg-type]


def test_only_mssr_errors_escape_when_the_link_dies(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(stream=True)
    assert len(lms.read()) == 361
    r.sim.close()
    # Drain what the simulator sent last, so the relay is idle when the pair goes away.
    drained = False
    for _ in range(10):
        try:
            lms.read(timeout=0.1)
        except MssrTimeoutError:
            drained = True
            break
    assert drained
    r.pair.close()
    errors: list[BaseException] = []
    for _ in range(5):
        try:
            lms.read(timeout=0.2)
        except Exception as exc:
            errors.append(exc)
    assert len(errors) == 5
    assert all(isinstance(e, MssrError) for e in errors), errors
    lms.close()
    with pytest.raises(DeviceError, match="closed"):
        lms.read()


def test_background_reader_and_close_stops_streaming(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(stream=True)
    with BackgroundReader(lms) as reader:
        scans = [reader.get(timeout=2.0) for _ in range(3)]
    assert all(len(s) == 361 for s in scans)
    lms.close()
    lms.close()
    assert lms.closed


def _raw_port(path: str, baud: int) -> serial.Serial:
    return cast(serial.Serial, open_serial(path, baudrate=baud, timeout=0.3))


def _replies(port: serial.Serial, n: int) -> tuple[bytes, list[int]]:
    dec = TelegramDecoder()
    got: list[int] = []
    head = b""
    for _ in range(20):
        chunk = port.read(max(1, port.in_waiting))
        if not chunk:
            break
        head += chunk[:1] if not head else b""
        got += [t.command for t in dec.feed(chunk)]
        if len(got) >= n:
            break
    return head, got


def test_simulator_protocol_seen_from_a_raw_port(rig: Callable[..., Rig]) -> None:
    r = rig()
    with contextlib.closing(_raw_port(r.pair.b, 9600)) as port:
        port.write(build_telegram(0x99))  # unknown command
        head, got = _replies(port, 1)
        assert head == bytes((ACK,))
        assert got == [ReplyCode.NOT_ACKNOWLEDGED]
        bad = bytearray(status_request())
        bad[-1] ^= 1
        port.write(bytes(bad))  # a request with a bad CRC: NAK
        assert port.read(1) == b"\x15"
        # Switch the scanner to 38400 but stay at 9600: its answers become garbage.
        port.write(baud_request(38400))
        _, got = _replies(port, 1)
        assert got == [ReplyCode.MODE]
        port.reset_input_buffer()
        port.write(status_request())
        _, got = _replies(port, 1)
        assert got == []
        port.baudrate = 38400
        port.reset_input_buffer()
        port.write(status_request())
        _, got = _replies(port, 1)
        assert got == [ReplyCode.STATUS]
        decode_telegram(status_request())


def test_simulator_arguments_and_counts(rig: Callable[..., Rig]) -> None:
    with virtual_serial_pair() as pair:
        with pytest.raises(ConfigurationError, match="mount"):
            SimulatedLms(pair.a, mount=(0.0, math.nan, 0.0))
        with pytest.raises(ConfigurationError, match="57600"):
            SimulatedLms(pair.a, baudrate=57600)
        with SimulatedLms(pair.a, start=False, range_noise=0.01, seed=4) as sim:
            counts = sim.scan_counts()
            assert counts.shape == (361,)
            assert np.all(counts <= 8182)
            with pytest.raises(ValueError, match="bogus"):
                sim.inject("bogus")


def test_garbage_before_every_reply_is_survived(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.sim.inject(Fault.GARBAGE, 40)
    lms = r.driver(variant=(100, 1.0), units="cm", stream=False)
    assert len(lms.request_scan()) == 101
    assert lms.stats.bytes_skipped >= 16 * 5


def test_a_url_with_nothing_behind_it_times_out() -> None:
    # pyserial's loop:// echoes the driver's own requests: never a reply.
    with pytest.raises(MssrTimeoutError, match="loop://"):
        Lms2xx("loop://", probe_timeout=0.05)


def test_random_bytes_from_the_line_raise_only_mssr_errors(rig: Callable[..., Rig]) -> None:
    r = rig()
    lms = r.driver(baudrate=38400, stream=True)
    r.sim.silent = True  # the simulator stays on the line but says nothing
    rng = np.random.default_rng(11)
    good = encode_measured_values(rng.integers(0, 8000, 361))
    scans = 0
    with contextlib.closing(_raw_port(r.pair.a, 38400)) as line:
        for k in range(30):
            junk = rng.integers(0, 256, int(rng.integers(0, 600))).astype(np.uint8).tobytes()
            if k % 3 == 0:
                junk += good  # a valid scan after the junk must come through
            elif k % 3 == 1:
                bad = bytearray(good)
                bad[int(rng.integers(0, len(bad)))] ^= 0xFF
                junk += bytes(bad)
            line.write(junk)
            try:
                scan = lms.read(timeout=0.15)
            except MssrError:
                continue
            assert len(scan) == 361
            scans += 1
    assert scans >= 10


def test_slow_decoding_does_not_time_out_a_waiting_reply(
    rig: Callable[..., Rig], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The first bytes in a process may compile the decoder's kernels, which can outlast a
    # probe's timeout on a slow machine; the reply then waits in the port's buffer and must
    # be read, not taken for a silent scanner (which would send the probe on to the wrong
    # rates). Here the first feed is made slower than the probe timeout (0.25 s).
    r = rig()
    sim_decoder = r.sim._decoder  # the scanner's own decoder keeps its speed
    feed = TelegramDecoder.feed
    calls: list[int] = []

    def slow_first_feed(self: TelegramDecoder, data: bytes) -> Any:
        if self is not sim_decoder:
            calls.append(len(data))
            if len(calls) == 1:
                time.sleep(0.4)
        return feed(self, data)

    monkeypatch.setattr(TelegramDecoder, "feed", slow_first_feed)
    # One byte per read, so the first feed holds only part of the reply (else the reply
    # would be decoded whole by the slow feed, and nothing would wait after it).
    monkeypatch.setattr(serial.Serial, "in_waiting", property(lambda self: 0))
    lms = r.driver(baudrate=9600, stream=False)
    assert lms.baudrate == 9600
    assert r.pair.bytes_garbled == 0  # no probe at another rate
    assert [t.raw for t in r.sim.requests].count(mode_request(Mode.ON_REQUEST)) == 1
    assert calls[0] == 1
    assert lms.request_scan().ranges.shape == (361,)


def test_lms_stats_carries_exactly_the_decoders_stream_counters() -> None:
    """Lms2xx.stats copies the stream decoder's counters by name (the fields LmsStats shares
    with TelegramStats beyond SensorStats'): a field added to either class must not change
    that set by accident (a silent copy, or a keyword given twice)."""
    from dataclasses import fields

    from mssr.drivers.sick_lms import LmsStats
    from mssr.drivers.sick_lms.frame import TelegramStats
    from mssr.sensor import SensorStats

    base = {f.name for f in fields(SensorStats)}
    shared = {f.name for f in fields(LmsStats)} & {f.name for f in fields(TelegramStats)}
    assert shared - base == {"bytes_in", "bytes_skipped", "crc_failures", "acks", "naks"}


def test_read_with_zero_timeout_takes_buffered_scans(rig: Callable[..., Rig]) -> None:
    r = rig(clock_driven=True)
    lms = r.driver(stream=True)
    with pytest.raises(MssrTimeoutError):
        lms.read(timeout=0)
    assert advance_one_scan(r.sim) == 1
    scan = poll_read0(lms)
    assert scan is not None, "read(0) never read the port"
    assert len(scan) == 361


def test_close_from_another_thread_ends_iteration_quietly(rig: Callable[..., Rig]) -> None:
    r = rig(clock_driven=True)
    lms = r.driver(stream=True, timeout=0.05, reconnect_after=None)  # no scans: it waits
    assert close_while_iterating(lms) == []
