"""Helpers several test files share: an independent MODBUS CRC, a scripted raw RTU device,
and fast timings for the LMS driver against the simulator.

Imported as ``from support import ...`` (pytest puts ``tests/`` on ``sys.path``).
"""

from __future__ import annotations

import threading
from typing import Any, Final

from mssr.transport import open_serial

__all__ = [
    "LMS_FAST",
    "ScriptedDevice",
    "close_while_iterating",
    "crc16_modbus",
    "poll_read0",
    "rtu",
]


def crc16_modbus(frame: bytes) -> bytes:
    """CRC-16/MODBUS written out bit by bit (poly 0xA001 reflected, init 0xFFFF), low byte
    first: a reference independent of the library's table-driven CRC."""
    crc = 0xFFFF
    for byte in frame:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return bytes([crc & 0xFF, crc >> 8])


def rtu(hexstr: str) -> bytes:
    """An RTU frame from its hex body, with its CRC appended."""
    body = bytes.fromhex(hexstr)
    return body + crc16_modbus(body)


def poll_read0(sensor: Any, timeout: float = 10.0) -> Any:
    """``sensor.read(0)`` until it returns a measurement (None after ``timeout`` s): what a
    polling main loop does."""
    from mssr.errors import MssrTimeoutError
    from mssr.timing import poll_until

    def once() -> Any:
        try:
            return sensor.read(0)
        except MssrTimeoutError:
            return None

    return poll_until(once, timeout, 0.005)


def close_while_iterating(sensor: Any) -> list[BaseException]:
    """Run ``for msg in sensor`` in a thread, close the sensor once that loop is waiting in
    its reads (two timeouts counted), join the thread; what escaped the loop."""
    from mssr.timing import poll_until

    escaped: list[BaseException] = []

    def iterate() -> None:
        try:
            for _msg in sensor:
                pass
        except BaseException as exc:  # reported to the caller
            escaped.append(exc)

    t = threading.Thread(target=iterate, name="iterate-until-closed")
    t.start()
    assert poll_until(lambda: sensor.stats.timeouts >= 2 or None, 10.0, 0.01)
    sensor.close()  # lands inside a port read almost every time
    t.join(10.0)
    assert not t.is_alive(), "iteration did not end when the sensor was closed"
    return escaped


class ScriptedDevice:
    """A scripted device on one end of a link: for each (request, reply) of ``script`` it
    reads ``len(request)`` bytes (kept in :attr:`received`) and sends ``reply`` (nothing for
    an empty one; with ``only_on_match``, only when the bytes read are the request).

    Close it (joins its thread) after the master is done."""

    def __init__(self, port: str, script: list[tuple[bytes, bytes]], *,
                 only_on_match: bool = False) -> None:
        self.link = open_serial(port, baudrate=115200, timeout=2.0)
        self.script = script
        self.only_on_match = only_on_match
        self.received: list[bytes] = []
        self.thread = threading.Thread(target=self._run, name="scripted-device")
        self.thread.start()

    def _run(self) -> None:
        for request, reply in self.script:
            got = self.link.read(len(request))
            self.received.append(got)
            if reply and (got == request or not self.only_on_match):
                self.link.write(reply)

    def close(self) -> None:
        self.thread.join(5.0)
        self.link.close()


#: Lms2xx keyword arguments that keep driver tests against the simulator short
LMS_FAST: Final[dict[str, Any]] = {
    "baud_settle": 0.02,
    "timeout": 0.4,
    "mode_timeout": 0.4,
    "config_timeout": 0.8,
    "probe_timeout": 0.25,
}
