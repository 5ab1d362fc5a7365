"""GPS receiver driver: NMEA 0183 over a serial link (the paper's HOLUX GPS UB-93).

:class:`GpsReceiver` is a :class:`~mssr.sensor.Sensor` of :class:`~mssr.messages.NavSatFix`:
each ``read()`` returns the next fix epoch (GGA/RMC/GSA/GLL/GNS of one time of day merged by
:class:`~mssr.drivers.nmea.FixAssembler`). It only moves bytes from the port into the
I/O-free codec :mod:`mssr.drivers.nmea`. Epochs without a fix come back too, with
``status == STATUS_NO_FIX`` and NaN position, so a caller sees an outage as it happens.

An epoch is complete when the next epoch's first timed sentence arrives or when the line
has been quiet for ``epoch_gap`` seconds after a position sentence (receivers send each
epoch as one burst), so a fix is delivered a few ten milliseconds after its burst rather
than one epoch later. Headers are stamped with ``time.monotonic_ns()`` when the epoch was
completed; the receiver's UTC time is in :attr:`GpsReceiver.last_epoch`.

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
import math
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import numpy.typing as npt
import serial

from mssr.drivers.nmea import (
    Epoch,
    FixAssembler,
    NmeaStreamDecoder,
    SatelliteInView,
    format_sentence,
)
from mssr.errors import ConfigurationError, DeviceError, MssrTimeoutError
from mssr.fusion.geodesy import GpsPositionConverter
from mssr.messages import NavSatFix
from mssr.sensor import Deadline, SensorBase, check_timeout
from mssr.transport import open_serial

__all__ = ["GpsReceiver"]

_POSITION_TYPES = frozenset(("GGA", "RMC", "GLL", "GNS"))


class GpsReceiver(SensorBase[NavSatFix]):
    """An NMEA GPS on a serial port.

    Args:
        port: device path (``/dev/ttyUSB0``) or pyserial URL.
        baudrate: line rate, bit/s (SiRF receivers such as the UB-93 default to 4800 Bd;
            unconfirmed for that exact model, hence configurable).
        frame_id: frame of the fixes.
        uere: user equivalent range error, m (1 sigma), for the HDOP covariance.
        strict: reject sentences without a checksum.
        epoch_gap: quiet time, s, after which an epoch with a position is complete.
        default_timeout: s a ``read()`` waits by default (> one epoch: 2 s at 1 Hz).
        datum: ENU datum (lat deg, lon deg, h m) of :meth:`position_update`; None = first
            fix.
        on_satellites: callbacks given each complete tuple of :class:`SatelliteInView`.
        serial_kwargs: further pyserial settings.

    Raises:
        DeviceError: the port cannot be opened. ConfigurationError: a bad argument.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 4800,
        *,
        frame_id: str = "gps",
        uere: float = 5.0,
        strict: bool = False,
        epoch_gap: float = 0.05,
        default_timeout: float = 2.5,
        datum: tuple[float, float, float] | None = None,
        on_satellites: Iterable[Callable[[tuple[SatelliteInView, ...]], object]] = (),
        **serial_kwargs: Any,
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=default_timeout)
        if not (isinstance(uere, (int, float)) and math.isfinite(uere) and uere > 0):
            raise ConfigurationError(f"uere must be a positive number of metres, got {uere!r}")
        if not (isinstance(epoch_gap, (int, float)) and 0 < epoch_gap < 1.0):
            raise ConfigurationError(f"epoch_gap must be in (0, 1) s, got {epoch_gap!r}")
        self.uere = float(uere)
        self.epoch_gap = float(epoch_gap)
        self.decoder = NmeaStreamDecoder(strict=strict)
        self.assembler = FixAssembler()
        self.position_update = GpsPositionConverter(datum)
        self.on_satellites: list[Callable[[tuple[SatelliteInView, ...]], object]] = list(
            on_satellites
        )
        self.last_epoch: Epoch | None = None
        self._ready: collections.deque[Epoch] = collections.deque()
        self._sky: tuple[SatelliteInView, ...] = ()
        self._sky_version = 0
        self._pending_position = False
        self._flushed_time: float | None = None
        self._serial: serial.Serial = self._own(
            open_serial(port, baudrate=baudrate, timeout=min(self.epoch_gap, 0.05),
                        **serial_kwargs)
        )

    @property
    def satellites(self) -> tuple[SatelliteInView, ...]:
        """The last complete set of satellites in view (GSV), empty before the first."""
        return self._sky

    @property
    def stats(self) -> dict[str, int]:
        """Stream counters: sentences, checksum_failures, malformed, truncated, bytes_skipped,
        missing_checksum."""
        s = self.decoder.stats
        return {"sentences": s.sentences, "checksum_failures": s.checksum_failures,
                "malformed": s.malformed + self.assembler.malformed, "truncated": s.truncated,
                "bytes_skipped": s.bytes_skipped, "missing_checksum": s.missing_checksum}

    def send_sentence(self, body: str) -> None:
        """Send a sentence to the receiver (e.g. a ``PSRF100`` configuration command); the
        ``$``, checksum and CR/LF are added."""
        if self.closed:
            raise DeviceError(f"GpsReceiver ({self.frame_id!r}) is closed")
        try:
            self._serial.write(format_sentence(body))
            self._serial.flush()
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"cannot write to GPS port: {exc}") from exc

    def read_epoch(self, timeout: float | None = None) -> Epoch:
        """The next complete epoch (everything its sentences said), within ``timeout`` s.

        The timeout counts the time spent waiting for the receiver: a decode call that
        stalled (the first in a process may compile the decoder's kernels) is given back,
        see :class:`mssr.sensor.Deadline`.

        Raises:
            MssrTimeoutError: no complete epoch within the timeout.
            DeviceError: the receiver is closed, or its port failed.
        """
        checked = check_timeout(timeout)
        t = self.default_timeout if checked is None else checked
        if self.closed:
            raise DeviceError(f"GpsReceiver ({self.frame_id!r}) is closed")
        deadline = Deadline(t)
        last_data = time.monotonic()
        while not self._ready:
            now = time.monotonic()
            if self._pending_position and now - last_data >= self.epoch_gap:
                self._flush_current()
                break
            if now >= deadline.at:
                raise MssrTimeoutError(
                    f"no complete NMEA epoch on the GPS port within {t:.3g} s "
                    f"({self.decoder.stats.sentences} sentences so far)"
                )
            try:
                waiting = self._serial.in_waiting
                data = self._serial.read(max(1, min(waiting, 4096)))  # port timeout <= gap
            except (serial.SerialException, OSError) as exc:
                raise DeviceError(f"GPS port failed: {exc}") from exc
            if data:
                started = time.monotonic()
                self._consume(data)
                last_data = time.monotonic()  # the quiet that ends an epoch starts here
                deadline.excuse(last_data - started)  # a stall of ours is not the receiver's
        epoch = self._ready.popleft()
        self.last_epoch = epoch
        return epoch

    def _read(self, timeout: float) -> NavSatFix:
        return self.read_epoch(timeout).to_navsatfix(uere=self.uere, frame_id=self.frame_id)

    def _consume(self, data: bytes) -> None:
        asm = self.assembler
        for s in self.decoder.feed(data):
            if s.sentence_type in _POSITION_TYPES and (
                self._flushed_time is not None and getattr(s, "time", None) == self._flushed_time
            ):
                continue  # a straggler of an epoch already delivered on a quiet line
            done = asm.add(s)
            if done is not None:
                self._ready.append(done)
                self._pending_position = False
            if s.sentence_type in _POSITION_TYPES:
                self._pending_position = True
            if s.sentence_type == "GSV" and asm.sky_version != self._sky_version:
                self._sky_version = asm.sky_version
                self._sky = asm.satellites
                for cb in self.on_satellites:
                    cb(self._sky)

    def _flush_current(self) -> None:
        e = self.assembler.flush()
        self._pending_position = False
        if e is not None:
            self._flushed_time = e.time
            self._ready.append(e)

    def enu(self, fix: NavSatFix) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Shorthand for :attr:`position_update` ``(fix)``: (z (2,), R (2, 2)) in m, m^2."""
        return self.position_update(fix)
