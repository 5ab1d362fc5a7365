"""NMEA fix epochs: :class:`FixAssembler` merges the sentences of one epoch into an
:class:`Epoch`, which converts to a :class:`~mssr.messages.NavSatFix`. No I/O.

Units: positions in degrees (WGS84), altitudes and errors in metres, speeds in m/s, courses
in rad clockwise from true north, times of day in seconds since midnight UTC.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Iterable
from dataclasses import MISSING, dataclass, field, fields, replace
from operator import attrgetter
from typing import Any

import numpy as np

from mssr.drivers.nmea.sentences import (
    GGA,
    GLL,
    GNS,
    GSA,
    GST,
    GSV,
    RMC,
    VTG,
    ZDA,
    NmeaSentence,
    RawSentence,
    Sentence,
)
from mssr.errors import ConfigurationError, FrameError
from mssr.messages import (
    CovarianceType,
    Header,
    NavSatFix,
    NavSatStatus,
    SatelliteInView,
    now_ns,
)

__all__ = [
    "DATE_WINDOW_S",
    "MAX_EPOCH_SENTENCES",
    "MAX_GSV_MESSAGES",
    "MAX_SKIES",
    "SKY_MAX_AGE",
    "AssemblerStats",
    "Epoch",
    "FixAssembler",
    "fill_dates",
    "format_time_of_day",
    "status_from_quality",
    "time_of",
]


def status_from_quality(quality: int | None) -> NavSatStatus:
    """Map a GGA fix quality to a NavSatStatus.

    0 (invalid) -> NO_FIX; 2 (DGPS, including SBAS) -> SBAS_FIX; 4 and 5 (RTK fixed/float)
    -> GBAS_FIX; 1, 3 (PPS), 6 (estimated), 7 (manual), 8 (simulation) -> FIX.
    """
    if quality is None or quality <= 0:
        return NavSatStatus.STATUS_NO_FIX
    if quality == 2:
        return NavSatStatus.STATUS_SBAS_FIX
    if quality in (4, 5):
        return NavSatStatus.STATUS_GBAS_FIX
    return NavSatStatus.STATUS_FIX


_GNS_STATUS = {"D": NavSatStatus.STATUS_SBAS_FIX, "R": NavSatStatus.STATUS_GBAS_FIX,
               "F": NavSatStatus.STATUS_GBAS_FIX}


_TIMED = frozenset(("GGA", "RMC", "GLL", "GNS", "ZDA", "GST"))


def format_time_of_day(t: float | None) -> str | None:
    """Seconds since midnight -> ``"hh:mm:ss.sss"`` (``None`` stays ``None``)."""
    if t is None:
        return None
    ms = round(t * 1000.0)
    h, rem = divmod(ms, 3_600_000)
    m, rem = divmod(rem, 60_000)
    s, ms = divmod(rem, 1000)
    return f"{h:02d}:{m:02d}:{s:02d}.{ms:03d}"


MAX_EPOCH_SENTENCES = 256
"""An epoch holds at most this many sentences; the next one starts a new epoch (a stream
that never sends a timed sentence cannot make one epoch grow without bound)."""
MAX_SKIES = 32
"""At most this many GSV sets (one per talker and signal id) are kept; the one completed
longest ago goes first."""
SKY_MAX_AGE = 10
"""A GSV set not completed again within this many epochs ages out of the satellites."""
MAX_GSV_MESSAGES = 16
"""A GSV set longer than this many messages is garbage and dropped."""
DATE_WINDOW_S = 43200.0
"""An epoch without a date takes the nearest dated epoch's date when they are at most this
far apart (12 h), moved across midnight as its time of day says."""

_POSITION_TYPES = frozenset(("GGA", "RMC", "GLL", "GNS"))
_DAY_S = 86400.0


def time_of(s: Sentence) -> float | None:
    """The time of day (s since midnight UTC) a sentence carries; None for sentence types
    without one, an empty time field, or a time field that cannot be decoded."""
    if s[1] not in _TIMED:
        return None
    try:
        return getattr(s, "time", None)
    except FrameError:
        return None


def _next_date(
    date: _dt.date, tod: float, t: float
) -> tuple[_dt.date, float] | None:
    """The date of time of day ``t`` nearest to ``tod`` on ``date`` (within 12 h), and the
    signed seconds from there; None when the date would leave the calendar."""
    dt = t - tod
    days = 0
    if dt > DATE_WINDOW_S:
        days, dt = -1, dt - _DAY_S
    elif dt <= -DATE_WINDOW_S:
        days, dt = 1, dt + _DAY_S
    try:
        return date + _dt.timedelta(days=days), dt
    except OverflowError:
        return None


@dataclass(frozen=True, slots=True)
class Epoch:
    """Everything one epoch's sentences said, merged (frozen: a completed epoch).

    Attributes:
        time: time of day, s since midnight UTC (None if no sentence carried one).
        date: UTC date from RMC or ZDA, else inferred (see ``date_inferred``).
        date_inferred: True when ``date`` was taken from the nearest dated epoch (within
            12 h, moved across midnight as the time of day says).
        status: fix status; NO_FIX means latitude/longitude are None.
        quality: GGA fix quality (None without GGA).
        fix_type: GSA fix type (1 none, 2 2D, 3 3D; the highest of the epoch's GSAs).
        latitude, longitude: degrees, None without a fix.
        altitude: above mean sea level, m.
        geoid_separation: geoid above the ellipsoid, m.
        satellites_used: from GGA/GNS, else the number of GSA PRNs.
        hdop, vdop, pdop: dilutions of precision.
        speed: over ground, m/s. course: over ground, rad clockwise from true north.
        latitude_error, longitude_error, altitude_error: 1-sigma errors from GST, m.
        sentences: types that contributed, in arrival order (at most
            :data:`MAX_EPOCH_SENTENCES`).
        positions: the position each source sentence type gave that counts (receivers
            round GGA, RMC and GLL positions differently, some even report different ones).
        claims: what each sentence type claimed: True when it reported a fix (GGA quality >
            0, RMC/GLL status A and mode not N, GNS a mode letter other than N, GSA fix type
            2 or 3), False when it said there was none; ``"GGA satellites"`` is True when a
            GGA of quality 0 still reports a position, a height and 4 or more satellites
            used (a 3D solution, which gpsd counts as a fix).
        bad_fields: the fields that could not be decoded and were ignored, as
            ``"RMC.date"``; the sentence's other fields were kept.
    """

    time: float | None = None
    date: _dt.date | None = None
    status: NavSatStatus = NavSatStatus.STATUS_NO_FIX
    quality: int | None = None
    fix_type: int | None = None
    latitude: float | None = None
    longitude: float | None = None
    altitude: float | None = None
    geoid_separation: float | None = None
    satellites_used: int | None = None
    hdop: float | None = None
    vdop: float | None = None
    pdop: float | None = None
    speed: float | None = None
    course: float | None = None
    latitude_error: float | None = None
    longitude_error: float | None = None
    altitude_error: float | None = None
    sentences: list[str] = field(default_factory=list)
    positions: dict[str, tuple[float, float]] = field(default_factory=dict)
    claims: dict[str, bool] = field(default_factory=dict)
    bad_fields: list[str] = field(default_factory=list)
    date_inferred: bool = False

    @property
    def has_fix(self) -> bool:
        """True when the epoch holds a position with a fix."""
        return self.status != NavSatStatus.STATUS_NO_FIX and self.latitude is not None

    @property
    def timestamp(self) -> _dt.datetime | None:
        """UTC date and time, when both the date and the time of day are known (None also
        when they make no valid date and time, e.g. 23:59:59 on 31 December 9999 plus a
        leap second)."""
        if self.date is None or self.time is None:
            return None
        try:
            midnight = _dt.datetime(self.date.year, self.date.month, self.date.day,
                                    tzinfo=_dt.UTC)
            return midnight + _dt.timedelta(seconds=self.time)
        except OverflowError:
            return None

    @property
    def ellipsoid_altitude(self) -> float:
        """Height above the WGS84 ellipsoid, m: MSL altitude + geoid separation (the MSL
        altitude when the separation is unknown; NaN when there is no altitude)."""
        if self.altitude is None:
            return math.nan
        return self.altitude + (self.geoid_separation or 0.0)

    def covariance(self, uere: float = 5.0) -> tuple[np.ndarray, CovarianceType]:
        """ENU position covariance (3x3, m^2) and how it was obtained.

        GST 1-sigma errors when present (DIAGONAL_KNOWN); otherwise HDOP x UERE for east and
        north and VDOP x UERE (2 x HDOP x UERE without VDOP) for up (APPROXIMATED); UNKNOWN
        (zeros) with neither.

        Args:
            uere: user equivalent range error, m (1 sigma).
        """
        if self.latitude_error is not None and self.longitude_error is not None:
            ex, ny = self.longitude_error, self.latitude_error
            up = self.altitude_error if self.altitude_error is not None else 2.0 * max(ex, ny)
            cov = np.diag([ex * ex, ny * ny, up * up])
            return cov, CovarianceType.COVARIANCE_TYPE_DIAGONAL_KNOWN
        if self.hdop is not None:
            h = self.hdop * uere
            v = (self.vdop if self.vdop is not None else 2.0 * self.hdop) * uere
            return np.diag([h * h, h * h, v * v]), CovarianceType.COVARIANCE_TYPE_APPROXIMATED
        return np.zeros((3, 3)), CovarianceType.COVARIANCE_TYPE_UNKNOWN

    def to_navsatfix(
        self, *, uere: float = 5.0, frame_id: str = "gps", stamp_ns: int | None = None
    ) -> NavSatFix:
        """This epoch as a NavSatFix (NaN position without a fix; altitude above the
        ellipsoid, see :attr:`ellipsoid_altitude`)."""
        header = Header(now_ns() if stamp_ns is None else stamp_ns, frame_id)
        if not self.has_fix:
            return NavSatFix(header, NavSatStatus.STATUS_NO_FIX, math.nan, math.nan, math.nan)
        cov, kind = self.covariance(uere)
        lat = math.nan if self.latitude is None else self.latitude
        lon = math.nan if self.longitude is None else self.longitude
        return NavSatFix(header, self.status, lat, lon,
                         self.ellipsoid_altitude, cov, kind)

    def to_json(self) -> dict[str, object]:
        """A JSON-ready summary (the ``mssr gps decode`` line): positions rounded to 1e-9
        deg, the altitude to 1 mm."""
        fix = self.has_fix
        return {
            "time": format_time_of_day(self.time),
            "date": None if self.date is None else self.date.isoformat(),
            "lat": round(self.latitude, 9) if fix and self.latitude is not None else None,
            "lon": round(self.longitude, 9) if fix and self.longitude is not None else None,
            "alt": round(self.altitude, 3) if fix and self.altitude is not None else None,
            "status": self.status.name,
            "quality": self.quality,
            "fix_type": self.fix_type,
            "satellites_used": self.satellites_used,
            "hdop": self.hdop,
            **self._other_positions(),
            **({"claims": dict(self.claims)} if self._disputed() else {}),
            **({"bad_fields": list(self.bad_fields)} if self.bad_fields else {}),
        }

    def _disputed(self) -> bool:
        return len(set(self.claims.values())) > 1

    def _other_positions(self) -> dict[str, object]:
        if not self.has_fix:
            return {}
        main = (self.latitude, self.longitude)
        others = {k: [round(v[0], 9), round(v[1], 9)] for k, v in self.positions.items()
                  if v != main}
        return {"other_positions": others} if others else {}


@dataclass(frozen=True, slots=True)
class AssemblerStats:
    """A snapshot of a :class:`FixAssembler`'s counters.

    Attributes:
        epochs: epochs completed (returned by ``add`` or ``flush``).
        fixes: of those, epochs with a fix.
        malformed: GSV sentences left out of the satellites because a satellite in them
            could not be decoded.
        bad_fields: fields that could not be decoded and were ignored (the sentence's
            other fields were kept), including dates that leave the calendar.
    """

    epochs: int = 0
    fixes: int = 0
    malformed: int = 0
    bad_fields: int = 0

    @property
    def messages(self) -> int:
        """Epochs completed (the same as :attr:`epochs`)."""
        return self.epochs

    @property
    def errors(self) -> int:
        """Malformed sentences and bad fields."""
        return self.malformed + self.bad_fields


_FIELDS = {  # what _merge reads of each type, in one attrgetter call (fields one by one on
    # a FrameError, so one bad field costs that field only)
    GGA: ("quality", "latitude", "longitude", "altitude", "geoid_separation",
          "satellites_used", "hdop"),
    RMC: ("date", "speed", "course", "latitude", "longitude"),
    GLL: ("latitude", "longitude"),
    GNS: ("mode", "latitude", "longitude", "altitude", "geoid_separation", "satellites_used",
          "hdop"),
    GSA: ("fix_type", "hdop", "pdop", "vdop", "prns"),
    VTG: ("speed", "course_true"),
    ZDA: ("date",),
    GST: ("latitude_error", "longitude_error", "altitude_error"),
}
_GETTERS = {cls: attrgetter(*names) for cls, names in _FIELDS.items()}


_Draft = dict[str, Any]
"""An epoch being assembled: :class:`Epoch`'s fields by name, and the assembler's own."""
_DRAFT_ONLY = ("source_rank", "fallback", "gns_status")
_SCALARS = {f.name: f.default for f in fields(Epoch) if f.default is not MISSING}


def _draft(t: float | None) -> _Draft:
    """A new epoch being assembled, at time of day ``t`` (s)."""
    d = dict(_SCALARS)
    d.update(time=t, sentences=[], positions={}, claims={}, bad_fields=[],
             source_rank=0, fallback={}, gns_status=None)
    return d


class FixAssembler:
    """Merge the sentences of each epoch into an :class:`Epoch`.

    An epoch is the run of sentences sharing one time of day; sentences without a time
    (GSA, GSV, VTG, GLL of NMEA 1.5) join the current epoch. A position sentence without a
    time whose type the epoch already has starts a new epoch (so a receiver sending only
    GLL, or only RMC, gives one epoch per sentence), and so does the sentence after
    :data:`MAX_EPOCH_SENTENCES`. :meth:`add` returns the epoch a sentence closes (or
    ``None``); :meth:`flush` returns the last one.

    As gpsd does, a sentence with a field that cannot be decoded keeps its other fields (the
    bad one is listed in :attr:`Epoch.bad_fields` and counted); a sentence whose time cannot
    be decoded joins the current epoch like an untimed one. Out-of-range dates are such
    errors too (the fix is kept, without a date).

    Position: from the most authoritative sentence that reports a fix, GGA, then GNS, then
    RMC, then GLL. Status: GGA quality when a GGA reported a fix, else GNS mode, else
    RMC/GLL validity, else the GSA fix type; NO_FIX when no sentence of the epoch reports a
    fix. When the sentences disagree (a receiver that marks RMC 'V' or GGA quality 0 while
    its GSA reports a 2D/3D fix), the epoch keeps the position the invalid-marked sentence
    gave (GGA first) with STATUS_FIX, and :attr:`Epoch.claims` says what each sentence
    claimed. With NO_FIX the position is None.

    Dates: an epoch without RMC/ZDA takes the date of the last dated epoch, moved across
    midnight as its time says, when that epoch is at most 12 h away
    (:data:`DATE_WINDOW_S`); :func:`fill_dates` also looks forward, for whole captures.

    GSV sentences are collected in :attr:`satellites` (the last complete sky view of each
    talker and signal id), at most :data:`MAX_SKIES` sets, each aging out when not renewed
    within :data:`SKY_MAX_AGE` epochs. A GSV whose satellites cannot be decoded is left out
    and counted as malformed.
    """

    def __init__(self) -> None:
        self._cur: _Draft | None = None
        self._sky: dict[tuple[str, str | None], list[GSV]] = {}
        self._sky_done: dict[tuple[str, str | None], tuple[tuple[GSV, ...], int]] = {}
        self._sky_cache: tuple[SatelliteInView, ...] | None = ()
        self.sky_version = 0
        """Incremented each time a complete GSV set arrives."""
        self._ref: tuple[_dt.date, float, float] | None = None  # date, time, s from dated
        self._epochs = 0
        self._fixes = 0
        self._malformed = 0
        self._bad_fields = 0

    @property
    def stats(self) -> AssemblerStats:
        """The counters so far (a frozen snapshot)."""
        return AssemblerStats(self._epochs, self._fixes, self._malformed, self._bad_fields)

    def add(self, s: Sentence) -> Epoch | None:
        """Take one sentence; return the epoch it closed, if any.

        Raises:
            ConfigurationError: ``s`` is not a sentence.
        """
        if isinstance(s, RawSentence):
            return None
        if not isinstance(s, NmeaSentence):
            raise ConfigurationError(f"a FixAssembler takes sentences, got {s!r}")
        st = s[1]
        t: float | None = None
        bad_time = False
        if st in _TIMED:
            try:
                t = s.time  # type: ignore[attr-defined]
            except FrameError:
                bad_time = True
        done: Epoch | None = None
        cur = self._cur
        if cur is not None and (
            (t is not None and cur["time"] is not None and t != cur["time"])
            or (st in _POSITION_TYPES and st in cur["claims"]
                and (t is None or cur["time"] is None))
            or len(cur["sentences"]) >= MAX_EPOCH_SENTENCES
        ):
            done = self._finish(cur)
            cur = None
        if cur is None:
            if isinstance(s, GSV):
                self._gsv(s)
                return done
            cur = self._cur = _draft(t)
        elif cur["time"] is None and t is not None:
            cur["time"] = t
        if bad_time:
            self._bad(cur, st, "time")
        self._merge(cur, s)
        return done

    def flush(self) -> Epoch | None:
        """Return the epoch being assembled (end of stream), if any."""
        cur, self._cur = self._cur, None
        return None if cur is None else self._finish(cur)

    def feed(self, sentences: Iterable[Sentence]) -> list[Epoch]:
        """Add many sentences; return the epochs they closed."""
        out = []
        for s in sentences:
            e = self.add(s)
            if e is not None:
                out.append(e)
        return out

    # -- epochs ------------------------------------------------------------------------------
    def _bad(self, e: _Draft, st: str, name: str) -> None:
        self._bad_fields += 1
        if len(e["bad_fields"]) < MAX_EPOCH_SENTENCES:
            e["bad_fields"].append(f"{st}.{name}")

    def _finish(self, e: _Draft) -> Epoch:
        self._cur = None
        self._date(e)
        claims = e["claims"]
        if e["quality"] and claims.get("GGA"):
            e["status"] = status_from_quality(e["quality"])
        elif e["gns_status"] is not None:
            e["status"] = e["gns_status"]
        elif any(claims.values()):
            e["status"] = NavSatStatus.STATUS_FIX
        else:
            e["status"] = NavSatStatus.STATUS_NO_FIX
        if e["status"] != NavSatStatus.STATUS_NO_FIX and e["latitude"] is None and e["fallback"]:
            # Some sentence reports a fix, but every position came from a sentence that
            # marked itself invalid: keep the most authoritative of those.
            for src in ("GGA", "GNS", "RMC", "GLL"):
                if src in e["fallback"]:
                    e["latitude"], e["longitude"] = e["positions"][src] = e["fallback"][src]
                    break
        if e["status"] == NavSatStatus.STATUS_NO_FIX or e["latitude"] is None:
            e["status"] = NavSatStatus.STATUS_NO_FIX  # (no sentence gave a position)
            e["latitude"] = e["longitude"] = None
            e["positions"].clear()
        for private in _DRAFT_ONLY:
            del e[private]
        done = Epoch(**e)
        self._epochs += 1
        self._fixes += done.has_fix
        self._age_skies()
        return done

    def _date(self, e: _Draft) -> None:
        """Set the date reference from a dated epoch, or give an undated one its date."""
        if e["date"] is not None:
            if e["time"] is not None:
                self._ref = (e["date"], e["time"], 0.0)
            return
        ref = self._ref
        if ref is None or e["time"] is None:
            return
        nxt = _next_date(ref[0], ref[1], e["time"])
        if nxt is None:  # the calendar ends (year 9999): a data error
            self._bad_fields += 1
            e["bad_fields"].append("date")
            self._ref = None
            return
        date, dt = nxt
        since = ref[2] + dt
        if abs(since) > DATE_WINDOW_S:
            self._ref = None  # too far from the dated epoch to trust its day count
            return
        e["date"], e["date_inferred"] = date, True
        self._ref = (date, e["time"], since)

    # -- merging -----------------------------------------------------------------------------
    def _values(self, e: _Draft, s: Sentence) -> tuple[Any, ...]:
        cls = type(s)
        try:
            v = _GETTERS[cls](s)
        except FrameError:
            out = []
            for name in _FIELDS[cls]:
                try:
                    out.append(getattr(s, name))
                except FrameError:
                    self._bad(e, s[1], name)
                    out.append(None)
            return tuple(out)
        return v if isinstance(v, tuple) else (v,)

    def _position(
        self, e: _Draft, claim: bool, rank: int, src: str, lat: Any, lon: Any
    ) -> None:
        if lat is None or lon is None:
            return
        p = (float(lat), float(lon))
        if not claim:
            e["fallback"][src] = p
            return
        e["positions"][src] = p
        if rank >= e["source_rank"]:
            e["latitude"], e["longitude"], e["source_rank"] = p[0], p[1], rank

    def _claim(self, e: _Draft, st: str, claim: bool) -> None:
        e["claims"][st] = e["claims"].get(st, False) or claim

    def _merge(self, e: _Draft, s: Sentence) -> None:
        st = s[1]
        if isinstance(s, GGA):
            q, lat, lon, alt, sep, sats, hdop = self._values(e, s)
            claim = isinstance(q, int) and q > 0
            self._claim(e, st, claim)
            if (not claim and isinstance(sats, int) and sats >= 4 and lat is not None
                    and alt is not None):
                # Quality 0 with a 3D solution's worth of satellites and a position and
                # height: gpsd counts it as a 3D fix, and so do we (said in claims).
                self._claim(e, "GGA satellites", True)
            e["quality"] = q
            self._position(e, claim, 4, st, lat, lon)
            if alt is not None:
                e["altitude"] = alt
            if sep is not None:
                e["geoid_separation"] = sep
            if sats is not None or e["satellites_used"] is None:
                e["satellites_used"] = sats
            if hdop is not None:
                e["hdop"] = hdop
        elif isinstance(s, RMC):
            date, speed, course, lat, lon = self._values(e, s)
            valid = s.valid
            self._claim(e, st, valid)
            if date is not None:
                e["date"] = date
            if speed is not None:
                e["speed"] = speed
            if course is not None:
                e["course"] = course
            self._position(e, valid, 2, st, lat, lon)
        elif isinstance(s, GLL):
            lat, lon = self._values(e, s)
            valid = s.valid
            self._claim(e, st, valid)
            self._position(e, valid, 1, st, lat, lon)
        elif isinstance(s, GNS):
            mode, lat, lon, alt, sep, sats, hdop = self._values(e, s)
            valid = s.valid
            self._claim(e, st, valid)
            self._position(e, valid, 3, st, lat, lon)
            if valid and isinstance(mode, str):
                status = NavSatStatus.STATUS_FIX
                for c in mode:
                    status = max(status, _GNS_STATUS.get(c, NavSatStatus.STATUS_FIX))
                e["gns_status"] = max(status, e["gns_status"] or status)
            if e["altitude"] is None:
                e["altitude"] = alt
            if e["geoid_separation"] is None:
                e["geoid_separation"] = sep
            if e["satellites_used"] is None:
                e["satellites_used"] = sats
            if e["hdop"] is None:
                e["hdop"] = hdop
        elif isinstance(s, GSA):
            fix_type, hdop, pdop, vdop, prns = self._values(e, s)
            if isinstance(fix_type, int):
                self._claim(e, st, fix_type >= 2)
                e["fix_type"] = fix_type if e["fix_type"] is None else max(e["fix_type"], fix_type)
            if e["hdop"] is None:
                e["hdop"] = hdop
            if pdop is not None:
                e["pdop"] = pdop
            if vdop is not None:
                e["vdop"] = vdop
            if e["satellites_used"] is None and prns:
                e["satellites_used"] = len(prns)
        elif isinstance(s, VTG):
            speed, course = self._values(e, s)
            if e["speed"] is None:
                e["speed"] = speed
            if e["course"] is None:
                e["course"] = course
        elif isinstance(s, ZDA):
            (d,) = self._values(e, s)
            if d is not None:
                e["date"] = d
        elif isinstance(s, GST):
            errs = self._values(e, s)
            e["latitude_error"], e["longitude_error"], e["altitude_error"] = errs
        elif isinstance(s, GSV):
            self._gsv(s)
        e["sentences"].append(st)

    # -- satellites --------------------------------------------------------------------------
    def _gsv(self, s: GSV) -> None:
        # One sky per talker and signal (multi-GNSS receivers send a GSV set for each).
        try:
            number, count = s.message_number, s.message_count
        except FrameError:
            self._malformed += 1
            return
        key = (s[0], s.signal_id)
        sky = self._sky
        if number in (None, 1) or key not in sky:
            if key not in sky and len(sky) >= MAX_SKIES:
                del sky[next(iter(sky))]  # the set begun longest ago
            sky[key] = []
        msgs = sky[key]
        msgs.append(s)
        if len(msgs) > MAX_GSV_MESSAGES:
            del sky[key]
            self._malformed += len(msgs)
            return
        if number is None or number == count:
            done = self._sky_done
            if key not in done and len(done) >= MAX_SKIES:
                del done[min(done, key=lambda k: done[k][1])]  # completed longest ago
            done[key] = (tuple(msgs), self._epochs)
            del sky[key]
            self._sky_cache = None
            self.sky_version += 1

    def _age_skies(self) -> None:
        done = self._sky_done
        old = [k for k, v in done.items() if self._epochs - v[1] > SKY_MAX_AGE]
        if old:
            for key in old:
                del done[key]
            self._sky_cache = None
            self.sky_version += 1

    @property
    def satellites(self) -> tuple[SatelliteInView, ...]:
        """The satellites of the last complete GSV set of each talker (and signal) that has
        not aged out, decoded on first access; a GSV with an undecodable satellite is left
        out and counted as malformed."""
        if self._sky_cache is None:
            sats: list[SatelliteInView] = []
            for key, (msgs, _) in list(self._sky_done.items()):
                good = []
                for msg in msgs:
                    try:
                        sats.extend(msg.satellites)
                        good.append(msg)
                    except FrameError:
                        self._malformed += 1
                if len(good) != len(msgs):  # counted once: keep only what decodes
                    self._sky_done[key] = (tuple(good), self._sky_done[key][1])
            self._sky_cache = tuple(sats)
        return self._sky_cache


def fill_dates(epochs: list[Epoch]) -> list[Epoch]:
    """The epochs, those before the first dated one given its date, moved across midnight
    as their times of day say, within 12 h of it (:data:`DATE_WINDOW_S`); a whole capture's
    counterpart of the assembler's forward inference (``date_inferred`` is set on them)."""
    first = next((k for k, e in enumerate(epochs)
                  if e.date is not None and e.time is not None and not e.date_inferred), None)
    if first is None:
        return list(epochs)
    out = list(epochs)
    ref_date, ref_tod = epochs[first].date, epochs[first].time
    assert ref_date is not None
    assert ref_tod is not None
    since = 0.0
    for k in range(first - 1, -1, -1):
        e = epochs[k]
        if e.time is None or e.date is not None:
            continue
        nxt = _next_date(ref_date, ref_tod, e.time)
        if nxt is None:
            break
        since += nxt[1]
        if abs(since) > DATE_WINDOW_S:
            break
        ref_date, ref_tod = nxt[0], e.time
        out[k] = replace(e, date=ref_date, date_inferred=True)
    return out
