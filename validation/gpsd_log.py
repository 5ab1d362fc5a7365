"""Reading the gpsd project's regression logs (test-corpus specifics kept out of the codec).

gpsd test logs may start with ``# Delay-Cookie: | 0.01``: the character (here ``|``) marks
write boundaries inside the data for gpsd's test harness and is not part of what the
receiver sent. :func:`read_log` returns a log's bytes with the cookie removed, ready for
:func:`mssr.commands.gps.decode_capture`; comment lines are left in (the stream decoder
skips them like any other non-NMEA bytes).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["delay_cookie", "read_log", "strip_delay_cookie"]


def delay_cookie(data: bytes) -> bytes | None:
    """The delay-cookie character a gpsd regression log declares in its header, if any."""
    for line in data.split(b"\n", 64)[:64]:
        if not line.startswith(b"#"):
            continue
        key, _, value = line[1:].partition(b":")
        if key.strip().lower() == b"delay-cookie":
            parts = value.split()
            if parts and len(parts[0]) == 1:
                return parts[0]
    return None


def strip_delay_cookie(data: bytes) -> bytes:
    """``data`` without its declared delay-cookie characters (unchanged without one)."""
    cookie = delay_cookie(data)
    return data if cookie is None else data.replace(cookie, b"")


def read_log(path: Path | str) -> bytes:
    """The receiver bytes of a gpsd regression log (delay cookie removed)."""
    return strip_delay_cookie(Path(path).read_bytes())
