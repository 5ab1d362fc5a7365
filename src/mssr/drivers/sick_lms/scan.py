"""SICK LMS 2xx scans: units, measuring modes, the 0xB0 measured values (decoded in one
numba call), the scan layouts of the variants and the REP-103 :class:`~mssr.messages.LaserScan`.

Units: ranges in metres; the angles of a variant in degrees as the protocol states them
(the :class:`~mssr.messages.LaserScan` built by :func:`to_laser_scan` is in radians).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Final

import numpy as np
import numpy.typing as npt

from mssr.drivers.sick_lms import _kernels
from mssr.drivers.sick_lms.frame import STX, ReplyCode, build_reply
from mssr.errors import ConfigurationError, FrameError
from mssr.messages import Header, LaserScan

__all__ = [
    "MEASURING_MODES",
    "MIRROR_HZ",
    "MeasuredValues",
    "MeasuringMode",
    "Unit",
    "decode_measured_values",
    "encode_measured_values",
    "measuring_mode",
    "parse_measured_values",
    "scan_layout",
    "to_laser_scan",
]

_U8 = npt.NDArray[np.uint8]
_F64 = npt.NDArray[np.float64]
_U16 = npt.NDArray[np.uint16]

#: Mirror turns per second (75 Hz).
MIRROR_HZ: Final = 75.0
_MAX_VALUES = 0x3FF


class Unit(IntEnum):
    """Distance unit of the measured values (bits 14-15 of the count word)."""

    CM = 0
    MM = 1

    @property
    def metres(self) -> float:
        """Metres per count."""
        return 0.01 if self is Unit.CM else 0.001

    @property
    def decimals(self) -> int:
        """Decimal places of a range in metres at this unit's resolution (2 cm, 3 mm)."""
        return 2 if self is Unit.CM else 3

    @classmethod
    def parse(cls, value: str | int | Unit) -> Unit:
        """``"cm"``/``"mm"`` (or 0/1) as a :class:`Unit`; ConfigurationError otherwise."""
        if isinstance(value, str):
            try:
                return cls[value.strip().upper()]
            except KeyError:
                pass
        elif isinstance(value, int) and not isinstance(value, bool) and value in (0, 1):
            return cls(value)
        raise ConfigurationError(f"units must be 'cm' or 'mm', got {value!r}")


@dataclass(frozen=True, slots=True)
class MeasuringMode:
    """How a measuring mode splits each 16-bit value.

    Attributes:
        code: the mode byte of the configuration block.
        value_bits: bits of distance (13, 14, 15 or 16); the bits above are flags.
        dazzle_bit: the flag bit (0-2) that marks dazzle, or -1 when the mode has none.
        description: what the flag bits mean.
    """

    code: int
    value_bits: int
    dazzle_bit: int
    description: str

    @property
    def full_scale(self) -> int:
        """The largest count (error codes sit within 8 counts of it)."""
        return (1 << self.value_bits) - 1

    @property
    def max_valid(self) -> int:
        """The largest count that is a distance."""
        return self.full_scale - 9


#: The measuring modes of the LMS 2xx: modes 0-2 give 13-bit values and 3 flag bits,
#: 3-4 14 bits, 5-6 15 bits, 0x0F 16 bits without flags (meanings after public drivers;
#: flag meanings of modes 1-6 UNCONFIRMED).
MEASURING_MODES: Final[dict[int, MeasuringMode]] = {
    0x00: MeasuringMode(0x00, 13, 2, "8/80 m; flags field A, field B, dazzle"),
    0x01: MeasuringMode(0x01, 13, -1, "8/80 m; 3 reflector bits"),
    0x02: MeasuringMode(0x02, 13, -1, "8/80 m; flags field A, field B, field C"),
    0x03: MeasuringMode(0x03, 14, -1, "16 m; 2 reflector bits"),
    0x04: MeasuringMode(0x04, 14, -1, "16 m; flags field A, field B"),
    0x05: MeasuringMode(0x05, 15, -1, "32 m; 1 reflector bit"),
    0x06: MeasuringMode(0x06, 15, -1, "32 m; flag field A"),
    0x0F: MeasuringMode(0x0F, 16, -1, "32 m (mm) / 320 m (cm); no flags"),
}


def measuring_mode(mode: int | MeasuringMode) -> MeasuringMode:
    """The :class:`MeasuringMode` for a mode byte; ConfigurationError for an unknown one."""
    if isinstance(mode, MeasuringMode):
        return mode
    try:
        if isinstance(mode, bool):  # True == 1 would find mode 0x01
            raise TypeError
        return MEASURING_MODES[mode]
    except (KeyError, TypeError):
        raise ConfigurationError(
            f"unknown measuring mode {mode!r}; expected one of "
            f"{[hex(m) for m in MEASURING_MODES]}"
        ) from None


@dataclass(frozen=True, slots=True, eq=False)
class MeasuredValues:
    """0xB0: one scan's measured values.

    Attributes:
        count_word: the raw count word (bits 0-9 count, 14-15 unit; 10-13 partial-scan
            information, UNCONFIRMED).
        unit: distance unit of the values.
        mode: the measuring mode used to split the values.
        values: (n,) uint16 distance counts (flag bits removed).
        ranges: (n,) float64 metres; +inf for no return, NaN for an error code or dazzle.
        flags: (n,) uint8 flag bits (bit 0 field A, bit 1 field B, bit 2 field C / dazzle,
            or the reflector bits of modes 1, 3, 5).
        status: the status byte.
    """

    count_word: int
    unit: Unit
    mode: MeasuringMode
    values: _U16
    ranges: _F64
    flags: _U8
    status: int

    @property
    def count(self) -> int:
        """Number of values."""
        return int(self.count_word & 0x3FF)

    def __len__(self) -> int:
        return self.count


_MODE_CACHE: Final[dict[int, MeasuringMode]] = dict(MEASURING_MODES)
_VALUES_CODE: Final = int(ReplyCode.VALUES)  # a plain int compares faster than the enum
_UNITS: Final = (Unit.CM, Unit.MM)


def _freeze_values(
    word: int, unit: Unit, mode: MeasuringMode, values: _U16, ranges: _F64, flags: _U8,
    status: int,
) -> MeasuredValues:
    values.setflags(write=False)
    ranges.setflags(write=False)
    flags.setflags(write=False)
    return MeasuredValues(word, unit, mode, values, ranges, flags, status)


def parse_measured_values(
    data: bytes, mode: int | MeasuringMode = 0, status: int = 0
) -> MeasuredValues:
    """The measured values in the data of a 0xB0 reply (count word, values; no status).

    Raises:
        FrameError: no count word, fewer values than it says, or unknown unit bits.
    """
    m = measuring_mode(mode)
    if len(data) < 2:
        raise FrameError(f"0xB0 telegram with {len(data)} data bytes has no count word")
    word = data[0] | data[1] << 8
    n = word & 0x3FF
    if len(data) < 2 + 2 * n:
        raise FrameError(
            f"0xB0 count word says {n} values ({2 + 2 * n} data bytes), telegram has {len(data)}"
        )
    unit_bits = word >> 14
    if unit_bits > 1:
        raise FrameError(f"0xB0 unit bits {unit_bits:#04b} are neither cm (00) nor mm (01)")
    unit = _UNITS[unit_bits]
    values = np.empty(n, np.uint16)
    ranges = np.empty(n, np.float64)
    flags = np.empty(n, np.uint8)
    _kernels.decode_values(
        np.frombuffer(data, dtype=np.uint8), 2, n, m.value_bits, m.dazzle_bit, unit.metres,
        values, ranges, flags,
    )
    return _freeze_values(word, unit, m, values, ranges, flags, status)


def decode_measured_values(
    frame: bytes, measuring_mode_code: int | MeasuringMode = 0
) -> MeasuredValues:
    """Check (length, CRC) and decode a whole 0xB0 telegram in one kernel call.

    The fast path of :func:`~mssr.drivers.sick_lms.decode_telegram` +
    :func:`~mssr.drivers.sick_lms.parse_reply` for scans.

    Raises:
        FrameError: not a 0xB0 reply, bad length, bad CRC, unknown unit bits.
    """
    mode = _MODE_CACHE.get(measuring_mode_code) if isinstance(measuring_mode_code, int) else None
    if mode is None:
        mode = measuring_mode(measuring_mode_code)
    if len(frame) < 10 or frame[0] != STX or frame[4] != _VALUES_CODE:
        raise FrameError(f"not a 0xB0 telegram: {bytes(frame[:8]).hex(' ')}")
    word = frame[5] | frame[6] << 8
    n = word & 0x3FF
    values = np.empty(n, np.uint16)
    ranges = np.empty(n, np.float64)
    flags = np.empty(n, np.uint8)
    rc = _kernels.decode_b0_frame(
        np.frombuffer(frame, dtype=np.uint8), mode.value_bits, mode.dazzle_bit, values,
        ranges, flags,
    )
    if rc != 0:
        if rc == _kernels.BAD_CRC:
            raise FrameError("bad CRC in 0xB0 telegram")
        if rc == _kernels.BAD_UNIT:
            raise FrameError("0xB0 unit bits are neither cm (00) nor mm (01)")
        raise FrameError(
            f"0xB0 telegram of {len(frame)} bytes disagrees with its length field or "
            f"its count of {n} values"
        )
    return _freeze_values(word, _UNITS[word >> 14], mode, values, ranges, flags, frame[-3])


def encode_measured_values(
    values: npt.ArrayLike,
    *,
    unit: Unit | str = Unit.MM,
    flags: npt.ArrayLike | None = None,
    mode: int | MeasuringMode = 0,
    status: int = 0x10,
    address: int = 0,
) -> bytes:
    """A 0xB0 reply telegram carrying distance counts ``values`` (and ``flags`` bits).

    Raises:
        ConfigurationError: a value over the mode's value bits, a flag over its flag bits,
            or more values than the count field holds.
    """
    m = measuring_mode(mode)
    u = Unit.parse(unit)
    v = np.asarray(values, dtype=np.int64).ravel()
    if v.shape[0] > _MAX_VALUES:
        raise ConfigurationError(f"{v.shape[0]} values do not fit the 10-bit count field")
    if v.size and (v.min() < 0 or v.max() > m.full_scale):
        raise ConfigurationError(
            f"values must be 0..{m.full_scale} in measuring mode 0x{m.code:02X}, got "
            f"{int(v.min())}..{int(v.max())}"
        )
    words = v.copy()
    if flags is not None:
        f = np.asarray(flags, dtype=np.int64).ravel()
        if f.shape != v.shape:
            raise ConfigurationError(f"flags has {f.shape[0]} entries, values {v.shape[0]}")
        limit = (1 << (16 - m.value_bits)) - 1
        if f.size and (f.min() < 0 or f.max() > limit):
            raise ConfigurationError(f"flags must be 0..{limit} in mode 0x{m.code:02X}")
        words |= f << m.value_bits
    word = v.shape[0] | (int(u) << 14)
    data = word.to_bytes(2, "little") + words.astype("<u2").tobytes()
    return build_reply(ReplyCode.VALUES, data, status, address)


#: Value count -> (scan angle deg, resolution deg) of the LMS 2xx variants.
_LAYOUTS: Final[dict[int, tuple[int, float]]] = {
    181: (180, 1.0),
    361: (180, 0.5),
    101: (100, 1.0),
    201: (100, 0.5),
    401: (100, 0.25),
}


def scan_layout(
    count: int, angle_deg: int | None = None, resolution_deg: float | None = None
) -> tuple[int, float]:
    """(scan angle deg, resolution deg) of a scan of ``count`` values.

    Uses the given variant when it matches ``count``; else infers it from ``count``.

    Raises:
        FrameError: the count fits no variant.
    """
    if (
        angle_deg is not None
        and resolution_deg is not None
        and resolution_deg > 0
        and round(angle_deg / resolution_deg) + 1 == count
    ):
        return int(angle_deg), float(resolution_deg)
    try:
        return _LAYOUTS[count]
    except KeyError:
        raise FrameError(f"a scan of {count} values fits no LMS 2xx variant") from None


def to_laser_scan(
    values: MeasuredValues,
    *,
    header: Header,
    angle_deg: int | None = None,
    resolution_deg: float | None = None,
    range_min: float = 0.0,
) -> LaserScan:
    """A REP-103 :class:`~mssr.messages.LaserScan` from measured values.

    The LMS scans counter-clockwise from its right (0 deg) to its left (180 deg), 90 deg
    straight ahead; so angle_min = -angle/2, angle_max = +angle/2, in radians. Scan time
    is one mirror turn (1/75 s) per interlaced pass (1, 2 or 4 for 1, 0.5, 0.25 deg);
    time_increment is the beam-to-beam time within a pass (interlacing timings
    UNCONFIRMED). range_max is the largest distance code of the mode and unit.
    """
    n = values.count
    angle, res = scan_layout(n, angle_deg, resolution_deg)
    half = math.radians(angle) / 2.0
    inc = math.radians(res)
    passes = max(1, round(1.0 / res))
    return LaserScan(
        header=header,
        angle_min=-half,
        angle_max=-half + inc * (n - 1),
        angle_increment=inc,
        time_increment=(1.0 / MIRROR_HZ) * res / 360.0,
        scan_time=passes / MIRROR_HZ,
        range_min=range_min,
        range_max=values.mode.max_valid * values.unit.metres,
        ranges=values.ranges.astype(np.float32),
        flags=values.flags,
    )
