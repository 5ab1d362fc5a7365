"""Serial links: open any port by pyserial URL, and virtual null-modem pairs.

:func:`open_serial` opens a real port (``/dev/ttyUSB0``, ``COM3``), a pseudo-terminal path,
or any pyserial URL (``socket://host:port``, ``rfc2217://...``, ``loop://``, ``spy://...``)
with one call, so a driver pointed at a simulator, a TCP bridge or real hardware needs no
code change.

:func:`virtual_serial_pair` links two pseudo-terminals like a null-modem cable::

    with virtual_serial_pair() as pair:
        sim = serial.Serial(pair.a, 115200)      # the simulated device
        drv = open_serial(pair.b, baudrate=115200)  # the unmodified driver

Bytes written on one end come out of the other, all 256 values, through a relay thread that
copies between the two pty masters. It is pure Python (``pty``, ``termios``), needs no system
package, and :meth:`VirtualSerialPair.close` stops the thread and closes every descriptor.

Pseudo-terminals do not enforce a baud rate, but each end keeps the line settings its
opener configured: :meth:`VirtualSerialPair.line_speed` reads them, and with
``match_speeds=True`` the relay garbles bytes while the two ends disagree, as a real line does
when the host and the device run at different rates. With ``baudrate=...`` the relay also
paces bytes at that line rate (10 bits per character), for wire-time realistic tests.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import selectors
import struct
import termios
import time
import tty
from typing import Any, Literal

import serial

from mssr._validate import check_bool, check_int, check_port
from mssr.errors import ConfigurationError, DeviceError
from mssr.resource import Resource, Worker

__all__ = ["VirtualSerialPair", "open_serial", "read_available", "virtual_serial_pair"]


def open_serial(
    port: str,
    *,
    baudrate: int = 9600,
    timeout: float | None = 0.1,
    write_timeout: float | None = 1.0,
    **kwargs: Any,
) -> serial.Serial:
    """Open a serial link by device path or pyserial URL.

    Args:
        port: a device path (``/dev/ttyUSB0``, a pty from :func:`virtual_serial_pair`,
            ``COM3``) or a pyserial URL (``socket://127.0.0.1:4001``, ``loop://``, ...).
        baudrate: line rate in bit/s.
        timeout: read timeout in seconds (``None`` blocks; mssr drivers always pass one).
        write_timeout: write timeout in seconds.
        **kwargs: further pyserial settings (``parity``, ``stopbits``, ``bytesize``, ...).

    Returns:
        An open port. For URLs pyserial returns its handler's class, which implements
        the same interface as :class:`serial.Serial` (``read``, ``write``, ``in_waiting``,
        ``baudrate``, ...); it is typed as ``serial.Serial`` for that reason.

    Raises:
        ConfigurationError: a bad argument (names it).
        DeviceError: the port does not exist or cannot be opened.
    """
    check_port(port)
    baudrate = check_int(baudrate, "baudrate", min=1)
    try:
        return serial.serial_for_url(
            port, baudrate=baudrate, timeout=timeout, write_timeout=write_timeout, **kwargs
        )
    except ValueError as exc:
        raise ConfigurationError(f"cannot open {port!r}: {exc}") from exc
    except (serial.SerialException, OSError, termios.error) as exc:
        # termios.error: the port exists but refuses a setting (e.g. parity on a pty).
        raise DeviceError(f"cannot open serial port {port!r}: {exc}") from exc


def read_available(
    link: serial.Serial, *, wait: bool, what: str, limit: int | None = None
) -> bytes:
    """The bytes ``link`` holds now, without waiting; with ``wait``, at least one unless the
    link's read timeout passes first (then at most ``limit`` bytes, when given).

    Raises:
        DeviceError: the port failed (the message starts with ``what``).
    """
    try:
        waiting = link.in_waiting
        if not wait:
            return bytes(link.read(waiting)) if waiting else b""
        n = max(1, waiting if limit is None else min(waiting, limit))
        return bytes(link.read(n))
    except (serial.SerialException, OSError) as exc:
        raise DeviceError(f"{what}: read failed: {exc}") from exc


# Linux termios2 access for rates without a B-constant (BOTHER).
_TCGETS2 = 0x802C542A
_BOTHER = 0o010000
_CBAUD = 0o010017
_SPEEDS = {
    getattr(termios, name): int(name[1:])
    for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit()
}


def _speed_of(fd: int) -> int:
    attrs = termios.tcgetattr(fd)
    code = attrs[5]
    if code in _SPEEDS and (attrs[2] & _CBAUD) != _BOTHER:
        return _SPEEDS[code]
    buf = bytearray(44)
    with contextlib.suppress(OSError):
        fcntl.ioctl(fd, _TCGETS2, buf)
        return int(struct.unpack_from("I", buf, 40)[0])  # c_ospeed
    return _SPEEDS.get(code, 0)


class VirtualSerialPair(Resource):
    """Two pseudo-terminals linked like a null-modem cable.

    Attributes:
        a: device path of end A (give it to a simulator).
        b: device path of end B (give it to a driver).

    Args:
        match_speeds: garble bytes while the two ends' configured baud rates differ.
        baudrate: if given, pace the relay at this line rate (bit/s, 10 bits per byte).

    An error in the relay thread is kept (:attr:`failure`) and re-raised by :meth:`close`
    as a :class:`~mssr.errors.DeviceError`.
    """

    def __init__(self, *, match_speeds: bool = False, baudrate: int | None = None) -> None:
        super().__init__()
        self.match_speeds = check_bool(match_speeds, "match_speeds")
        self.baudrate = None if baudrate is None else check_int(baudrate, "baudrate", min=1)
        self.bytes_relayed = {"a->b": 0, "b->a": 0}
        self.bytes_garbled = 0
        self._fds: list[int] = []
        self._on_close(self._close_fds)  # last: after the relay thread has stopped
        self._ma, self._sa = self._open_pty()
        self._mb, self._sb = self._open_pty()
        self.a: str = os.ttyname(self._sa)
        self.b: str = os.ttyname(self._sb)
        self._wake_r, self._wake_w = os.pipe()
        self._fds += [self._wake_r, self._wake_w]
        for fd in (self._ma, self._mb, self._wake_r):
            os.set_blocking(fd, False)
        self._relay_thread = self._own(Worker(
            lambda stop: self._relay(), name="mssr-vserial",
            what="the virtual serial pair's relay", wake=self._wake_relay,
        ))

    def _open_pty(self) -> tuple[int, int]:
        master, slave = os.openpty()
        self._fds += [master, slave]
        # Raw mode from the start: no echo, no CR/LF mangling, all 256 byte values pass.
        tty.setraw(slave, termios.TCSANOW)
        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        return master, slave

    def line_speed(self, end: Literal["a", "b"]) -> int:
        """The baud rate (bit/s) the opener of ``end`` configured."""
        if end not in ("a", "b"):
            raise ConfigurationError(f"end must be 'a' or 'b', got {end!r}")
        if self.closed:
            raise DeviceError("virtual serial pair is closed")
        return _speed_of(self._sa if end == "a" else self._sb)

    @property
    def failure(self) -> BaseException | None:
        """The exception that stopped the relay thread, if any (re-raised by close)."""
        return self._relay_thread.failure

    # -- relay ---------------------------------------------------------------------------
    def _relay(self) -> None:
        sel = selectors.DefaultSelector()
        pending = {self._ma: bytearray(), self._mb: bytearray()}  # bytes waiting to go to fd
        peer = {self._ma: self._mb, self._mb: self._ma}
        name = {self._ma: "a->b", self._mb: "b->a"}
        try:
            sel.register(self._wake_r, selectors.EVENT_READ)
            for fd in (self._ma, self._mb):
                sel.register(fd, selectors.EVENT_READ)
            while True:
                for key, events in sel.select():
                    fd = key.fd
                    if fd == self._wake_r:
                        return
                    if events & selectors.EVENT_READ:
                        self._pump(fd, peer[fd], pending, name[fd])
                    if events & selectors.EVENT_WRITE:
                        self._flush(fd, pending)
                for fd in (self._ma, self._mb):
                    want = selectors.EVENT_WRITE if pending[fd] else 0
                    # Stop reading a side while the peer's output is backed up.
                    if len(pending[peer[fd]]) < 65536:
                        want |= selectors.EVENT_READ
                    if want:
                        sel.modify(fd, want)
                    else:
                        sel.modify(fd, selectors.EVENT_READ)
        finally:
            sel.close()

    def _pump(self, src: int, dst: int, pending: dict[int, bytearray], direction: str) -> None:
        try:
            data = os.read(src, 4096)
        except BlockingIOError:
            return
        except OSError as exc:
            if exc.errno == errno.EIO:  # no slave open right now; nothing to relay
                time.sleep(0.001)
                return
            raise
        if not data:
            return
        if self.match_speeds and _speed_of(self._sa) != _speed_of(self._sb):
            data = bytes((b * 37 + 0x5A) & 0xFF for b in data)  # a line at the wrong rate
            self.bytes_garbled += len(data)
        if self.baudrate:
            time.sleep(len(data) * 10.0 / self.baudrate)
        self.bytes_relayed[direction] += len(data)
        pending[dst] += data
        self._flush(dst, pending)

    @staticmethod
    def _flush(fd: int, pending: dict[int, bytearray]) -> None:
        buf = pending[fd]
        if not buf:
            return
        try:
            n = os.write(fd, buf)
        except BlockingIOError:
            return
        del buf[:n]

    # -- lifetime ------------------------------------------------------------------------
    def _close_fds(self) -> None:
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds.clear()

    def _wake_relay(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def _resource_label(self) -> str:
        return "VirtualSerialPair"

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"a={self.a} b={self.b}"
        return f"<VirtualSerialPair {state}>"


def virtual_serial_pair(
    *, match_speeds: bool = False, baudrate: int | None = None
) -> VirtualSerialPair:
    """Create a :class:`VirtualSerialPair` (see there); use it as a context manager."""
    return VirtualSerialPair(match_speeds=match_speeds, baudrate=baudrate)
