"""GPS receiver driver: NMEA 0183 over a serial link (the paper's HOLUX GPS UB-93).

:class:`GpsReceiver` is a :class:`~mssr.sensor.SensorBase` of
:class:`~mssr.messages.NavSatFix`: each ``read()`` returns the next fix epoch
(GGA/RMC/GSA/GLL/GNS of one time of day merged by :class:`~mssr.drivers.nmea.FixAssembler`),
``latest()`` the newest one already received (decoding what is buffered, without waiting),
and ``for fix in gps`` keeps waiting through outages until the receiver is closed. It only
moves bytes from the port into the I/O-free codec :mod:`mssr.drivers.nmea`. Epochs without a
fix come back too, with ``status == STATUS_NO_FIX`` and NaN position, so a caller sees an
outage as it happens.

An epoch is complete when the next epoch's first timed sentence arrives or when the line
has been quiet for ``epoch_gap`` seconds after a position sentence (receivers send each
epoch as one burst), so a fix is delivered a few ten milliseconds after its burst rather
than one epoch later. Headers are stamped with ``time.monotonic_ns()`` when the epoch was
completed; the receiver's UTC date and time are in :attr:`GpsReceiver.last_epoch` (or use
:meth:`GpsReceiver.read_epoch`).

The covariance is HDOP x UERE per horizontal axis and VDOP x UERE vertically
(``uere`` configurable, default 5 m), or GST's 1-sigma errors when the receiver sends GST.
For the EKF, :meth:`GpsReceiver.position_update` (a
:class:`~mssr.fusion.geodesy.GpsPositionConverter`, datum = the first fix unless given)
turns a fix into ``(z, R)`` for ``DiffDriveEKF.update_position``.

Satellites in view (GSV) are kept in :attr:`GpsReceiver.satellites` and passed to
``on_satellites`` callbacks as each complete set arrives.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import serial

from mssr._validate import (
    check_bool,
    check_finite,
    check_int,
    check_positive,
    check_serial_kwargs,
)
from mssr.drivers.nmea import Epoch, FixAssembler, NmeaStreamDecoder, format_sentence, time_of
from mssr.errors import ConfigurationError, DeviceError, MssrTimeoutError
from mssr.fusion.geodesy import GpsPositionConverter
from mssr.messages import NavSatFix, SatelliteInView
from mssr.sensor import SensorBase, SensorStats
from mssr.timing import Deadline
from mssr.transport import open_serial, read_available

__all__ = ["GpsReceiver", "GpsStats"]

_POSITION_TYPES = frozenset(("GGA", "RMC", "GLL", "GNS"))


@dataclass(frozen=True, slots=True)
class GpsStats(SensorStats):
    """A snapshot of a :class:`GpsReceiver`'s counters.

    Attributes:
        messages: fixes delivered (by ``read`` or ``latest``).
        errors: rejected input and failed reads: checksum failures, malformed and truncated
            sentences, bad fields and malformed GSVs, and reads that failed (not timeouts).
        timeouts: reads that timed out.
        sentences: valid sentences decoded.
        checksum_failures: sentences whose checksum did not match (or was missing, strict).
        malformed: sentences with a bad address field or too few fields, and GSVs whose
            satellites could not be decoded.
        truncated: sentences cut off or overlong.
        bad_fields: fields that could not be decoded and were ignored (the rest of their
            sentence was kept).
        bytes_skipped: bytes outside valid sentences (CR/LF excluded).
        missing_checksum: valid sentences that came without a checksum.
        epochs: epochs completed (with or without a fix).
    """

    sentences: int = 0
    checksum_failures: int = 0
    malformed: int = 0
    truncated: int = 0
    bad_fields: int = 0
    bytes_skipped: int = 0
    missing_checksum: int = 0
    epochs: int = 0


class GpsReceiver(SensorBase[NavSatFix]):
    """An NMEA GPS on a serial port.

    Args:
        port: device path (``/dev/ttyUSB0``) or pyserial URL.
        baudrate: line rate, bit/s (SiRF receivers such as the UB-93 default to 4800 Bd;
            unconfirmed for that exact model, hence configurable).
        timeout: s a ``read()`` waits by default (more than one epoch: 2.5 s at 1 Hz).
        frame_id: frame of the fixes.
        serial_kwargs: further settings for :func:`mssr.transport.open_serial` (not
            ``baudrate`` or ``timeout``: they are arguments here).
        uere: user equivalent range error, m (1 sigma), for the HDOP covariance.
        strict: reject sentences without a checksum.
        epoch_gap: quiet time, s, after which an epoch with a position is complete (0..1).
        datum: ENU datum (lat deg, lon deg, h m) of :meth:`position_update`; None = first
            fix.
        on_satellites: callbacks given each complete tuple of :class:`SatelliteInView`.

    Raises:
        DeviceError: the port cannot be opened. ConfigurationError: a bad argument.
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 4800,
        timeout: float = 2.5,
        frame_id: str = "gps",
        serial_kwargs: Mapping[str, Any] | None = None,
        uere: float = 5.0,
        strict: bool = False,
        epoch_gap: float = 0.05,
        datum: tuple[float, float, float] | None = None,
        on_satellites: Iterable[Callable[[tuple[SatelliteInView, ...]], object]] = (),
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=timeout)
        baudrate = check_int(baudrate, "baudrate", min=1)
        extra = check_serial_kwargs(serial_kwargs)
        self.uere = check_positive(uere, "uere")
        self.epoch_gap = check_finite(epoch_gap, "epoch_gap", min=0.001, max=1.0)
        self.decoder = NmeaStreamDecoder(strict=check_bool(strict, "strict"))
        self.assembler = FixAssembler()
        self.position_update = GpsPositionConverter(datum)
        if callable(on_satellites) or not isinstance(on_satellites, Iterable):
            raise ConfigurationError(
                f"on_satellites must be a list of callables (one: [fn]), got {on_satellites!r}"
            )
        self.on_satellites: list[Callable[[tuple[SatelliteInView, ...]], object]] = list(
            on_satellites
        )
        for cb in self.on_satellites:
            if not callable(cb):
                raise ConfigurationError(f"on_satellites holds {cb!r}, which is not callable")
        self.last_epoch: Epoch | None = None
        """The epoch of the newest fix returned by ``read``/``latest``."""
        self._ready: collections.deque[Epoch] = collections.deque()
        self._sky: tuple[SatelliteInView, ...] = ()
        self._sky_version = 0
        self._pending_position = False
        self._flushed_time: float | None = None
        self._quiet = Deadline(self.epoch_gap)
        self._serial: serial.Serial = self._own(
            open_serial(port, baudrate=baudrate, timeout=min(self.epoch_gap, 0.05),
                        **extra)
        )

    @property
    def satellites(self) -> tuple[SatelliteInView, ...]:
        """The last complete set of satellites in view (GSV), empty before the first."""
        return self._sky

    @property
    def stats(self) -> GpsStats:
        """A snapshot of the counters (see :class:`GpsStats`)."""
        base = super().stats
        s = self.decoder.stats
        a = self.assembler.stats
        return GpsStats(
            messages=base.messages,
            errors=base.errors + s.errors + a.errors,
            timeouts=base.timeouts,
            sentences=s.sentences,
            checksum_failures=s.checksum_failures,
            malformed=s.malformed + a.malformed,
            truncated=s.truncated,
            bad_fields=a.bad_fields,
            bytes_skipped=s.bytes_skipped,
            missing_checksum=s.missing_checksum,
            epochs=a.epochs,
        )

    def send_sentence(self, body: str) -> None:
        """Send a sentence to the receiver (e.g. a ``PSRF100`` configuration command); the
        ``$``, checksum and CR/LF are added."""
        if self.closed:
            raise DeviceError(f"GpsReceiver ({self.frame_id!r}) is closed")
        try:
            self._serial.write(format_sentence(body))
            self._serial.flush()
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"cannot write to the GPS on {self._serial.port!r}: {exc}") \
                from exc

    def read_epoch(self, timeout: float | None = None) -> Epoch:
        """Like :meth:`read`, but return the whole epoch (everything its sentences said,
        with the receiver's date and time of day) instead of the NavSatFix.

        Raises:
            MssrTimeoutError: no complete epoch within the timeout.
            DeviceError: the receiver is closed, or its port failed.
        """
        self.read(timeout)
        epoch = self.last_epoch
        assert epoch is not None  # set by every read
        return epoch

    def enu(self, fix: NavSatFix) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Shorthand for :attr:`position_update` ``(fix)``: (z (2,), R (2, 2)) in m, m^2."""
        return self.position_update(fix)

    # -- SensorBase hooks ----------------------------------------------------------------
    def _fix(self, epoch: Epoch) -> NavSatFix:
        self.last_epoch = epoch
        return epoch.to_navsatfix(uere=self.uere, frame_id=self.frame_id)

    def _read(self, timeout: float) -> NavSatFix:
        """The next complete epoch within ``timeout`` s, as a fix.

        The timeout counts the time spent waiting for the receiver: a decode call that
        stalled (the first in a process may compile the decoder's kernels) is given back,
        see :class:`mssr.timing.Deadline`.
        """
        deadline = Deadline(timeout)
        while not self._ready:
            if self._pending_position and self._quiet.expired():
                self._flush_current()
                break
            # once the deadline has passed, what is buffered is still taken (read(0))
            last = deadline.expired()
            data = self._receive(wait=not last)
            if data:
                started = time.monotonic()
                self._consume(data)
                deadline.excuse(time.monotonic() - started)  # a stall of ours is not the GPS's
            if last and not self._ready:
                raise MssrTimeoutError(
                    f"no complete NMEA epoch on {self._serial.port!r} within {timeout:.3g} s "
                    f"({self.decoder.stats.sentences} sentences so far)"
                )
        return self._fix(self._ready.popleft())

    def _drain(self) -> None:
        """Decode what is buffered (no waiting) and deliver every epoch it completes."""
        data = self._receive(wait=False)
        if data:
            self._consume(data)
        if not self._ready and self._pending_position and self._quiet.expired():
            self._flush_current()
        while self._ready:
            self._deliver(self._fix(self._ready.popleft()))

    # -- bytes to epochs -----------------------------------------------------------------
    def _receive(self, wait: bool) -> bytes:
        """Bytes from the port: what is waiting; with ``wait``, at least one byte unless the
        port's timeout (<= ``epoch_gap``) passes first."""
        return read_available(self._serial, wait=wait, what="GPS port", limit=4096)

    def _consume(self, data: bytes) -> None:
        asm = self.assembler
        for s in self.decoder.feed(data):
            st = s.sentence_type
            if (st in _POSITION_TYPES and self._flushed_time is not None
                    and time_of(s) == self._flushed_time):
                continue  # a straggler of an epoch already delivered on a quiet line
            done = asm.add(s)
            if done is not None:
                self._ready.append(done)
                self._pending_position = False
            if st in _POSITION_TYPES:
                self._pending_position = True
            if st == "GSV" and asm.sky_version != self._sky_version:
                self._sky_version = asm.sky_version
                self._sky = asm.satellites
                for cb in self.on_satellites:
                    cb(self._sky)
        self._quiet = Deadline(self.epoch_gap)  # the quiet that ends an epoch starts here

    def _flush_current(self) -> None:
        e = self.assembler.flush()
        self._pending_position = False
        if e is not None:
            self._flushed_time = e.time
            self._ready.append(e)
