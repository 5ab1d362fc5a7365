"""A simulated NMEA GPS receiver on a serial link.

:class:`SimulatedGps` opens one end of a (virtual) serial line and, once per epoch, sends
``GGA``, ``RMC``, ``GSA`` and a ``GSV`` set describing the true pose of a
:class:`~mssr.sim.robot.SimulatedRobot`. The robot's world frame is taken as the local ENU
plane about ``datum`` (x east, y north, REP-103), and positions are converted to WGS84
through :mod:`mssr.fusion.geodesy`, so a driver that converts fixes back to ENU about the
same datum recovers the robot's position.

Realism knobs:

* ``noise_std`` / ``noise_tau``: horizontal position error, a first-order Gauss-Markov
  process (m, s): GPS errors are strongly correlated from one epoch to the next.
  ``vertical_noise_std`` likewise for the height.
* ``outages``: (start, end) intervals of simulation time, s, with no fix (the receiver keeps
  talking: quality 0, RMC status V, empty position fields, GSA fix type 1).
* ``corrupt_probability``: the chance that a sentence is damaged on the line (one character
  changed, so its checksum fails, or the sentence cut short).

Time: with ``clock_driven=False`` a thread emits epochs at ``rate_hz`` by the wall clock;
with ``clock_driven=True`` nothing is sent until :meth:`SimulatedGps.advance` moves the
simulated clock on, which emits every epoch that has fallen due (the main demo steps time).
The simulator is a :class:`~mssr.sim.base.SerialSimulator`: it owns its port and its
thread, and a failure of the thread is kept and raised by ``close()``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import math
import threading
import time
from collections.abc import Sequence

import numpy as np
import serial

from mssr._validate import (
    check_bool,
    check_finite,
    check_int,
    check_nonnegative,
    check_positive,
    check_str,
)
from mssr.drivers.nmea import KNOT, format_sentence
from mssr.errors import ConfigurationError
from mssr.fusion.geodesy import LocalTangentPlane
from mssr.sim.base import SerialSimulator
from mssr.sim.robot import SimulatedRobot

__all__ = ["SimulatedGps"]

def _ddmm(value: float, deg_digits: int, pos: str, neg: str) -> tuple[str, str]:
    hemi = pos if value >= 0 else neg
    v = abs(value)
    d = int(v)
    m = (v - d) * 60.0
    if round(m, 5) >= 60.0:
        d += 1
        m = 0.0
    return f"{d:0{deg_digits}d}{m:08.5f}", hemi


def _hhmmss(t: float) -> str:
    cs = round(t * 100.0) % 8_640_000
    h, rem = divmod(cs, 360_000)
    m, rem = divmod(rem, 6000)
    return f"{h:02d}{m:02d}{rem / 100.0:05.2f}"


class SimulatedGps(SerialSimulator):
    """An NMEA receiver simulator writing to ``port`` (end "a" of a virtual pair).

    Args:
        port: device path or pyserial URL to write to.
        robot: the ground truth.
        datum: (lat deg, lon deg, ellipsoidal height m) of the world frame's origin.
        rate_hz: epochs per second (> 0, at most 20).
        seed: seed of every random process.
        clock_driven: emit only from :meth:`advance` (True) or from a wall-clock thread.
        noise_std: horizontal error per axis, 1 sigma, m. noise_tau: its correlation time, s.
        vertical_noise_std: m.
        hdop: the HDOP reported. satellites: number of satellites used (4..12).
        geoid_separation: geoid above the ellipsoid, m (GGA reports MSL height).
        outages: (start, end) simulation-time intervals without a fix, s.
        corrupt_probability: per-sentence probability of damage on the line.
        talker: talker id of the sentences ("GP", "GN", ...).
        start: UTC date and time of simulation time 0.
        baudrate: line rate of the port, bit/s.
    """

    def __init__(
        self,
        port: str,
        robot: SimulatedRobot,
        *,
        datum: tuple[float, float, float] = (48.1371, 11.5754, 520.0),
        rate_hz: float = 1.0,
        seed: int = 0,
        clock_driven: bool = False,
        noise_std: float = 1.5,
        noise_tau: float = 30.0,
        vertical_noise_std: float = 3.0,
        hdop: float = 0.9,
        satellites: int = 9,
        geoid_separation: float = 47.0,
        outages: Sequence[tuple[float, float]] = (),
        corrupt_probability: float = 0.0,
        talker: str = "GP",
        start: _dt.datetime | None = None,
        baudrate: int = 4800,
    ) -> None:
        super().__init__(name="simulated GPS")
        rate_hz = check_positive(rate_hz, "rate_hz")
        if rate_hz > 20:
            raise ConfigurationError(f"rate_hz must be in (0, 20], got {rate_hz!r}")
        noise_std = check_nonnegative(noise_std, "noise_std")
        vertical_noise_std = check_nonnegative(vertical_noise_std, "vertical_noise_std")
        noise_tau = check_positive(noise_tau, "noise_tau")
        corrupt_probability = check_finite(
            corrupt_probability, "corrupt_probability", min=0.0, max=1.0
        )
        satellites = check_int(satellites, "satellites", min=4, max=12)
        talker = check_str(talker, "talker")
        if len(talker) != 2 or not talker.isalpha() or not talker.isupper():
            raise ConfigurationError(f"talker must be two capital letters, got {talker!r}")
        spans = []
        for iv in outages:
            try:
                a, b = iv
            except (TypeError, ValueError):
                raise ConfigurationError(f"outage must be (start, end), got {iv!r}") from None
            a, b = check_finite(a, "outage start"), check_finite(b, "outage end")
            if a > b:
                raise ConfigurationError(f"outage must be (start, end) with start <= end: {iv!r}")
            spans.append((a, b))
        seed = check_int(seed, "seed", min=0)
        baudrate = check_int(baudrate, "baudrate", min=1)
        self.robot = robot
        self.plane = LocalTangentPlane(*datum)
        self.period = 1.0 / float(rate_hz)
        self.clock_driven = check_bool(clock_driven, "clock_driven")
        self.noise_std = noise_std
        self.noise_tau = noise_tau
        self.vertical_noise_std = vertical_noise_std
        self.hdop = check_positive(hdop, "hdop")
        self.satellites = satellites
        self.geoid_separation = check_finite(geoid_separation, "geoid_separation")
        self.outages = spans
        self.corrupt_probability = corrupt_probability
        self.talker = talker
        self.start = start or _dt.datetime(2024, 6, 1, 12, 0, 0, tzinfo=_dt.UTC)
        self._rng = np.random.default_rng(seed)
        self._err = np.zeros(3)
        self._err_t: float | None = None
        self._next_t = 0.0
        self._last_xy: tuple[float, float, float] | None = None
        self.epochs_sent = 0
        self.sentences_corrupted = 0
        # A fixed sky: PRN, elevation deg, azimuth deg, SNR dB-Hz.
        prns = self._rng.choice(np.arange(1, 33), size=12, replace=False)
        self._sky = [
            (int(p), int(self._rng.integers(10, 85)), int(self._rng.integers(0, 360)),
             int(self._rng.integers(25, 48)))
            for p in sorted(prns)
        ]
        self._lock = threading.Lock()
        self._now = 0.0
        self._serial: serial.Serial = self._open_port(port, baudrate=baudrate, timeout=0.1)
        self._t0 = time.monotonic()
        if not self.clock_driven:
            self._start_thread(self._run, "mssr-sim-gps")

    # -- time --------------------------------------------------------------------------
    @property
    def now(self) -> float:
        """Simulated time, s since the start (``clock_driven=True``: moved by
        :meth:`advance`; otherwise the wall-clock time since the start)."""
        return self._now

    def advance(self, dt: float) -> None:
        """Move simulated time on by ``dt`` s (>= 0) and send every epoch due by then;
        :attr:`epochs_sent` counts them. Only for ``clock_driven=True`` simulators.

        Raises:
            ConfigurationError: a negative or non-finite ``dt``, or a wall-clock simulator.
        """
        self._emit_due(self._now + self._clock_step(dt, clock_driven=self.clock_driven))

    def _emit_due(self, now_s: float) -> None:
        with self._lock:
            self._now = max(self._now, now_s)
            while self._next_t <= self._now + 1e-9 and not self._stop.is_set():
                self._emit(self._next_t)
                self._next_t += self.period

    def _run(self) -> None:
        while not self._stop.is_set():
            self._emit_due(time.monotonic() - self._t0)
            wait = self._t0 + self._next_t - time.monotonic()
            self._stop.wait(max(0.0, wait))

    # -- sentences -----------------------------------------------------------------------
    def in_outage(self, t: float) -> bool:
        """True when simulation time ``t`` (s) falls in an outage."""
        return any(a <= t < b for a, b in self.outages)

    def _error(self, t: float) -> np.ndarray:
        """Gauss-Markov position error (e, n, u), m, advanced to time t."""
        sig = np.array([self.noise_std, self.noise_std, self.vertical_noise_std], dtype=np.float64)
        if self._err_t is None:
            self._err = self._rng.normal(0.0, 1.0, 3) * sig
        else:
            a = math.exp(-(t - self._err_t) / self.noise_tau)
            self._err = a * self._err + math.sqrt(max(0.0, 1 - a * a)) * sig * self._rng.normal(
                0.0, 1.0, 3
            )
        self._err_t = t
        return self._err

    def epoch_sentences(self, t: float) -> list[str]:
        """The sentence bodies (no ``$``/``*HH``) of the epoch at simulation time ``t``."""
        st = self.robot.state
        x, y = st.x, st.y
        err = self._error(t)
        utc = self.start + _dt.timedelta(seconds=t)
        tod = utc.hour * 3600 + utc.minute * 60 + utc.second + utc.microsecond * 1e-6
        hhmmss = _hhmmss(tod)
        ddmmyy = utc.strftime("%d%m%y")
        fix = not self.in_outage(t)
        tk = self.talker
        # Speed and course from the true motion between epochs.
        speed_kn = course = 0.0
        if self._last_xy is not None and t > self._last_xy[2]:
            dx, dy = x - self._last_xy[0], y - self._last_xy[1]
            dt = t - self._last_xy[2]
            speed_kn = math.hypot(dx, dy) / dt / KNOT
            course = math.degrees(math.atan2(dx, dy)) % 360.0  # clockwise from north
        self._last_xy = (x, y, t)
        used = [p for p, *_ in self._sky][: self.satellites]
        if fix:
            lat, lon, h = self.plane.to_geodetic(x + err[0], y + err[1], err[2])
            la, ns = _ddmm(float(lat), 2, "N", "S")
            lo, ew = _ddmm(float(lon), 3, "E", "W")
            msl = float(h) - self.geoid_separation
            gga = (f"{tk}GGA,{hhmmss},{la},{ns},{lo},{ew},1,{self.satellites:02d},"
                   f"{self.hdop:.1f},{msl:.1f},M,{self.geoid_separation:.1f},M,,")
            rmc = (f"{tk}RMC,{hhmmss},A,{la},{ns},{lo},{ew},{speed_kn:.2f},{course:.1f},"
                   f"{ddmmyy},,,A")
            prn_fields = [f"{p:02d}" for p in used] + [""] * (12 - len(used))
            pdop, vdop = self.hdop * 1.6, self.hdop * 1.3
            gsa = f"{tk}GSA,A,3,{','.join(prn_fields)},{pdop:.1f},{self.hdop:.1f},{vdop:.1f}"
        else:
            gga = f"{tk}GGA,{hhmmss},,,,,0,00,,,M,,M,,"
            rmc = f"{tk}RMC,{hhmmss},V,,,,,,,{ddmmyy},,,N"
            gsa = f"{tk}GSA,A,1,,,,,,,,,,,,,,,"
        out = [gga, rmc, gsa]
        sky = self._sky
        count = (len(sky) + 3) // 4
        for k in range(count):
            group = sky[4 * k : 4 * k + 4]
            sats = ",".join(
                f"{p:02d},{el:02d},{az:03d},{snr if fix else '':}" for p, el, az, snr in group
            )
            out.append(f"{tk}GSV,{count},{k + 1},{len(sky):02d},{sats}")
        return out

    def _damage(self, raw: bytes) -> bytes:
        self.sentences_corrupted += 1
        if self._rng.random() < 0.5:  # cut short (cold-boot style): no CR/LF follows
            return raw[: int(self._rng.integers(3, max(4, len(raw) - 6)))]
        i = int(self._rng.integers(1, len(raw) - 5))
        b = bytearray(raw)
        b[i] = ord("#") if b[i] != ord("#") else ord("%")
        return bytes(b)

    def _emit(self, t: float) -> None:
        data = bytearray()
        for body in self.epoch_sentences(t):
            raw = format_sentence(body)
            if self.corrupt_probability and self._rng.random() < self.corrupt_probability:
                raw = self._damage(raw)
            data += raw
        with contextlib.suppress(serial.SerialTimeoutException, OSError):
            self._serial.write(bytes(data))
            self._serial.flush()
        self.epochs_sent += 1
