"""A typed MODBUS RTU master on pymodbus's serial client.

:class:`ModbusRtuMaster` wraps :class:`pymodbus.client.ModbusSerialClient` (its RTU framer does
all the framing and CRC work; there is no second framer here) and adds what a robot's
RS-485 line needs:

* argument checks against the MODBUS application protocol limits (device id 1..247,
  addresses 0..65535, at most 125 registers / 2000 coils per read, 123 registers / 1968
  coils per write, register values 0..65535), each error naming the bad value;
* one transaction at a time: every method holds the master's lock, so several drivers
  (both motor controllers and the sensor board) can share one line from several threads;
* its own retry loop (pymodbus runs with ``retries=0``) so that every failure is classified
  and counted: a silent device raises :class:`~mssr.errors.MssrTimeoutError` after about
  ``timeout * (retries + 1)`` seconds; a reply whose CRC fails is dropped and the request
  repeated once the line is silent, and when every attempt failed that way
  :class:`~mssr.errors.FrameError` is raised; a reply that stops short of a whole frame is
  treated the same way; a MODBUS exception response raises :class:`ModbusExceptionError` (a
  :class:`~mssr.errors.DeviceError` carrying ``.code``), never retried since the device
  did answer. Corrupt or partial data is never returned. The line is usable after every
  error (stale input is flushed before each request);
* counters (:class:`MasterStats`) of transactions, retries, timeouts, CRC errors, short
  frames and exception responses;
* the serial line's silence rule: before each request the line must have been silent for
  t3.5 (1.75 ms above 19200 Bd); bytes arriving meanwhile restart the wait and are
  discarded and counted. After a failed attempt the silence required is
  :data:`ERROR_SILENCE_S` (20 ms), so the rest of a corrupted reply is drained before the
  request is repeated. A reply itself is handed to pymodbus's framer as it arrives (the
  framer knows its length), with no wait for the line to go quiet after it.

``port`` is a device path (``/dev/ttyUSB0``, a pty) or any pyserial URL
(``socket://host:port``, ``rfc2217://...``); it is opened with
:func:`mssr.transport.open_serial`.

Register helpers: MODBUS registers are unsigned 16-bit words. :func:`to_s16` /
:func:`from_s16` convert two's-complement signed values; 32-bit values span two registers
with the **high word first** (big-endian word order, "ABCD"), see :func:`to_u32`,
:func:`to_s32`, :func:`from_u32`, :func:`from_s32`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import termios
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Self

from pymodbus.client import ModbusSerialClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException
from pymodbus.framer import FramerRTU, FramerType
from pymodbus.pdu import DecodePDU, ExceptionResponse, ModbusPDU

from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrTimeoutError
from mssr.transport import open_serial

__all__ = [
    "EXCEPTION_NAMES",
    "MasterStats",
    "ModbusExceptionError",
    "ModbusRtuMaster",
    "from_s16",
    "from_s32",
    "from_u32",
    "to_s16",
    "to_s32",
    "to_u32",
]

_log = logging.getLogger(__name__)

#: MODBUS exception codes and their names (MODBUS Application Protocol v1.1b3, section 7).
EXCEPTION_NAMES: dict[int, str] = {
    1: "illegal function",
    2: "illegal data address",
    3: "illegal data value",
    4: "server device failure",
    5: "acknowledge",
    6: "server device busy",
    8: "memory parity error",
    10: "gateway path unavailable",
    11: "gateway target device failed to respond",
}

_MAX_READ_REGISTERS = 125
_MAX_WRITE_REGISTERS = 123
_MAX_READ_COILS = 2000
_MAX_WRITE_COILS = 1968


class ModbusExceptionError(DeviceError):
    """A device answered with a MODBUS exception response.

    Attributes:
        code: the exception code (1 illegal function, 2 illegal data address, 3 illegal
            data value, 4 server device failure, ...).
        function_code: the request's function code (without the 0x80 error bit).
        device_id: the answering device.
    """

    def __init__(self, device_id: int, function_code: int, code: int) -> None:
        self.device_id = device_id
        self.function_code = function_code
        self.code = code
        name = EXCEPTION_NAMES.get(code, "unknown exception")
        super().__init__(
            f"device {device_id} answered function 0x{function_code:02X} with exception "
            f"{code} ({name})"
        )

    def __reduce__(self) -> tuple[type[ModbusExceptionError], tuple[int, int, int]]:
        return (type(self), (self.device_id, self.function_code, self.code))


@dataclass
class MasterStats:
    """Counters of a :class:`ModbusRtuMaster` (all since construction).

    Attributes:
        transactions: requests issued (each counted once however many attempts it took).
        retries: repeated attempts after a timeout, CRC error or short frame.
        timeouts: attempts that received no reply (nothing, or only frames of other devices).
        crc_errors: attempts whose reply failed the CRC check.
        short_frames: attempts whose reply stopped before a whole frame (or was garbage).
        exceptions: MODBUS exception responses received.
        failures: transactions that raised (timeout, frame or link error).
        bytes_sent: bytes written to the line, including retries.
        bytes_received: bytes read from the line (including those discarded).
        discarded: bytes that arrived while the master waited for the line to go silent
            before a request (the rest of a corrupted or late reply, noise); dropped.
    """

    transactions: int = 0
    retries: int = 0
    timeouts: int = 0
    crc_errors: int = 0
    short_frames: int = 0
    exceptions: int = 0
    failures: int = 0
    bytes_sent: int = 0
    bytes_received: int = 0
    discarded: int = 0


#: after a failed attempt, the line must be silent this long (s, and at least t3.5) before
#: the request is repeated: the rest of a corrupted reply must not meet the repeat (on
#: RS-485 it would collide with it), including USB adapters that deliver bytes in chunks up
#: to their 16 ms latency timer apart.
ERROR_SILENCE_S = 0.02


class _CountingSerialClient(ModbusSerialClient):
    """pymodbus's sync serial client, counting the bytes it moves into ``stats``."""

    def __init__(self, stats: MasterStats, port: str, **kwargs: Any) -> None:
        super().__init__(port, **kwargs)
        self._stats = stats

    def send(self, request: bytes, addr: tuple[Any, ...] | None = None) -> int:
        n = super().send(request, addr)
        self._stats.bytes_sent += n
        return n

    def recv(self, size: int | None) -> bytes:
        data: bytes = self._recv_arrived() if size is None else super().recv(size)
        self._stats.bytes_received += len(data)
        return data

    def _recv_arrived(self) -> bytes:
        """Wait for the first byte (up to the port's timeout), then take what else is there.

        pymodbus's own ``recv(None)`` polls in 1 ms sleeps until the count of waiting bytes
        stops growing, which costs about 2 ms per reply. Its caller (the transaction's
        receive loop) accumulates what ``recv`` returns and asks the RTU framer, which knows
        each reply's length, whether a whole frame is there, calling again while it is not;
        so a reply can be handed over as it arrives. b"" means nothing came in time.
        """
        sock = self.socket
        if sock is None:
            raise ConnectionException(str(self))
        try:
            first: bytes = sock.read(1)
            if not first:
                return b""
            waiting = sock.in_waiting
            return first + sock.read(waiting) if waiting else first
        except (BlockingIOError, InterruptedError):
            raise
        except OSError:  # pyserial's SerialException included
            self.close()  # type: ignore[no-untyped-call]  # as pymodbus does
            raise ConnectionException(str(self)) from None


class _BadCrcError(Exception):
    """Raised from inside the framer to abandon an attempt whose reply failed its CRC."""


class _ObservedFramerRTU(FramerRTU):
    """pymodbus's RTU framer, reporting the frames it rejects for a bad CRC.

    The base framer discards a complete frame whose CRC does not match and keeps waiting
    until the timeout; this subclass raises instead so the master can count the error and
    repeat the request at once. All framing and CRC arithmetic stay in pymodbus.
    """

    #: bytes received that do not (yet) form a whole frame; reset by the master per attempt
    pending = 0

    def decode(self, data: bytes) -> tuple[int, int, int, bytes]:
        used, dev_id, tid, frame = super().decode(data)
        if used and not frame:  # the base framer consumed a whole frame that failed its CRC
            raise _BadCrcError(data.hex(" "))
        self.pending = 0 if used else len(data)
        return used, dev_id, tid, frame


# -- register value helpers ------------------------------------------------------------


def _check_int(value: int, lo: int, hi: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigurationError(f"{name} must be an int, got {value!r}")
    if not lo <= value <= hi:
        raise ConfigurationError(f"{name} must be in {lo}..{hi}, got {value!r}")
    return value


def to_s16(register: int) -> int:
    """Interpret one register (0..65535) as a two's-complement signed 16-bit value."""
    _check_int(register, 0, 0xFFFF, "register")
    return register - 0x10000 if register & 0x8000 else register


def from_s16(value: int) -> int:
    """Encode a signed 16-bit value (-32768..32767) as one register."""
    _check_int(value, -0x8000, 0x7FFF, "signed 16-bit value")
    return value & 0xFFFF


def to_u32(high: int, low: int) -> int:
    """Combine two registers, high word first, into an unsigned 32-bit value."""
    _check_int(high, 0, 0xFFFF, "high register")
    _check_int(low, 0, 0xFFFF, "low register")
    return (high << 16) | low


def to_s32(high: int, low: int) -> int:
    """Combine two registers, high word first, into a two's-complement signed 32-bit value."""
    u = to_u32(high, low)
    return u - 0x1_0000_0000 if u & 0x8000_0000 else u


def from_u32(value: int) -> list[int]:
    """Split an unsigned 32-bit value into two registers ``[high, low]``."""
    _check_int(value, 0, 0xFFFF_FFFF, "unsigned 32-bit value")
    return [(value >> 16) & 0xFFFF, value & 0xFFFF]


def from_s32(value: int) -> list[int]:
    """Split a signed 32-bit value into two registers ``[high, low]`` (two's complement)."""
    _check_int(value, -0x8000_0000, 0x7FFF_FFFF, "signed 32-bit value")
    return from_u32(value & 0xFFFF_FFFF)


# -- the master ------------------------------------------------------------------------


class ModbusRtuMaster:
    """MODBUS RTU master (client) for one serial line.

    Args:
        port: device path or pyserial URL of the line.
        baudrate: line rate, bit/s.
        parity: ``"N"``, ``"E"`` or ``"O"`` (MODBUS RTU's default is even parity; the MSSR
            boards use ``"N"`` with one stop bit, which the MODBUS spec allows with two
            stop bits: set ``stopbits=2`` for a strictly conforming line).
        stopbits: 1 or 2.
        timeout: seconds to wait for each reply, > 0.
        retries: extra attempts after a timeout, CRC error or short reply, >= 0.
        bytesize: data bits, 8 for RTU.
        local_echo: the adapter hears its own transmissions (RS-485 transceivers with the
            receiver left enabled): each request's echo is removed from what is received
            before the reply is decoded (pymodbus's ``handle_local_echo``).

    Raises:
        ConfigurationError: a bad argument (named in the message).
        DeviceError: the port cannot be opened.

    A context manager; :meth:`close` is idempotent. Thread-safe: one transaction at a time.
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 115200,
        parity: str = "N",
        stopbits: int = 1,
        timeout: float = 0.1,
        retries: int = 1,
        bytesize: int = 8,
        local_echo: bool = False,
    ) -> None:
        if not isinstance(port, str) or not port:
            raise ConfigurationError(f"port must be a device path or URL, got {port!r}")
        _check_int(baudrate, 1, 100_000_000, "baudrate")
        if not isinstance(local_echo, bool):
            raise ConfigurationError(f"local_echo must be True or False, got {local_echo!r}")
        if parity not in ("N", "E", "O"):
            raise ConfigurationError(f"parity must be 'N', 'E' or 'O', got {parity!r}")
        if stopbits not in (1, 2) or isinstance(stopbits, bool):
            raise ConfigurationError(f"stopbits must be 1 or 2, got {stopbits!r}")
        if bytesize not in (7, 8) or isinstance(bytesize, bool):
            raise ConfigurationError(f"bytesize must be 7 or 8, got {bytesize!r}")
        if isinstance(timeout, bool) or not isinstance(timeout, int | float):
            raise ConfigurationError(f"timeout must be a number of seconds, got {timeout!r}")
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ConfigurationError(f"timeout must be finite and > 0 s, got {timeout!r}")
        _check_int(retries, 0, 100, "retries")
        self.port = port
        self.baudrate = baudrate
        self.timeout = float(timeout)
        self.retries = retries
        self.stats = MasterStats()
        self._lock = threading.RLock()
        self._closed = True  # until the line is open
        self._idle_since = 0.0
        #: one character time on the line (start + data + parity + stop bits), s
        self.char_time = (1 + bytesize + (parity != "N") + stopbits) / baudrate
        #: minimum silence between frames, s: 3.5 characters, fixed 1.75 ms above 19200 Bd
        self.frame_gap = 3.5 * self.char_time if baudrate <= 19200 else 0.00175
        self._error_silence = max(self.frame_gap, ERROR_SILENCE_S)
        self._silence = self.frame_gap  # the silence the next request needs, s
        self._client = _CountingSerialClient(
            self.stats,
            port,
            framer=FramerType.RTU,
            baudrate=baudrate,
            bytesize=bytesize,
            parity=parity,
            stopbits=stopbits,
            timeout=self.timeout,
            retries=0,
            handle_local_echo=local_echo,
        )
        self._framer = _ObservedFramerRTU(DecodePDU(False))
        self._client.framer = self._framer
        self._client.transaction.framer = self._framer
        # Open with the project's one serial opener, then hand the port to pymodbus.
        try:
            link = open_serial(
                port,
                baudrate=baudrate,
                timeout=self.timeout,
                write_timeout=max(1.0, self.timeout),
                bytesize=bytesize,
                parity=parity,
                stopbits=stopbits,
                exclusive=True,  # one master per line
            )
        except termios.error as exc:  # pyserial lets this through when a setting is refused
            raise DeviceError(f"cannot configure serial port {port!r}: {exc}") from exc
        link.inter_byte_timeout = self._client.inter_byte_timeout or None
        self._client.socket = link
        self._closed = False

    # -- plumbing ------------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._closed

    @property
    def lock(self) -> threading.RLock:
        """The line's lock: hold it to run several transactions back to back."""
        return self._lock

    def _check_device(self, device_id: int) -> int:
        return _check_int(device_id, 1, 247, "device_id")

    def _check_span(self, address: int, count: int, limit: int, what: str) -> None:
        _check_int(address, 0, 0xFFFF, "address")
        _check_int(count, 1, limit, f"count of {what}")
        if address + count > 0x10000:
            raise ConfigurationError(
                f"address {address} + count {count} runs past the last address 65535"
            )

    def _wait_for_silence(self, device_id: int) -> None:
        """Wait until the line has been silent for the required time since the last frame
        (t3.5, MODBUS over serial line v1.02, 2.5.1.1; longer after a failed attempt).

        Bytes that arrive meanwhile are read, counted as discarded and restart the wait; the
        wait gives up (and the request goes out) after one reply timeout of arrivals.
        """
        link = self._client.socket
        give_up = time.monotonic() + self.timeout
        try:
            while True:
                wait = self._idle_since + self._silence - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                if link is None or not (waiting := link.in_waiting):
                    break
                got = len(link.read(waiting))
                self.stats.bytes_received += got
                self.stats.discarded += got
                self._idle_since = time.monotonic()
                _log.debug("device %d: discarded %d byte(s) before the request", device_id, got)
                if self._idle_since >= give_up:
                    break
        except OSError as exc:  # pyserial's SerialException included
            self.stats.failures += 1
            raise DeviceError(
                f"serial line {self.port!r} failed talking to device {device_id}: {exc}"
            ) from exc
        self._silence = self.frame_gap

    def _transact(
        self, device_id: int, function_code: int, call: Callable[[], ModbusPDU]
    ) -> ModbusPDU:
        """Run one transaction with retries; classify and count every failure."""
        with self._lock:
            if self._closed:
                raise DeviceError(f"MODBUS master on {self.port!r} is closed")
            self.stats.transactions += 1
            bad_crc = short = silent = 0
            for attempt in range(self.retries + 1):
                if attempt:
                    self.stats.retries += 1
                self._framer.pending = 0
                self._wait_for_silence(device_id)
                try:
                    try:
                        response = call()
                    finally:
                        self._idle_since = time.monotonic()
                except _BadCrcError as exc:
                    self._silence = self._error_silence
                    bad_crc += 1
                    self.stats.crc_errors += 1
                    _log.debug("device %d: reply failed CRC check: %s", device_id, exc)
                    continue
                except ConnectionException as exc:
                    self.stats.failures += 1
                    raise DeviceError(
                        f"serial line {self.port!r} failed talking to device {device_id}: {exc}"
                    ) from exc
                except ModbusIOException:
                    self._silence = self._error_silence
                    if self._framer.pending:  # bytes that never became a whole frame
                        short += 1
                        self.stats.short_frames += 1
                    else:
                        silent += 1
                        self.stats.timeouts += 1
                    continue
                except ModbusException as exc:
                    self.stats.failures += 1
                    raise DeviceError(
                        f"MODBUS error talking to device {device_id} on {self.port!r}: {exc}"
                    ) from exc
                except OSError as exc:
                    self.stats.failures += 1
                    raise DeviceError(
                        f"serial line {self.port!r} failed talking to device {device_id}: {exc}"
                    ) from exc
                if isinstance(response, ExceptionResponse) or response.isError():
                    self.stats.exceptions += 1
                    code = int(getattr(response, "exception_code", 0))
                    raise ModbusExceptionError(device_id, function_code, code)
                if response.function_code != function_code:
                    self.stats.failures += 1
                    raise FrameError(
                        f"device {device_id} answered function 0x{response.function_code:02X} "
                        f"to a request of function 0x{function_code:02X}"
                    )
                return response
            self.stats.failures += 1
            attempts = self.retries + 1
            if bad_crc or short:
                raise FrameError(
                    f"device {device_id}, function 0x{function_code:02X}: no valid reply in "
                    f"{attempts} attempt(s) ({bad_crc} failed the CRC check, {short} cut "
                    f"short, {silent} silent)"
                )
            raise MssrTimeoutError(
                f"device {device_id} did not answer function 0x{function_code:02X} within "
                f"{self.timeout} s x {attempts} attempt(s) on {self.port!r}"
            )

    # -- function codes ------------------------------------------------------------------
    def read_coils(self, device_id: int, address: int, count: int = 1) -> list[bool]:
        """Read ``count`` coils from ``address`` (function 0x01)."""
        self._check_device(device_id)
        self._check_span(address, count, _MAX_READ_COILS, "coils")
        r = self._transact(
            device_id,
            0x01,
            lambda: self._client.read_coils(address, count=count, device_id=device_id),
        )
        bits = list(r.bits)
        if len(bits) < count:
            raise FrameError(f"device {device_id} returned {len(bits)} coils, asked {count}")
        return [bool(b) for b in bits[:count]]

    def read_holding_registers(self, device_id: int, address: int, count: int = 1) -> list[int]:
        """Read ``count`` holding registers from ``address`` (function 0x03)."""
        return self._read_registers(device_id, address, count, 0x03)

    def read_input_registers(self, device_id: int, address: int, count: int = 1) -> list[int]:
        """Read ``count`` input registers from ``address`` (function 0x04)."""
        return self._read_registers(device_id, address, count, 0x04)

    def _read_registers(self, device_id: int, address: int, count: int, fc: int) -> list[int]:
        self._check_device(device_id)
        self._check_span(address, count, _MAX_READ_REGISTERS, "registers")
        method = (
            self._client.read_holding_registers if fc == 0x03 else self._client.read_input_registers
        )
        r = self._transact(device_id, fc, lambda: method(address, count=count, device_id=device_id))
        regs = [int(v) for v in r.registers]
        if len(regs) != count:
            raise FrameError(
                f"device {device_id} returned {len(regs)} registers, asked for {count}"
            )
        return regs

    def write_coil(self, device_id: int, address: int, value: bool) -> None:
        """Write one coil (function 0x05)."""
        self._check_device(device_id)
        _check_int(address, 0, 0xFFFF, "address")
        if not isinstance(value, bool):
            raise ConfigurationError(f"coil value must be a bool, got {value!r}")
        self._transact(
            device_id,
            0x05,
            lambda: self._client.write_coil(address, value, device_id=device_id),
        )

    def write_coils(self, device_id: int, address: int, values: Sequence[bool]) -> None:
        """Write consecutive coils from ``address`` (function 0x0F)."""
        self._check_device(device_id)
        vals = list(values)
        self._check_span(address, len(vals), _MAX_WRITE_COILS, "coils")
        for i, v in enumerate(vals):
            if not isinstance(v, bool):
                raise ConfigurationError(f"coil value [{i}] must be a bool, got {v!r}")
        self._transact(
            device_id,
            0x0F,
            lambda: self._client.write_coils(address, vals, device_id=device_id),
        )

    def write_register(self, device_id: int, address: int, value: int) -> None:
        """Write one holding register (function 0x06); ``value`` 0..65535."""
        self._check_device(device_id)
        _check_int(address, 0, 0xFFFF, "address")
        _check_int(value, 0, 0xFFFF, "register value")
        self._transact(
            device_id,
            0x06,
            lambda: self._client.write_register(address, value, device_id=device_id),
        )

    def write_registers(self, device_id: int, address: int, values: Sequence[int]) -> None:
        """Write consecutive holding registers from ``address`` (function 0x10)."""
        self._check_device(device_id)
        vals = list(values)
        self._check_span(address, len(vals), _MAX_WRITE_REGISTERS, "registers")
        for i, v in enumerate(vals):
            _check_int(v, 0, 0xFFFF, f"register value [{i}]")
        self._transact(
            device_id,
            0x10,
            lambda: self._client.write_registers(address, vals, device_id=device_id),
        )

    # -- lifetime ------------------------------------------------------------------------
    def close(self) -> None:
        """Close the line (waits for a transaction in progress); idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._client.close()  # type: ignore[no-untyped-call]

    def __del__(self) -> None:
        if self.__dict__.get("_closed") is False:
            warnings.warn(
                f"ModbusRtuMaster on {self.port!r} was never closed",
                ResourceWarning,
                stacklevel=2,
                source=self,
            )
            with contextlib.suppress(Exception):
                self.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"<ModbusRtuMaster {self.port!r} {self.baudrate} Bd {state}>"
