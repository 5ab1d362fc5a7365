"""The Sensor protocol and base class, with a small real sensor on a virtual serial link.

``LineSensor`` is a genuine driver: it reads ASCII lines (``"1.250\\n"``: a distance in
metres) from a serial port and turns each into a float, raising FrameError on garbage. The
"device" is the test writing to the other end of a virtual null-modem pair.
"""

from __future__ import annotations

import gc
import queue
import time
import warnings
from collections.abc import Iterator

import pytest
import serial

from mssr import timing as timing_mod
from mssr.errors import (
    ConfigurationError,
    DeviceError,
    FrameError,
    MssrError,
    MssrTimeoutError,
)
from mssr.sensor import BackgroundReader, Sensor, SensorBase
from mssr.timing import Deadline
from mssr.transport import VirtualSerialPair, open_serial, virtual_serial_pair


class LineSensor(SensorBase[float]):
    """Reads one float per line, in metres."""

    def __init__(self, port: str, *, probe: bool = False, timeout: float = 0.5) -> None:
        super().__init__(frame_id="ranger", default_timeout=timeout)
        self.link = self._own(open_serial(port, baudrate=115200, timeout=0.01))
        self._buf = bytearray()
        if probe:
            # Ask the device to identify itself; a silent device makes the constructor fail.
            self.link.write(b"?\n")
            self.ident = self._line(0.1).decode()

    def _line(self, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        while b"\n" not in self._buf:
            if time.monotonic() >= deadline:
                raise MssrTimeoutError(f"no line from {self.link.port!r} within {timeout} s")
            self._buf += self.link.read(64)
        line, _, rest = bytes(self._buf).partition(b"\n")
        self._buf = bytearray(rest)
        return line

    def _read(self, timeout: float) -> float:
        line = self._line(timeout)
        try:
            return float(line)
        except ValueError:
            raise FrameError(f"not a number: {line!r}") from None


@pytest.fixture
def pair() -> Iterator[VirtualSerialPair]:
    with virtual_serial_pair() as p:
        yield p


@pytest.fixture
def device(pair: VirtualSerialPair) -> Iterator[serial.Serial]:
    dev = serial.Serial(pair.a, 115200, timeout=1.0)
    yield dev
    dev.close()


def test_linesensor_satisfies_the_protocol(pair: VirtualSerialPair) -> None:
    with LineSensor(pair.b) as s:
        assert isinstance(s, Sensor)
        assert s.frame_id == "ranger"
    assert not isinstance(object(), Sensor)


def test_read_returns_measurements_in_order(pair: VirtualSerialPair, device: serial.Serial) -> None:
    with LineSensor(pair.b) as s:
        device.write(b"1.5\n2.25\n")
        assert s.read() == 1.5
        assert s.read(timeout=1.0) == 2.25


def test_read_times_out_with_mssr_timeout(pair: VirtualSerialPair) -> None:
    with LineSensor(pair.b) as s:
        t0 = time.monotonic()
        with pytest.raises(MssrTimeoutError, match=r"0\.05 s"):
            s.read(timeout=0.05)
        assert time.monotonic() - t0 < 1.0


def test_default_timeout_bounds_read(pair: VirtualSerialPair) -> None:
    with LineSensor(pair.b, timeout=0.05) as s, pytest.raises(TimeoutError):
        s.read()


def test_bad_timeout_is_a_configuration_error(pair: VirtualSerialPair) -> None:
    with LineSensor(pair.b) as s:
        for bad in (-1.0, float("nan"), float("inf"), "soon"):
            with pytest.raises(ConfigurationError, match="timeout"):
                s.read(timeout=bad)  # type: ignore[arg-type]


def test_iteration_yields_until_closed(pair: VirtualSerialPair, device: serial.Serial) -> None:
    s = LineSensor(pair.b)
    device.write(b"1\n2\n3\n")
    got = []
    for value in s:
        got.append(value)
        if len(got) == 3:
            s.close()
    assert got == [1.0, 2.0, 3.0]


def test_close_is_idempotent_and_read_after_close_fails(pair: VirtualSerialPair) -> None:
    s = LineSensor(pair.b)
    link = s.link
    s.close()
    s.close()
    assert s.closed
    assert not link.is_open
    with pytest.raises(DeviceError, match="closed"):
        s.read()


def test_garbage_raises_frame_error_and_sensor_recovers(
    pair: VirtualSerialPair, device: serial.Serial
) -> None:
    with LineSensor(pair.b) as s:
        device.write(b"\x00\xffzz\n4.5\n")
        with pytest.raises(FrameError, match="zz"):
            s.read()
        assert s.read() == 4.5


def test_constructor_failure_closes_what_was_opened(pair: VirtualSerialPair) -> None:
    # Nobody answers the probe: the constructor raises, and the port it opened is closed
    # (the autouse leak fixture would fail this test on a leaked descriptor).
    with pytest.raises(MssrTimeoutError):
        LineSensor(pair.b, probe=True)


def test_constructor_failure_on_bad_port_leaks_nothing() -> None:
    with pytest.raises(DeviceError, match="/dev/does-not-exist"):
        LineSensor("/dev/does-not-exist")


def test_garbage_collected_open_sensor_warns(pair: VirtualSerialPair) -> None:
    s = LineSensor(pair.b)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        del s
        gc.collect()
    assert any(issubclass(w.category, ResourceWarning) for w in caught)


def test_background_reader_feeds_callbacks_and_queue(
    pair: VirtualSerialPair, device: serial.Serial
) -> None:
    seen: list[float] = []
    with LineSensor(pair.b) as s, BackgroundReader(s, [seen.append], poll=0.02) as reader:
        device.write(b"1\n2\n3\n")
        got = [reader.get(timeout=2.0) for _ in range(3)]
    assert got == [1.0, 2.0, 3.0]
    assert seen == [1.0, 2.0, 3.0]
    assert reader.count == 3
    assert not reader.running


def test_background_reader_reports_errors(pair: VirtualSerialPair, device: serial.Serial) -> None:
    errors: queue.Queue[BaseException] = queue.Queue()
    with LineSensor(pair.b) as s:
        reader = BackgroundReader(s, on_error=[errors.put], poll=0.02)
        device.write(b"oops\n")
        exc = errors.get(timeout=2.0)
        assert isinstance(exc, FrameError)
        with pytest.raises(FrameError, match="oops"):
            reader.stop()
        assert not reader.running


def test_background_reader_get_after_failure_names_the_cause(
    pair: VirtualSerialPair, device: serial.Serial
) -> None:
    with LineSensor(pair.b) as s:
        reader = BackgroundReader(s, poll=0.02)
        device.write(b"bad\n")
        reader._thread.join(2.0)
        with pytest.raises(MssrError, match="bad"):
            reader.get()
        with pytest.raises(FrameError):
            reader.stop()


def test_background_reader_rejects_non_sensor() -> None:
    with pytest.raises(ConfigurationError, match="Sensor protocol"):
        BackgroundReader(object())  # type: ignore[arg-type]


def test_a_failing_error_callback_warns_instead_of_hiding_the_error(
    pair: VirtualSerialPair, device: serial.Serial
) -> None:
    def broken(exc: BaseException) -> None:
        raise RuntimeError("callback bug")

    # The warning is raised in the reader thread; the warnings machinery is process-wide.
    with LineSensor(pair.b) as s, pytest.warns(RuntimeWarning, match="callback bug"):  # noqa: PT031
        reader = BackgroundReader(s, on_error=[broken], poll=0.02)
        device.write(b"junk\n")
        reader._thread.join(2.0)
    with pytest.raises(FrameError, match="junk"):
        reader.stop()


def test_stop_needs_a_finite_timeout(pair: VirtualSerialPair) -> None:
    with LineSensor(pair.b) as s:
        reader = BackgroundReader(s, poll=0.02)
        with pytest.raises(ConfigurationError, match="timeout"):
            reader.stop(None)  # type: ignore[arg-type]
        reader.stop()


def test_deadline_gives_back_stalls_only_and_at_most_the_cap(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [100.0]
    monkeypatch.setattr(timing_mod.time, "monotonic", lambda: now[0])
    d = Deadline(2.0)
    assert d.at == 102.0
    assert d.remaining() == 2.0
    d.excuse(timing_mod.DECODE_STALL_S)  # ordinary decoding: not given back
    d.excuse(0.001)
    assert d.at == 102.0
    d.excuse(1.5)  # a stall (a compile): given back
    assert d.at == 103.5
    for _ in range(20):  # no more than the cap in all, so every read ends
        d.excuse(3.0)
    assert d.at == pytest.approx(102.0 + timing_mod.MAX_STALL_EXCUSE_S)
    now[0] = d.at - 1e-6
    assert not d.expired()
    now[0] = d.at
    assert d.expired()
    assert d.remaining() == 0.0


# -- serial_kwargs: one check on every driver that opens a port ----------------------------


def _port_drivers() -> list[object]:
    from mssr.drivers.gps import GpsReceiver
    from mssr.drivers.modbus import ModbusRtuMaster
    from mssr.drivers.sick_lms import Lms2xx

    line = ("baudrate", "timeout", "bytesize", "parity", "stopbits")
    return [
        pytest.param(GpsReceiver, ("baudrate", "timeout"), id="gps"),
        pytest.param(Lms2xx, ("baudrate", "timeout"), id="lms"),
        pytest.param(ModbusRtuMaster, line, id="modbus"),
    ]


@pytest.mark.parametrize(("cls", "own"), _port_drivers())
def test_serial_kwargs_are_checked_the_same_way_by_every_driver(
    pair: VirtualSerialPair, cls: type, own: tuple[str, ...]
) -> None:
    for bad in ([("exclusive", False)], "exclusive", {1: True}):
        with pytest.raises(ConfigurationError, match=r"^serial_kwargs must be a mapping"):
            cls(pair.b, serial_kwargs=bad)
    for key in own:  # a setting the driver takes as its own argument is never overridden
        with pytest.raises(ConfigurationError, match=rf"serial_kwargs must not set {key}\b"):
            cls(pair.b, serial_kwargs={key: 1})
    with pytest.raises(ConfigurationError, match="no_such_setting"):
        cls(pair.b, serial_kwargs={"no_such_setting": 1})  # refused when the port opens


def test_serial_kwargs_reach_the_gps_port(pair: VirtualSerialPair) -> None:
    from types import MappingProxyType

    from mssr.drivers.gps import GpsReceiver

    with GpsReceiver(pair.b, serial_kwargs=MappingProxyType({"write_timeout": 2.5})) as gps:
        assert gps._serial.write_timeout == 2.5


def _framed_drivers() -> list[object]:
    from mssr.drivers.board import MssrBoard
    from mssr.drivers.gps import GpsReceiver
    from mssr.drivers.sick_lms import Lms2xx

    return [pytest.param(c, id=c.__name__) for c in (GpsReceiver, Lms2xx, MssrBoard)]


@pytest.mark.parametrize("cls", _framed_drivers())
def test_frame_id_and_timeout_errors_name_the_keyword(pair: VirtualSerialPair, cls: type) -> None:
    with pytest.raises(ConfigurationError, match=r"^frame_id must be a non-empty str, got ''$"):
        cls(pair.b, frame_id="")  # no tf frame has an empty name
    with pytest.raises(ConfigurationError, match=r"^timeout must be a finite number > 0, got -1$"):
        cls(pair.b, timeout=-1)
