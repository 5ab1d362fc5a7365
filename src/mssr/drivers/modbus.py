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
* replies checked beyond the CRC: the function code, and the byte count of every read
  reply against the count asked for (pymodbus's framer takes the byte count on trust), so
  a reply with a wrong or odd byte count is a :class:`~mssr.errors.FrameError`, never data;
* a dead device on a multi-drop line does not starve the live ones: after a transaction
  to a device timed out on every attempt, requests to it fail at once
  (:class:`~mssr.errors.MssrTimeoutError`, nothing sent) for a back-off time, then one
  attempt probes it; each failed probe doubles the back-off (``backoff`` .. ``backoff_max``
  s), any answer ends it;
* ``stats``: a frozen :class:`MasterStats` snapshot of transactions, retries, timeouts,
  CRC errors, short frames, exception responses, skipped requests and the devices in
  back-off;
* close callbacks (:meth:`ModbusRtuMaster.add_close_callback`): what must still talk to the
  line when it closes (a :class:`~mssr.drivers.board.DifferentialDrive` stopping its
  motors) runs first, while the line is open;
* the serial line's silence rule: before each request the line must have been silent for
  t3.5 (1.75 ms above 19200 Bd); bytes arriving meanwhile restart the wait and are
  discarded and counted. After a failed attempt the silence required is
  :data:`ERROR_SILENCE_S` (20 ms), so the rest of a corrupted reply is drained before the
  request is repeated. A reply itself is handed to pymodbus's framer as it arrives (the
  framer knows its length), with no wait for the line to go quiet after it.

``port`` is a device path (``/dev/ttyUSB0``, a pty) or any pyserial URL
(``socket://host:port``, ``rfc2217://...``); it is opened with
:func:`mssr.transport.open_serial`.

Register words (signed 16-bit, 32-bit high word first) are converted by
:mod:`mssr.units` (``to_s16``, ``from_s16``, ``to_u32``, ...).
"""

from __future__ import annotations

import logging
import threading
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, fields
from typing import Any

from pymodbus.client import ModbusSerialClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException
from pymodbus.framer import FramerRTU, FramerType
from pymodbus.pdu import DecodePDU, ExceptionResponse, ModbusPDU

from mssr._validate import (
    check_bool,
    check_choice,
    check_int,
    check_nonnegative,
    check_port,
    check_positive,
    check_serial_kwargs,
)
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrTimeoutError
from mssr.resource import Resource
from mssr.timing import Deadline
from mssr.transport import open_serial

__all__ = [
    "ERROR_SILENCE_S",
    "EXCEPTION_NAMES",
    "MasterStats",
    "ModbusExceptionError",
    "ModbusRtuMaster",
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


@dataclass(frozen=True, slots=True)
class MasterStats:
    """A snapshot of a :class:`ModbusRtuMaster`'s counters (all since construction).

    Attributes:
        messages: transactions that returned a valid reply.
        errors: transactions that raised (``failures`` + ``exceptions``).
        transactions: requests issued (each counted once however many attempts it took).
        retries: repeated attempts after a timeout, CRC error or short frame.
        timeouts: attempts that received no reply (nothing, or only frames of other devices).
        crc_errors: attempts whose reply failed the CRC check.
        short_frames: attempts whose reply stopped before a whole frame (or was garbage).
        exceptions: MODBUS exception responses received.
        failures: transactions that raised a timeout, frame or link error.
        bytes_sent: bytes written to the line, including retries.
        bytes_received: bytes read from the line (including those discarded).
        discarded: bytes that arrived while the master waited for the line to go silent
            before a request (the rest of a corrupted or late reply, noise); dropped.
        skipped: requests refused without touching the line because their device was in
            back-off (not counted in ``transactions``).
        down: device ids in back-off now (their last transaction timed out).
    """

    messages: int = 0
    errors: int = 0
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
    skipped: int = 0
    down: tuple[int, ...] = ()


#: the counters a master keeps: every MasterStats field but the derived ``errors``, ``down``
_COUNTED = tuple(f.name for f in fields(MasterStats) if f.name not in ("errors", "down"))
#: the master's live counters (``stats`` hands out frozen snapshots of them)
_Counters = dict[str, int]


@dataclass(slots=True)
class _Backoff:
    """A device that stopped answering: skipped until ``until`` (monotonic s)."""

    until: float
    delay: float
    failures: int


#: after a failed attempt, the line must be silent this long (s, and at least t3.5) before
#: the request is repeated: the rest of a corrupted reply must not meet the repeat (on
#: RS-485 it would collide with it), including USB adapters that deliver bytes in chunks up
#: to their 16 ms latency timer apart.
ERROR_SILENCE_S = 0.02

#: Line settings the master takes as arguments of its own; ``serial_kwargs`` may not set them.
_OWN_SETTINGS = ("baudrate", "timeout", "bytesize", "parity", "stopbits")


def _values(values: object, name: str) -> list[object]:
    """The values of a multiple write, in order: a sequence (list, tuple, numpy array), not
    text, a mapping, a set or a scalar."""
    if isinstance(values, (str, bytes, Mapping, AbstractSet)) or not (
        hasattr(values, "__len__") and hasattr(values, "__iter__")
    ):
        raise ConfigurationError(f"{name} must be a sequence, got {values!r}")
    return list(values)


class _CountingSerialClient(ModbusSerialClient):
    """pymodbus's sync serial client, counting the bytes it moves."""

    def __init__(self, counters: _Counters, port: str, **kwargs: Any) -> None:
        super().__init__(port, **kwargs)
        self._counters = counters

    def send(self, request: bytes, addr: tuple[Any, ...] | None = None) -> int:
        n = super().send(request, addr)
        self._counters["bytes_sent"] += n
        return n

    def recv(self, size: int | None) -> bytes:
        data: bytes = self._recv_arrived() if size is None else super().recv(size)
        self._counters["bytes_received"] += len(data)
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
    repeat the request at once. It also keeps the last accepted frame's PDU bytes
    (function code, data) so the master can check what pymodbus does not (byte counts).
    All framing and CRC arithmetic stay in pymodbus.
    """

    #: bytes received that do not (yet) form a whole frame; reset by the master per attempt
    pending = 0
    #: the PDU bytes (function code onwards, without address and CRC) of the last frame
    last_pdu = b""

    def decode(self, data: bytes) -> tuple[int, int, int, bytes]:
        used, dev_id, tid, frame = super().decode(data)
        if used and not frame:  # the base framer consumed a whole frame that failed its CRC
            raise _BadCrcError(data.hex(" "))
        self.pending = 0 if used else len(data)
        if frame:
            self.last_pdu = frame
        return used, dev_id, tid, frame


# -- the master ------------------------------------------------------------------------


class ModbusRtuMaster(Resource):
    """MODBUS RTU master (client) for one serial line.

    Args:
        port: device path or pyserial URL of the line.
        baudrate: line rate, bit/s.
        timeout: seconds to wait for each reply, > 0.
        serial_kwargs: further settings for :func:`mssr.transport.open_serial` (pyserial
            options such as ``rs485_mode``, or ``write_timeout``, default max(1 s,
            ``timeout``)); it may not set ``baudrate``, ``timeout`` or the line settings
            below (they are arguments here).
        parity: ``"N"``, ``"E"`` or ``"O"`` (MODBUS RTU's default is even parity; the MSSR
            boards use ``"N"`` with one stop bit, which the MODBUS spec allows with two
            stop bits: set ``stopbits=2`` for a strictly conforming line).
        stopbits: 1 or 2.
        retries: extra attempts after a timeout, CRC error or short reply, >= 0.
        bytesize: data bits, 8 for RTU.
        local_echo: the adapter hears its own transmissions (RS-485 transceivers with the
            receiver left enabled): each request's echo is removed from what is received
            before the reply is decoded (pymodbus's ``handle_local_echo``).
        backoff: first back-off of a device whose transaction timed out on every attempt,
            s (0 turns back-off off: every request to a silent device waits out its
            timeouts, which starves the other devices on the line).
        backoff_max: the back-off doubles with each failed probe up to this, s; it bounds
            how long a device that comes back stays unasked.

    Raises:
        ConfigurationError: a bad argument (named in the message).
        DeviceError: the port cannot be opened.

    A :class:`~mssr.resource.Resource`: a context manager; :meth:`close` is idempotent and
    runs the close callbacks first. Thread-safe: one transaction at a time.
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 115200,
        timeout: float = 0.1,
        serial_kwargs: Mapping[str, Any] | None = None,
        parity: str = "N",
        stopbits: int = 1,
        retries: int = 1,
        bytesize: int = 8,
        local_echo: bool = False,
        backoff: float = 0.1,
        backoff_max: float = 2.0,
    ) -> None:
        super().__init__()
        self._lock = threading.RLock()
        self._line_open = False  # until the line is open; False again once closing
        self._close_callbacks: list[Callable[[], Callable[[], object] | None]] = []
        self.port = check_port(port)
        self.baudrate = check_int(baudrate, "baudrate", min=1, max=100_000_000)
        local_echo = check_bool(local_echo, "local_echo")
        check_choice(parity, "parity", ("N", "E", "O"))
        stopbits = check_int(stopbits, "stopbits", min=1, max=2)
        bytesize = check_int(bytesize, "bytesize", min=7, max=8)
        self.timeout = check_positive(timeout, "timeout")
        self.retries = check_int(retries, "retries", min=0, max=100)
        self.backoff = check_nonnegative(backoff, "backoff")
        self.backoff_max = check_nonnegative(backoff_max, "backoff_max")
        if self.backoff_max < self.backoff:
            raise ConfigurationError(
                f"backoff_max must be >= backoff ({self.backoff} s), got {backoff_max!r}"
            )
        extra = check_serial_kwargs(serial_kwargs, _OWN_SETTINGS)
        self._counters: _Counters = dict.fromkeys(_COUNTED, 0)
        self._idle_since = 0.0
        self._down: dict[int, _Backoff] = {}
        #: one character time on the line (start + data + parity + stop bits), s
        self.char_time = (1 + bytesize + (parity != "N") + stopbits) / self.baudrate
        #: minimum silence between frames, s: 3.5 characters, fixed 1.75 ms above 19200 Bd
        self.frame_gap = 3.5 * self.char_time if self.baudrate <= 19200 else 0.00175
        self._error_silence = max(self.frame_gap, ERROR_SILENCE_S)
        self._silence = self.frame_gap  # the silence the next request needs, s
        self._client = _CountingSerialClient(
            self._counters,
            port,
            framer=FramerType.RTU,
            baudrate=self.baudrate,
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
        extra.update(timeout=self.timeout, bytesize=bytesize, parity=parity, stopbits=stopbits)
        extra.setdefault("write_timeout", max(1.0, self.timeout))
        extra.setdefault("exclusive", True)  # one master per line
        link = open_serial(port, baudrate=self.baudrate, **extra)
        link.inter_byte_timeout = self._client.inter_byte_timeout or None
        self._client.socket = link
        self._on_close(self._client.close)
        self._line_open = True

    # -- plumbing ------------------------------------------------------------------------
    @property
    def line_open(self) -> bool:
        """True while requests can be sent: until :meth:`close` has run its close callbacks
        (``closed`` is already True while they run, so they can still talk to the line)."""
        return self._line_open

    @property
    def lock(self) -> threading.RLock:
        """The line's lock: hold it to run several transactions back to back."""
        return self._lock

    @property
    def stats(self) -> MasterStats:
        """A frozen snapshot of the counters (see :class:`MasterStats`)."""
        c = self._counters
        with self._lock:
            down = tuple(sorted(self._down))
        return MasterStats(errors=c["failures"] + c["exceptions"], down=down, **c)

    def add_close_callback(self, callback: Callable[[], object]) -> None:
        """Run ``callback`` when the master closes, first, while the line is still open.

        For whatever must still talk to the line before it goes (a drive stopping its
        motors). A bound method is held weakly: its object may be collected first. Runs
        last registered first; an exception is logged and the others still run.
        """
        if not callable(callback):
            raise ConfigurationError(f"close callback must be callable, got {callback!r}")
        ref: Callable[[], Callable[[], object] | None]
        if hasattr(callback, "__self__") and hasattr(callback, "__func__"):
            ref = weakref.WeakMethod(callback)
        else:
            ref = lambda: callback  # noqa: E731
        with self._lock:
            self._close_callbacks.append(ref)

    def remove_close_callback(self, callback: Callable[[], object]) -> None:
        """Forget a callback given to :meth:`add_close_callback` (no error if unknown)."""
        with self._lock:
            self._close_callbacks = [
                r for r in self._close_callbacks if (f := r()) is not None and f != callback
            ]

    def _before_close(self) -> None:
        """Run the close callbacks (the line still open), then stop taking requests."""
        with self._lock:
            callbacks = [f for r in reversed(self._close_callbacks) if (f := r()) is not None]
            self._close_callbacks = []
        for cb in callbacks:
            try:
                cb()
            except Exception as exc:
                _log.warning("close callback %r of the master on %r failed: %s", cb, self.port, exc)
        with self._lock:  # waits for a transaction in progress
            self._line_open = False

    def _resource_label(self) -> str:
        return f"ModbusRtuMaster on {self.__dict__.get('port')!r}"

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        port, baud = self.__dict__.get("port"), self.__dict__.get("baudrate")
        return f"<ModbusRtuMaster {port!r} {baud} Bd {state}>"

    @staticmethod
    def _check_device(device_id: int) -> int:
        return check_int(device_id, "device_id", min=1, max=247)

    @staticmethod
    def _check_span(address: int, count: int, limit: int, what: str) -> tuple[int, int]:
        a = check_int(address, "address", min=0, max=0xFFFF)
        n = check_int(count, f"count of {what}", min=1, max=limit)
        if a + n > 0x10000:
            raise ConfigurationError(
                f"address {a} + count {n} runs past the last address 65535"
            )
        return a, n

    def _link_error(self, device_id: int, exc: BaseException) -> DeviceError:
        self._counters["failures"] += 1
        return DeviceError(f"serial line {self.port!r} failed talking to device {device_id}: {exc}")

    def _wait_for_silence(self, device_id: int) -> None:
        """Wait until the line has been silent for the required time since the last frame
        (t3.5, MODBUS over serial line v1.02, 2.5.1.1; longer after a failed attempt).

        Bytes that arrive meanwhile are read, counted as discarded and restart the wait; the
        wait gives up (and the request goes out) after one reply timeout of arrivals.
        """
        link = self._client.socket
        c = self._counters
        give_up = Deadline(self.timeout)
        try:
            while True:
                wait = self._idle_since + self._silence - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                if link is None or not (waiting := link.in_waiting):
                    break
                got = len(link.read(waiting))
                c["bytes_received"] += got
                c["discarded"] += got
                self._idle_since = time.monotonic()
                _log.debug("device %d: discarded %d byte(s) before the request", device_id, got)
                if give_up.expired():
                    break
        except OSError as exc:  # pyserial's SerialException included
            raise self._link_error(device_id, exc) from exc
        self._silence = self.frame_gap

    def _skip_if_down(self, device_id: int) -> int:
        """The attempts this transaction may take; raise at once while the device backs off."""
        state = self._down.get(device_id)
        if state is None:
            return self.retries + 1
        left = state.until - time.monotonic()
        if left > 0:
            self._counters["skipped"] += 1
            raise MssrTimeoutError(
                f"device {device_id} on {self.port!r} is not answering ({state.failures} "
                f"timed-out transaction(s) in a row); skipped, next try in {left:.2f} s"
            )
        return 1  # a probe: one attempt

    def _mark_down(self, device_id: int) -> None:
        if not self.backoff:
            return
        state = self._down.get(device_id)
        if state is None:
            delay, failures = self.backoff, 1
        else:
            delay, failures = min(2.0 * state.delay, self.backoff_max), state.failures + 1
        self._down[device_id] = _Backoff(time.monotonic() + delay, delay, failures)

    def _transact(
        self, device_id: int, function_code: int, call: Callable[[], ModbusPDU]
    ) -> ModbusPDU:
        """Run one transaction with retries; classify and count every failure."""
        c = self._counters
        with self._lock:
            if not self._line_open:
                raise DeviceError(f"MODBUS master on {self.port!r} is closed")
            attempts = self._skip_if_down(device_id)
            c["transactions"] += 1
            bad_crc = short = silent = 0
            for attempt in range(attempts):
                if attempt:
                    c["retries"] += 1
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
                    c["crc_errors"] += 1
                    _log.debug("device %d: reply failed CRC check: %s", device_id, exc)
                    continue
                except ModbusIOException:
                    self._silence = self._error_silence
                    if self._framer.pending:  # bytes that never became a whole frame
                        short += 1
                        c["short_frames"] += 1
                    else:
                        silent += 1
                        c["timeouts"] += 1
                    continue
                except (ConnectionException, OSError) as exc:
                    raise self._link_error(device_id, exc) from exc
                except ModbusException as exc:
                    c["failures"] += 1
                    raise DeviceError(
                        f"MODBUS error talking to device {device_id} on {self.port!r}: {exc}"
                    ) from exc
                self._down.pop(device_id, None)  # it answered
                if isinstance(response, ExceptionResponse) or response.isError():
                    c["exceptions"] += 1
                    code = int(getattr(response, "exception_code", 0))
                    raise ModbusExceptionError(device_id, function_code, code)
                if response.function_code != function_code:
                    c["failures"] += 1
                    raise FrameError(
                        f"device {device_id} answered function 0x{response.function_code:02X} "
                        f"to a request of function 0x{function_code:02X}"
                    )
                return response
            c["failures"] += 1
            if bad_crc or short:
                self._down.pop(device_id, None)  # it answered, badly
                raise FrameError(
                    f"device {device_id}, function 0x{function_code:02X}: no valid reply in "
                    f"{attempts} attempt(s) ({bad_crc} failed the CRC check, {short} cut "
                    f"short, {silent} silent)"
                )
            self._mark_down(device_id)
            raise MssrTimeoutError(
                f"device {device_id} did not answer function 0x{function_code:02X} within "
                f"{self.timeout} s x {attempts} attempt(s) on {self.port!r}"
            )

    def _check_byte_count(self, device_id: int, function_code: int, count: int) -> None:
        """The reply's byte count (the PDU's second byte) must match the ``count`` of
        registers (2 bytes each) or coils (8 a byte) asked for; pymodbus's framer takes it
        on trust, so a reply with a wrong or odd byte count would otherwise return data."""
        registers = function_code in (0x03, 0x04)
        expected = 2 * count if registers else (count + 7) // 8
        pdu = self._framer.last_pdu
        got = pdu[1] if len(pdu) > 1 else 0
        if got != expected:
            self._counters["failures"] += 1
            what = f"{got / 2:g} registers" if registers else f"{got * 8} coils"
            raise FrameError(
                f"device {device_id} returned {what} (byte count {got}) to function "
                f"0x{function_code:02X}, asked for {count} (byte count {expected})"
            )
        self._counters["messages"] += 1

    # -- function codes ------------------------------------------------------------------
    def read_coils(self, device_id: int, address: int, count: int = 1) -> list[bool]:
        """Read ``count`` coils from ``address`` (function 0x01)."""
        dev = self._check_device(device_id)
        a, n = self._check_span(address, count, _MAX_READ_COILS, "coils")
        with self._lock:
            r = self._transact(
                dev, 0x01, lambda: self._client.read_coils(a, count=n, device_id=dev)
            )
            self._check_byte_count(dev, 0x01, n)
        return [bool(b) for b in r.bits[:n]]

    def read_holding_registers(self, device_id: int, address: int, count: int = 1) -> list[int]:
        """Read ``count`` holding registers from ``address`` (function 0x03)."""
        return self._read_registers(device_id, address, count, 0x03)

    def read_input_registers(self, device_id: int, address: int, count: int = 1) -> list[int]:
        """Read ``count`` input registers from ``address`` (function 0x04)."""
        return self._read_registers(device_id, address, count, 0x04)

    def _read_registers(self, device_id: int, address: int, count: int, fc: int) -> list[int]:
        dev = self._check_device(device_id)
        a, n = self._check_span(address, count, _MAX_READ_REGISTERS, "registers")
        method = (
            self._client.read_holding_registers if fc == 0x03 else self._client.read_input_registers
        )
        with self._lock:
            r = self._transact(dev, fc, lambda: method(a, count=n, device_id=dev))
            self._check_byte_count(dev, fc, n)
        return [int(v) for v in r.registers]

    def _write(self, dev: int, fc: int, call: Callable[[], ModbusPDU]) -> None:
        with self._lock:
            self._transact(dev, fc, call)
            self._counters["messages"] += 1

    def write_coil(self, device_id: int, address: int, value: bool) -> None:
        """Write one coil (function 0x05)."""
        dev = self._check_device(device_id)
        a = check_int(address, "address", min=0, max=0xFFFF)
        v = check_bool(value, "coil value (a bool)")
        self._write(dev, 0x05, lambda: self._client.write_coil(a, v, device_id=dev))

    def write_coils(self, device_id: int, address: int, values: Sequence[bool]) -> None:
        """Write consecutive coils from ``address`` (function 0x0F)."""
        dev = self._check_device(device_id)
        vals = [
            check_bool(v, f"coil value [{i}] (a bool)")
            for i, v in enumerate(_values(values, "coil values"))
        ]
        a, _ = self._check_span(address, len(vals), _MAX_WRITE_COILS, "coils")
        self._write(dev, 0x0F, lambda: self._client.write_coils(a, vals, device_id=dev))

    def write_register(self, device_id: int, address: int, value: int) -> None:
        """Write one holding register (function 0x06); ``value`` 0..65535."""
        dev = self._check_device(device_id)
        a = check_int(address, "address", min=0, max=0xFFFF)
        v = check_int(value, "register value", min=0, max=0xFFFF)
        self._write(dev, 0x06, lambda: self._client.write_register(a, v, device_id=dev))

    def write_registers(self, device_id: int, address: int, values: Sequence[int]) -> None:
        """Write consecutive holding registers from ``address`` (function 0x10)."""
        dev = self._check_device(device_id)
        vals = [
            check_int(v, f"register value [{i}]", min=0, max=0xFFFF)
            for i, v in enumerate(_values(values, "register values"))
        ]
        a, _ = self._check_span(address, len(vals), _MAX_WRITE_REGISTERS, "registers")
        self._write(dev, 0x10, lambda: self._client.write_registers(a, vals, device_id=dev))
