"""The SICK LMS 2xx driver: a :class:`~mssr.sensor.SensorBase` of :class:`~mssr.messages.LaserScan`.

The driver only moves bytes between a serial link (:func:`mssr.transport.open_serial`: a
device path or any pyserial URL) and the codec (:mod:`.frame`, :mod:`.requests`,
:mod:`.replies`, :mod:`.scan`). It connects at the power-on 9600 Bd (probing 19200, 38400
and 500000 Bd when nothing answers), switches to the requested rate and reopens the port at
it, sets the variant, units and measuring mode (the latter two through installation mode),
and then streams scans or requests them one by one. Timeouts after public drivers: 1 s per
message, 3 s for a mode switch, 15 s for a configuration write, 3 tries; each failure
raises :class:`~mssr.errors.MssrTimeoutError` or :class:`~mssr.errors.DeviceError` naming
the request sent (as hex).

A scanner that falls silent (a power cycle puts it back at 9600 Bd, on request, with its
stored variant) is re-initialised on its own: a read that finds no telegram for
``reconnect_after`` seconds probes the rates again and restores the rate, variant,
configuration and streaming of this session (``stats.reconnects`` counts it).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Final, TypeVar

import serial

from mssr._validate import (
    check_bool,
    check_choice,
    check_finite_tuple,
    check_int,
    check_positive,
    check_serial_kwargs,
    check_timeout,
)
from mssr.drivers.sick_lms import requests as rq
from mssr.drivers.sick_lms.frame import ReplyCode, Telegram, TelegramDecoder, TelegramStats
from mssr.drivers.sick_lms.replies import (
    ConfigReply,
    LmsConfig,
    ModeReply,
    StatusReply,
    TypeReply,
    VariantReply,
    expect_reply,
    parse_reply,
)
from mssr.drivers.sick_lms.scan import (
    MEASURING_MODES,
    MeasuredValues,
    Unit,
    to_laser_scan,
)
from mssr.drivers.sick_lms.scan import measuring_mode as find_measuring_mode
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrError, MssrTimeoutError
from mssr.messages import Header, LaserScan
from mssr.sensor import SensorBase, SensorStats
from mssr.timing import Deadline
from mssr.transport import open_serial, read_available

__all__ = ["POWER_ON_BAUDRATE", "Lms2xx", "LmsStats"]

#: The rate an LMS 2xx talks at after power-on, bit/s.
POWER_ON_BAUDRATE = 9600
_PROBE_ORDER = (9600, 19200, 38400, 500000)

_ReplyT = TypeVar("_ReplyT")


class _NakError(DeviceError):
    """The scanner answered NAK to every try."""


@dataclass(frozen=True, slots=True)
class LmsStats(SensorStats):
    """Counters of an :class:`Lms2xx` (a snapshot).

    Attributes:
        messages: scans delivered (by ``read`` or ``latest``).
        errors: telegrams rejected (CRC failures, malformed scans) plus reads that failed
            with an error other than a timeout.
        timeouts: reads that timed out.
        bytes_in: bytes received from the line.
        bytes_skipped: garbage bytes (not ACK/NAK, outside valid telegrams).
        crc_failures: plausible telegrams with a bad CRC.
        acks: ACK bytes received.
        naks: NAK bytes received.
        malformed: 0xB0 telegrams with a good CRC that did not decode (count, unit).
        reconnects: re-initialisations after the scanner fell silent (e.g. a power cycle).
    """

    bytes_in: int = 0
    bytes_skipped: int = 0
    crc_failures: int = 0
    acks: int = 0
    naks: int = 0
    malformed: int = 0
    reconnects: int = 0


#: The stream decoder's counters an :class:`LmsStats` carries as they are: the fields it
#: shares with :class:`~.frame.TelegramStats` beyond the :class:`~mssr.sensor.SensorStats`
#: ones (``messages`` and ``errors`` there count scans and the driver's own errors too).
_DECODER_COUNTERS: Final = tuple(
    f.name for f in fields(LmsStats)
    if f.name in TelegramStats.__dataclass_fields__
    and f.name not in SensorStats.__dataclass_fields__
)


class Lms2xx(SensorBase[LaserScan]):
    """A SICK LMS 2xx (LMS 200/211/221/291) on RS-232 or RS-422.

    Args:
        port: device path (``/dev/ttyUSB0``) or pyserial URL.
        baudrate: the session rate to switch to (9600, 19200, 38400 or 500000 bit/s;
            500000 needs an RS-422 adapter).
        timeout: seconds a :meth:`read` waits by default, and for the reply to an ordinary
            request (1 s).
        frame_id: frame of the scans.
        serial_kwargs: further settings for :func:`mssr.transport.open_serial` (not
            ``baudrate`` or ``timeout``: they are arguments here).
        variant: ``(scan angle deg, resolution deg)`` to set, e.g. ``(180, 0.5)``; None
            keeps the scanner's. 0.25 deg needs 100 deg.
        units: ``"cm"`` or ``"mm"`` to set (through installation mode); None keeps them.
        measuring_mode: measuring mode byte to set (see :data:`~.scan.MEASURING_MODES`);
            None keeps it.
        stream: start continuous output (mode 0x24) after connecting; else each
            :meth:`read` requests one scan.
        password: installation-mode password (8 ASCII characters).
        address: scanner address (0..127, 0 by default).
        probe_rates: rates tried, in order, when the scanner does not answer at 9600 Bd.
        mode_timeout: seconds for a mode or baud-rate switch (3 s).
        config_timeout: seconds for a configuration write (15 s).
        tries: attempts per request (3).
        probe_timeout: seconds per rate while probing (default ``timeout``).
        baud_settle: seconds to wait after a baud-rate switch before reopening (~0.25 s).
        reconnect_after: seconds without any telegram after which a timed-out read
            re-initialises the scanner (probe, restore rate, variant, configuration and
            streaming); None never does.

    Raises:
        ConfigurationError: a bad argument (named).
        MssrTimeoutError: no scanner answered at any rate, or a step timed out.
        DeviceError: the port cannot be opened, or the scanner refused a step or sent an
            impossible reply.
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 38400,
        timeout: float = 1.0,
        frame_id: str = "laser",
        serial_kwargs: Mapping[str, Any] | None = None,
        variant: tuple[int, float] | None = None,
        units: str | Unit | None = None,
        measuring_mode: int | None = None,
        stream: bool = True,
        password: str = rq.DEFAULT_PASSWORD,
        address: int = 0,
        probe_rates: Sequence[int] = _PROBE_ORDER,
        mode_timeout: float = 3.0,
        config_timeout: float = 15.0,
        tries: int = 3,
        probe_timeout: float | None = None,
        baud_settle: float = 0.25,
        reconnect_after: float | None = 1.0,
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=check_positive(timeout, "timeout"))
        self.session_baudrate = check_choice(baudrate, "baudrate", tuple(rq.BAUD_CODES))
        if isinstance(probe_rates, (str, bytes)) or not isinstance(probe_rates, Sequence) or (
            not probe_rates
        ):
            raise ConfigurationError(
                f"probe_rates must be a non-empty sequence of LMS rates "
                f"{tuple(rq.BAUD_CODES)}, got {probe_rates!r}"
            )
        rates = [
            check_choice(r, f"probe_rates[{i}]", tuple(rq.BAUD_CODES))
            for i, r in enumerate(probe_rates)
        ]
        if variant is not None:
            rq.check_variant(
                *check_finite_tuple(variant, "variant", 2, form="(scan angle deg, resolution deg)")
            )
        unit = None if units is None else Unit.parse(units)
        if measuring_mode is not None:
            find_measuring_mode(measuring_mode)
        self.tries = check_int(tries, "tries", min=1)
        rq.mode_request(rq.Mode.INSTALLATION, password)  # validates the password
        self.port = port
        self.address = check_int(address, "address", min=0, max=0x7F)
        self.password = password
        self.mode_timeout = check_positive(mode_timeout, "mode_timeout")
        self.config_timeout = check_positive(config_timeout, "config_timeout")
        self.probe_timeout = check_positive(
            self.default_timeout if probe_timeout is None else probe_timeout, "probe_timeout"
        )
        self.baud_settle = check_timeout(baud_settle, "baud_settle") or 0.0
        self.reconnect_after = (
            None if reconnect_after is None
            else check_positive(reconnect_after, "reconnect_after")
        )
        stream = check_bool(stream, "stream")
        self._serial_kwargs = check_serial_kwargs(serial_kwargs)
        self._rates = [POWER_ON_BAUDRATE] + [r for r in rates if r != POWER_ON_BAUDRATE]
        self._lock = threading.RLock()
        self._decoder = TelegramDecoder(address=self.address)
        self._scans: deque[tuple[int, Telegram]] = deque(maxlen=64)
        self._ser: serial.Serial | None = None
        self._baudrate = 0
        self._streaming = False
        self._measuring_mode = 0
        self._units: Unit = Unit.CM
        self._variant: tuple[int, float] | None = None
        self._last_rx = time.monotonic()
        self._malformed = 0
        self._reconnects = 0
        # What this session asked for, restored after a power cycle.
        self._want_variant = variant
        self._want_units = unit
        self._want_mode = measuring_mode
        self._want_stream = stream
        self._on_close(self._shutdown)
        self._initialise(self._rates)

    def _initialise(self, rates: list[int]) -> None:
        """Find the scanner and bring it to this session's settings."""
        with self._lock:
            self._connect(rates)
            if self.session_baudrate != self._baudrate:
                self.set_baudrate(self.session_baudrate)
            self._learn_config(self.read_config())
            with contextlib.suppress(MssrError):
                st = self.status()
                if st.angle_deg in (100, 180) and st.resolution_cdeg in (25, 50, 100):
                    self._variant = (st.angle_deg, st.resolution_cdeg / 100.0)
            if self._want_variant is not None:
                self.set_variant(*self._want_variant)
            if self._want_units is not None or self._want_mode is not None:
                self.configure(units=self._want_units, measuring_mode=self._want_mode)
            if self._want_stream:
                self.start_streaming()

    # -- properties ------------------------------------------------------------------
    @property
    def baudrate(self) -> int:
        """The current line rate, bit/s."""
        return self._baudrate

    @property
    def streaming(self) -> bool:
        """True while continuous output (mode 0x24) is on."""
        return self._streaming

    @property
    def units(self) -> Unit:
        """Distance unit of the scanner's values."""
        return self._units

    @property
    def measuring_mode(self) -> int:
        """The scanner's measuring mode byte."""
        return self._measuring_mode

    @property
    def variant(self) -> tuple[int, float] | None:
        """(scan angle deg, resolution deg), when known."""
        return self._variant

    @property
    def stats(self) -> LmsStats:
        """A snapshot of the driver's and its stream decoder's counters."""
        d = self._decoder.stats
        return LmsStats(
            messages=self._messages,
            errors=self._errors + d.errors + self._malformed,
            timeouts=self._timeouts,
            malformed=self._malformed,
            reconnects=self._reconnects,
            **{name: getattr(d, name) for name in _DECODER_COUNTERS},
        )

    # -- link ------------------------------------------------------------------------
    def _open(self, baudrate: int) -> None:
        if self._ser is not None:
            self._close_port()
        self._ser = open_serial(
            self.port, baudrate=baudrate, timeout=0.05, **self._serial_kwargs
        )
        self._baudrate = baudrate
        self._decoder.reset()

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def _shutdown(self) -> None:
        if self._ser is not None and self._streaming:
            with contextlib.suppress(Exception):
                self._ser.write(rq.mode_request(rq.Mode.ON_REQUEST, address=self.address))
                self._ser.flush()
        self._streaming = False
        self._close_port()

    def _port(self) -> serial.Serial:
        if self._ser is None:
            raise DeviceError(f"LMS on {self.port!r}: port is not open")
        return self._ser

    def _write(self, data: bytes) -> None:
        try:
            self._port().write(data)
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(
                f"LMS on {self.port!r}: cannot send {data.hex(' ')}: {exc}"
            ) from exc

    def _feed(self, chunk: bytes, deadline: Deadline | None) -> list[Telegram]:
        started = time.monotonic()
        telegrams = self._decoder.feed(chunk)
        if deadline is not None:
            deadline.excuse(time.monotonic() - started)
        if telegrams:
            self._last_rx = time.monotonic()
        return telegrams

    def _chunk(self, wait: bool) -> bytes:
        """The bytes the port holds; with ``wait``, at least one unless a port timeout
        (50 ms) passes first."""
        return read_available(self._port(), wait=wait, what=f"LMS on {self.port!r}")

    def _receive(self, deadline: Deadline) -> list[Telegram]:
        """Read what arrives within one port timeout (50 ms), or only what is buffered once
        ``deadline`` has expired, and decode it; a decode that stalled is given back to
        ``deadline`` (the first bytes in a process may compile the decoder's kernels while
        the reply waits in the port's buffer)."""
        wait = not deadline.expired()
        chunk = self._chunk(wait)
        if chunk:
            return self._feed(chunk, deadline)
        # The line was quiet for a port timeout: a telegram held back for more bytes
        # (see TelegramDecoder.settle) is not going to get them.
        return self._decoder.settle() if wait and self._decoder.pending else []

    def _keep_scan(self, tg: Telegram) -> None:
        self._scans.append((time.monotonic_ns(), tg))

    def _transact(
        self, request: bytes, expect: int, timeout: float, tries: int | None = None
    ) -> Telegram:
        """Send ``request`` until a reply ``expect`` arrives; NAK bytes cause a resend.

        Raises:
            DeviceError: the scanner answered 0x92 (not acknowledged) or only NAKs.
            MssrTimeoutError: no reply in ``tries`` x ``timeout`` seconds.
        """
        n = self.tries if tries is None else tries
        what = f"{rq.describe(request)} [{request.hex(' ')}]"
        naks = 0
        with self._lock:
            for _ in range(n):
                with contextlib.suppress(serial.SerialException, OSError):
                    if not self._streaming:
                        self._port().reset_input_buffer()
                naks_before = self._decoder.stats.naks
                self._write(request)
                deadline = Deadline(timeout)
                got_nak = False
                while not deadline.expired() and not got_nak:
                    for tg in self._receive(deadline):
                        if not tg.is_reply:
                            continue
                        if tg.command == expect:
                            return tg
                        if tg.command == ReplyCode.NOT_ACKNOWLEDGED:
                            raise DeviceError(
                                f"LMS on {self.port!r} did not acknowledge {what} "
                                f"(0x92 reply {tg.data.hex(' ')})"
                            )
                        if tg.command == ReplyCode.VALUES:
                            self._keep_scan(tg)
                    if self._decoder.stats.naks > naks_before:
                        got_nak = True
                        naks += 1
            if naks == n:
                raise _NakError(
                    f"LMS on {self.port!r} answered NAK to {what} {n} times"
                )
            raise MssrTimeoutError(
                f"no 0x{expect:02X} reply from LMS on {self.port!r} to {what} within "
                f"{timeout:g} s, {n} tries, at {self._baudrate} Bd"
            )

    def _ask(
        self, request: bytes, reply_code: int, kind: type[_ReplyT], timeout: float,
        tries: int | None = None,
    ) -> _ReplyT:
        """Send ``request`` (see :meth:`_transact`) and return its ``reply_code`` reply,
        which must parse as a ``kind`` (FrameError otherwise)."""
        tg = self._transact(request, reply_code, timeout, tries)
        return expect_reply(parse_reply(tg), kind)

    @contextlib.contextmanager
    def _stream_paused(self) -> Iterator[None]:
        """Hold the lock with continuous output off for the block, and turn it back on
        after the block if it was on (not after a failing block: that leaves it off)."""
        with self._lock:
            was_streaming = self._streaming
            if was_streaming:
                self.stop_streaming()
            yield
            if was_streaming:
                self.start_streaming()

    def _mode(self, mode: int, timeout: float | None = None, password: str | None = None,
              tries: int | None = None) -> None:
        req = rq.mode_request(mode, password, self.address)
        reply = self._ask(req, ReplyCode.MODE, ModeReply, timeout or self.mode_timeout, tries)
        if not reply.accepted:
            hint = " (wrong password?)" if mode == rq.Mode.INSTALLATION else ""
            raise DeviceError(
                f"LMS on {self.port!r} refused {rq.describe(req)}{hint}: result "
                f"0x{reply.code:02X}"
            )

    def _connect(self, rates: list[int]) -> None:
        errors: list[str] = []
        last: MssrTimeoutError | None = None
        for rate in rates:
            self._open(rate)
            try:
                self._mode(rq.Mode.ON_REQUEST, timeout=self.probe_timeout, tries=1)
            except MssrTimeoutError as exc:
                errors.append(f"{rate} Bd")
                last = exc
                continue
            self._streaming = False
            return
        raise MssrTimeoutError(
            f"no LMS 2xx answered on {self.port!r} at {', '.join(errors)} "
            f"(sent 0x20 0x25 {rq.mode_request(rq.Mode.ON_REQUEST).hex(' ')}); "
            "check power, wiring and the RS-232/RS-422 setting"
        ) from last

    def _learn_config(self, cfg: LmsConfig) -> None:
        """Take the units and measuring mode of ``cfg``; refuse impossible values."""
        if cfg.units not in (0, 1) or cfg.measuring_mode not in MEASURING_MODES:
            raise DeviceError(
                f"LMS on {self.port!r} sent an impossible configuration (units byte "
                f"0x{cfg.units:02X}, measuring mode 0x{cfg.measuring_mode:02X}): "
                f"{cfg.raw.hex(' ')}"
            )
        self._measuring_mode = cfg.measuring_mode
        self._units = Unit(cfg.units)

    def _recover(self) -> bool:
        """Re-initialise a scanner that fell silent; True when it answers again.

        Probes the current rate first, then the power-on rate and the others, and restores
        this session's rate, variant, configuration and streaming.
        """
        with self._lock:
            before, was_streaming = self._baudrate, self._streaming
            first = [before] if before else []
            rates = first + [r for r in self._rates if r not in first]
            self._streaming = False
            self._scans.clear()
            try:
                self._initialise(rates)
            except (MssrTimeoutError, DeviceError):
                # Back to the line as it was; the next try after another silence.
                self._last_rx = time.monotonic()
                self._streaming = was_streaming
                if before and self._baudrate != before:
                    self._open(before)
                return False
            self._reconnects += 1
            return True

    def _silent(self) -> bool:
        return (
            self.reconnect_after is not None
            and time.monotonic() - self._last_rx > self.reconnect_after
        )

    # -- commands --------------------------------------------------------------------
    def set_baudrate(self, baudrate: int) -> None:
        """Switch the scanner to ``baudrate`` and reopen the port at it.

        Raises:
            ConfigurationError: not an LMS rate.
            DeviceError: the scanner refused; MssrTimeoutError: no answer at the new rate.
        """
        req = rq.baud_request(baudrate, self.address)
        with self._stream_paused():
            reply = self._ask(req, ReplyCode.MODE, ModeReply, self.mode_timeout)
            if not reply.accepted:
                raise DeviceError(
                    f"LMS on {self.port!r} refused {rq.describe(req)} [{req.hex(' ')}]: "
                    f"result 0x{reply.code:02X}"
                )
            with contextlib.suppress(serial.SerialException, OSError):
                self._port().flush()
            self._close_port()
            if self.baud_settle:
                time.sleep(self.baud_settle)  # the scanner needs ~250 ms to switch
            self._open(baudrate)
            self._mode(rq.Mode.ON_REQUEST)  # proves the link at the new rate
            self.session_baudrate = baudrate

    def set_variant(self, angle_deg: int, resolution_deg: float) -> None:
        """Set the scan angle (100 or 180 deg) and resolution (1, 0.5 or 0.25 deg).

        Raises:
            ConfigurationError: an impossible variant (0.25 deg at 180 deg is refused here).
            DeviceError: the scanner refused, or echoed an impossible variant.
        """
        req = rq.variant_request(angle_deg, resolution_deg, self.address)
        with self._stream_paused():
            tg = self._transact(req, ReplyCode.VARIANT, self.mode_timeout)
            reply = expect_reply(parse_reply(tg), VariantReply)
            if not reply.accepted:
                raise DeviceError(
                    f"LMS on {self.port!r} refused variant {angle_deg} deg / "
                    f"{resolution_deg} deg [{req.hex(' ')}]"
                )
            if not reply.possible:
                raise DeviceError(
                    f"LMS on {self.port!r} answered variant {angle_deg} deg / "
                    f"{resolution_deg} deg with an impossible variant reply (angle "
                    f"{reply.angle_deg} deg, resolution {reply.resolution_cdeg} x 0.01 deg): "
                    f"{tg.raw.hex(' ')}"
                )
            self._variant = (reply.angle_deg, reply.resolution_deg)
            self._want_variant = self._variant

    def read_config(self) -> LmsConfig:
        """Read the configuration block (0x74 -> 0xF4)."""
        reply = self._ask(rq.read_config_request(self.address), ReplyCode.CONFIG, ConfigReply,
                          self.default_timeout)
        if reply.config is None:
            raise FrameError(f"LMS on {self.port!r} sent a configuration reply without a block")
        return reply.config

    def configure(
        self, *, units: str | Unit | None = None, measuring_mode: int | None = None
    ) -> LmsConfig:
        """Set units and/or measuring mode: read the block, enter installation mode, write
        the changed block (15 s timeout), return to on-request mode.

        Returns the configuration now in force.

        Raises:
            ConfigurationError: bad units or mode; DeviceError: refused (or wrong password).
        """
        with self._stream_paused():
            current = self.read_config()
            new = current.replace(units=units, measuring_mode=measuring_mode)
            if new != current:
                self._mode(rq.Mode.INSTALLATION, password=self.password)
                req = rq.configure_request(new, self.address)
                try:
                    reply = self._ask(req, ReplyCode.CONFIGURED, ConfigReply,
                                      self.config_timeout)
                    # Some firmware answers 0x00 on success (UNCONFIRMED): check.
                    if not reply.accepted and self.read_config().raw[:7] != new.raw[:7]:
                        raise DeviceError(
                            f"LMS on {self.port!r} refused the configuration "
                            f"[{req.hex(' ')}]: result 0x{reply.code:02X}"
                        )
                finally:
                    self._mode(rq.Mode.ON_REQUEST)
                current = new
            self._learn_config(current)
            if units is not None:
                self._want_units = Unit.parse(units)
            if measuring_mode is not None:
                self._want_mode = measuring_mode
            return current

    def start_streaming(self) -> None:
        """Start continuous output of all values (mode 0x24)."""
        with self._lock:
            self._mode(rq.Mode.STREAM)
            self._streaming = True
            self._want_stream = True

    def stop_streaming(self) -> None:
        """Stop continuous output (mode 0x25, values on request only)."""
        with self._lock:
            self._mode(rq.Mode.ON_REQUEST)
            self._streaming = False
            self._want_stream = False
            self._scans.clear()

    def status(self) -> StatusReply:
        """Read the status block (0x31 -> 0xB1)."""
        return self._ask(rq.status_request(self.address), ReplyCode.STATUS, StatusReply,
                         self.default_timeout)

    def device_type(self) -> str:
        """Read the type string (0x3A -> 0xBA), e.g. ``"LMS221;30206;V02.10 "``."""
        return self._ask(rq.type_request(self.address), ReplyCode.TYPE, TypeReply,
                         self.default_timeout).type_string

    def request_scan(self, timeout: float | None = None) -> LaserScan:
        """Request one scan (0x30 0x01) and return it; only outside continuous output.

        Raises:
            ConfigurationError: continuous output is on (use :meth:`read`).
        """
        if self._streaming:
            raise ConfigurationError("request_scan needs on-request mode; streaming is on")
        t = self.default_timeout * self.tries if timeout is None else check_positive(
            timeout, "timeout")
        return self._request(t)

    # -- reading ---------------------------------------------------------------------
    def _to_scan(self, stamp_ns: int, tg: Telegram) -> LaserScan | None:
        try:
            values = expect_reply(parse_reply(tg, self._measuring_mode), MeasuredValues)
            return to_laser_scan(
                values,
                header=Header(stamp_ns, self.frame_id),
                angle_deg=None if self._variant is None else self._variant[0],
                resolution_deg=None if self._variant is None else self._variant[1],
            )
        except FrameError:
            self._malformed += 1
            return None

    def _request(self, timeout: float, *, may_recover: bool = True) -> LaserScan:
        """Request scans until one decodes or ``timeout`` s pass (NAKs: up to ``tries``);
        a scanner silent for ``reconnect_after`` s is re-initialised once per call."""
        req = rq.scan_request(self.address)
        deadline = Deadline(timeout)
        naks = 0
        with self._lock:
            while True:
                left = deadline.remaining()
                if left <= 0:
                    if may_recover and self._silent() and self._recover():
                        return self._request(timeout, may_recover=False)
                    break
                try:
                    tg = self._transact(req, ReplyCode.VALUES, min(self.default_timeout, left),
                                        tries=1)
                except _NakError:
                    naks += 1
                    if naks >= self.tries:
                        raise
                    continue
                except MssrTimeoutError:
                    continue
                scan = self._to_scan(time.monotonic_ns(), tg)
                if scan is not None:
                    return scan
        raise MssrTimeoutError(
            f"no valid scan from LMS on {self.port!r} within {timeout:g} s (sent "
            f"{rq.describe(req)} [{req.hex(' ')}] at {self._baudrate} Bd)"
        )

    def _next_kept(self) -> LaserScan | None:
        while self._scans:
            stamp, tg = self._scans.popleft()
            scan = self._to_scan(stamp, tg)
            if scan is not None:
                return scan
        return None

    def _keep_scans(self, telegrams: list[Telegram]) -> None:
        for tg in telegrams:
            if tg.is_reply and tg.command == ReplyCode.VALUES:
                self._keep_scan(tg)

    def _read(self, timeout: float) -> LaserScan:
        if not self._streaming:
            return self._request(timeout)
        deadline = Deadline(timeout)
        with self._lock:
            last = False
            while True:
                scan = self._next_kept()
                if scan is not None:
                    return scan
                if last:
                    break
                # once the deadline has passed, what is buffered is still taken (read(0))
                last = deadline.expired()
                self._keep_scans(self._receive(deadline))
            if self._silent() and self._recover():
                deadline = Deadline(timeout)
                while not deadline.expired():
                    self._keep_scans(self._receive(deadline))
                    scan = self._next_kept()
                    if scan is not None:
                        return scan
        raise MssrTimeoutError(
            f"no scan from LMS on {self.port!r} within {timeout} s while streaming at "
            f"{self._baudrate} Bd"
        )

    def _drain(self) -> None:
        """Decode the bytes already buffered (no waiting) and deliver the scans in them."""
        if self._ser is None or not self._streaming or not self._lock.acquire(blocking=False):
            return
        try:
            chunk = self._chunk(wait=False)
            if chunk:
                self._keep_scans(self._feed(chunk, None))
            while (scan := self._next_kept()) is not None:
                self._deliver(scan)
        finally:
            self._lock.release()
