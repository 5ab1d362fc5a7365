"""SICK LMS 2xx telegram codec: bytes in, typed objects out, no I/O.

Frame (both directions)::

    STX 0x02 | ADR | LEN lo | LEN hi | CMD | DATA ... | [STATUS] | CRC lo | CRC hi

``LEN`` counts CMD + DATA (+ the STATUS byte that only replies carry). The host sends to
address 0x00; a reply carries 0x80 + the scanner's address and a command byte 0x80 above
the request's. Before each reply telegram the scanner sends one ACK (0x06) or NAK (0x15)
byte. The CRC is SICK's own (see :func:`crc16`), over STX .. last byte before the CRC.

The same codec serves the driver (:mod:`.driver`), the simulator (:mod:`mssr.sim.lms`), the
capture decoder (``mssr lms decode``) and the fuzz tests.

Units: ranges in metres, angles of a variant in degrees as the protocol states them (the
:class:`~mssr.messages.LaserScan` built by :func:`to_laser_scan` is in radians, REP-103).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Final, TypeVar

import numpy as np
import numpy.typing as npt

from mssr.drivers.sick_lms import _kernels
from mssr.errors import ConfigurationError, FrameError
from mssr.messages import Header, LaserScan

__all__ = [
    "ACK",
    "BAUD_CODES",
    "DEFAULT_PASSWORD",
    "MAX_LENGTH",
    "MEASURING_MODES",
    "NAK",
    "STX",
    "Command",
    "ConfigReply",
    "GenericReply",
    "LmsConfig",
    "MeasuredValues",
    "MeasuringMode",
    "Mode",
    "ModeReply",
    "NotAcknowledged",
    "Reply",
    "ReplyCode",
    "StatusReply",
    "Telegram",
    "TelegramDecoder",
    "TypeReply",
    "Unit",
    "VariantReply",
    "baud_request",
    "build_reply",
    "build_telegram",
    "configure_request",
    "crc16",
    "decode_measured_values",
    "decode_telegram",
    "describe",
    "encode_measured_values",
    "mode_request",
    "parse_reply",
    "read_config_request",
    "scan_layout",
    "scan_request",
    "status_request",
    "to_laser_scan",
    "type_request",
    "variant_request",
]

STX: Final = 0x02
ACK: Final = 0x06
NAK: Final = 0x15
#: Largest LEN field (CMD + DATA + STATUS) a LMS 2xx sends; anything larger is garbage.
MAX_LENGTH: Final = 812
#: Factory password of the installation mode.
DEFAULT_PASSWORD: Final = "SICK_LMS"
#: Length of the configuration block (0x74 reply / 0x77 request), bytes after the command.
CONFIG_LENGTH: Final = 33
#: Length of the status block of a 0xB1 reply, bytes after the command (before STATUS).
STATUS_LENGTH: Final = 152

_U8 = npt.NDArray[np.uint8]
_F64 = npt.NDArray[np.float64]
_U16 = npt.NDArray[np.uint16]


class Command(IntEnum):
    """Host request command bytes."""

    MODE = 0x20
    REQUEST_VALUES = 0x30
    STATUS = 0x31
    TYPE = 0x3A
    VARIANT = 0x3B
    READ_CONFIG = 0x74
    CONFIGURE = 0x77


class ReplyCode(IntEnum):
    """Scanner reply command bytes (request + 0x80, and 0x92 "not acknowledged")."""

    MODE = 0xA0
    VALUES = 0xB0
    STATUS = 0xB1
    TYPE = 0xBA
    VARIANT = 0xBB
    CONFIG = 0xF4
    CONFIGURED = 0xF7
    NOT_ACKNOWLEDGED = 0x92


class Mode(IntEnum):
    """Operating-mode codes of the 0x20 request (modes and baud-rate switches)."""

    INSTALLATION = 0x00
    STREAM = 0x24
    ON_REQUEST = 0x25
    STREAM_MEAN = 0x26
    STREAM_SUBRANGE = 0x27
    BAUD_38400 = 0x40
    BAUD_19200 = 0x41
    BAUD_9600 = 0x42
    BAUD_500000 = 0x48


#: Baud rate (bit/s) -> mode code of the 0x20 request that switches to it.
BAUD_CODES: Final[dict[int, int]] = {
    9600: Mode.BAUD_9600,
    19200: Mode.BAUD_19200,
    38400: Mode.BAUD_38400,
    500000: Mode.BAUD_500000,
}


class Unit(IntEnum):
    """Distance unit of the measured values (bits 14-15 of the count word)."""

    CM = 0
    MM = 1

    @property
    def metres(self) -> float:
        """Metres per count."""
        return 0.01 if self is Unit.CM else 0.001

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
        return MEASURING_MODES[mode]
    except (KeyError, TypeError):
        raise ConfigurationError(
            f"unknown measuring mode {mode!r}; expected one of "
            f"{[hex(m) for m in MEASURING_MODES]}"
        ) from None


# --------------------------------------------------------------------------------------
# CRC and framing
# --------------------------------------------------------------------------------------
def _as_u8(data: bytes | bytearray | memoryview) -> _U8:
    return np.frombuffer(data, dtype=np.uint8)


def crc16(data: bytes | bytearray | memoryview) -> int:
    """SICK's CRC-16 of ``data`` (not any standard preset).

    With ``prev`` the previous byte (0 before the first): shift the register left by one,
    xor 0x8005 if bit 15 fell out, then xor ``byte | prev << 8``.
    """
    try:
        arr = _as_u8(data)
    except TypeError:
        raise ConfigurationError(f"crc16 needs bytes, got {type(data).__name__}") from None
    return int(_kernels.crc16(arr, 0, arr.shape[0]))


def _check_byte(value: int, name: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 0xFF:
        raise ConfigurationError(f"{name} must be a byte 0..255, got {value!r}")
    return value


def build_telegram(command: int, data: bytes = b"", address: int = 0) -> bytes:
    """A complete telegram: STX, ``address``, LEN, ``command``, ``data``, CRC.

    For a reply, ``data`` includes the trailing status byte (see :func:`build_reply`).

    Raises:
        ConfigurationError: a value out of range (named), or data over :data:`MAX_LENGTH`.
    """
    _check_byte(command, "command")
    _check_byte(address, "address")
    if not isinstance(data, (bytes, bytearray)):
        raise ConfigurationError(f"data must be bytes, got {type(data).__name__}")
    length = 1 + len(data)
    if length > MAX_LENGTH:
        raise ConfigurationError(
            f"telegram length {length} (command + {len(data)} data bytes) is over "
            f"the protocol maximum {MAX_LENGTH}"
        )
    head = bytes((STX, address, length & 0xFF, length >> 8, command)) + bytes(data)
    crc = crc16(head)
    return head + bytes((crc & 0xFF, crc >> 8))


def build_reply(command: int, data: bytes = b"", status: int = 0x10, address: int = 0) -> bytes:
    """A scanner reply telegram (address 0x80 + ``address``, ``data`` then ``status``)."""
    _check_byte(status, "status")
    return build_telegram(command, bytes(data) + bytes((status,)), 0x80 | _check_byte(
        address, "address"))


@dataclass(frozen=True, slots=True)
class Telegram:
    """One CRC-checked telegram.

    Attributes:
        address: the address byte (0x80 + scanner address in replies).
        command: the command byte.
        data: bytes after the command (without the status byte of a reply).
        status: the status byte of a reply; None for host requests.
        raw: the whole telegram as received, STX to CRC.
    """

    address: int
    command: int
    data: bytes
    status: int | None
    raw: bytes = field(repr=False)

    @property
    def is_reply(self) -> bool:
        """True for a scanner reply (address bit 7 set)."""
        return bool(self.address & 0x80)


def _telegram_from_frame(frame: bytes) -> Telegram:
    address = frame[1]
    command = frame[4]
    if address & 0x80 and len(frame) > 7:
        return Telegram(address, command, frame[5:-3], frame[-3], frame)
    return Telegram(address, command, frame[5:-2], None, frame)


def decode_telegram(frame: bytes | bytearray) -> Telegram:
    """Check and split one complete telegram.

    Raises:
        FrameError: no STX, a length field that disagrees with the frame or is over the
            protocol maximum, or a bad CRC (the message names the values).
    """
    frame = bytes(frame)
    if len(frame) < 7:
        raise FrameError(f"telegram of {len(frame)} bytes is too short (minimum 7)")
    if frame[0] != STX:
        raise FrameError(f"telegram starts with 0x{frame[0]:02X}, not STX 0x02")
    length = frame[2] | frame[3] << 8
    if length == 0 or length > MAX_LENGTH:
        raise FrameError(f"length field {length} is outside 1..{MAX_LENGTH}")
    if len(frame) != length + 6:
        raise FrameError(
            f"length field {length} needs a {length + 6}-byte telegram, got {len(frame)} bytes"
        )
    want = frame[-2] | frame[-1] << 8
    got = crc16(frame[:-2])
    if want != got:
        raise FrameError(f"bad CRC: telegram carries 0x{want:04X}, computed 0x{got:04X}")
    return _telegram_from_frame(frame)


class TelegramDecoder:
    """Streaming decoder: feed it bytes in any pieces, get complete CRC-checked telegrams.

    ACK/NAK bytes between telegrams are counted (``acks``, ``naks``) and skipped; other
    bytes outside valid telegrams are garbage, counted in ``bytes_skipped``. A telegram
    with a bad CRC is counted in ``crc_failures`` and never raised; decoding resumes at
    the next STX after its first byte, so a valid telegram that starts inside a corrupt
    one or inside garbage is still found. A length field of 0 or over ``max_length`` is
    garbage. While a frame is incomplete the decoder looks ahead: a complete, valid
    telegram starting later in the buffer proves the earlier STX was garbage.

    Args:
        max_length: the largest LEN field accepted (default :data:`MAX_LENGTH`).
    """

    def __init__(self, *, max_length: int = MAX_LENGTH) -> None:
        if not isinstance(max_length, int) or not 1 <= max_length <= 0xFFFF:
            raise ConfigurationError(f"max_length must be 1..65535, got {max_length!r}")
        self.max_length = max_length
        self._buf = bytearray()
        self.telegrams = 0
        self.bytes_in = 0
        self.bytes_skipped = 0
        self.crc_failures = 0
        self.acks = 0
        self.naks = 0

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the rest of a telegram."""
        return len(self._buf)

    def reset(self) -> None:
        """Drop buffered bytes (counted as skipped); counters are kept."""
        self._skip(0, len(self._buf))
        self._buf.clear()

    def _skip(self, start: int, stop: int) -> None:
        if stop <= start:
            return
        buf = self._buf
        acks = buf.count(ACK, start, stop)
        naks = buf.count(NAK, start, stop)
        self.acks += acks
        self.naks += naks
        self.bytes_skipped += stop - start - acks - naks

    def _frame_at(self, j: int) -> int:
        """Length of the complete valid telegram at ``j``: >0 valid, 0 incomplete,
        -1 garbage (bad length), -2 bad CRC."""
        buf = self._buf
        avail = len(buf) - j
        if avail < 4:
            return 0
        length = buf[j + 2] | buf[j + 3] << 8
        if length == 0 or length > self.max_length:
            return -1
        total = length + 6
        if avail < total:
            return 0
        frame = bytes(buf[j : j + total])
        want = frame[-2] | frame[-1] << 8
        if int(_kernels.crc16(_as_u8(frame), 0, total - 2)) != want:
            return -2
        return total

    def _lookahead(self, start: int) -> int:
        """Index of the first complete valid telegram at or after ``start``, else -1."""
        buf = self._buf
        k = buf.find(STX, start)
        while k >= 0:
            if self._frame_at(k) > 0:
                return k
            k = buf.find(STX, k + 1)
        return -1

    def feed(self, data: bytes | bytearray | memoryview) -> list[Telegram]:
        """Add bytes; return the telegrams completed by them, in order."""
        buf = self._buf
        buf += data
        self.bytes_in += len(data)
        out: list[Telegram] = []
        i = 0
        while True:
            j = buf.find(STX, i)
            if j < 0:
                self._skip(i, len(buf))
                i = len(buf)
                break
            self._skip(i, j)
            i = j
            n = self._frame_at(j)
            if n > 0:
                out.append(_telegram_from_frame(bytes(buf[j : j + n])))
                self.telegrams += 1
                i = j + n
            elif n == 0:
                k = self._lookahead(j + 1)
                if k < 0:
                    break  # wait for more bytes
                self._skip(j, k)
                i = k
            else:
                if n == -2:
                    self.crc_failures += 1
                self._skip(j, j + 1)
                i = j + 1
        del buf[:i]
        return out

    def stats(self) -> dict[str, int]:
        """Counters as a dict (telegrams, bytes_in, bytes_skipped, crc_failures, acks,
        naks, pending)."""
        return {
            "telegrams": self.telegrams,
            "bytes_in": self.bytes_in,
            "bytes_skipped": self.bytes_skipped,
            "crc_failures": self.crc_failures,
            "acks": self.acks,
            "naks": self.naks,
            "pending": self.pending,
        }


# --------------------------------------------------------------------------------------
# Requests
# --------------------------------------------------------------------------------------
def mode_request(mode: int, password: str | None = None, address: int = 0) -> bytes:
    """0x20: change the operating mode (``password`` only for installation mode 0x00)."""
    _check_byte(mode, "mode")
    data = bytes((mode,))
    if mode == Mode.INSTALLATION:
        pw = DEFAULT_PASSWORD if password is None else password
        raw = pw.encode("ascii", "replace")
        if len(raw) != 8:
            raise ConfigurationError(f"installation password must be 8 ASCII bytes, got {pw!r}")
        data += raw
    elif password is not None:
        raise ConfigurationError(f"a password goes only with mode 0x00, not mode 0x{mode:02X}")
    return build_telegram(Command.MODE, data, address)


def baud_request(baudrate: int, address: int = 0) -> bytes:
    """0x20 0x4x: switch the scanner's line to ``baudrate`` (9600, 19200, 38400, 500000)."""
    try:
        code = BAUD_CODES[baudrate]
    except (KeyError, TypeError):
        raise ConfigurationError(
            f"baud rate {baudrate!r} is not one the LMS 2xx knows; expected one of "
            f"{sorted(BAUD_CODES)}"
        ) from None
    return build_telegram(Command.MODE, bytes((code,)), address)


def check_variant(angle_deg: int, resolution_deg: float) -> tuple[int, int]:
    """Validate a variant; returns (angle in deg, resolution in 1/100 deg).

    Raises:
        ConfigurationError: not 180 or 100 deg, not 1, 0.5 or 0.25 deg, or 0.25 deg at 180 deg
            (the LMS 2xx offers 0.25 deg only over 100 deg).
    """
    if angle_deg not in (100, 180):
        raise ConfigurationError(f"scan angle must be 100 or 180 deg, got {angle_deg!r}")
    try:
        res = round(float(resolution_deg) * 100)
    except (TypeError, ValueError):
        raise ConfigurationError(f"resolution must be 1, 0.5 or 0.25 deg, got {resolution_deg!r}"
                                 ) from None
    if res not in (25, 50, 100) or abs(float(resolution_deg) * 100 - res) > 1e-6:
        raise ConfigurationError(f"resolution must be 1, 0.5 or 0.25 deg, got {resolution_deg!r}")
    if res == 25 and angle_deg == 180:
        raise ConfigurationError(
            "resolution 0.25 deg is only available with the 100 deg scan angle, not 180 deg"
        )
    return int(angle_deg), res


def variant_request(angle_deg: int, resolution_deg: float, address: int = 0) -> bytes:
    """0x3B: set the scan angle (100/180 deg) and resolution (1, 0.5, 0.25 deg)."""
    angle, res = check_variant(angle_deg, resolution_deg)
    data = angle.to_bytes(2, "little") + res.to_bytes(2, "little")
    return build_telegram(Command.VARIANT, data, address)


def scan_request(address: int = 0) -> bytes:
    """0x30 0x01: request one scan of all values."""
    return build_telegram(Command.REQUEST_VALUES, b"\x01", address)


def status_request(address: int = 0) -> bytes:
    """0x31: request the status block."""
    return build_telegram(Command.STATUS, b"", address)


def type_request(address: int = 0) -> bytes:
    """0x3A: request the type string."""
    return build_telegram(Command.TYPE, b"", address)


def read_config_request(address: int = 0) -> bytes:
    """0x74: read the configuration block."""
    return build_telegram(Command.READ_CONFIG, b"", address)


def configure_request(config: LmsConfig, address: int = 0) -> bytes:
    """0x77: write a configuration block (needs installation mode)."""
    return build_telegram(Command.CONFIGURE, config.raw, address)


# --------------------------------------------------------------------------------------
# Typed replies
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class LmsConfig:
    """The 33-byte configuration block (0x74 reply 0xF4, 0x77 request).

    Offsets after the command byte: [0..1] blanking LE16 (cm), [2] stop threshold,
    [3] peak threshold / sensitivity (LMS 211/221/291), [4] availability, [5] measuring
    mode, [6] units (0 cm, 1 mm); the rest (fields, restart, ...) is kept as is.
    """

    raw: bytes

    def __post_init__(self) -> None:
        if not isinstance(self.raw, bytes) or len(self.raw) < 7:
            raise FrameError(
                f"configuration block must be at least 7 bytes, got {len(self.raw)!r}"
            )

    @classmethod
    def default(cls) -> LmsConfig:
        """A factory-like block: no blanking, measuring mode 0, units mm."""
        raw = bytearray(CONFIG_LENGTH)
        raw[2] = 70  # stop threshold
        raw[5] = 0x00
        raw[6] = Unit.MM
        return cls(bytes(raw))

    @property
    def blanking(self) -> int:
        """Blanking value (raw LE16)."""
        return self.raw[0] | self.raw[1] << 8

    @property
    def stop_threshold(self) -> int:
        """Stop threshold byte."""
        return self.raw[2]

    @property
    def sensitivity(self) -> int:
        """Peak threshold / sensitivity byte."""
        return self.raw[3]

    @property
    def availability(self) -> int:
        """Availability byte."""
        return self.raw[4]

    @property
    def measuring_mode(self) -> int:
        """Measuring mode byte (see :data:`MEASURING_MODES`)."""
        return self.raw[5]

    @property
    def units(self) -> int:
        """Units byte: 0 cm, 1 mm."""
        return self.raw[6]

    def replace(
        self, *, units: Unit | str | int | None = None, measuring_mode: int | None = None
    ) -> LmsConfig:
        """A copy with new units and/or measuring mode (validated)."""
        raw = bytearray(self.raw)
        if units is not None:
            raw[6] = Unit.parse(units)
        if measuring_mode is not None:
            raw[5] = _measuring_mode_code(measuring_mode)
        return LmsConfig(bytes(raw))


def _measuring_mode_code(mode: int | MeasuringMode) -> int:
    return measuring_mode(mode).code


@dataclass(frozen=True, slots=True)
class ModeReply:
    """0xA0: reply to an operating-mode (or baud-rate) change.

    Attributes:
        code: the result byte (0x00 accepted; 0x01 wrong password, 0x02 refused ...).
        status: the status byte.
    """

    code: int
    status: int

    @property
    def accepted(self) -> bool:
        """True when the scanner accepted the change."""
        return self.code == 0x00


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


@dataclass(frozen=True, slots=True)
class VariantReply:
    """0xBB: reply to a variant change.

    Attributes:
        code: 0x01 accepted, 0x00 refused.
        angle_deg: the scan angle now set, deg.
        resolution_cdeg: the resolution now set, 1/100 deg.
        status: the status byte.
    """

    code: int
    angle_deg: int
    resolution_cdeg: int
    status: int

    @property
    def accepted(self) -> bool:
        """True when the scanner accepted the variant."""
        return self.code == 0x01

    @property
    def resolution_deg(self) -> float:
        """Resolution, deg."""
        return self.resolution_cdeg / 100.0


@dataclass(frozen=True, slots=True)
class ConfigReply:
    """0xF4 (current configuration) or 0xF7 (reply to a configuration write).

    Attributes:
        command: 0xF4 or 0xF7.
        code: for 0xF7 the result byte (0x01 accepted; one public capture shows 0x00:
            UNCONFIRMED); for 0xF4 None.
        config: the configuration block carried, if any.
        status: the status byte.
    """

    command: int
    code: int | None
    config: LmsConfig | None
    status: int

    @property
    def accepted(self) -> bool:
        """For 0xF7: True when the result byte is 0x01. For 0xF4: True."""
        return self.code is None or self.code == 0x01


@dataclass(frozen=True, slots=True)
class StatusReply:
    """0xB1: the status block.

    Offsets after the command byte as public drivers read them (UNCONFIRMED beyond the
    first ones): [0..6] software version (ASCII), [7] operating mode, [8] error flag,
    [101] measuring mode, [106..107] scan angle LE16 (deg), [108..109] resolution LE16
    (1/100 deg), [121] units. Fields the block is too short for are None.
    """

    software_version: str
    operating_mode: int
    error: bool
    measuring_mode: int | None
    angle_deg: int | None
    resolution_cdeg: int | None
    units: int | None
    raw: bytes = field(repr=False)
    status: int = 0


@dataclass(frozen=True, slots=True)
class TypeReply:
    """0xBA: the type string, e.g. ``"LMS221;30206;V02.10 "``."""

    type_string: str
    status: int


@dataclass(frozen=True, slots=True)
class NotAcknowledged:
    """0x92: the scanner did not acknowledge a request.

    Attributes:
        code: the first data byte, if any (reason; meanings UNCONFIRMED).
    """

    code: int | None
    status: int


@dataclass(frozen=True, slots=True)
class GenericReply:
    """A telegram without a typed parser (a host request, or a reply not listed above)."""

    command: int
    data: bytes
    status: int | None


Reply = (
    ModeReply
    | MeasuredValues
    | VariantReply
    | ConfigReply
    | StatusReply
    | TypeReply
    | NotAcknowledged
    | GenericReply
)


def _u16(data: bytes, offset: int) -> int | None:
    if len(data) < offset + 2:
        return None
    return data[offset] | data[offset + 1] << 8


def _values_from_data(data: bytes, mode: MeasuringMode, status: int) -> MeasuredValues:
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
        _as_u8(data), 2, n, mode.value_bits, mode.dazzle_bit, unit.metres, values, ranges, flags
    )
    return _freeze_values(word, unit, mode, values, ranges, flags, status)


def _freeze_values(
    word: int, unit: Unit, mode: MeasuringMode, values: _U16, ranges: _F64, flags: _U8,
    status: int,
) -> MeasuredValues:
    values.setflags(write=False)
    ranges.setflags(write=False)
    flags.setflags(write=False)
    return MeasuredValues(word, unit, mode, values, ranges, flags, status)


_MAX_VALUES = 0x3FF


def decode_measured_values(
    frame: bytes, measuring_mode_code: int | MeasuringMode = 0
) -> MeasuredValues:
    """Check (length, CRC) and decode a whole 0xB0 telegram in one kernel call.

    The fast path of :func:`decode_telegram` + :func:`parse_reply` for scans.

    Raises:
        FrameError: not a 0xB0 reply, bad length, bad CRC, unknown unit bits.
    """
    mode = _MODE_CACHE.get(measuring_mode_code) if isinstance(measuring_mode_code, int) else None
    if mode is None:
        mode = measuring_mode(measuring_mode_code)
    if len(frame) < 10 or frame[0] != STX or frame[4] != 0xB0:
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


_MODE_CACHE: Final[dict[int, MeasuringMode]] = dict(MEASURING_MODES)
_UNITS: Final = (Unit.CM, Unit.MM)


_ReplyT = TypeVar("_ReplyT")


def expect_reply(reply: object, kind: type[_ReplyT]) -> _ReplyT:
    """``reply`` if it is a ``kind``; otherwise FrameError naming what came instead."""
    if not isinstance(reply, kind):
        raise FrameError(f"expected a {kind.__name__} reply, got {reply!r}")
    return reply


def parse_reply(telegram: Telegram, measuring_mode_code: int | MeasuringMode = 0) -> Reply:
    """The typed reply carried by ``telegram``.

    ``measuring_mode_code`` says how to split 0xB0 values (the telegram does not carry it).
    Host requests and unlisted replies come back as :class:`GenericReply`.

    Raises:
        FrameError: a listed reply whose data is too short or inconsistent.
    """
    cmd, data = telegram.command, telegram.data
    if not telegram.is_reply or telegram.status is None:
        return GenericReply(cmd, data, telegram.status)
    status = telegram.status
    if cmd == ReplyCode.MODE:
        if not data:
            raise FrameError("0xA0 telegram carries no result byte")
        return ModeReply(data[0], status)
    if cmd == ReplyCode.VALUES:
        return _values_from_data(data, measuring_mode(measuring_mode_code), status)
    if cmd == ReplyCode.VARIANT:
        if len(data) < 5:
            raise FrameError(f"0xBB telegram needs 5 data bytes, got {len(data)}")
        return VariantReply(data[0], data[1] | data[2] << 8, data[3] | data[4] << 8, status)
    if cmd == ReplyCode.CONFIG:
        return ConfigReply(cmd, None, LmsConfig(bytes(data)), status)
    if cmd == ReplyCode.CONFIGURED:
        if not data:
            raise FrameError("0xF7 telegram carries no result byte")
        cfg = LmsConfig(bytes(data[1:])) if len(data) >= 8 else None
        return ConfigReply(cmd, data[0], cfg, status)
    if cmd == ReplyCode.STATUS:
        if len(data) < 9:
            raise FrameError(f"0xB1 telegram needs at least 9 data bytes, got {len(data)}")
        return StatusReply(
            software_version=data[0:7].decode("ascii", "replace").strip("\x00 "),
            operating_mode=data[7],
            error=bool(data[8]),
            measuring_mode=data[101] if len(data) > 101 else None,
            angle_deg=_u16(data, 106),
            resolution_cdeg=_u16(data, 108),
            units=data[121] if len(data) > 121 else None,
            raw=bytes(data),
            status=status,
        )
    if cmd == ReplyCode.TYPE:
        return TypeReply(data.decode("ascii", "replace").rstrip("\x00"), status)
    if cmd == ReplyCode.NOT_ACKNOWLEDGED:
        return NotAcknowledged(data[0] if data else None, status)
    return GenericReply(cmd, data, status)


_REQUEST_NAMES = {
    Command.MODE: "operating mode",
    Command.REQUEST_VALUES: "request measured values",
    Command.STATUS: "status",
    Command.TYPE: "type",
    Command.VARIANT: "variant",
    Command.READ_CONFIG: "read configuration",
    Command.CONFIGURE: "configure",
}

_MODE_NAMES = {
    Mode.INSTALLATION: "installation mode",
    Mode.STREAM: "stream all values continuously",
    Mode.ON_REQUEST: "values on request only",
    Mode.STREAM_MEAN: "stream mean values",
    Mode.STREAM_SUBRANGE: "stream a sub-range",
    Mode.BAUD_38400: "switch to 38400 Bd",
    Mode.BAUD_19200: "switch to 19200 Bd",
    Mode.BAUD_9600: "switch to 9600 Bd",
    Mode.BAUD_500000: "switch to 500 kBd",
}


def describe(telegram: Telegram | bytes) -> str:
    """A one-line human description of a telegram (request or reply), for messages."""
    if not isinstance(telegram, Telegram):
        raw = bytes(telegram)
        try:
            telegram = decode_telegram(raw)
        except FrameError as exc:
            return f"undecodable telegram {raw.hex(' ')} ({exc})"
    cmd = telegram.command
    if telegram.is_reply:
        try:
            name = ReplyCode(cmd).name.lower().replace("_", " ")
        except ValueError:
            name = "unknown reply"
        return f"reply 0x{cmd:02X} ({name})"
    name = _REQUEST_NAMES.get(cmd, "unknown command")  # type: ignore[call-overload]
    if cmd == Command.MODE and telegram.data:
        sub = _MODE_NAMES.get(telegram.data[0], "unknown mode")  # type: ignore[call-overload]
        return f"0x20 0x{telegram.data[0]:02X} ({sub})"
    return f"0x{cmd:02X} ({name})"


# --------------------------------------------------------------------------------------
# Scans
# --------------------------------------------------------------------------------------
#: Value count -> (scan angle deg, resolution deg) of the LMS 2xx variants.
_LAYOUTS: Final[dict[int, tuple[int, float]]] = {
    181: (180, 1.0),
    361: (180, 0.5),
    101: (100, 1.0),
    201: (100, 0.5),
    401: (100, 0.25),
}

#: Mirror turns per second (75 Hz).
MIRROR_HZ: Final = 75.0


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
