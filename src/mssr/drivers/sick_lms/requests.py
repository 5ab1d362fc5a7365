"""SICK LMS 2xx host requests: operating modes and baud rates, variants, scans, status,
type, configuration; and :func:`describe`, a one-line name of any telegram (no I/O)."""

from __future__ import annotations

from enum import IntEnum
from typing import Final

from mssr.drivers.sick_lms.frame import (
    Command,
    ReplyCode,
    Telegram,
    build_telegram,
    check_byte,
    decode_telegram,
)
from mssr.drivers.sick_lms.replies import LmsConfig
from mssr.errors import ConfigurationError, FrameError

__all__ = [
    "BAUD_CODES",
    "DEFAULT_PASSWORD",
    "Mode",
    "baud_request",
    "check_variant",
    "configure_request",
    "describe",
    "mode_request",
    "read_config_request",
    "scan_request",
    "status_request",
    "type_request",
    "variant_request",
]

#: Factory password of the installation mode.
DEFAULT_PASSWORD: Final = "SICK_LMS"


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


def mode_request(mode: int, password: str | None = None, address: int = 0) -> bytes:
    """0x20: change the operating mode (``password`` only for installation mode 0x00)."""
    check_byte(mode, "mode")
    data = bytes((mode,))
    if mode == Mode.INSTALLATION:
        pw = DEFAULT_PASSWORD if password is None else password
        if not isinstance(pw, str):
            raise ConfigurationError(
                f"installation password must be 8 ASCII characters, got {pw!r}"
            )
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


def check_variant(angle_deg: float, resolution_deg: float) -> tuple[int, int]:
    """Validate a variant; returns (angle in deg, resolution in 1/100 deg).

    Raises:
        ConfigurationError: not 180 or 100 deg, not 1, 0.5 or 0.25 deg, or 0.25 deg at 180 deg
            (the LMS 2xx offers 0.25 deg only over 100 deg).
    """
    if isinstance(angle_deg, bool) or angle_deg not in (100, 180):
        raise ConfigurationError(f"scan angle must be 100 or 180 deg, got {angle_deg!r}")
    if isinstance(resolution_deg, bool):
        raise ConfigurationError(f"resolution must be 1, 0.5 or 0.25 deg, got {resolution_deg!r}")
    try:
        res = round(float(resolution_deg) * 100)
    except (TypeError, ValueError, OverflowError):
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
