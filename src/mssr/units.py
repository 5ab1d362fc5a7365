"""Units and encodings shared by every mssr module (the bottom layer: stdlib only).

* angles: :func:`wrap_angle` into (-pi, pi];
* compass bearings: the one conversion between a compass bearing (degrees clockwise from
  magnetic north, what a CMPS03 or the board's compass relay reports) and a REP-103 yaw
  (radians counter-clockwise from true east), :func:`bearing_deg_to_yaw` and
  :func:`yaw_to_bearing_deg`;
* MODBUS register words: signed 16-bit and 32-bit values in 16-bit registers, high word
  first (:func:`to_s16`, :func:`from_s16`, :func:`to_u32`, :func:`from_u32`, :func:`to_s32`,
  :func:`from_s32`).
"""

from __future__ import annotations

import math

from mssr._validate import check_finite, check_int

__all__ = [
    "bearing_deg_to_yaw",
    "from_s16",
    "from_s32",
    "from_u32",
    "to_s16",
    "to_s32",
    "to_u32",
    "wrap_angle",
    "yaw_to_bearing_deg",
]

_PI = math.pi
_TWO_PI = 2.0 * math.pi
#: the largest |angle| (rad) a conversion takes: beyond it degrees() overflows to inf, and
#: such an angle is a unit error (the EKF bounds its angles the same way)
_ANGLE_BOUND = 1e6


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) into (-pi, pi].

    Angles already in range are returned bit-identical. Non-finite input gives NaN (inf has
    no direction).
    """
    if -_PI < a <= _PI:
        return float(a)
    if not math.isfinite(a):
        return math.nan
    w = math.fmod(a + _PI, _TWO_PI)
    if w <= 0.0:
        w += _TWO_PI
    w -= _PI
    # a + pi may round so that the result lands a hair outside the interval.
    if w <= -_PI:
        w = _PI
    return w


def bearing_deg_to_yaw(bearing_deg: float, declination: float = 0.0) -> float:
    """REP-103 yaw from a compass bearing.

    Args:
        bearing_deg: bearing in degrees clockwise from magnetic north (any finite value;
            360 and 0 are the same direction).
        declination: magnetic declination in rad, east positive (true = magnetic +
            declination).

    Returns:
        yaw in rad, counter-clockwise from true east, in (-pi, pi].
    """
    b = check_finite(bearing_deg, "bearing_deg")
    d = check_finite(declination, "declination")
    return wrap_angle(_PI / 2.0 - (math.radians(b) + d))


def yaw_to_bearing_deg(yaw: float, declination: float = 0.0) -> float:
    """Compass bearing in degrees clockwise from magnetic north, in [0, 360), of a REP-103 yaw
    (rad, counter-clockwise from true east, at most 1e6 in size); ``declination`` in rad,
    east positive."""
    y = check_finite(yaw, "yaw (rad)", min=-_ANGLE_BOUND, max=_ANGLE_BOUND)
    d = check_finite(declination, "declination (rad)", min=-_ANGLE_BOUND, max=_ANGLE_BOUND)
    deg = math.degrees(_PI / 2.0 - y - d) % 360.0
    return 0.0 if deg >= 360.0 else deg


def to_s16(register: int) -> int:
    """Interpret one register (0..65535) as a two's-complement signed 16-bit value."""
    r = check_int(register, "register", min=0, max=0xFFFF)
    return r - 0x10000 if r & 0x8000 else r


def from_s16(value: int) -> int:
    """Encode a signed 16-bit value (-32768..32767) as one register."""
    return check_int(value, "signed 16-bit value", min=-0x8000, max=0x7FFF) & 0xFFFF


def to_u32(high: int, low: int) -> int:
    """Combine two registers, high word first, into an unsigned 32-bit value."""
    h = check_int(high, "high register", min=0, max=0xFFFF)
    lo = check_int(low, "low register", min=0, max=0xFFFF)
    return (h << 16) | lo


def to_s32(high: int, low: int) -> int:
    """Combine two registers, high word first, into a two's-complement signed 32-bit value."""
    u = to_u32(high, low)
    return u - 0x1_0000_0000 if u & 0x8000_0000 else u


def from_u32(value: int) -> list[int]:
    """Split an unsigned 32-bit value into two registers ``[high, low]``."""
    v = check_int(value, "unsigned 32-bit value", min=0, max=0xFFFF_FFFF)
    return [(v >> 16) & 0xFFFF, v & 0xFFFF]


def from_s32(value: int) -> list[int]:
    """Split a signed 32-bit value into two registers ``[high, low]`` (two's complement)."""
    v = check_int(value, "signed 32-bit value", min=-0x8000_0000, max=0x7FFF_FFFF)
    return from_u32(v & 0xFFFF_FFFF)
