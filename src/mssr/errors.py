"""The mssr error hierarchy.

Every error mssr raises on purpose derives from :class:`MssrError`. Each child also inherits
the builtin exception an ordinary caller would expect, so ``except TimeoutError`` or
``except ValueError`` keeps working around mssr code::

    MssrError
    +-- MssrTimeoutError(MssrError, TimeoutError)   a device did not answer in time
    +-- FrameError(MssrError, ValueError)           bad CRC, checksum, length or framing
    +-- DeviceError(MssrError, OSError)             device absent, refusing or answering wrongly
    +-- ConfigurationError(MssrError, ValueError)   a bad setting or argument
"""

from __future__ import annotations

__all__ = [
    "ConfigurationError",
    "DeviceError",
    "FrameError",
    "MssrError",
    "MssrTimeoutError",
]


class MssrError(Exception):
    """Root of every error raised by mssr."""


class MssrTimeoutError(MssrError, TimeoutError):
    """A device did not answer within the allowed time."""


class FrameError(MssrError, ValueError):
    """Bytes on a link do not form a valid frame (bad CRC or checksum, bad length, cut short)."""


class DeviceError(MssrError, OSError):
    """A device is absent, refuses a request, or answers something it should not."""


class ConfigurationError(MssrError, ValueError):
    """A setting or argument is out of range or inconsistent."""
