"""CMPS03 compass and the three I2C bus implementations."""

from __future__ import annotations

import ctypes
import errno
import math
import threading

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mssr.drivers import i2c
from mssr.drivers.cmps03 import RESOLUTION, Cmps03
from mssr.errors import ConfigurationError, DeviceError, MssrTimeoutError
from mssr.sensor import Sensor
from mssr.sim.cmps03 import MagneticAnomaly, SimulatedCmps03
from mssr.sim.robot import SimulatedRobot
from mssr.units import bearing_deg_to_yaw


def _bus(robot: SimulatedRobot, **kw: object) -> tuple[i2c.RegisterFileBus, SimulatedCmps03]:
    sim = SimulatedCmps03(robot, noise_std_deg=0.0, **kw)  # type: ignore[arg-type]
    return i2c.RegisterFileBus({0x60: sim}), sim


# ----------------------------------------------------------------------------- conversion
@pytest.mark.parametrize(
    ("bearing_deg", "yaw_deg"),
    [(0.0, 90.0), (90.0, 0.0), (180.0, -90.0), (270.0, 180.0), (359.9, 90.1), (45.0, 45.0)],
)
def test_bearing_to_yaw(bearing_deg: float, yaw_deg: float) -> None:
    assert math.degrees(bearing_deg_to_yaw(bearing_deg)) == pytest.approx(yaw_deg)


def test_declination_east_positive() -> None:
    # Declination 10 deg east: magnetic north points 10 deg east of true north, so a
    # magnetic bearing of 0 is a true bearing of 10 deg: yaw 80 deg.
    assert math.degrees(bearing_deg_to_yaw(0.0, math.radians(10.0))) == pytest.approx(80.0)


# ----------------------------------------------------------------------------- driver
@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 90.0, 179.0, -90.0, -135.5])
def test_heading_follows_the_robot(theta_deg: float) -> None:
    robot = SimulatedRobot(pose=(0.0, 0.0, math.radians(theta_deg)))
    bus, _ = _bus(robot)
    with Cmps03(bus) as compass:
        assert isinstance(compass, Sensor)
        h = compass.read()
        assert h.yaw == pytest.approx(math.radians(theta_deg), abs=math.radians(0.051))
        assert h.variance == pytest.approx(RESOLUTION**2 / 12)
        assert h.header.frame_id == "compass"


def test_registers_revision_byte_and_word() -> None:
    robot = SimulatedRobot(pose=(0.0, 0.0, math.radians(90.0 - 123.4)))  # bearing 123.4
    bus, _ = _bus(robot, revision=9)
    with Cmps03(bus) as c:
        assert c.revision == 9
        assert c.software_revision() == 9
        assert c.bearing_word() == 1234
        assert c.bearing_byte() == round(123.4 * 256 / 360)
        assert c.bearing_deg() == pytest.approx(123.4)


def test_word_is_read_in_one_transaction() -> None:
    robot = SimulatedRobot()
    bus, sim = _bus(robot)
    with Cmps03(bus) as c:
        before = sim.transactions
        c.bearing_word()
        assert sim.transactions == before + 1


def test_declination_and_configured_variance() -> None:
    robot = SimulatedRobot(pose=(0.0, 0.0, 0.25))
    bus, _ = _bus(robot, declination=math.radians(3.0))
    with Cmps03(bus, declination=math.radians(3.0), variance=math.radians(3.0) ** 2) as c:
        h = c.read()
    assert h.yaw == pytest.approx(0.25, abs=math.radians(0.051))
    assert h.variance == pytest.approx(math.radians(3.0) ** 2)


def test_probe_failure_names_the_address() -> None:
    bus = i2c.RegisterFileBus()
    with pytest.raises(DeviceError, match="0x60"):
        Cmps03(bus)
    with pytest.raises(ConfigurationError, match="0x60"):
        Cmps03(bus, address=0xC0)


def test_busy_module_is_retried_and_a_gone_one_times_out() -> None:
    robot = SimulatedRobot()
    bus, _ = _bus(robot, busy_every=2)
    with Cmps03(bus, retry_delay=0.0) as c:
        for _ in range(4):
            c.read()
        bus.detach(0x60)
        with pytest.raises(MssrTimeoutError, match="0x60"):
            c.read(0.02)


def test_out_of_range_word_is_rejected() -> None:
    robot = SimulatedRobot()
    bus, sim = _bus(robot)
    with Cmps03(bus, retry_delay=0.0) as c:
        sim.begin = lambda: None  # type: ignore[method-assign]
        sim.registers[2:4] = bytes([0x0E, 0x10])  # 3600
        with pytest.raises(MssrTimeoutError, match="3600"):
            c.read(0.01)


def test_noise_anomaly_and_calibration() -> None:
    robot = SimulatedRobot(pose=(0.0, 0.0, 0.0))
    sim = SimulatedCmps03(robot, noise_std_deg=1.0, seed=4,
                          anomalies=[MagneticAnomaly(0.0, 0.0, 2.0, 20.0)],
                          deviation_deg=5.0)
    bus = i2c.RegisterFileBus({0x60: sim})
    with Cmps03(bus) as c:
        yaws = [math.degrees(c.read().yaw) for _ in range(200)]
        mean = sum(yaws) / len(yaws)
        spread = math.sqrt(sum((y - mean) ** 2 for y in yaws) / len(yaws))
        assert 0.7 < spread < 1.3
        # bearing 90 deg, +20 deg anomaly, then deviation 5 sin(110 + 30 deg): yaw clockwise
        assert mean == pytest.approx(-20.0 - 5.0 * math.sin(math.radians(140.0)), abs=0.5)
        prompts: list[str] = []
        c.calibrate(prompts.append)
        assert prompts == ["north", "east", "south", "west"]
        assert sim.calibrated
        robot_far = SimulatedRobot(pose=(50.0, 50.0, 0.0))
        sim.robot = robot_far
        yaws = [math.degrees(c.read().yaw) for _ in range(100)]
        assert sum(yaws) / len(yaws) == pytest.approx(0.0, abs=0.5)


def test_disturbance_function() -> None:
    robot = SimulatedRobot(pose=(3.0, 0.0, 0.0))
    sim = SimulatedCmps03(robot, noise_std_deg=0.0, disturbance=lambda x, y: 2.0 * x)
    with Cmps03(i2c.RegisterFileBus({0x60: sim})) as c:
        assert math.degrees(c.read().yaw) == pytest.approx(-6.0, abs=0.06)


def test_simulator_arguments() -> None:
    with pytest.raises(ConfigurationError, match="noise_std_deg"):
        SimulatedCmps03(SimulatedRobot(), noise_std_deg=-1.0)
    with pytest.raises(ConfigurationError, match="busy_every"):
        SimulatedCmps03(SimulatedRobot(), busy_every=-1)


# ----------------------------------------------------------------------------- buses
def test_a_closed_bus_fails_at_once_and_ends_iteration() -> None:
    # a closed bus is not a busy module: no retrying for the timeout, and no endless loop
    robot = SimulatedRobot()
    bus, _ = _bus(robot)
    with Cmps03(bus, timeout=5.0) as c:
        c.read()
        bus.close()
        with pytest.raises(DeviceError, match="closed"):
            c.read()
        assert c.stats.timeouts == 0
        ended: list[BaseException] = []

        def iterate() -> None:
            try:
                next(iter(c))
            except BaseException as exc:  # reported below
                ended.append(exc)

        t = threading.Thread(target=iterate)
        t.start()
        t.join(10.0)  # bounded: the old code looped here for ever
        assert not t.is_alive()
        assert len(ended) == 1
        assert isinstance(ended[0], DeviceError)


def test_what_is_not_a_bus_is_refused() -> None:
    for bad in ("/dev/i2c-1", 1, None):
        with pytest.raises(ConfigurationError, match=r"^bus must be an I2C bus"):
            Cmps03(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("length", [True, 1.5, "2", 0, 8193])
def test_bus_read_length_is_an_int(length: object) -> None:
    bus = i2c.RegisterFileBus({0x21: i2c.RegisterFile(8)})
    with pytest.raises(ConfigurationError, match=r"^I2C read length must be an int in 1\.\.8192"):
        bus.read(0x21, length)  # type: ignore[arg-type]


@pytest.mark.parametrize("data", ["ab", [1, 2], None, 7])
def test_bus_write_data_is_bytes(data: object) -> None:
    bus = i2c.RegisterFileBus({0x21: i2c.RegisterFile(8)})
    with pytest.raises(ConfigurationError, match=r"^I2C write data must be bytes"):
        bus.write(0x21, data)  # type: ignore[arg-type]
    bus.write(0x21, bytearray([1, 2]))  # bytes-like is fine
    bus.write(0x21, memoryview(b"\x01\x02"))


def test_register_file_bus_basics() -> None:
    rf = i2c.RegisterFile(8, read_only=[0])
    bus = i2c.RegisterFileBus({0x21: rf})
    bus.write_register(0x21, 3, 0xAB)
    bus.write(0x21, bytes([0, 0x55]))  # read-only: ignored
    assert bus.read_registers(0x21, 2, 3) == bytes([0, 0xAB, 0])
    assert bus.read(0x21, 1) == b"\x00"  # pointer continued at 5
    with pytest.raises(DeviceError, match="0x22"):
        bus.read(0x22, 1)
    with pytest.raises(ConfigurationError, match="7-bit"):
        bus.read(0x80, 1)
    with pytest.raises(ConfigurationError, match="length"):
        bus.read(0x21, 0)
    with pytest.raises(ConfigurationError, match="at least one"):
        bus.transfer([])
    bus.close()
    bus.close()
    with pytest.raises(DeviceError, match="closed"):
        bus.read(0x21, 1)


@given(st.binary(min_size=1, max_size=20), st.integers(1, 16))
def test_register_file_never_escapes_with_foreign_errors(data: bytes, n: int) -> None:
    rf = i2c.RegisterFile(16)
    bus = i2c.RegisterFileBus({0x30: rf})
    bus.write(0x30, data)
    assert len(bus.read(0x30, n)) == n


def test_linux_bus_open_failure_names_the_path() -> None:
    with pytest.raises(DeviceError, match="/dev/i2c-97"):
        i2c.LinuxI2cBus(97)
    with pytest.raises(ConfigurationError):
        i2c.LinuxI2cBus(True)  # type: ignore[arg-type]


class _FakeI2cDev:
    """Stands in for the kernel: decodes the I2C_RDWR structures and serves a bus."""

    def __init__(self, bus: i2c.RegisterFileBus) -> None:
        self.bus = bus
        self.calls = 0

    def ioctl(self, fd: int, request: int, arg: object) -> int:
        assert request == i2c.I2C_RDWR
        data = arg
        assert isinstance(data, i2c._I2cRdwrData)
        self.calls += 1
        msgs = []
        for k in range(data.nmsgs):
            m = data.msgs[k]
            if m.flags & i2c.I2C_M_RD:
                msgs.append(i2c.I2cMessage.read_msg(m.addr, m.len))
            else:
                msgs.append(i2c.I2cMessage.write_msg(m.addr, bytes(m.buf[: m.len])))
        try:
            reads = iter(self.bus.transfer(msgs))
        except DeviceError:
            raise OSError(errno.EREMOTEIO, "Remote I/O error") from None
        for k in range(data.nmsgs):
            m = data.msgs[k]
            if m.flags & i2c.I2C_M_RD:
                got = next(reads)
                ctypes.memmove(m.buf, got, len(got))
        return 0


def test_linux_bus_marshals_i2c_rdwr(monkeypatch: pytest.MonkeyPatch, tmp_path: object) -> None:
    robot = SimulatedRobot(pose=(0.0, 0.0, math.radians(90.0 - 200.5)))
    sim_bus, _ = _bus(robot)
    fake = _FakeI2cDev(sim_bus)
    monkeypatch.setattr(i2c.fcntl, "ioctl", fake.ioctl)
    with i2c.LinuxI2cBus("/dev/null") as bus, Cmps03(bus) as c:
        assert c.bearing_word() == 2005
        assert fake.calls >= 3
        with pytest.raises(DeviceError, match="0x61"):
            bus.read(0x61, 1)


class _FakeTinyUsb:
    """An i2c-tiny-usb adapter in software: vendor requests onto a register-file bus."""

    def __init__(self, bus: i2c.RegisterFileBus) -> None:
        self.bus = bus
        self.status = i2c.TinyUsbI2cBus.STATUS_IDLE
        self.delay: int | None = None
        self.pending: list[i2c.I2cMessage] = []
        self.log: list[tuple[int, int]] = []

    def ctrl_transfer(self, bmRequestType: int, bRequest: int, wValue: int = 0,
                      wIndex: int = 0, data_or_wLength: object = None,
                      timeout: int | None = None) -> object:
        t = i2c.TinyUsbI2cBus
        self.log.append((bmRequestType, bRequest))
        if bRequest == t.CMD_SET_DELAY:
            self.delay = wValue
            return 0
        if bRequest == t.CMD_GET_STATUS:
            return bytes([self.status])
        if bRequest == t.CMD_GET_FUNC:
            return (0x0EFF0009).to_bytes(4, "little")
        assert bRequest & ~3 == t.CMD_I2C_IO
        if wIndex not in self.bus.devices:
            self.status = t.STATUS_ADDRESS_NAK
            return b"" if wValue & 1 else 0
        self.status = t.STATUS_ADDRESS_ACK
        if wValue & i2c.I2C_M_RD:
            assert bmRequestType == 0xC1
            assert isinstance(data_or_wLength, int)
            return self.bus.transfer([i2c.I2cMessage.write_msg(wIndex, b"")] * 0
                                     + [i2c.I2cMessage.read_msg(wIndex, data_or_wLength)])[0]
        assert bmRequestType == 0x41
        assert isinstance(data_or_wLength, bytes)
        self.bus.write(wIndex, data_or_wLength)
        return len(data_or_wLength)


def test_tiny_usb_protocol() -> None:
    robot = SimulatedRobot(pose=(0.0, 0.0, math.radians(90.0 - 10.0)))
    sim_bus, _ = _bus(robot)
    fake = _FakeTinyUsb(sim_bus)
    with i2c.TinyUsbI2cBus(fake, delay_us=20) as bus:
        assert fake.delay == 20
        assert bus.functionality() == 0x0EFF0009
        with Cmps03(bus) as c:
            fake.log.clear()
            assert c.bearing_word() == 100
        # write (BEGIN) + status, read (END) + status
        assert fake.log == [(0x41, 4 | 1), (0xC1, 3), (0xC1, 4 | 2), (0xC1, 3)]
        with pytest.raises(DeviceError, match="0x33"):
            bus.read(0x33, 1)
    with pytest.raises(ConfigurationError, match="delay_us"):
        i2c.TinyUsbI2cBus(fake, delay_us=-1)
