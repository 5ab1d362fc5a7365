"""SICK LMS 2xx replies: the configuration block and the typed replies of the scanner, and
:func:`parse_reply` that turns a checked :class:`~.frame.Telegram` into one (no I/O)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, TypeVar, overload

from mssr.drivers.sick_lms.frame import ReplyCode, Telegram
from mssr.drivers.sick_lms.scan import (
    MeasuredValues,
    MeasuringMode,
    Unit,
    measuring_mode,
    parse_measured_values,
)
from mssr.errors import FrameError

__all__ = [
    "CONFIG_LENGTH",
    "STATUS_LENGTH",
    "ConfigReply",
    "GenericReply",
    "LmsConfig",
    "ModeReply",
    "NotAcknowledged",
    "Reply",
    "StatusReply",
    "TypeReply",
    "VariantReply",
    "expect_reply",
    "parse_reply",
]

#: Length of the configuration block (0x74 reply / 0x77 request), bytes after the command.
CONFIG_LENGTH: Final = 33
#: Length of the status block of a 0xB1 reply, bytes after the command (before STATUS).
STATUS_LENGTH: Final = 152


class _ConfigField:
    """A read-only unsigned little-endian field of :class:`LmsConfig`'s block: ``width``
    bytes at ``offset`` after the command byte; ``doc`` is what ``help()`` shows for it."""

    def __init__(self, offset: int, doc: str, *, width: int = 1) -> None:
        self.offset = offset
        self.width = width
        self.__doc__ = doc

    @overload
    def __get__(self, obj: None, owner: type[LmsConfig] | None = None) -> _ConfigField: ...

    @overload
    def __get__(self, obj: LmsConfig, owner: type[LmsConfig] | None = None) -> int: ...

    def __get__(
        self, obj: LmsConfig | None, owner: type[LmsConfig] | None = None
    ) -> int | _ConfigField:
        if obj is None:
            return self
        return int.from_bytes(obj.raw[self.offset : self.offset + self.width], "little")

    def __set__(self, obj: LmsConfig, value: object) -> None:
        raise AttributeError("LmsConfig fields are read-only (see LmsConfig.replace)")


@dataclass(frozen=True, slots=True)
class LmsConfig:
    """The 33-byte configuration block (0x74 reply 0xF4, 0x77 request).

    Offsets after the command byte: [0..1] blanking LE16 (cm), [2] stop threshold,
    [3] peak threshold / sensitivity (LMS 211/221/291), [4] availability, [5] measuring
    mode, [6] units (0 cm, 1 mm); the rest (fields, restart, ...) is kept as is.
    """

    raw: bytes

    blanking = _ConfigField(0, "Blanking value (raw LE16).", width=2)
    stop_threshold = _ConfigField(2, "Stop threshold byte.")
    sensitivity = _ConfigField(3, "Peak threshold / sensitivity byte.")
    availability = _ConfigField(4, "Availability byte.")
    measuring_mode = _ConfigField(
        5, "Measuring mode byte (see :data:`~.scan.MEASURING_MODES`).")
    units = _ConfigField(6, "Units byte: 0 cm, 1 mm.")

    def __post_init__(self) -> None:
        if not isinstance(self.raw, bytes) or len(self.raw) < 7:
            raise FrameError(
                f"configuration block must be at least 7 bytes, got {len(self.raw)!r}"
            )

    @classmethod
    def default(cls) -> LmsConfig:
        """A factory-like block: no blanking, measuring mode 0, units mm."""
        raw = bytearray(CONFIG_LENGTH)
        raw[cls.stop_threshold.offset] = 70
        raw[cls.measuring_mode.offset] = 0x00
        raw[cls.units.offset] = Unit.MM
        return cls(bytes(raw))

    def replace(
        self, *, units: Unit | str | int | None = None, measuring_mode: int | None = None
    ) -> LmsConfig:
        """A copy with new units and/or measuring mode (validated)."""
        raw = bytearray(self.raw)
        if units is not None:
            raw[LmsConfig.units.offset] = Unit.parse(units)
        if measuring_mode is not None:
            raw[LmsConfig.measuring_mode.offset] = _mode_code(measuring_mode)
        return LmsConfig(bytes(raw))


def _mode_code(mode: int | MeasuringMode) -> int:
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

    @property
    def possible(self) -> bool:
        """True when the echoed variant is one an LMS 2xx has (100 or 180 deg; 1, 0.5 or
        0.25 deg; 0.25 deg only at 100 deg)."""
        return (
            self.angle_deg in (100, 180)
            and self.resolution_cdeg in (25, 50, 100)
            and not (self.resolution_cdeg == 25 and self.angle_deg == 180)
        )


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

_ReplyT = TypeVar("_ReplyT")


def expect_reply(reply: object, kind: type[_ReplyT]) -> _ReplyT:
    """``reply`` if it is a ``kind``; otherwise FrameError naming what came instead."""
    if not isinstance(reply, kind):
        raise FrameError(f"expected a {kind.__name__} reply, got {reply!r}")
    return reply


def _u16(data: bytes, offset: int) -> int | None:
    if len(data) < offset + 2:
        return None
    return data[offset] | data[offset + 1] << 8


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
        return parse_measured_values(data, measuring_mode(measuring_mode_code), status)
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
