"""The MSSR register map codec: pure functions, no I/O."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mssr.drivers.board import regmap as rm
from mssr.errors import ConfigurationError, FrameError


def test_poll_blocks_fit_one_transaction_each() -> None:
    assert rm.MOTOR_POLL_COUNT == 6
    assert rm.SENSOR_POLL_COUNT == 12
    assert rm.MOTOR_POLL_ADDRESS + rm.MOTOR_POLL_COUNT - 1 == rm.MotorInput.FAULTS
    assert rm.SENSOR_POLL_ADDRESS + rm.SENSOR_POLL_COUNT - 1 == rm.SensorInput.STATUS


def test_firing_slots_cover_every_sonar_once_and_pair_opposite_sides() -> None:
    fired = sorted(i for slot in rm.FIRING_SLOTS for i in slot)
    assert fired == list(range(rm.SONAR_COUNT))
    for a, b in rm.FIRING_SLOTS:
        ya, yb = rm.SONAR_MOUNTS[a].yaw, rm.SONAR_MOUNTS[b].yaw
        assert math.cos(ya - yb) == pytest.approx(-1.0)  # facing away from each other


def test_mounts_one_pair_per_side() -> None:
    yaws = sorted(round(math.degrees(m.yaw)) for m in rm.SONAR_MOUNTS)
    assert yaws == [-90, -90, 0, 0, 90, 90, 180, 180]
    assert [m.index for m in rm.SONAR_MOUNTS] == list(range(8))


@given(
    st.integers(0, 0xFFFF),
    st.integers(0, 0xFFFF_FFFF),
    st.integers(-32767, 32767),
    st.integers(0, 0x1F),
    st.integers(0, 0x1F),
)
def test_motor_poll_round_trip(loop: int, count: int, speed: int, status: int, faults: int) -> None:
    sample = rm.MotorSample(
        loop, count, speed / 1000.0, rm.MotorStatus(status), rm.MotorFault(faults)
    )
    regs = rm.encode_motor_poll(sample)
    assert len(regs) == rm.MOTOR_POLL_COUNT
    assert all(0 <= r <= 0xFFFF for r in regs)
    assert rm.decode_motor_poll(regs) == sample


@given(
    st.integers(0, 0xFFFF),
    st.lists(st.integers(0, 30000), min_size=8, max_size=8),
    st.one_of(st.none(), st.integers(0, 3599)),
    st.integers(0, 0xFFFF),
)
def test_sensor_poll_round_trip(
    sweep: int, echoes: list[int], bearing: int | None, counter: int
) -> None:
    sample = rm.SensorSample(sweep, tuple(echoes), bearing, counter, rm.SensorStatus(3))
    regs = rm.encode_sensor_poll(sample)
    assert len(regs) == rm.SENSOR_POLL_COUNT
    assert rm.decode_sensor_poll(regs) == sample


def test_decoders_reject_wrong_sizes_and_values() -> None:
    with pytest.raises(FrameError, match="6 registers"):
        rm.decode_motor_poll([0] * 5)
    with pytest.raises(FrameError, match="12 registers"):
        rm.decode_sensor_poll([0] * 13)
    regs = [0] * 12
    regs[9] = 3600
    with pytest.raises(FrameError, match="3600"):
        rm.decode_sensor_poll(regs)
    with pytest.raises(FrameError, match="identity"):
        rm.decode_identity([1, 2])


def test_identity() -> None:
    ident = rm.decode_identity([rm.FIRMWARE_ID_MOTOR, 0x0102, 0x0305])
    assert ident.kind == "motor controller"
    assert ident.map_version_str == "1.2"
    assert ident.firmware_version_str == "3.5"
    assert rm.encode_identity(ident) == [rm.FIRMWARE_ID_MOTOR, 0x0102, 0x0305]
    assert rm.Identity(rm.FIRMWARE_ID_SENSOR, 0, 0).kind == "sensor board"
    assert "0x1234" in rm.Identity(0x1234, 0, 0).kind


def test_speed_scaling() -> None:
    assert rm.speed_to_register(1.5) == 1500
    assert rm.speed_to_register(-0.001) == 0xFFFF
    assert rm.speed_from_register(0xFFFF) == -0.001
    assert rm.speed_from_register(20000) == 20.0
    with pytest.raises(ConfigurationError, match="inf"):
        rm.speed_to_register(math.inf)
    with pytest.raises(ConfigurationError, match=r"40\.0"):
        rm.speed_to_register(40.0)


def test_gain_scaling() -> None:
    assert rm.gain_to_register(0.08) == 800
    assert rm.gain_from_register(15000) == pytest.approx(1.5)
    with pytest.raises(ConfigurationError, match="-1"):
        rm.gain_to_register(-1.0)
    with pytest.raises(ConfigurationError, match=r"6\.5535"):
        rm.gain_to_register(7.0)


def test_huge_values_are_configuration_errors_not_overflows() -> None:
    # 1e308 is finite, but scaled for a register it is not
    with pytest.raises(ConfigurationError, match="does not fit"):
        rm.speed_to_register(1e308)
    with pytest.raises(ConfigurationError, match=r"6\.5535"):
        rm.gain_to_register(1e308)
    with pytest.raises(ConfigurationError, match=r"^yaw \(rad\) must be a finite number in"):
        rm.yaw_to_bearing_tenths(1e308)
    assert rm.speed_to_register(32.767) == 0x7FFF  # the edges still fit
    assert rm.speed_to_register(-32.768) == 0x8000
    assert rm.gain_to_register(6.5535) == 0xFFFF
    for bad in (None, 5, "abc"):
        with pytest.raises(FrameError, match="needs a list of"):
            rm.decode_motor_poll(bad)  # type: ignore[arg-type]


def test_echo_conversion_follows_rep117() -> None:
    assert math.isnan(rm.echo_to_range(0))  # never measured
    assert rm.echo_to_range(rm.ECHO_NO_OBJECT_US) == math.inf
    assert rm.echo_to_range(rm.ECHO_TIMEOUT_US) == math.inf
    assert rm.echo_to_range(5800) == pytest.approx(1.0)  # 58 us per cm
    assert rm.echo_to_range(232) == pytest.approx(0.04)
    assert rm.echo_to_range(23199) == pytest.approx(23199 / 5800)
    assert rm.range_to_echo(1.0) == 5800
    assert rm.range_to_echo(math.inf) == rm.ECHO_TIMEOUT_US
    assert rm.range_to_echo(4.5) == rm.ECHO_TIMEOUT_US
    assert rm.range_to_echo(math.nan) == 0
    assert rm.range_to_echo(0.0) == 1


@pytest.mark.parametrize(
    ("tenths", "yaw"),
    [(0, math.pi / 2), (900, 0.0), (1800, -math.pi / 2), (2700, math.pi), (450, math.pi / 4)],
)
def test_bearing_to_yaw(tenths: int, yaw: float) -> None:
    assert rm.bearing_tenths_to_yaw(tenths) == pytest.approx(yaw, abs=1e-12)
    assert rm.yaw_to_bearing_tenths(yaw) == tenths


def test_declination_east_positive() -> None:
    # 10 deg east declination: magnetic north points 10 deg east of true north, so a robot
    # facing true north reads a magnetic bearing of 350 deg.
    d = math.radians(10.0)
    assert rm.yaw_to_bearing_tenths(math.pi / 2, d) == 3500
    assert rm.bearing_tenths_to_yaw(3500, d) == pytest.approx(math.pi / 2)
    with pytest.raises(ConfigurationError, match="3600"):
        rm.bearing_tenths_to_yaw(3600)


@given(st.floats(-math.pi, math.pi), st.floats(-0.5, 0.5))
def test_bearing_round_trip_within_resolution(yaw: float, decl: float) -> None:
    back = rm.bearing_tenths_to_yaw(rm.yaw_to_bearing_tenths(yaw, decl), decl)
    err = math.remainder(back - yaw, 2 * math.pi)
    assert abs(err) <= math.radians(0.05) + 1e-12
    assert -math.pi < back <= math.pi
