"""The dependency-free bottom layer: argument checks, units, the resource base, deadlines,
the simulator base and the sensor base's read/latest/iterate contract."""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import warnings

import numpy as np
import pytest
import serial

from mssr import units
from mssr._validate import (
    check_bool,
    check_choice,
    check_finite,
    check_finite_tuple,
    check_instance,
    check_int,
    check_nonnegative,
    check_port,
    check_positive,
    check_serial_kwargs,
    check_str,
    check_timeout,
)
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrTimeoutError
from mssr.resource import Resource, Worker
from mssr.sensor import SensorBase, SensorStats
from mssr.sim.base import SerialSimulator
from mssr.timing import Deadline, poll_until
from mssr.transport import open_serial, virtual_serial_pair

# -- _validate ------------------------------------------------------------------------


@pytest.mark.parametrize("good", [3, np.int64(3), np.uint8(3)])
def test_check_int_accepts_integers(good: object) -> None:
    assert check_int(good, "n", min=0, max=5) == 3
    assert type(check_int(good, "n")) is int


@pytest.mark.parametrize("bad", [True, np.bool_(True), 3.0, "3", None, 6, -1])
def test_check_int_refuses_and_names_the_value(bad: object) -> None:
    with pytest.raises(ConfigurationError, match=r"^n must be an int in 0\.\.5, got "):
        check_int(bad, "n", min=0, max=5)


def test_check_int_other_error_class() -> None:
    with pytest.raises(FrameError, match="count"):
        check_int(-1, "count", min=0, exc=FrameError)


@pytest.mark.parametrize("good", [0.5, 1, np.float32(0.5), np.float64(0.5), np.int64(2)])
def test_check_finite_accepts_numpy_scalars(good: object) -> None:
    assert check_finite(good, "v") == pytest.approx(float(good))  # type: ignore[arg-type]
    assert type(check_finite(good, "v")) is float


@pytest.mark.parametrize(
    "bad", ["0.1", True, None, 1j, math.nan, math.inf, -math.inf, 10**400, np.array([1.0, 2.0])]
)
def test_check_finite_refuses(bad: object) -> None:
    with pytest.raises(ConfigurationError, match=r"^speed must be a finite number, got "):
        check_finite(bad, "speed")


def test_check_finite_bounds() -> None:
    assert check_finite(2.0, "v", min=0.0, max=2.0) == 2.0
    with pytest.raises(ConfigurationError, match=r"v must be a finite number in 0\.0\.\.2\.0"):
        check_finite(2.5, "v", min=0.0, max=2.0)


def test_check_positive_and_nonnegative() -> None:
    assert check_positive(1e-9, "dt") == 1e-9
    assert check_nonnegative(0, "noise") == 0.0
    with pytest.raises(ConfigurationError, match=r"dt must be a finite number > 0, got 0"):
        check_positive(0, "dt")
    with pytest.raises(ConfigurationError, match=r">= 0, got -1"):
        check_nonnegative(-1, "noise")


def test_check_bool() -> None:
    assert check_bool(np.bool_(False), "flag") is False
    for bad in (0, 1, "yes", None):
        with pytest.raises(ConfigurationError, match="flag must be True or False"):
            check_bool(bad, "flag")


def test_check_timeout() -> None:
    assert check_timeout(None) is None
    assert check_timeout(np.float32(0.25)) == 0.25
    for bad in (-1, math.inf, math.nan, "1", True, 10**400):
        with pytest.raises(ConfigurationError, match="timeout"):
            check_timeout(bad)


def test_check_port_str_choice() -> None:
    assert check_port("socket://127.0.0.1:1") == "socket://127.0.0.1:1"
    for bad in ("", "  ", None, 3):
        with pytest.raises(ConfigurationError, match="port must be a non-empty"):
            check_port(bad)
    assert check_str("", "name", empty=True) == ""
    with pytest.raises(ConfigurationError, match="name must be a non-empty str"):
        check_str("", "name")
    assert check_choice("mm", "unit", ("cm", "mm")) == "mm"
    with pytest.raises(ConfigurationError, match=r"unit must be one of 'cm', 'mm', got 'km'"):
        check_choice("km", "unit", ("cm", "mm"))
    with pytest.raises(ConfigurationError, match="unit must be one of"):
        check_choice([1], "unit", {"cm"})  # unhashable


def test_check_finite_tuple() -> None:
    assert check_finite_tuple([1, np.float32(2.5), np.int64(3)], "pose", 3) == (1.0, 2.5, 3.0)
    assert check_finite_tuple(np.array([1.0, 2.0]), "xy", 2) == (1.0, 2.0)
    for bad in ((1.0, 2.0), (1.0, 2.0, math.nan), (1.0, "2", 3.0), 5, "abc", None, (1, True, 2)):
        with pytest.raises(ConfigurationError, match=r"^pose must be three finite numbers \(x"):
            check_finite_tuple(bad, "pose", 3, form="(x m, y m, theta rad)")


def test_tuple_arguments_use_the_one_check() -> None:
    from mssr.fusion.geodesy import GpsPositionConverter
    from mssr.sim.robot import SimulatedRobot

    with pytest.raises(ConfigurationError, match=r"^pose must be three finite numbers"):
        SimulatedRobot(pose=(0.0, "a", 0.0))  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match=r"^map_origin must be two finite numbers"):
        GpsPositionConverter(map_origin=(1.0,))  # type: ignore[arg-type]


def test_check_instance() -> None:
    from mssr.kinematics import DiffDriveGeometry

    g = DiffDriveGeometry()
    assert check_instance(g, "geometry", DiffDriveGeometry) is g
    assert isinstance(
        check_instance(None, "geometry", DiffDriveGeometry, default=DiffDriveGeometry),
        DiffDriveGeometry,
    )
    with pytest.raises(ConfigurationError, match=r"^geometry must be a DiffDriveGeometry, got No"):
        check_instance(None, "geometry", DiffDriveGeometry)
    with pytest.raises(ConfigurationError, match=r"^model must be an Exception or None \(hint\)"):
        check_instance("x", "model", Exception, default=Exception, hint=" (hint)")


def test_check_serial_kwargs() -> None:
    assert check_serial_kwargs(None) == {}
    given = {"rtscts": True}
    got = check_serial_kwargs(given)
    assert got == given
    assert got is not given  # a copy: the caller's dict may change later
    with pytest.raises(ConfigurationError, match=r"must not set baudrate, parity: .*'parity'"):
        check_serial_kwargs({"parity": "E", "baudrate": 9600}, own=("baudrate", "parity"))
    with pytest.raises(ConfigurationError, match=r"^settings must be a mapping .* got 3$"):
        check_serial_kwargs(3, name="settings")


def test_bottom_layer_imports_nothing_heavy() -> None:
    code = (
        "import sys, mssr._validate, mssr.units, mssr.resource, mssr.timing;"
        "print(sorted(m for m in ('numpy', 'numba', 'serial', 'pymodbus', 'cv2')"
        " if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


# -- units ----------------------------------------------------------------------------


def test_wrap_angle() -> None:
    assert units.wrap_angle(math.pi) == math.pi
    assert units.wrap_angle(-math.pi) == math.pi
    assert units.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert math.isnan(units.wrap_angle(math.inf))
    x = 0.1234
    assert units.wrap_angle(x) == x


@pytest.mark.parametrize(
    ("bearing", "yaw"), [(0.0, math.pi / 2), (90.0, 0.0), (180.0, -math.pi / 2), (270.0, math.pi)]
)
def test_bearing_conversion(bearing: float, yaw: float) -> None:
    assert units.bearing_deg_to_yaw(bearing) == pytest.approx(yaw)
    assert units.yaw_to_bearing_deg(yaw) == pytest.approx(bearing % 360.0)


def test_bearing_declination_and_round_trip() -> None:
    decl = math.radians(3.0)  # east: true = magnetic + 3 deg
    assert units.bearing_deg_to_yaw(87.0, decl) == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(5)
    for b in rng.uniform(0.0, 360.0, 200):
        back = units.yaw_to_bearing_deg(units.bearing_deg_to_yaw(float(b), decl), decl)
        assert 0.0 <= back < 360.0
        assert min(abs(back - b), 360.0 - abs(back - b)) < 1e-9
    with pytest.raises(ConfigurationError, match="bearing_deg"):
        units.bearing_deg_to_yaw(math.nan)


def test_register_words() -> None:
    assert units.to_s16(0xFFFF) == -1
    assert units.from_s16(-2) == 0xFFFE
    assert units.to_u32(0x1234, 0x5678) == 0x12345678
    assert units.from_u32(0x12345678) == [0x1234, 0x5678]
    assert units.to_s32(*units.from_s32(-5)) == -5
    for bad in (-1, 0x10000, True, 1.0):
        with pytest.raises(ConfigurationError, match="register"):
            units.to_s16(bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="signed 32-bit value"):
        units.from_s32(2**31)


# -- Resource -------------------------------------------------------------------------


class _Thing(Resource):
    def __init__(self, log: list[str], fail: bool = False) -> None:
        super().__init__()
        self._on_close(lambda: log.append("first registered"))
        self._on_close(lambda: log.append("second registered"))
        if fail:
            raise DeviceError("constructor failed")

    def _before_close(self) -> None:
        log_of(self).append("before")


def log_of(t: _Thing) -> list[str]:
    return t.__dict__.setdefault("_log", [])


def test_resource_close_order_idempotent_and_context() -> None:
    log: list[str] = []
    with _Thing(log) as t:
        assert not t.closed
    assert t.closed
    assert log == ["second registered", "first registered"]
    assert log_of(t) == ["before"]
    t.close()
    assert log == ["second registered", "first registered"]
    assert "closed" in repr(t)


def test_resource_failed_constructor_closes_what_it_registered() -> None:
    log: list[str] = []
    with pytest.raises(DeviceError, match="constructor failed"):
        _Thing(log, fail=True)
    assert log == ["second registered", "first registered"]


def test_resource_close_is_thread_safe() -> None:
    count = [0]

    class Counted(Resource):
        def __init__(self) -> None:
            super().__init__()
            self._on_close(lambda: count.__setitem__(0, count[0] + 1))

    for _ in range(20):
        r = Counted()
        barrier = threading.Barrier(4)

        def closer(res: Resource = r, b: threading.Barrier = barrier) -> None:
            b.wait()
            res.close()

        threads = [threading.Thread(target=closer) for _ in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    assert count[0] == 20


def test_resource_warns_when_collected_open() -> None:
    log: list[str] = []
    t = _Thing(log)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t.__del__()
    assert any(issubclass(w.category, ResourceWarning) for w in caught)
    assert t.closed
    assert log == ["second registered", "first registered"]


def test_resource_close_errors_are_raised_after_every_callback() -> None:
    ran: list[str] = []

    class Bad(Resource):
        def __init__(self) -> None:
            super().__init__()
            self._on_close(lambda: ran.append("outer"))
            self._on_close(self._boom)

        def _boom(self) -> None:
            raise DeviceError("port already gone")

    b = Bad()
    with pytest.raises(DeviceError, match="already gone"):
        b.close()
    assert ran == ["outer"]
    assert b.closed


def test_worker_runs_until_stopped_and_close_joins_it() -> None:
    started = threading.Event()
    seen: list[bool] = []

    def body(stop: threading.Event) -> None:
        started.set()
        seen.append(stop.wait(10.0))

    w = Worker(body, name="mssr-test-worker", what="the test loop")
    assert started.wait(5.0)
    w.close()  # sets stop, joins
    assert seen == [True]
    assert not any(t.name == "mssr-test-worker" for t in threading.enumerate())
    w.close()  # idempotent


def test_worker_failure_is_kept_and_raised_at_close() -> None:
    w = Worker(lambda stop: 1 / 0, name="mssr-test-worker", what="the test loop")
    assert poll_until(lambda: w.failure, 5.0, 0.005) is not None
    assert isinstance(w.failure, ZeroDivisionError)
    with pytest.raises(DeviceError, match="the test loop failed: ZeroDivisionError"):
        w.close()
    assert w.failure is None
    assert w.closed


def test_worker_wake_runs_and_a_thread_that_does_not_stop_is_reported() -> None:
    release = threading.Event()
    woken: list[bool] = []
    w = Worker(lambda stop: release.wait(10.0), name="mssr-test-worker", what="the test loop",
               wake=lambda: woken.append(True), join_timeout=0.05)
    with pytest.raises(DeviceError, match=r"the test loop did not stop within 0\.05 s"):
        w.close()  # the body ignores stop: the join gives up
    assert woken == [True]
    release.set()  # now it ends; no thread is left behind
    assert poll_until(
        lambda: not any(t.name == "mssr-test-worker" for t in threading.enumerate()) or None,
        5.0, 0.005,
    )


# -- timing ---------------------------------------------------------------------------


def test_poll_until_returns_value_or_none() -> None:
    calls = [0]

    def third() -> int | None:
        calls[0] += 1
        return 7 if calls[0] == 3 else None

    assert poll_until(third, 5.0, 0.0) == 7
    assert calls[0] == 3
    assert poll_until(lambda: None, 0.0, 0.01) is None
    stop = threading.Event()
    stop.set()
    assert poll_until(lambda: None, 60.0, 60.0, stop=stop) is None  # ends at once


def test_deadline_refuses_bad_timeouts() -> None:
    with pytest.raises(ConfigurationError, match="timeout"):
        Deadline(-1.0)
    assert not Deadline(60.0).expired()
    assert Deadline(0.0).remaining() <= 0.0


# -- SerialSimulator ------------------------------------------------------------------


class _EchoSim(SerialSimulator):
    """Echoes every byte back in upper case; advance(dt) sends b'T' once per whole second."""

    def __init__(self, port: str, *, crash_on: bytes | None = None) -> None:
        super().__init__(name="echo simulator")
        self._ser = self._open_port(port, baudrate=9600)
        self._crash_on = crash_on
        self._t = 0.0
        self._start_thread(self._serve, "mssr-test-echo")

    def _serve(self) -> None:
        while not self._stop.is_set():
            data = self._ser.read(64)
            if self._crash_on is not None and self._crash_on in data:
                raise RuntimeError(f"cannot handle {data!r}")
            if data:
                self._ser.write(data.upper())

    def advance(self, dt: float) -> None:
        before = int(self._t)
        self._t += dt
        self._ser.write(b"T" * (int(self._t) - before))


def _read_exactly(port: serial.Serial, n: int) -> bytes:
    got = b""
    deadline = Deadline(5.0)
    while len(got) < n and not deadline.expired():
        got += port.read(n - len(got))
    return got


def test_simulator_serves_over_a_real_link_and_advances() -> None:
    with virtual_serial_pair() as pair, _EchoSim(pair.a) as sim:
        host = open_serial(pair.b, baudrate=9600, timeout=0.1)
        try:
            host.write(b"abc")
            assert _read_exactly(host, 3) == b"ABC"
            sim.advance(2.5)
            assert _read_exactly(host, 2) == b"TT"
            sim.check()
        finally:
            host.close()
    assert sim.closed
    assert sim.failure is None


def test_simulator_failure_is_kept_and_reraised_on_close() -> None:
    with virtual_serial_pair() as pair:
        sim = _EchoSim(pair.a, crash_on=b"!")
        host = open_serial(pair.b, baudrate=9600, timeout=0.1)
        try:
            host.write(b"!")
            sim._threads[0].join(5.0)
            assert isinstance(sim.failure, RuntimeError)
            with pytest.raises(DeviceError, match=r"echo simulator failed: RuntimeError"):
                sim.check()
            with pytest.raises(DeviceError, match="cannot handle"):
                sim.close()
            assert sim.closed
            sim.close()  # idempotent, the failure was reported once
        finally:
            host.close()


# -- SensorBase: read / latest / iterate ------------------------------------------------


class _LineSensor(SensorBase[bytes]):
    """Newline-framed lines from a serial port (a tiny stream driver)."""

    def __init__(self, port: str, *, timeout: float = 0.2) -> None:
        super().__init__(frame_id="line", default_timeout=timeout)
        self._ser = self._own(open_serial(port, baudrate=9600, timeout=0.01))
        self._buf = b""
        self._ready: list[bytes] = []

    def _take(self, data: bytes) -> None:
        self._buf += data
        *lines, self._buf = self._buf.split(b"\n")
        self._ready.extend(lines)

    def _read(self, timeout: float) -> bytes:
        deadline = Deadline(timeout)
        while not self._ready:
            if deadline.expired():
                raise MssrTimeoutError(f"no line within {timeout} s")
            self._take(self._ser.read(64))
        return self._ready.pop(0)

    def _drain(self) -> None:
        self._take(self._ser.read(self._ser.in_waiting or 0))
        while self._ready:
            self._deliver(self._ready.pop(0))


def _wait_buffered(port: serial.Serial, n: int) -> None:
    assert poll_until(lambda: True if port.in_waiting >= n else None, 5.0, 0.001)


def test_latest_read_and_stats() -> None:
    with virtual_serial_pair() as pair:
        dev = open_serial(pair.a, baudrate=9600)
        try:
            with _LineSensor(pair.b) as s:
                assert s.latest() is None
                dev.write(b"one\ntwo\n")
                assert s.read() == b"one"  # the next new one
                assert s.latest() == b"two"  # decoded from the buffer, no wait
                dev.write(b"three\n")
                assert s.read() == b"three"  # "two" was handed out by latest()
                assert s.latest() == b"three"
                with pytest.raises(MssrTimeoutError):
                    s.read(0.05)
                st = s.stats
                assert isinstance(st, SensorStats)
                assert (st.messages, st.errors, st.timeouts) == (3, 0, 1)
                with pytest.raises(AttributeError):
                    st.messages = 0  # type: ignore[misc]
        finally:
            dev.close()


def test_iteration_waits_through_timeouts_until_closed() -> None:
    with virtual_serial_pair() as pair:
        dev = open_serial(pair.a, baudrate=9600)
        try:
            s = _LineSensor(pair.b, timeout=0.02)

            def after_two_timeouts() -> None:
                # The next line comes only once the iterating reader has timed out twice.
                poll_until(lambda: True if s.stats.timeouts >= 2 else None, 10.0, 0.005)
                dev.write(b"b\n")

            writer = threading.Thread(target=after_two_timeouts)
            dev.write(b"a\n")
            got: list[bytes] = []
            for line in s:
                got.append(line)
                if line == b"a":
                    writer.start()
                else:
                    s.close()
            writer.join()
            assert got == [b"a", b"b"]
            assert s.stats.timeouts >= 2
        finally:
            dev.close()


# -- lazy packages (mssr._lazy) ----------------------------------------------------------

_LAZY_PACKAGES = ("mssr.drivers.omnicam", "mssr.record", "mssr.robot", "mssr.telecontrol")


def _type_checking_imports(package: str) -> dict[str, str]:
    """name -> submodule, from the package's ``if TYPE_CHECKING:`` block (what mypy sees)."""
    import ast
    import importlib.util
    import pathlib

    spec = importlib.util.find_spec(package)
    assert spec is not None
    assert spec.origin is not None
    tree = ast.parse(pathlib.Path(spec.origin).read_text(encoding="utf-8"))
    found: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom)
                assert imp.module is not None
                assert imp.module.startswith(package + "."), imp.module
                for alias in imp.names:
                    found[alias.asname or alias.name] = imp.module[len(package) + 1 :]
    return found


@pytest.mark.parametrize("package", _LAZY_PACKAGES)
def test_lazy_package_lists_agree_and_every_name_loads(package: str) -> None:
    import importlib

    mod = importlib.import_module(package)
    homes: dict[str, str] = mod._HOMES
    # the three lists a lazy package keeps: __all__, the homes, the names mypy sees
    assert sorted(mod.__all__) == sorted(homes)
    assert _type_checking_imports(package) == homes
    for name, home in homes.items():
        value = getattr(mod, name)
        assert value is getattr(importlib.import_module(f"{package}.{home}"), name)
    assert set(homes) <= set(dir(mod))
    with pytest.raises(AttributeError, match=rf"module '{package}' has no attribute 'nope'"):
        mod.nope  # noqa: B018


def test_every_lazy_package_is_checked() -> None:
    import pathlib

    import mssr

    root = pathlib.Path(mssr.__file__).parent
    users = {
        ".".join(("mssr", *p.parent.relative_to(root).parts))
        for p in root.rglob("__init__.py")
        if "lazy_attributes(__name__" in p.read_text(encoding="utf-8")
    }
    assert users == set(_LAZY_PACKAGES)
