"""The MSSR board register map and its codec (no I/O).

This module is the executable form of ``docs/register-map.md``, the contract between the
host and the dsPIC30F4011 firmware: register addresses, bit fields, scalings, and pure
functions that turn register values into typed samples and back. The drivers
(:mod:`mssr.drivers.board.drivers`) and the simulated board (:mod:`mssr.sim.board`) both use
it, so the two cannot drift apart. It loads no MODBUS I/O (no pymodbus): register words are
packed by :mod:`mssr.units`, the sample types live in :mod:`mssr.messages`.

Conventions: addresses are MODBUS protocol addresses (0-based); 32-bit values occupy two
registers, high word first; signed values are two's complement; speeds are wheel angular
speeds in mrad/s; echo times in microseconds; bearings in tenths of a degree clockwise from
magnetic north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import Final

from mssr._validate import check_finite, check_int, check_nonnegative
from mssr.errors import ConfigurationError, FrameError
from mssr.messages import MotorFault, MotorSample, MotorStatus
from mssr.units import (
    bearing_deg_to_yaw,
    from_s16,
    from_u32,
    to_s16,
    to_u32,
    yaw_to_bearing_deg,
)

__all__ = [
    "COMPASS_NONE",
    "DEFAULT_LEFT_ID",
    "DEFAULT_RIGHT_ID",
    "DEFAULT_SENSOR_ID",
    "ECHO_NO_OBJECT_US",
    "ECHO_TIMEOUT_US",
    "FIRING_SLOTS",
    "FIRMWARE_ID_MOTOR",
    "FIRMWARE_ID_SENSOR",
    "MAP_VERSION",
    "MOTOR_POLL_ADDRESS",
    "MOTOR_POLL_COUNT",
    "SENSOR_POLL_ADDRESS",
    "SENSOR_POLL_COUNT",
    "SONAR_COUNT",
    "SONAR_FIELD_OF_VIEW",
    "SONAR_MAX_RANGE",
    "SONAR_MIN_RANGE",
    "SONAR_MOUNTS",
    "US_PER_METRE",
    "Identity",
    "MotorCoil",
    "MotorFault",
    "MotorHolding",
    "MotorInput",
    "MotorSample",
    "MotorStatus",
    "SensorHolding",
    "SensorInput",
    "SensorSample",
    "SensorStatus",
    "SonarMount",
    "bearing_tenths_to_yaw",
    "decode_identity",
    "decode_motor_poll",
    "decode_sensor_poll",
    "echo_to_range",
    "encode_identity",
    "encode_motor_poll",
    "encode_sensor_poll",
    "gain_from_register",
    "gain_to_register",
    "range_to_echo",
    "speed_from_register",
    "speed_to_register",
    "yaw_to_bearing_tenths",
]

# -- identity ----------------------------------------------------------------------------

#: Default device ids on the RS-485 line.
DEFAULT_RIGHT_ID: Final = 1
DEFAULT_LEFT_ID: Final = 2
DEFAULT_SENSOR_ID: Final = 3

#: Firmware ids (input register 0): ASCII "MC" motor controller, "SB" sensor board.
FIRMWARE_ID_MOTOR: Final = 0x4D43
FIRMWARE_ID_SENSOR: Final = 0x5342
#: Register map version (input register 1): major << 8 | minor. Hosts accept any minor.
MAP_VERSION: Final = 0x0100


@dataclass(frozen=True, slots=True)
class Identity:
    """Identity block of a board (input registers 0..2).

    Attributes:
        firmware_id: FIRMWARE_ID_MOTOR or FIRMWARE_ID_SENSOR.
        map_version: register map version, major << 8 | minor.
        firmware_version: firmware release, major << 8 | minor.
    """

    firmware_id: int
    map_version: int
    firmware_version: int

    @property
    def kind(self) -> str:
        """``"motor controller"``, ``"sensor board"`` or ``"unknown (0x....)"``."""
        if self.firmware_id == FIRMWARE_ID_MOTOR:
            return "motor controller"
        if self.firmware_id == FIRMWARE_ID_SENSOR:
            return "sensor board"
        return f"unknown device (firmware id 0x{self.firmware_id:04X})"

    @property
    def map_version_str(self) -> str:
        """Map version as ``"major.minor"``."""
        return f"{self.map_version >> 8}.{self.map_version & 0xFF}"

    @property
    def firmware_version_str(self) -> str:
        """Firmware version as ``"major.minor"``."""
        return f"{self.firmware_version >> 8}.{self.firmware_version & 0xFF}"


def _expect(regs: list[int], n: int, what: str) -> None:
    """A block of ``n`` registers, each a 16-bit word (an int in 0..65535)."""
    if not isinstance(regs, (list, tuple)):
        raise FrameError(f"{what} needs a list of {n} registers, got {regs!r}")
    if len(regs) != n:
        raise FrameError(f"{what} needs {n} registers, got {len(regs)}")
    for i, r in enumerate(regs):
        if type(r) is not int or not 0 <= r <= 0xFFFF:
            raise FrameError(f"{what} register {i} is {r!r}, not a 16-bit word (0..65535)")


def decode_identity(regs: list[int]) -> Identity:
    """Identity from input registers 0..2."""
    _expect(regs, 3, "identity block")
    return Identity(regs[0], regs[1], regs[2])


def encode_identity(identity: Identity) -> list[int]:
    """Input registers 0..2 of an identity."""
    return [identity.firmware_id, identity.map_version, identity.firmware_version]


# -- motor controller --------------------------------------------------------------------


class MotorInput(IntEnum):
    """Motor controller input registers (function 0x04)."""

    FIRMWARE_ID = 0
    MAP_VERSION = 1
    FIRMWARE_VERSION = 2
    LOOP_COUNTER = 3  #: u16, +1 per speed-control period (5 ms), wraps
    ENCODER_HI = 4  #: u32 encoder count, high word
    ENCODER_LO = 5  #: u32 encoder count, low word
    SPEED = 6  #: s16 measured wheel speed, mrad/s
    STATUS = 7  #: MotorStatus bits
    FAULTS = 8  #: MotorFault bits (latched until FAULT_RESET)
    DUTY = 9  #: s16 PWM duty, per mille (-1000..1000)
    WATCHDOG_LEFT = 10  #: u16 ms until the watchdog trips (0: tripped or disabled)
    SUPPLY = 11  #: u16 motor supply voltage, mV


class MotorHolding(IntEnum):
    """Motor controller holding registers (functions 0x03, 0x06, 0x10)."""

    SETPOINT = 0  #: s16 wheel speed setpoint, mrad/s; every write feeds the watchdog
    WATCHDOG_MS = 1  #: u16 command watchdog, ms (0 disables; else 20..60000)
    KP = 2  #: u16 proportional gain, 1e-4 duty per rad/s
    KI = 3  #: u16 integral gain, 1e-4 duty per rad
    KD = 4  #: u16 derivative gain, 1e-4 duty per rad/s^2
    MAX_SPEED = 5  #: u16 setpoint limit, mrad/s (larger |setpoint| is refused, code 3)


class MotorCoil(IntEnum):
    """Motor controller coils (functions 0x01, 0x05, 0x0F)."""

    DRIVE_ENABLE = 0  #: 1 = H-bridge enabled (refused with code 4 while a fault is latched)
    FAULT_RESET = 1  #: write 1 to clear latched faults; always reads 0


# MotorStatus (MotorInput.STATUS bits), MotorFault (MotorInput.FAULTS bits, latched) and
# MotorSample (one motor poll) are defined in mssr.messages and re-exported here.


#: The motor block of a full poll: LOOP_COUNTER .. FAULTS.
MOTOR_POLL_ADDRESS: Final = int(MotorInput.LOOP_COUNTER)
MOTOR_POLL_COUNT: Final = int(MotorInput.FAULTS) - int(MotorInput.LOOP_COUNTER) + 1

_MRAD: Final = 1000.0
_GAIN_SCALE: Final = 1e-4


def speed_to_register(omega: float, name: str = "wheel speed") -> int:
    """A wheel angular speed in rad/s as an s16 register in mrad/s (rounded).

    Raises:
        ConfigurationError: not a finite number, or beyond +-32.767 rad/s.
    """
    scaled = check_finite(omega, f"{name} (rad/s)") * _MRAD
    if not -0x8000 - 0.5 < scaled < 0x7FFF + 0.5:  # before round(): 1e308 * 1000 is inf
        raise ConfigurationError(f"{name} {omega!r} rad/s does not fit -32.768..32.767 rad/s")
    return from_s16(round(scaled))


def speed_from_register(register: int) -> float:
    """An s16 mrad/s register as rad/s."""
    return to_s16(register) / _MRAD


def gain_to_register(gain: float, name: str = "gain") -> int:
    """A PID gain (duty per rad/s, per rad, or per rad/s^2) as a u16 in units of 1e-4."""
    scaled = check_nonnegative(gain, name) / _GAIN_SCALE
    if not scaled < 0xFFFF + 0.5:  # before round(): 1e308 / 1e-4 is inf
        raise ConfigurationError(f"{name} {gain!r} exceeds the register limit 6.5535")
    return round(scaled)


def gain_from_register(register: int) -> float:
    """A u16 gain register in units of 1e-4 as a float."""
    return check_int(register, "gain register", min=0, max=0xFFFF) * _GAIN_SCALE


def decode_motor_poll(regs: list[int]) -> MotorSample:
    """MotorSample from the MOTOR_POLL_COUNT registers read at MOTOR_POLL_ADDRESS."""
    _expect(regs, MOTOR_POLL_COUNT, "motor poll")
    return MotorSample(
        loop_counter=regs[0],
        count=to_u32(regs[1], regs[2]),
        speed=speed_from_register(regs[3]),
        status=MotorStatus(regs[4] & 0x1F),
        faults=MotorFault(regs[5] & 0x1F),
    )


def encode_motor_poll(sample: MotorSample) -> list[int]:
    """The registers of a motor poll (the firmware's side of decode_motor_poll)."""
    return [
        sample.loop_counter & 0xFFFF,
        *from_u32(sample.count & 0xFFFF_FFFF),
        speed_to_register(sample.speed, "measured speed"),
        int(sample.status),
        int(sample.faults),
    ]


# -- sensor board ------------------------------------------------------------------------

SONAR_COUNT: Final = 8
#: Echo longer than this means no object (SRF05: 23.2 ms ~ 4 m), us.
ECHO_NO_OBJECT_US: Final = 23200
#: What the firmware stores when the echo line never rose or fell (the SRF05 times out ~30 ms).
ECHO_TIMEOUT_US: Final = 30000
#: Round-trip echo time per metre of range: 58 us per cm.
US_PER_METRE: Final = 5800.0
SONAR_MIN_RANGE: Final = 0.04
SONAR_MAX_RANGE: Final = 4.0
#: SRF05 beam, full cone angle, rad (about 30 degrees).
SONAR_FIELD_OF_VIEW: Final = math.radians(30.0)
#: COMPASS_BEARING value when the CMPS03 does not answer the sensor board.
COMPASS_NONE: Final = 0xFFFF


class SensorInput(IntEnum):
    """Sensor board input registers (function 0x04)."""

    FIRMWARE_ID = 0
    MAP_VERSION = 1
    FIRMWARE_VERSION = 2
    SWEEP_COUNTER = 3  #: u16, +1 when all four firing slots of a sweep are done
    ECHO_0 = 4  #: u16 echo time of sonar 0, us (0: not measured yet; >= 23200: no object)
    ECHO_1 = 5
    ECHO_2 = 6
    ECHO_3 = 7
    ECHO_4 = 8
    ECHO_5 = 9
    ECHO_6 = 10
    ECHO_7 = 11
    COMPASS_BEARING = 12  #: u16 tenths of a degree clockwise from magnetic north, 0..3599
    COMPASS_COUNTER = 13  #: u16, +1 per compass reading
    STATUS = 14  #: SensorStatus bits


class SensorHolding(IntEnum):
    """Sensor board holding registers (functions 0x03, 0x06, 0x10)."""

    SLOT_PERIOD_MS = 0  #: u16 time between firing slots, ms (25..1000, default 50)
    SONAR_ENABLE = 1  #: u16 bit i enables sonar i (bits 8..15 must be 0; default 0x00FF)
    COMPASS_PERIOD_MS = 2  #: u16 compass read period, ms (20..1000, default 100)


class SensorStatus(IntFlag):
    """SensorInput.STATUS bits."""

    SWEEPING = 1 << 0  #: at least one sonar enabled and firing
    COMPASS_OK = 1 << 1  #: the CMPS03 answered its last read


SENSOR_POLL_ADDRESS: Final = int(SensorInput.SWEEP_COUNTER)
SENSOR_POLL_COUNT: Final = int(SensorInput.STATUS) - int(SensorInput.SWEEP_COUNTER) + 1


@dataclass(frozen=True, slots=True)
class SonarMount:
    """Where a sonar sits on the robot (REP-103 base_link frame).

    Attributes:
        index: sonar number 0..7 (ECHO_<index>).
        name: frame name, e.g. ``"sonar_front_left"``.
        x: forward offset, m.
        y: leftward offset, m.
        yaw: beam direction, rad, counter-clockwise from forward.
    """

    index: int
    name: str
    x: float
    y: float
    yaw: float


_H = 0.35  # half the robot's length and width, m
_P = 0.15  # half the spacing of the two sonars of a pair, m

#: The default layout: one pair on each of the four sides.
SONAR_MOUNTS: Final[tuple[SonarMount, ...]] = (
    SonarMount(0, "sonar_front_left", _H, _P, 0.0),
    SonarMount(1, "sonar_front_right", _H, -_P, 0.0),
    SonarMount(2, "sonar_left_front", _P, _H, math.pi / 2),
    SonarMount(3, "sonar_left_rear", -_P, _H, math.pi / 2),
    SonarMount(4, "sonar_rear_left", -_H, _P, math.pi),
    SonarMount(5, "sonar_rear_right", -_H, -_P, math.pi),
    SonarMount(6, "sonar_right_rear", -_P, -_H, -math.pi / 2),
    SonarMount(7, "sonar_right_front", _P, -_H, -math.pi / 2),
)

#: Which sonars fire together: sensors facing away from each other share a slot; slots are
#: SLOT_PERIOD_MS (50 ms) apart, so a full sweep takes 200 ms, and the two sonars of one
#: side fire 100 ms apart.
FIRING_SLOTS: Final[tuple[tuple[int, int], ...]] = ((0, 5), (2, 6), (1, 4), (3, 7))


@dataclass(frozen=True, slots=True)
class SensorSample:
    """One sensor board poll.

    Attributes:
        sweep_counter: completed sweeps (u16, wraps).
        echo_us: the eight echo times, us.
        bearing: compass bearing in tenths of a degree clockwise from magnetic north, or
            None when the compass does not answer.
        compass_counter: compass readings so far (u16, wraps).
        status: SensorStatus bits.
    """

    sweep_counter: int
    echo_us: tuple[int, ...]
    bearing: int | None
    compass_counter: int
    status: SensorStatus


def decode_sensor_poll(regs: list[int]) -> SensorSample:
    """SensorSample from the SENSOR_POLL_COUNT registers read at SENSOR_POLL_ADDRESS.

    Raises:
        FrameError: wrong register count, or a bearing outside 0..3599 that is not
            COMPASS_NONE.
    """
    _expect(regs, SENSOR_POLL_COUNT, "sensor poll")
    raw_bearing = regs[1 + SONAR_COUNT]
    if raw_bearing != COMPASS_NONE and raw_bearing > 3599:
        raise FrameError(f"compass bearing register holds {raw_bearing}, outside 0..3599")
    return SensorSample(
        sweep_counter=regs[0],
        echo_us=tuple(regs[1 : 1 + SONAR_COUNT]),
        bearing=None if raw_bearing == COMPASS_NONE else raw_bearing,
        compass_counter=regs[2 + SONAR_COUNT],
        status=SensorStatus(regs[3 + SONAR_COUNT] & 0x3),
    )


def encode_sensor_poll(sample: SensorSample) -> list[int]:
    """The registers of a sensor poll (the firmware's side of decode_sensor_poll)."""
    if len(sample.echo_us) != SONAR_COUNT:
        raise ConfigurationError(f"need {SONAR_COUNT} echo times, got {len(sample.echo_us)}")
    return [
        sample.sweep_counter & 0xFFFF,
        *(min(max(int(e), 0), 0xFFFF) for e in sample.echo_us),
        COMPASS_NONE if sample.bearing is None else sample.bearing,
        sample.compass_counter & 0xFFFF,
        int(sample.status),
    ]


def echo_to_range(echo_us: int) -> float:
    """Range in m from an SRF05 echo time (REP-117).

    0 (never measured) gives NaN; an echo of ECHO_NO_OBJECT_US (23.2 ms) or longer gives
    +inf (no object); otherwise ``echo_us / 5800`` m. Readings below 0.04 m are returned as
    measured: the Range message's ``valid`` flags them.
    """
    echo_us = check_int(echo_us, "echo time (us)")
    if echo_us <= 0:
        return math.nan
    if echo_us >= ECHO_NO_OBJECT_US:
        return math.inf
    return echo_us / US_PER_METRE


def range_to_echo(distance: float) -> int:
    """The echo time in us an SRF05 reports for an object at ``distance`` m.

    +inf or anything farther than SONAR_MAX_RANGE gives ECHO_TIMEOUT_US (no echo);
    NaN gives 0 (no measurement).
    """
    if math.isnan(distance):
        return 0
    if distance > SONAR_MAX_RANGE or math.isinf(distance):
        return ECHO_TIMEOUT_US
    return max(1, round(max(distance, 0.0) * US_PER_METRE))


def bearing_tenths_to_yaw(tenths: int, declination: float = 0.0) -> float:
    """REP-103 yaw (rad, counter-clockwise from east, in (-pi, pi]) from the board's bearing.

    Args:
        tenths: bearing in tenths of a degree clockwise from magnetic north, 0..3599.
        declination: magnetic declination, rad, east positive (true = magnetic + declination).

    The conversion is :func:`mssr.units.bearing_deg_to_yaw`.
    """
    t = check_int(tenths, "bearing (tenths of a degree)", min=0, max=3599)
    return bearing_deg_to_yaw(t / 10.0, declination)


def yaw_to_bearing_tenths(yaw: float, declination: float = 0.0) -> int:
    """The board's compass bearing, tenths of a degree (0..3599), for a REP-103 yaw in rad
    (:func:`mssr.units.yaw_to_bearing_deg`, rounded to the register's resolution)."""
    return round(yaw_to_bearing_deg(yaw, declination) * 10.0) % 3600
