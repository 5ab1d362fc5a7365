"""SICK LMS 2xx telegram framing: the command set, SICK's CRC, building and checking one
telegram, and the streaming :class:`TelegramDecoder` (no I/O).

Frame (both directions)::

    STX 0x02 | ADR | LEN lo | LEN hi | CMD | DATA ... | [STATUS] | CRC lo | CRC hi

``LEN`` counts CMD + DATA (+ the STATUS byte that only replies carry). The host sends to
address 0x00; a reply carries 0x80 + the scanner's address and a command byte 0x80 above
the request's. Before each reply telegram the scanner sends one ACK (0x06) or NAK (0x15)
byte. The CRC is SICK's own (see :func:`crc16`), over STX .. last byte before the CRC.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Final

import numpy as np
import numpy.typing as npt

from mssr._validate import check_bool, check_int
from mssr.drivers.sick_lms import _kernels
from mssr.errors import ConfigurationError, FrameError

__all__ = [
    "ACK",
    "MAX_LENGTH",
    "NAK",
    "STX",
    "Command",
    "ReplyCode",
    "Telegram",
    "TelegramDecoder",
    "TelegramStats",
    "build_reply",
    "build_telegram",
    "check_byte",
    "crc16",
    "decode_telegram",
]

STX: Final = 0x02
ACK: Final = 0x06
NAK: Final = 0x15
#: Largest LEN field (CMD + DATA + STATUS) a LMS 2xx sends; anything larger is garbage.
MAX_LENGTH: Final = 812

_U8 = npt.NDArray[np.uint8]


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
    """Scanner reply command bytes (request + 0x80, 0x90 power-on, 0x92 not acknowledged)."""

    POWER_ON = 0x90
    NOT_ACKNOWLEDGED = 0x92
    MODE = 0xA0
    VALUES = 0xB0
    STATUS = 0xB1
    TYPE = 0xBA
    VARIANT = 0xBB
    CONFIG = 0xF4
    CONFIGURED = 0xF7


def _length_table(bounds: dict[int, tuple[int, int]], default: tuple[int, int]) -> np.ndarray:
    table = np.empty((256, 2), np.int32)
    table[:] = default
    for code, (lo, hi) in bounds.items():
        table[code] = (lo, hi)
    return table


#: LEN bounds (CMD + DATA + STATUS) of each reply the codec knows; other reply codes are
#: garbage. 0xB0 is checked further against its count word (2 bytes per value).
REPLY_LENGTHS: Final[dict[int, tuple[int, int]]] = {
    ReplyCode.POWER_ON: (2, MAX_LENGTH),
    ReplyCode.NOT_ACKNOWLEDGED: (2, 4),
    ReplyCode.MODE: (3, 3),
    ReplyCode.VALUES: (4, MAX_LENGTH),
    ReplyCode.STATUS: (11, MAX_LENGTH),
    ReplyCode.TYPE: (2, MAX_LENGTH),
    ReplyCode.VARIANT: (7, 7),
    ReplyCode.CONFIG: (9, MAX_LENGTH),
    ReplyCode.CONFIGURED: (3, MAX_LENGTH),
}
#: LEN bounds of the host requests the codec knows; a request with another command is
#: garbage unless the decoder is made with ``unknown_requests=True`` (a scanner, which
#: answers it with 0x92).
REQUEST_LENGTHS: Final[dict[int, tuple[int, int]]] = {
    Command.MODE: (2, 10),
    Command.REQUEST_VALUES: (2, 6),
    Command.STATUS: (1, 1),
    Command.TYPE: (1, 1),
    Command.VARIANT: (5, 5),
    Command.READ_CONFIG: (1, 1),
    Command.CONFIGURE: (8, MAX_LENGTH),
}
_REPLY_TABLE: Final = _length_table(REPLY_LENGTHS, (-1, -1))
_REQUEST_TABLE: Final = _length_table(REQUEST_LENGTHS, (-1, -1))
_ANY_REQUEST_TABLE: Final = _length_table(REQUEST_LENGTHS, (1, 0xFFFF))


@functools.cache
def _shift_table(max_length: int) -> np.ndarray:
    return _kernels.crc_shift_table(max_length + 6)


# --------------------------------------------------------------------------------------
# CRC and one telegram
# --------------------------------------------------------------------------------------
def crc16(data: bytes | bytearray | memoryview) -> int:
    """SICK's CRC-16 of ``data`` (not any standard preset).

    With ``prev`` the previous byte (0 before the first): shift the register left by one,
    xor 0x8005 if bit 15 fell out, then xor ``byte | prev << 8``.
    """
    try:
        arr = np.frombuffer(data, dtype=np.uint8)
    except TypeError:
        raise ConfigurationError(f"crc16 needs bytes, got {type(data).__name__}") from None
    return int(_kernels.crc16(arr, 0, arr.shape[0]))


def check_byte(value: object, name: str) -> int:
    """``value`` as a byte 0..255; ConfigurationError naming ``name`` otherwise."""
    return check_int(value, name, min=0, max=0xFF)


def build_telegram(command: int, data: bytes = b"", address: int = 0) -> bytes:
    """A complete telegram: STX, ``address``, LEN, ``command``, ``data``, CRC.

    For a reply, ``data`` includes the trailing status byte (see :func:`build_reply`).

    Raises:
        ConfigurationError: a value out of range (named), or data over :data:`MAX_LENGTH`.
    """
    check_byte(command, "command")
    check_byte(address, "address")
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
    check_byte(status, "status")
    return build_telegram(command, bytes(data) + bytes((status,)),
                          0x80 | check_byte(address, "address"))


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

    @classmethod
    def from_frame(cls, frame: bytes) -> Telegram:
        """Split an already checked frame (STX .. CRC) into its fields."""
        address = frame[1]
        command = frame[4]
        if address & 0x80 and len(frame) > 7:
            return cls(address, command, frame[5:-3], frame[-3], frame)
        return cls(address, command, frame[5:-2], None, frame)


def decode_telegram(frame: bytes | bytearray) -> Telegram:
    """Check and split one complete telegram (framing and CRC only: the typed parsers of
    :mod:`.replies` check the contents).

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
    return Telegram.from_frame(frame)


# --------------------------------------------------------------------------------------
# Streaming
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class TelegramStats:
    """Counters of a :class:`TelegramDecoder` (a snapshot).

    Attributes:
        messages: telegrams decoded.
        errors: plausible telegrams rejected for their CRC (same as ``crc_failures``).
        bytes_in: bytes fed.
        bytes_skipped: garbage bytes (outside valid telegrams, not ACK/NAK).
        crc_failures: plausible candidates whose CRC did not match.
        acks: ACK bytes (0x06) between telegrams.
        naks: NAK bytes (0x15) between telegrams.
        pending: bytes held while waiting for the rest of a telegram.
    """

    messages: int = 0
    errors: int = 0
    bytes_in: int = 0
    bytes_skipped: int = 0
    crc_failures: int = 0
    acks: int = 0
    naks: int = 0
    pending: int = 0


class TelegramDecoder:
    """Streaming decoder: feed it bytes in any pieces, get complete CRC-checked telegrams.

    ACK/NAK bytes between telegrams are counted and skipped; other bytes outside valid
    telegrams are garbage, counted in ``stats.bytes_skipped``. Before its CRC counts, a
    candidate must be plausible: the address byte names the scanner (``address``, + 0x80
    for a reply), LEN is 1..``max_length`` and within the bounds of its command
    (:data:`REPLY_LENGTHS`, :data:`REQUEST_LENGTHS`; a 0xB0 reply's LEN agrees with its
    value count), and replies the codec does not know are garbage; so random bytes that
    happen to match a CRC (1 in 65536) cost no valid telegram. A plausible telegram with a
    bad CRC is counted in ``stats.crc_failures`` and never raised; decoding resumes at the
    next STX after its first byte, so a valid telegram that starts inside a corrupt one or
    inside garbage is still found. While a frame is incomplete the decoder looks ahead: a
    complete, valid telegram starting later in the buffer proves the earlier STX was
    garbage. Decoding is one numba pass per feed, linear in the bytes held (an STX flood
    costs no more than any other garbage). A telegram with a candidate starting inside it
    whose plausible header is there but not its body waits for more bytes (it could be
    garbage matching a CRC by chance, ending inside a real telegram); :meth:`settle` takes
    it when no more bytes are coming.

    Args:
        max_length: the largest LEN field accepted (default :data:`MAX_LENGTH`).
        address: the scanner address (0..127) telegrams must carry; None accepts any.
        unknown_requests: accept host requests with commands the codec does not know (a
            scanner's view: it answers them with 0x92); by default they are garbage.
    """

    def __init__(
        self, *, max_length: int = MAX_LENGTH, address: int | None = 0,
        unknown_requests: bool = False,
    ) -> None:
        self.max_length = check_int(max_length, "max_length", min=1, max=0xFFFF)
        self.address = None if address is None else check_int(
            address, "address", min=0, max=0x7F)
        self.unknown_requests = check_bool(unknown_requests, "unknown_requests")
        self._requests = _ANY_REQUEST_TABLE if self.unknown_requests else _REQUEST_TABLE
        self._table = _shift_table(self.max_length)
        self._buf = bytearray()
        self._counts = np.zeros(5, np.int64)
        self._bytes_in = 0

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the rest of a telegram."""
        return len(self._buf)

    @property
    def stats(self) -> TelegramStats:
        """A snapshot of the counters."""
        c = self._counts
        crc = int(c[_kernels.C_CRC])
        return TelegramStats(
            messages=int(c[_kernels.C_FRAMES]),
            errors=crc,
            bytes_in=self._bytes_in,
            bytes_skipped=int(c[_kernels.C_SKIPPED]),
            crc_failures=crc,
            acks=int(c[_kernels.C_ACKS]),
            naks=int(c[_kernels.C_NAKS]),
            pending=len(self._buf),
        )

    def reset(self) -> None:
        """Drop buffered bytes, counted as skipped (they are the start of a telegram that
        never completed: a 0x06 or 0x15 among them is its data, not an ACK or NAK);
        counters are kept."""
        self._counts[_kernels.C_SKIPPED] += len(self._buf)
        self._buf.clear()

    def feed(self, data: bytes | bytearray | memoryview) -> list[Telegram]:
        """Add bytes; return the telegrams completed by them, in order."""
        self._buf += data
        self._bytes_in += len(data)
        return self._scan(settle=False)

    def settle(self) -> list[Telegram]:
        """No more bytes are coming for now (the line is quiet, or a capture ended): return
        the telegram held back because a candidate starting inside it had its header but
        not yet its body (see above), and what follows it. Incomplete bytes stay pending."""
        return self._scan(settle=True)

    def _scan(self, *, settle: bool) -> list[Telegram]:
        buf = self._buf
        if not buf:
            return []
        arr = np.frombuffer(buf, dtype=np.uint8)
        frames = np.empty((len(buf) // 7 + 1, 2), np.int64)
        before = int(self._counts[_kernels.C_FRAMES])
        done = _kernels.scan_stream(
            arr, -1 if self.address is None else self.address, self.max_length,
            _REPLY_TABLE, self._requests, self._table, frames, self._counts, settle,
        )
        del arr  # release the export before the bytearray is resized
        found = int(self._counts[_kernels.C_FRAMES]) - before
        out = [
            Telegram.from_frame(bytes(buf[s : s + t])) for s, t in frames[:found].tolist()
        ]
        del buf[:done]
        return out
