"""The SICK LMS 2xx driver: a :class:`~mssr.sensor.Sensor` of :class:`~mssr.messages.LaserScan`.

The driver only moves bytes between a serial link (:func:`mssr.transport.open_serial`: a
device path or any pyserial URL) and the codec (:mod:`.codec`). It connects at the
power-on 9600 Bd (probing 19200, 38400 and 500000 Bd when nothing answers), switches to
the requested rate and reopens the port at it, sets the variant, units and measuring mode
(the latter two through installation mode), and then streams scans or requests them one by
one. Timeouts after public drivers: 1 s per message, 3 s for a mode switch, 15 s for a
configuration write, 3 tries; each failure raises :class:`~mssr.errors.MssrTimeoutError`
or :class:`~mssr.errors.DeviceError` naming the request sent (as hex).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

import serial

from mssr.drivers.sick_lms import codec
from mssr.drivers.sick_lms.codec import (
    BAUD_CODES,
    DEFAULT_PASSWORD,
    ConfigReply,
    LmsConfig,
    MeasuredValues,
    Mode,
    ModeReply,
    ReplyCode,
    StatusReply,
    Telegram,
    TelegramDecoder,
    TypeReply,
    Unit,
    VariantReply,
)
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrError, MssrTimeoutError
from mssr.messages import Header, LaserScan
from mssr.sensor import Deadline, SensorBase, check_timeout
from mssr.transport import open_serial

__all__ = ["POWER_ON_BAUDRATE", "Lms2xx"]

#: The rate an LMS 2xx talks at after power-on, bit/s.
POWER_ON_BAUDRATE = 9600
_PROBE_ORDER = (9600, 19200, 38400, 500000)


class _NakError(DeviceError):
    """The scanner answered NAK to every try."""


def _positive(value: float, name: str) -> float:
    t = check_timeout(value, name)
    if t is None or t <= 0.0:
        raise ConfigurationError(f"{name} must be > 0 s, got {value!r}")
    return t


class Lms2xx(SensorBase[LaserScan]):
    """A SICK LMS 2xx (LMS 200/211/221/291) on RS-232 or RS-422.

    Args:
        port: device path (``/dev/ttyUSB0``) or pyserial URL.
        baudrate: the session rate to switch to (9600, 19200, 38400 or 500000 bit/s;
            500000 needs an RS-422 adapter).
        variant: ``(scan angle deg, resolution deg)`` to set, e.g. ``(180, 0.5)``; None
            keeps the scanner's. 0.25 deg needs 100 deg.
        units: ``"cm"`` or ``"mm"`` to set (through installation mode); None keeps them.
        measuring_mode: measuring mode byte to set (see :data:`codec.MEASURING_MODES`);
            None keeps it.
        stream: start continuous output (mode 0x24) after connecting; else each
            :meth:`read` requests one scan.
        password: installation-mode password (8 ASCII characters).
        address: scanner address (0 by default).
        probe_rates: rates tried, in order, when the scanner does not answer at 9600 Bd.
        frame_id: frame of the scans.
        message_timeout: seconds to wait for a reply to an ordinary request (1 s).
        mode_timeout: seconds for a mode or baud-rate switch (3 s).
        config_timeout: seconds for a configuration write (15 s).
        tries: attempts per request (3).
        probe_timeout: seconds per rate while probing.
        baud_settle: seconds to wait after a baud-rate switch before reopening (~0.25 s).
        serial_kwargs: further settings for :func:`mssr.transport.open_serial`.

    Raises:
        ConfigurationError: a bad argument (named).
        MssrTimeoutError: no scanner answered at any rate, or a step timed out.
        DeviceError: the port cannot be opened, or the scanner refused a step.
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 38400,
        variant: tuple[int, float] | None = None,
        units: str | Unit | None = None,
        measuring_mode: int | None = None,
        stream: bool = True,
        password: str = DEFAULT_PASSWORD,
        address: int = 0,
        probe_rates: Sequence[int] = _PROBE_ORDER,
        frame_id: str = "laser",
        message_timeout: float = 1.0,
        mode_timeout: float = 3.0,
        config_timeout: float = 15.0,
        tries: int = 3,
        probe_timeout: float | None = None,
        baud_settle: float = 0.25,
        serial_kwargs: dict[str, Any] | None = None,
    ) -> None:
        # A bad message_timeout is reported below under its own name.
        ok = isinstance(message_timeout, (int, float)) and 0 < message_timeout < math.inf
        super().__init__(frame_id=frame_id, default_timeout=message_timeout if ok else 1.0)
        if baudrate not in BAUD_CODES:
            raise ConfigurationError(
                f"baudrate {baudrate!r} is not an LMS 2xx rate; expected one of "
                f"{sorted(BAUD_CODES)}"
            )
        rates = list(probe_rates)
        for r in rates:
            if r not in BAUD_CODES:
                raise ConfigurationError(f"probe rate {r!r} is not an LMS 2xx rate")
        if variant is not None:
            codec.check_variant(*variant)
        unit = None if units is None else Unit.parse(units)
        if measuring_mode is not None:
            codec.measuring_mode(measuring_mode)
        if not isinstance(tries, int) or isinstance(tries, bool) or tries < 1:
            raise ConfigurationError(f"tries must be an int >= 1, got {tries!r}")
        codec.mode_request(Mode.INSTALLATION, password)  # validates the password
        self.port = port
        self.address = codec._check_byte(address, "address")
        self.password = password
        self.message_timeout = _positive(message_timeout, "message_timeout")
        self.mode_timeout = _positive(mode_timeout, "mode_timeout")
        self.config_timeout = _positive(config_timeout, "config_timeout")
        self.probe_timeout = _positive(
            self.message_timeout if probe_timeout is None else probe_timeout, "probe_timeout"
        )
        settle = check_timeout(baud_settle, "baud_settle")
        self.baud_settle = 0.0 if settle is None else settle
        self.tries = tries
        self._serial_kwargs = dict(serial_kwargs or {})
        self._lock = threading.RLock()
        self._decoder = TelegramDecoder()
        self._scans: deque[tuple[int, Telegram]] = deque(maxlen=64)
        self._ser: serial.Serial | None = None
        self._baudrate = 0
        self._streaming = False
        self._measuring_mode = 0
        self._units: Unit = Unit.CM
        self._variant: tuple[int, float] | None = None
        #: 0xB0 telegrams with a good CRC that did not decode (count, unit) and were skipped.
        self.malformed = 0
        self._on_close(self._shutdown)

        self._connect([POWER_ON_BAUDRATE] + [r for r in rates if r != POWER_ON_BAUDRATE])
        if baudrate != self._baudrate:
            self.set_baudrate(baudrate)
        cfg = self.read_config()
        self._measuring_mode = cfg.measuring_mode
        self._units = Unit(cfg.units) if cfg.units in (0, 1) else Unit.CM
        with contextlib.suppress(MssrError):
            st = self.status()
            if st.angle_deg in (100, 180) and st.resolution_cdeg in (25, 50, 100):
                self._variant = (st.angle_deg, st.resolution_cdeg / 100.0)
        if variant is not None:
            self.set_variant(*variant)
        if unit is not None or measuring_mode is not None:
            self.configure(units=unit, measuring_mode=measuring_mode)
        if stream:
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
    def stats(self) -> dict[str, int]:
        """The stream decoder's counters plus ``malformed``."""
        return {**self._decoder.stats(), "malformed": self.malformed}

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
                self._ser.write(codec.mode_request(Mode.ON_REQUEST, address=self.address))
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

    def _receive(self, deadline: Deadline) -> list[Telegram]:
        """Read what arrives within one port timeout (50 ms) and decode it; a decode that
        stalled is given back to ``deadline`` (the first bytes in a process may compile the
        decoder's kernels while the reply waits in the port's buffer)."""
        ser = self._port()
        if deadline.expired():
            return []
        try:
            waiting = ser.in_waiting
            chunk = ser.read(max(1, waiting))
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"LMS on {self.port!r}: read failed: {exc}") from exc
        if not chunk:
            return []
        started = time.monotonic()
        telegrams = self._decoder.feed(chunk)
        deadline.excuse(time.monotonic() - started)
        return telegrams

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
        what = f"{codec.describe(request)} [{request.hex(' ')}]"
        naks = 0
        with self._lock:
            for _ in range(n):
                with contextlib.suppress(serial.SerialException, OSError):
                    if not self._streaming:
                        self._port().reset_input_buffer()
                naks_before = self._decoder.naks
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
                    if self._decoder.naks > naks_before:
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

    def _mode(self, mode: int, timeout: float | None = None, password: str | None = None,
              tries: int | None = None) -> None:
        req = codec.mode_request(mode, password, self.address)
        tg = self._transact(req, ReplyCode.MODE, timeout or self.mode_timeout, tries)
        reply = codec.parse_reply(tg)
        reply = codec.expect_reply(reply, ModeReply)
        if not reply.accepted:
            hint = " (wrong password?)" if mode == Mode.INSTALLATION else ""
            raise DeviceError(
                f"LMS on {self.port!r} refused {codec.describe(req)}{hint}: result "
                f"0x{reply.code:02X}"
            )

    def _connect(self, rates: list[int]) -> None:
        errors: list[str] = []
        last: MssrTimeoutError | None = None
        for rate in rates:
            self._open(rate)
            try:
                self._mode(Mode.ON_REQUEST, timeout=self.probe_timeout, tries=1)
            except MssrTimeoutError as exc:
                errors.append(f"{rate} Bd")
                last = exc
                continue
            self._streaming = False
            return
        raise MssrTimeoutError(
            f"no LMS 2xx answered on {self.port!r} at {', '.join(errors)} "
            f"(sent 0x20 0x25 {codec.mode_request(Mode.ON_REQUEST).hex(' ')}); "
            "check power, wiring and the RS-232/RS-422 setting"
        ) from last

    # -- commands --------------------------------------------------------------------
    def set_baudrate(self, baudrate: int) -> None:
        """Switch the scanner to ``baudrate`` and reopen the port at it.

        Raises:
            ConfigurationError: not an LMS rate.
            DeviceError: the scanner refused; MssrTimeoutError: no answer at the new rate.
        """
        req = codec.baud_request(baudrate, self.address)
        with self._lock:
            was_streaming = self._streaming
            if was_streaming:
                self.stop_streaming()
            tg = self._transact(req, ReplyCode.MODE, self.mode_timeout)
            reply = codec.parse_reply(tg)
            reply = codec.expect_reply(reply, ModeReply)
            if not reply.accepted:
                raise DeviceError(
                    f"LMS on {self.port!r} refused {codec.describe(req)} [{req.hex(' ')}]: "
                    f"result 0x{reply.code:02X}"
                )
            with contextlib.suppress(serial.SerialException, OSError):
                self._port().flush()
            self._close_port()
            if self.baud_settle:
                time.sleep(self.baud_settle)  # the scanner needs ~250 ms to switch
            self._open(baudrate)
            self._mode(Mode.ON_REQUEST)  # proves the link at the new rate
            if was_streaming:
                self.start_streaming()

    def set_variant(self, angle_deg: int, resolution_deg: float) -> None:
        """Set the scan angle (100 or 180 deg) and resolution (1, 0.5 or 0.25 deg).

        Raises:
            ConfigurationError: an impossible variant (0.25 deg at 180 deg is refused here).
            DeviceError: the scanner refused.
        """
        req = codec.variant_request(angle_deg, resolution_deg, self.address)
        with self._lock:
            was_streaming = self._streaming
            if was_streaming:
                self.stop_streaming()
            tg = self._transact(req, ReplyCode.VARIANT, self.mode_timeout)
            reply = codec.parse_reply(tg)
            reply = codec.expect_reply(reply, VariantReply)
            if not reply.accepted:
                raise DeviceError(
                    f"LMS on {self.port!r} refused variant {angle_deg} deg / "
                    f"{resolution_deg} deg [{req.hex(' ')}]"
                )
            self._variant = (reply.angle_deg, reply.resolution_deg)
            if was_streaming:
                self.start_streaming()

    def read_config(self) -> LmsConfig:
        """Read the configuration block (0x74 -> 0xF4)."""
        tg = self._transact(codec.read_config_request(self.address), ReplyCode.CONFIG,
                            self.message_timeout)
        reply = codec.parse_reply(tg)
        reply = codec.expect_reply(reply, ConfigReply)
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
        with self._lock:
            was_streaming = self._streaming
            if was_streaming:
                self.stop_streaming()
            current = self.read_config()
            new = current.replace(units=units, measuring_mode=measuring_mode)
            if new != current:
                self._mode(Mode.INSTALLATION, password=self.password)
                req = codec.configure_request(new, self.address)
                try:
                    tg = self._transact(req, ReplyCode.CONFIGURED, self.config_timeout)
                    reply = codec.parse_reply(tg)
                    reply = codec.expect_reply(reply, ConfigReply)
                    # Some firmware answers 0x00 on success (UNCONFIRMED): check.
                    if not reply.accepted and self.read_config().raw[:7] != new.raw[:7]:
                        raise DeviceError(
                            f"LMS on {self.port!r} refused the configuration "
                            f"[{req.hex(' ')}]: result 0x{reply.code:02X}"
                        )
                finally:
                    self._mode(Mode.ON_REQUEST)
                current = new
            self._measuring_mode = current.measuring_mode
            self._units = Unit(current.units) if current.units in (0, 1) else self._units
            if was_streaming:
                self.start_streaming()
            return current

    def start_streaming(self) -> None:
        """Start continuous output of all values (mode 0x24)."""
        with self._lock:
            self._mode(Mode.STREAM)
            self._streaming = True

    def stop_streaming(self) -> None:
        """Stop continuous output (mode 0x25, values on request only)."""
        with self._lock:
            self._mode(Mode.ON_REQUEST)
            self._streaming = False
            self._scans.clear()

    def status(self) -> StatusReply:
        """Read the status block (0x31 -> 0xB1)."""
        tg = self._transact(codec.status_request(self.address), ReplyCode.STATUS,
                            self.message_timeout)
        reply = codec.parse_reply(tg)
        reply = codec.expect_reply(reply, StatusReply)
        return reply

    def device_type(self) -> str:
        """Read the type string (0x3A -> 0xBA), e.g. ``"LMS221;30206;V02.10 "``."""
        tg = self._transact(codec.type_request(self.address), ReplyCode.TYPE,
                            self.message_timeout)
        reply = codec.parse_reply(tg)
        reply = codec.expect_reply(reply, TypeReply)
        return reply.type_string

    def request_scan(self, timeout: float | None = None) -> LaserScan:
        """Request one scan (0x30 0x01) and return it; only outside continuous output.

        Raises:
            ConfigurationError: continuous output is on (use :meth:`read`).
        """
        if self._streaming:
            raise ConfigurationError("request_scan needs on-request mode; streaming is on")
        t = self.message_timeout * self.tries if timeout is None else _positive(
            timeout, "timeout")
        return self._request(t)

    # -- reading ---------------------------------------------------------------------
    def _to_scan(self, stamp_ns: int, tg: Telegram) -> LaserScan | None:
        try:
            values = codec.parse_reply(tg, self._measuring_mode)
            values = codec.expect_reply(values, MeasuredValues)
            return codec.to_laser_scan(
                values,
                header=Header(stamp_ns, self.frame_id),
                angle_deg=None if self._variant is None else self._variant[0],
                resolution_deg=None if self._variant is None else self._variant[1],
            )
        except FrameError:
            self.malformed += 1
            return None

    def _request(self, timeout: float) -> LaserScan:
        """Request scans until one decodes or ``timeout`` s pass (NAKs: up to ``tries``)."""
        req = codec.scan_request(self.address)
        deadline = time.monotonic() + timeout
        naks = 0
        with self._lock:
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                try:
                    tg = self._transact(req, ReplyCode.VALUES, min(self.message_timeout, left),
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
            f"{codec.describe(req)} [{req.hex(' ')}] at {self._baudrate} Bd)"
        )

    def _read(self, timeout: float) -> LaserScan:
        if not self._streaming:
            return self._request(timeout)
        deadline = Deadline(timeout)
        with self._lock:
            while True:
                while self._scans:
                    stamp, tg = self._scans.popleft()
                    scan = self._to_scan(stamp, tg)
                    if scan is not None:
                        return scan
                if deadline.expired():
                    break
                for tg in self._receive(deadline):
                    if tg.is_reply and tg.command == ReplyCode.VALUES:
                        self._keep_scan(tg)
        raise MssrTimeoutError(
            f"no scan from LMS on {self.port!r} within {timeout} s while streaming at "
            f"{self._baudrate} Bd"
        )
