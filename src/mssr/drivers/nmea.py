"""NMEA 0183 codec: sentences, a byte-stream decoder and a fix assembler. No I/O.

Three layers, each usable on its own (the GPS driver, the GPS simulator, the ``mssr gps decode``
command, the corpus check and the fuzz tests all share them):

* :func:`parse` turns one sentence (``str`` or ``bytes``) into a typed sentence: :class:`GGA`,
  :class:`RMC`, :class:`GSA`, :class:`GSV`, :class:`VTG`, :class:`GLL`, :class:`ZDA`,
  :class:`GNS` or :class:`GST`; any other well-formed sentence (``$GPRMB``, proprietary
  ``$PGRME``, ...) becomes a :class:`RawSentence` with its talker, type and fields. Every talker
  id is accepted (GP, GN, GL, GA, GB, BD, QZ, ...). The checksum is verified whenever present
  (upper- or lowercase hex); a missing checksum is accepted and marked
  (``checksum_present=False``) unless ``strict=True``. Empty fields become ``None``.
  :func:`format_sentence` is the inverse framing helper (adds ``$``, ``*HH`` and CRLF).
  Sentences are tuples underneath; their typed fields decode lazily, when read.
* :class:`NmeaStreamDecoder` takes raw bytes in chunks of any size and yields every valid
  sentence. It skips and counts garbage (NUL bytes, binary protocols, comments, truncated or
  overlong sentences, bad checksums) and never loses a valid sentence that follows garbage.
  Framing and checksums run in one numba kernel pass per chunk (:func:`frame_candidates`).
* :class:`FixAssembler` merges the sentences of one epoch (same time of day) into an
  :class:`Epoch`, which converts to a :class:`~mssr.messages.NavSatFix`.

Units: positions in degrees (WGS84, north and east positive), altitudes and errors in metres,
speeds in m/s, angles of satellites and courses in radians (azimuth and course clockwise from
true north, as NMEA gives them), times of day in seconds since midnight UTC.
"""

from __future__ import annotations

import datetime as _dt
import math
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, NamedTuple, Self, TypeVar, cast, overload

import numpy as np
import numpy.typing as npt
from numba import njit

from mssr.errors import ConfigurationError, FrameError
from mssr.messages import CovarianceType, Header, NavSatFix, NavSatStatus, now_ns

__all__ = [
    "GGA",
    "GLL",
    "GNS",
    "GSA",
    "GST",
    "GSV",
    "RMC",
    "VTG",
    "ZDA",
    "ChecksumError",
    "Epoch",
    "FixAssembler",
    "NmeaSentence",
    "NmeaStreamDecoder",
    "RawSentence",
    "SatelliteInView",
    "Sentence",
    "StreamStats",
    "checksum",
    "decode_capture",
    "format_sentence",
    "format_time_of_day",
    "frame_candidates",
    "gpsd_delay_cookie",
    "parse",
    "status_from_quality",
]

KNOT = 1852.0 / 3600.0  # m/s per knot
_DEG = math.pi / 180.0


class ChecksumError(FrameError):
    """A sentence's ``*HH`` checksum does not match its contents (or is missing when strict)."""


# --------------------------------------------------------------------------- checksum
# XOR of all bytes via big-integer folding: one C-level XOR per halving instead of one
# Python-level operation per byte.
_MASKS = [(1 << (8 * h)) - 1 for h in range(0, 1025)]


def _xor_bytes(data: bytes) -> int:
    width = len(data)
    if width == 0:
        return 0
    x = int.from_bytes(data, "little")
    masks = _MASKS
    while width > 1:
        h = width >> 1
        if h >= len(masks):
            h = len(masks) - 1
        x = (x >> (8 * h)) ^ (x & masks[h])
        width -= h
    return x


def checksum(body: str | bytes) -> int:
    """The NMEA checksum (XOR of every byte) of ``body``, the text between ``$`` and ``*``."""
    if isinstance(body, str):
        try:
            data = body.encode("ascii")
        except UnicodeEncodeError:
            raise FrameError(f"NMEA text must be ASCII, got {body!r}") from None
    else:
        data = bytes(body)
    return _xor_bytes(data)


def format_sentence(body: str) -> bytes:
    """Frame ``body`` (e.g. ``"GPGGA,..."``) as ``$body*HH\\r\\n`` bytes."""
    if not body or "$" in body or "*" in body or "\r" in body or "\n" in body:
        raise FrameError(f"cannot frame NMEA body {body!r}")
    return f"${body}*{checksum(body):02X}\r\n".encode("ascii")


# --------------------------------------------------------------------------- field helpers
def _f(s: str) -> float | None:
    if not s:
        return None
    v = float(s)
    if v != v or v in (math.inf, -math.inf):
        raise ValueError(f"non-finite number {s!r}")
    return v


def _i(s: str) -> int | None:
    return int(s) if s else None


def _c(s: str) -> str | None:
    return s if s else None


def _tod(s: str) -> float | None:
    """hhmmss[.sss] -> seconds since midnight."""
    if not s:
        return None
    if len(s) < 6 or not s[:4].isdigit():
        raise ValueError(f"bad time of day {s!r}")
    hh = int(s[0:2])
    mm = int(s[2:4])
    ss = float(s[4:])
    if hh > 23 or mm > 59 or not 0.0 <= ss < 61.0:
        raise ValueError(f"bad time of day {s!r}")
    return hh * 3600 + mm * 60 + ss


def _coordinate(
    v: str, h: str, limit: int, positive: str, negative: str, name: str
) -> float | None:
    """``(d)ddmm.mmmm`` plus a hemisphere letter -> signed degrees (None when empty)."""
    if not v:
        return None
    x = float(v)
    d = int(x // 100.0)
    m = x - 100.0 * d
    if not (0.0 <= m <= 60.0 and d <= limit):
        raise ValueError(f"bad {name} {v!r}")
    deg = d + m / 60.0
    if deg > limit:
        raise ValueError(f"{name} {v!r} is beyond {limit} degrees")
    if h == negative:
        return -deg
    if h == positive or h == "":
        return deg
    raise ValueError(f"bad {name} hemisphere {h!r}")


def _lat(v: str, h: str) -> float | None:
    return _coordinate(v, h, 90, "N", "S", "latitude")


def _lon(v: str, h: str) -> float | None:
    return _coordinate(v, h, 180, "E", "W", "longitude")


def _date(s: str) -> _dt.date | None:
    """ddmmyy -> date (years 80..99 are 19xx, 00..79 are 20xx)."""
    if not s:
        return None
    if len(s) != 6 or not s.isdigit():
        raise ValueError(f"bad date {s!r}")
    yy = int(s[4:6])
    return _dt.date(yy + (1900 if yy >= 80 else 2000), int(s[2:4]), int(s[0:2]))


# --------------------------------------------------------------------------- sentences
T = TypeVar("T")


class _Field(Generic[T]):
    """A typed sentence field decoded on access from the text fields at ``idx``."""

    __slots__ = ("conv", "idx", "name")

    def __init__(self, conv: Callable[..., T], *idx: int) -> None:
        self.conv = conv
        self.idx = idx
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, objtype: type | None = None) -> _Field[T]: ...
    @overload
    def __get__(self, obj: NmeaSentence, objtype: type | None = None) -> T: ...
    def __get__(self, obj: NmeaSentence | None, objtype: type | None = None) -> T | _Field[T]:
        if obj is None:
            return self
        f = obj[2]
        n = len(f)
        try:
            return self.conv(*[f[i] if i < n else "" for i in self.idx])
        except (ValueError, OverflowError) as exc:
            raise FrameError(
                f"bad {self.name} in {obj[0]}{obj[1]} field "
                f"{self.idx[0] + 1}: {exc}"
            ) from None


def _knots(s: str) -> float | None:
    v = _f(s)
    return None if v is None else v * KNOT


def _degrad(s: str) -> float | None:
    v = _f(s)
    return None if v is None else v * _DEG


def _magvar(v: str, h: str) -> float | None:
    x = _degrad(v)
    if x is None:
        return None
    return -x if h == "W" else x


class NmeaSentence(tuple[Any, ...]):
    """Base of every decoded sentence (an immutable tuple underneath, for speed).

    Attributes:
        talker: the talker id (``"GP"``, ``"GN"``, ``"BD"``, ...; ``"P"`` for proprietary).
        sentence_type: ``"GGA"``, ``"RMC"``, ... (for proprietary sentences the rest of the
            address field, e.g. ``"GRME"``).
        fields: the text of the data fields after the address field (``""`` when empty).
        checksum_present: False when the sentence came without ``*HH`` (lenient mode).

    Typed fields are decoded from the text when read (so a sentence costs little until it is
    used); a field that cannot be decoded raises :class:`~mssr.errors.FrameError` naming it.
    :meth:`validate` decodes every field at once. Empty fields read as ``None``.
    """

    __slots__ = ()
    MIN_FIELDS = 0
    FIELDS: tuple[str, ...] = ()

    def __new__(
        cls, talker: str, sentence_type: str, fields: Sequence[str],
        checksum_present: bool = True,
    ) -> Self:
        """Make a sentence from its parts (``parse`` is the usual way)."""
        fields = list(fields)
        if len(fields) < cls.MIN_FIELDS:
            raise FrameError(
                f"{talker}{sentence_type} needs at least {cls.MIN_FIELDS} fields, "
                f"got {len(fields)}"
            )
        return _tuple_new(cls, (talker, sentence_type, fields, bool(checksum_present)))

    @property
    def talker(self) -> str:
        """The talker id."""
        return cast(str, self[0])

    @property
    def sentence_type(self) -> str:
        """The sentence type (``"GGA"``, ...)."""
        return cast(str, self[1])

    @property
    def fields(self) -> list[str]:
        """The data fields as text (do not modify)."""
        return cast(list[str], self[2])

    @property
    def checksum_present(self) -> bool:
        """False when the sentence came without a checksum."""
        return cast(bool, self[3])

    def as_dict(self) -> dict[str, object]:
        """Every typed field decoded, by name (raises FrameError for a bad one)."""
        return {name: getattr(self, name) for name in self.FIELDS}

    def validate(self) -> NmeaSentence:
        """Decode every typed field now; return self, or raise FrameError."""
        self.as_dict()
        return self

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NmeaSentence):
            return NotImplemented
        return type(self) is type(other) and tuple.__eq__(self, other)

    def __ne__(self, other: object) -> bool:
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    def __hash__(self) -> int:
        return hash((self[0], self[1], tuple(self[2]), self[3]))

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self[0]}{self[1]} {','.join(self[2])}>"


_tuple_new = tuple.__new__


class RawSentence(NmeaSentence):
    """Any well-formed sentence without a typed decoder."""

    __slots__ = ()

    @property
    def values(self) -> tuple[str | None, ...]:
        """The fields as text, ``None`` for empty ones."""
        return tuple(x or None for x in self.fields)


class GGA(NmeaSentence):
    """Fix data.

    time: s since midnight UTC; latitude/longitude: degrees; quality: 0 none, 1 GPS,
    2 DGPS, 3 PPS, 4 RTK, 5 float RTK, 6 estimated, 7 manual, 8 simulation;
    satellites_used; hdop; altitude: above mean sea level, m; geoid_separation: geoid above
    the WGS84 ellipsoid, m; dgps_age: s; dgps_station.
    """

    __slots__ = ()
    MIN_FIELDS = 9
    FIELDS = ("time", "latitude", "longitude", "quality", "satellites_used", "hdop",
              "altitude", "geoid_separation", "dgps_age", "dgps_station")
    time = _Field(_tod, 0)
    latitude = _Field(_lat, 1, 2)
    longitude = _Field(_lon, 3, 4)
    quality = _Field(_i, 5)
    satellites_used = _Field(_i, 6)
    hdop = _Field(_f, 7)
    altitude = _Field(_f, 8)
    geoid_separation = _Field(_f, 10)
    dgps_age = _Field(_f, 12)
    dgps_station = _Field(_c, 13)


class RMC(NmeaSentence):
    """Recommended minimum data.

    time: s since midnight UTC; status: 'A' valid, 'V' warning; latitude/longitude:
    degrees; speed over ground: m/s; course over ground: rad clockwise from true north;
    date; magnetic_variation: rad, east positive; mode: indicator (NMEA 2.3: A, D, E, N,
    ...); nav_status: NMEA 4.1 navigational status.
    """

    __slots__ = ()
    MIN_FIELDS = 9
    FIELDS = ("time", "status", "latitude", "longitude", "speed", "course", "date",
              "magnetic_variation", "mode", "nav_status")
    time = _Field(_tod, 0)
    status = _Field(_c, 1)
    latitude = _Field(_lat, 2, 3)
    longitude = _Field(_lon, 4, 5)
    speed = _Field(_knots, 6)
    course = _Field(_degrad, 7)
    date = _Field(_date, 8)
    magnetic_variation = _Field(_magvar, 9, 10)
    mode = _Field(_c, 11)
    nav_status = _Field(_c, 12)

    @property
    def valid(self) -> bool:
        """True when the status is 'A' and the mode (if any) is not 'N' (no fix)."""
        f = self.fields
        return f[1] == "A" and (len(f) < 12 or f[11] != "N")


def _prns(*f: str) -> tuple[int, ...]:
    return tuple(int(p) for p in f if p)


class GSA(NmeaSentence):
    """DOP and active satellites.

    selection_mode: 'A' automatic / 'M' manual; fix_type: 1 none, 2 2D, 3 3D; prns: PRNs
    used; pdop, hdop, vdop; system_id: NMEA 4.11 GNSS system id.
    """

    __slots__ = ()
    MIN_FIELDS = 5
    FIELDS = ("selection_mode", "fix_type", "prns", "pdop", "hdop", "vdop", "system_id")
    selection_mode = _Field(_c, 0)
    fix_type = _Field(_i, 1)

    def _dop_base(self) -> int:
        n = len(self.fields)
        return 14 if n == 18 else n - 3

    @property
    def prns(self) -> tuple[int, ...]:
        """PRNs of the satellites used."""
        try:
            return _prns(*self.fields[2 : self._dop_base()])
        except ValueError as exc:
            raise FrameError(f"bad prns in {self.talker}GSA: {exc}") from None

    def _dop(self, k: int, name: str) -> float | None:
        try:
            return _f(self.fields[self._dop_base() + k])
        except ValueError as exc:
            raise FrameError(f"bad {name} in {self.talker}GSA: {exc}") from None

    @property
    def pdop(self) -> float | None:
        """Position dilution of precision."""
        return self._dop(0, "pdop")

    @property
    def hdop(self) -> float | None:
        """Horizontal dilution of precision."""
        return self._dop(1, "hdop")

    @property
    def vdop(self) -> float | None:
        """Vertical dilution of precision."""
        return self._dop(2, "vdop")

    @property
    def system_id(self) -> int | None:
        """NMEA 4.11 system id (1 GPS, 2 GLONASS, 3 Galileo, 4 BeiDou), if sent."""
        if len(self.fields) != 18:
            return None
        s = self.fields[17]
        return int(s) if s.isdigit() else None


class SatelliteInView(NamedTuple):
    """One satellite of a GSV sentence: elevation and azimuth (clockwise from true north) in
    rad, SNR in dB-Hz; None when not given. ``talker`` is the GSV's talker (GP GPS,
    GL GLONASS, GA Galileo, GB/BD BeiDou, ...), since PRN numbers repeat across systems."""

    prn: int
    elevation: float | None
    azimuth: float | None
    snr: float | None
    talker: str = ""


class GSV(NmeaSentence):
    """Satellites in view: message_count, message_number, in_view (total), satellites (up to
    four :class:`SatelliteInView`), signal_id (NMEA 4.10)."""

    __slots__ = ()
    MIN_FIELDS = 3
    FIELDS = ("message_count", "message_number", "in_view", "satellites", "signal_id")
    message_count = _Field(_i, 0)
    message_number = _Field(_i, 1)
    in_view = _Field(_i, 2)

    @property
    def signal_id(self) -> str | None:
        """NMEA 4.10 signal id, if sent."""
        n = len(self.fields)
        return self.fields[n - 1] or None if (n - 3) % 4 == 1 else None

    @property
    def satellites(self) -> tuple[SatelliteInView, ...]:
        """The satellites of this message."""
        f = self.fields
        n = len(f)
        end = n - 1 if (n - 3) % 4 == 1 else n
        sats = []
        try:
            for k in range(3, end, 4):
                g = f[k : k + 4]
                if not g[0]:
                    continue
                g += [""] * (4 - len(g))
                sats.append(SatelliteInView(int(g[0]), _degrad(g[1]), _degrad(g[2]), _f(g[3]),
                                            self[0]))
        except ValueError as exc:
            raise FrameError(f"bad satellite in {self.talker}GSV: {exc}") from None
        return tuple(sats)


class VTG(NmeaSentence):
    """Course over ground (rad clockwise from true / magnetic north), speed over ground (m/s,
    from knots, else km/h) and mode indicator. The NMEA 1.5 form without unit letters too."""

    __slots__ = ()
    MIN_FIELDS = 4
    FIELDS = ("course_true", "course_magnetic", "speed", "mode")

    def _old(self) -> bool:
        return self.fields[1] not in ("T", "")

    def _get(self, conv: Callable[[str], float | None], new: int, old: int, name: str
             ) -> float | None:
        i = old if self._old() else new
        try:
            return conv(self.fields[i]) if i < len(self.fields) else None
        except ValueError as exc:
            raise FrameError(f"bad {name} in {self.talker}VTG: {exc}") from None

    @property
    def course_true(self) -> float | None:
        """Course over ground, rad clockwise from true north."""
        return self._get(_degrad, 0, 0, "course_true")

    @property
    def course_magnetic(self) -> float | None:
        """Course over ground, rad clockwise from magnetic north."""
        return self._get(_degrad, 2, 1, "course_magnetic")

    @property
    def speed(self) -> float | None:
        """Speed over ground, m/s."""
        kn = self._get(_knots, 4, 2, "speed")
        if kn is not None:
            return kn
        kmh = self._get(_f, 6, 3, "speed")
        return None if kmh is None else kmh / 3.6

    @property
    def mode(self) -> str | None:
        """Mode indicator (NMEA 2.3), if sent."""
        f = self.fields
        return None if self._old() or len(f) < 9 else (f[8] or None)


class GLL(NmeaSentence):
    """Geographic position: latitude, longitude (degrees), time (s since midnight UTC,
    absent in NMEA 1.5), status ('A' / 'V'), mode indicator."""

    __slots__ = ()
    MIN_FIELDS = 4
    FIELDS = ("latitude", "longitude", "time", "status", "mode")
    latitude = _Field(_lat, 0, 1)
    longitude = _Field(_lon, 2, 3)
    time = _Field(_tod, 4)
    status = _Field(_c, 5)
    mode = _Field(_c, 6)

    @property
    def valid(self) -> bool:
        """True when a position is given, the status is not 'V' and the mode is not 'N'."""
        f = self.fields
        n = len(f)
        return bool(f[0]) and not (n > 5 and f[5] == "V") and not (n > 6 and f[6] == "N")


class ZDA(NmeaSentence):
    """Time and date: time (s since midnight UTC), day, month, year, zone_hours,
    zone_minutes."""

    __slots__ = ()
    MIN_FIELDS = 4
    FIELDS = ("time", "day", "month", "year", "zone_hours", "zone_minutes", "date")
    time = _Field(_tod, 0)
    day = _Field(_i, 1)
    month = _Field(_i, 2)
    year = _Field(_i, 3)
    zone_hours = _Field(_i, 4)
    zone_minutes = _Field(_i, 5)

    @property
    def date(self) -> _dt.date | None:
        """The date, when day, month and year are all given and valid."""
        d, m, y = self.day, self.month, self.year
        if d is None or m is None or y is None:
            return None
        try:
            return _dt.date(y, m, d)
        except (ValueError, OverflowError):  # e.g. a year of 11 digits
            return None


class GNS(NmeaSentence):
    """Multi-constellation fix: time (s since midnight UTC), latitude/longitude (degrees),
    mode (one letter per system: N no fix, A autonomous, D differential, P precise, R RTK,
    F float RTK, E estimated, M manual, S simulator), satellites_used, hdop, altitude (MSL,
    m), geoid_separation (m), dgps_age (s), dgps_station, nav_status (NMEA 4.1)."""

    __slots__ = ()
    MIN_FIELDS = 8
    FIELDS = ("time", "latitude", "longitude", "mode", "satellites_used", "hdop", "altitude",
              "geoid_separation", "dgps_age", "dgps_station", "nav_status")
    time = _Field(_tod, 0)
    latitude = _Field(_lat, 1, 2)
    longitude = _Field(_lon, 3, 4)
    mode = _Field(_c, 5)
    satellites_used = _Field(_i, 6)
    hdop = _Field(_f, 7)
    altitude = _Field(_f, 8)
    geoid_separation = _Field(_f, 9)
    dgps_age = _Field(_f, 10)
    dgps_station = _Field(_c, 11)
    nav_status = _Field(_c, 12)

    @property
    def valid(self) -> bool:
        """True when some system has a fix (a mode letter other than 'N')."""
        m = self.fields[5]
        return bool(m) and any(c != "N" for c in m)


class GST(NmeaSentence):
    """Pseudorange error statistics, m: rms, error ellipse semi_major, semi_minor,
    orientation (rad clockwise from true north), 1-sigma latitude_error, longitude_error,
    altitude_error; time: s since midnight UTC."""

    __slots__ = ()
    MIN_FIELDS = 8
    FIELDS = ("time", "rms", "semi_major", "semi_minor", "orientation", "latitude_error",
              "longitude_error", "altitude_error")
    time = _Field(_tod, 0)
    rms = _Field(_f, 1)
    semi_major = _Field(_f, 2)
    semi_minor = _Field(_f, 3)
    orientation = _Field(_degrad, 4)
    latitude_error = _Field(_f, 5)
    longitude_error = _Field(_f, 6)
    altitude_error = _Field(_f, 7)


Sentence = NmeaSentence
"""What :func:`parse` returns (an :class:`NmeaSentence` subclass)."""

_TYPES: dict[str, type[NmeaSentence]] = {
    "GGA": GGA, "RMC": RMC, "GSA": GSA, "GSV": GSV, "VTG": VTG, "GLL": GLL, "ZDA": ZDA,
    "GNS": GNS, "GST": GST,
}

_HEX = frozenset("0123456789ABCDEFabcdef")


def _build(body: str, present: bool) -> NmeaSentence:
    """Make the sentence object from the text between '$' and '*' (checksum done)."""
    head, _, rest = body.partition(",")
    fields = rest.split(",") if rest or _ else []
    stype = head[2:]
    cls = _TYPES.get(stype)
    if cls is not None and head.isalnum():
        if len(fields) < cls.MIN_FIELDS:
            raise FrameError(
                f"{head} needs at least {cls.MIN_FIELDS} fields, got {len(fields)}"
            )
        return _tuple_new(cls, (head[:2], stype, fields, present))
    if head[0:1] == "P":  # proprietary: P + manufacturer + type; checksummed text may be free
        if not head.isalnum() and not present:
            raise FrameError(f"bad NMEA address field {head!r}")
        return _tuple_new(RawSentence, ("P", head[1:], fields, present))
    if len(head) < 3 or not head.isalnum() or not head.isascii():
        raise FrameError(f"bad NMEA address field {head!r}")
    return _tuple_new(RawSentence, (head[:2], head[2:], fields, present))


# What an address field ("GPGGA", "PGRME", ...) decodes to: (class, talker, sentence type,
# fewest fields). Only address fields whose outcome in _build does not depend on the checksum
# being present are kept. The table starts with the talker + type combinations of the typed
# sentences and other common address fields (so garbage cannot crowd them out) and learns
# others as they arrive, up to _HEADS_MAX entries in all, and only plausible ones: uppercase
# letters and digits, at most _HEAD_MAX_LEN characters (the longest in the gpsd corpus are 7,
# e.g. PMTK001, PSRF151; Quectel's PQTM... commands run to about 15), so neither the number
# nor the size of the keys can grow without limit. Any other address field takes the
# general path, with the same result.
_HeadInfo = tuple[type[NmeaSentence], str, str, int]
_HEADS: dict[str, _HeadInfo] = {}
_HEADS_MAX = 1024
_HEAD_MAX_LEN = 16
_UNSEEN: _HeadInfo = (RawSentence, "", "", sys.maxsize)  # default: fails any field count
# GPS, GLONASS, Galileo, BeiDou (two ids), QZSS (two ids), NavIC, multi-GNSS, integrated
# navigation, ECDIS, integrated instrumentation.
_SEED_TALKERS = ("GP", "GL", "GA", "GB", "BD", "GQ", "QZ", "GI", "GN", "IN", "EC", "II")
_SEED_OTHER = (  # common untyped address fields (all of them in the gpsd corpus)
    "GPRMB", "GPXTE", "GPBOD", "GPBWC", "GPAPB", "GPAAM", "GPRTE", "GPHDT", "GPGBS", "GNGBS",
    "GPGLC", "GPTXT", "GNTXT", "SDHDG", "SDDBT", "SDDPT", "SDVLW", "SDVHW", "SDMTW", "WIMWV",
    "WIMWD", "IIXDR", "PASHR", "PGRME", "PGRMM", "PGRMZ", "PUBX", "PSTI",
)


def _learn_head(head: str) -> _HeadInfo | None:
    """The table entry for ``head`` (same rules as :func:`_build`); None for address fields
    that :func:`_build` rejects or treats by checksum presence (left to it). The entry is
    kept for a plausible address field while the table has room."""
    stype = head[2:]
    cls = _TYPES.get(stype)
    info: _HeadInfo
    if cls is not None and head.isalnum():
        info = (cls, head[:2], stype, cls.MIN_FIELDS)
    elif head[0:1] == "P":
        if not head.isalnum():
            return None
        info = (RawSentence, "P", head[1:], 0)
    elif len(head) < 3 or not head.isalnum() or not head.isascii():
        return None
    else:
        info = (RawSentence, head[:2], stype, 0)
    if (len(head) <= _HEAD_MAX_LEN and head.isupper() and head.isascii()
            and len(_HEADS) < _HEADS_MAX):
        _HEADS[head] = info  # (all of them alphanumeric, see above)
    return info


def _seed_heads() -> None:
    """Put the typed sentences' address fields and other common ones into the table."""
    for head in (*(t + stype for t in _SEED_TALKERS for stype in _TYPES), *_SEED_OTHER):
        _learn_head(head)


def _make(body: str, present: bool) -> NmeaSentence:
    """:func:`_build` by table: one ``str.split`` and one dictionary look-up per sentence.

    Learns address fields it has not seen; falls back to :func:`_build` (which raises its
    FrameError) for anything unusual. :func:`parse` and the stream decoder inline the case
    of a known address field with enough fields.
    """
    parts = body.split(",")
    info = _HEADS.get(parts[0]) or _learn_head(parts[0])
    if info is None or len(parts) <= info[3]:
        return _build(body, present)  # a bad address field or too few fields: its error
    del parts[0]  # the fields after the address field, as body.partition + split gives them
    return _tuple_new(info[0], (info[1], info[2], parts, present))


_seed_heads()


def _parse_text(text: str, strict: bool) -> NmeaSentence:
    if not text or (text[0] != "$" and text[0] != "!"):
        raise FrameError(f"an NMEA sentence starts with '$' or '!', got {text[:20]!r}")
    if not text.isascii() or not text.isprintable():
        raise FrameError(f"NMEA sentence with non-text characters: {text[:40]!r}")
    star = text.rfind("*")
    if star >= 0:
        body = text[1:star]
        hh = text[star + 1 :]
        if len(hh) != 2 or hh[0] not in _HEX or hh[1] not in _HEX:
            raise ChecksumError(f"bad checksum field {hh!r} in {text!r}")
        actual = _xor_bytes(body.encode("ascii"))
        if actual != int(hh, 16):
            raise ChecksumError(
                f"checksum mismatch in {text!r}: sentence says {hh}, contents give {actual:02X}"
            )
        present = True
    else:
        if strict:
            raise ChecksumError(f"missing checksum in {text!r} (strict mode)")
        body = text[1:]
        present = False
    try:
        return _build(body, present)
    except FrameError as exc:
        raise FrameError(f"{exc} in {text!r}") from None


def parse(
    sentence: str | bytes | bytearray | memoryview, *, strict: bool = False
) -> NmeaSentence:
    """Decode one NMEA sentence.

    Args:
        sentence: the sentence, with or without the trailing CR/LF.
        strict: reject a sentence without a checksum (default: accept it and set
            ``checksum_present=False``). A checksum that is present is always verified.

    Returns:
        a typed sentence (GGA, RMC, GSA, GSV, VTG, GLL, ZDA, GNS, GST) or a
        :class:`RawSentence` for any other type. Typed fields decode when read.

    Raises:
        ChecksumError: the checksum does not match (or is missing with ``strict``).
        FrameError: not a sentence, a bad address field, or too few fields.
    """
    if isinstance(sentence, str):
        text = sentence.strip()
    elif isinstance(sentence, (bytes, bytearray, memoryview)):
        try:
            text = bytes(sentence).decode("ascii").strip()
        except UnicodeDecodeError:
            raise FrameError(f"non-ASCII NMEA sentence {bytes(sentence)[:40]!r}") from None
    else:
        raise FrameError(f"an NMEA sentence is str or bytes, got {type(sentence).__name__}")
    if not text.isascii():  # (constant time) _parse_text says why
        return _parse_text(text, strict)
    # Fast path: one compiled pass checks the framing, the characters and the checksum.
    # Anything it does not accept as is goes through _parse_text, which raises its error.
    star: int = _line_kernel(text.encode("ascii"))
    if star > 0:
        body = text[1:star]
        present = True
    elif star == _LINE_NO_STAR and not strict:
        body = text[1:]
        present = False
    else:
        return _parse_text(text, strict)
    parts = body.split(",")  # _make inlined for a known address field
    cls, talker, stype, least = _HEADS.get(parts[0], _UNSEEN)
    if len(parts) > least:
        del parts[0]
        return _tuple_new(cls, (talker, stype, parts, present))
    try:
        return _make(body, present)
    except FrameError as exc:
        raise FrameError(f"{exc} in {text!r}") from None


# --------------------------------------------------------------------------- stream framing
# Candidate flags written by the framing kernel.
_OK = 0  # '$' ... '*HH', checksum matches
_NO_CHECKSUM = 1  # '$' ... line end, no '*'
_BAD_CHECKSUM = 2  # '*HH' does not match
_TRUNCATED = 3  # cut by '$', a non-text byte, or a bad '*' field
_OVERLONG = 4  # longer than max_length


def _hexval(c: int) -> int:
    if 48 <= c <= 57:
        return c - 48
    if 65 <= c <= 70:
        return c - 55
    if 97 <= c <= 102:
        return c - 87
    return -1


_hexval_jit = njit(cache=True)(_hexval)


_LINE_NO_STAR = -2  # _line_kernel: a well-formed line without '*'


@njit(cache=True)
def _line_kernel(line: bytes) -> int:
    """Check one stripped sentence for :func:`parse`'s fast path.

    Returns the index of its ``*`` when the line starts with ``$`` or ``!``, holds only
    printable ASCII (32..126), ends ``*HH`` at its only-or-last ``*`` and the checksum
    matches; ``_LINE_NO_STAR`` when it is such a line without any ``*``; -1 otherwise
    (anything else, including every error, is left to the general path).
    """
    n = len(line)
    if n == 0 or (line[0] != 36 and line[0] != 33):
        return -1
    x = 0
    star = -1
    at_star = 0
    for i in range(1, n):
        c = line[i]
        if c < 32 or c > 126:
            return -1
        if c == 42:  # '*': the last one counts, as in str.rfind
            star = i
            at_star = x
        x ^= c
    if star < 0:
        return _LINE_NO_STAR
    if star != n - 3:
        return -1
    h1 = _hexval_jit(line[n - 2])
    h2 = _hexval_jit(line[n - 1])
    if h1 < 0 or h2 < 0 or h1 * 16 + h2 != at_star:
        return -1
    return star


# What each byte does to a candidate in the framing kernel.
_PLAIN = 0  # printable text, part of the body
_STAR = 1  # '*', the checksum follows
_EOL = 2  # CR or LF, the end of a sentence without checksum
_CUT = 3  # '$' or '!' (a new candidate) or a non-text byte: truncates the candidate
_BYTE_KIND = np.full(256, _CUT, dtype=np.uint8)
_BYTE_KIND[32:127] = _PLAIN
_BYTE_KIND[ord("*")] = _STAR
_BYTE_KIND[[10, 13]] = _EOL
_BYTE_KIND[[ord("$"), ord("!")]] = _CUT


@njit(cache=True)
def _frame_kernel(
    buf: npt.NDArray[np.uint8],
    final: bool,
    max_length: int,
    mark: bool,
    rec: npt.NDArray[np.int64],
    lines: npt.NDArray[np.uint8],
) -> tuple[int, int, int, int, int, int, int]:
    """Find sentence candidates in ``buf``.

    Writes per candidate a record of three values into ``rec`` (the index of its ``$``; the
    end of its body, i.e. the index of ``*`` or of the line end; its flag) and, into
    ``lines``, lines ended by LF: the body (the text between ``$`` and ``*``) of a candidate
    whose checksum matched (flag ``_OK``); ``*`` and the body of one without checksum
    (``_NO_CHECKSUM``); ``**`` for any other candidate when ``mark`` is true, nothing when it
    is false. A body never holds ``*`` (that ends it), so a line starting with ``*`` is never
    a body. ``lines`` needs room for ``len(buf) + 2 * (len(rec) // 3) + 1`` bytes.

    Returns (candidates, consumed bytes, skipped bytes outside candidates, not counting
    CR/LF, bytes written to ``lines``, candidates with a checksum mismatch, candidates
    truncated or overlong, the bytes of these two kinds of candidates); candidates is -1
    when ``rec`` is too short. Bytes from ``consumed`` on are an unterminated candidate to
    keep for later.
    """
    n = buf.shape[0]
    kind = _BYTE_KIND
    k = 0
    i = 0
    w = 0  # write position in lines
    skipped = 0
    n_mismatch = 0
    n_cut = 0
    cut_bytes = 0
    cap = rec.shape[0] // 3
    while i < n:
        c = buf[i]
        if c != 36 and c != 33:  # neither '$' nor '!' (encapsulation, e.g. AIS)
            if c != 10 and c != 13:
                skipped += 1
            i += 1
            continue
        if k == cap:
            return -1, 0, 0, 0, 0, 0, 0
        start = i
        line = w  # the body is copied as it is scanned, and replaced unless it is _OK
        x = 0
        j = i + 1
        end = -1
        flag = _TRUNCATED
        nxt = -1  # where scanning resumes
        limit = start + max_length
        while j < n:
            d = buf[j]
            kd = kind[d]
            if kd == _PLAIN:
                x ^= d
                lines[w] = d
                w += 1
                j += 1
                if j > limit:
                    end = j
                    flag = _OVERLONG
                    nxt = j
                    break
                continue
            if kd == _STAR:
                if j + 2 >= n:  # the checksum digits have not arrived yet
                    if not final:
                        return k, start, skipped, line, n_mismatch, n_cut, cut_bytes
                    end = j
                    flag = _TRUNCATED
                    nxt = n
                    break
                h1 = _hexval_jit(buf[j + 1])
                h2 = _hexval_jit(buf[j + 2])
                end = j
                if h1 < 0 or h2 < 0:
                    flag = _TRUNCATED
                    nxt = j + 1
                else:
                    flag = _OK if (h1 * 16 + h2) == x else _BAD_CHECKSUM
                    nxt = j + 3
                break
            end = j
            flag = _NO_CHECKSUM if kd == _EOL else _TRUNCATED
            nxt = j
            break
        if end < 0:
            if final:
                end = n
                flag = _NO_CHECKSUM
                nxt = n
            else:  # wait for more bytes
                return k, start, skipped, line, n_mismatch, n_cut, cut_bytes
        if end - start > max_length:
            flag = _OVERLONG
        rec[3 * k] = start
        rec[3 * k + 1] = end
        rec[3 * k + 2] = flag
        k += 1
        i = nxt
        if flag == _NO_CHECKSUM:  # '*' before the body (all of buf[start + 1:end], copied)
            for m in range(w, line, -1):
                lines[m] = lines[m - 1]
            lines[line] = 42
            w += 1
        elif flag != _OK:
            w = line
            if flag == _BAD_CHECKSUM:
                n_mismatch += 1
                cut_bytes += end + 3 - start
            else:
                n_cut += 1
                cut_bytes += end - start
            if not mark:
                continue
            lines[w] = 42
            lines[w + 1] = 42
            w += 2
        lines[w] = 10
        w += 1
    return k, n, skipped, w, n_mismatch, n_cut, cut_bytes


class _Framed(NamedTuple):
    """What :func:`_frame` found in a buffer (see :func:`_frame_kernel`)."""

    rec: npt.NDArray[np.int64]  # start, body end and flag per candidate, flattened
    lines: list[str]  # the kernel's lines, without their LF
    consumed: int
    skipped: int  # bytes outside candidates (CR/LF excluded)
    mismatches: int  # candidates whose checksum did not match
    cut: int  # candidates truncated or overlong
    cut_bytes: int  # the bytes of the mismatched, truncated and overlong candidates


def _frame(buf: bytes | bytearray, final: bool, max_length: int, mark: bool) -> _Framed:
    """Run the framing kernel over ``buf`` (``mark``: a ``**`` line for each candidate that
    can be no sentence), see :func:`_frame_kernel`."""
    arr = np.frombuffer(buf, dtype=np.uint8)
    cap = len(buf) // 16 + 16  # candidates: NMEA sentences are longer than 16 bytes
    rec = np.empty(3 * cap, dtype=np.int64)
    lines = np.empty(len(buf) + 2 * cap + 1, dtype=np.uint8)
    k, consumed, skipped, w, mismatches, cut, cut_bytes = _frame_kernel(
        arr, final, max_length, mark, rec, lines
    )
    if k < 0:  # more candidates than that (runs of '$'): room for one per '$' or '!'
        cap = buf.count(b"$") + buf.count(b"!") + 1
        rec = np.empty(3 * cap, dtype=np.int64)
        lines = np.empty(len(buf) + 2 * cap + 1, dtype=np.uint8)
        k, consumed, skipped, w, mismatches, cut, cut_bytes = _frame_kernel(
            arr, final, max_length, mark, rec, lines
        )
    text = lines[:w].tobytes().decode("ascii").split("\n")
    del text[-1]  # after the last LF
    return _Framed(rec[: 3 * k], text, int(consumed), int(skipped), int(mismatches), int(cut),
                   int(cut_bytes))


def frame_candidates(
    buf: bytes | bytearray, *, final: bool = False, max_length: int = 255
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64], int, int]:
    """Typed wrapper of the framing kernel (whole buffer in one jitted call).

    Returns ``(starts, ends, flags, consumed, skipped)``: per candidate the index of its
    ``$``, the index of its ``*`` (or line end) and its flag (0 checksum ok, 1 no checksum,
    2 checksum mismatch, 3 truncated, 4 overlong); the number of bytes consumed (the rest is
    an unterminated candidate) and the bytes skipped outside candidates (CR/LF excluded).
    """
    if not isinstance(buf, (bytes, bytearray)):
        raise ConfigurationError(f"buf must be bytes, got {type(buf).__name__}")
    fr = _frame(buf, final, int(max_length), False)
    rec = fr.rec
    return rec[0::3].copy(), rec[1::3].copy(), rec[2::3].copy(), fr.consumed, fr.skipped


# --------------------------------------------------------------------------- stream decoder
@dataclass
class StreamStats:
    """Counters of a :class:`NmeaStreamDecoder`.

    Attributes:
        sentences: valid sentences decoded.
        checksum_failures: sentences whose checksum did not match (or was missing, strict).
        malformed: sentences framed correctly but with a bad address field or too few fields.
        truncated: candidates cut off by a new ``$`` or a non-text byte, or overlong.
        bytes_skipped: bytes that were not part of any valid sentence (CR/LF excluded).
        missing_checksum: valid sentences accepted without a checksum.
    """

    sentences: int = 0
    checksum_failures: int = 0
    malformed: int = 0
    truncated: int = 0
    bytes_skipped: int = 0
    missing_checksum: int = 0


class NmeaStreamDecoder:
    """Find and decode NMEA sentences in a raw byte stream.

    Feed bytes as they arrive (any chunking); :meth:`feed` returns the sentences completed so
    far. A sentence runs from ``$`` to ``*HH`` or, without a checksum, to CR or LF. Anything
    else is skipped and counted in :attr:`stats`: bytes outside sentences (binary protocols,
    NULs, comments), a candidate cut off by a new ``$`` or by a non-text byte (truncated),
    one longer than ``max_length``, bad checksums, bad address fields. Scanning restarts at
    every ``$``, so a valid sentence after garbage is never lost. Framing and checksums run
    in one numba-compiled pass over each chunk.

    Args:
        strict: reject sentences without a checksum (see :func:`parse`).
        max_length: longest accepted sentence in characters from ``$`` to ``*`` (NMEA allows
            79; receivers exceed it, so the default is 255).
        on_error: optional callback given a :class:`FrameError` for each rejected sentence.
    """

    def __init__(
        self,
        *,
        strict: bool = False,
        max_length: int = 255,
        on_error: Callable[[FrameError], object] | None = None,
    ) -> None:
        if not isinstance(max_length, int) or isinstance(max_length, bool) or max_length < 6:
            raise ConfigurationError(f"max_length must be an int >= 6, got {max_length!r}")
        self.strict = strict
        self.max_length = max_length
        self.on_error = on_error
        self.stats = StreamStats()
        self._partial = b""

    def reset(self) -> None:
        """Forget any partial sentence (its bytes count as skipped)."""
        self.stats.bytes_skipped += len(self._partial)
        self._partial = b""

    def feed(self, data: bytes | bytearray | memoryview) -> list[NmeaSentence]:
        """Consume ``data``; return the sentences completed by it, in order."""
        buf = self._partial + bytes(data) if self._partial else bytes(data)
        out = self._run(buf, final=False)
        return out

    def flush(self) -> list[NmeaSentence]:
        """End of stream: decode a final sentence that lacked its line end."""
        buf, self._partial = self._partial, b""
        return self._run(buf, final=True) if buf else []

    def decode(self, data: bytes | bytearray | memoryview) -> list[NmeaSentence]:
        """Decode a whole capture at once (feed + flush)."""
        return self.feed(data) + self.flush()

    def __call__(self, chunks: Iterable[bytes]) -> Iterator[NmeaSentence]:
        """Decode an iterable of byte chunks lazily."""
        for chunk in chunks:
            yield from self.feed(chunk)
        yield from self.flush()

    def _reject(self, exc: FrameError) -> None:
        if self.on_error is not None:
            self.on_error(exc)

    def _run(self, buf: bytes, final: bool) -> list[NmeaSentence]:
        stats = self.stats
        verbose = self.on_error is not None  # then every rejected candidate is reported
        fr = _frame(buf, final, self.max_length, verbose)
        stats.bytes_skipped += fr.skipped
        if not verbose:  # candidates that can be no sentence have no line: counted here
            stats.checksum_failures += fr.mismatches
            stats.truncated += fr.cut
            stats.bytes_skipped += fr.cut_bytes
        out: list[NmeaSentence] = []
        append = out.append
        strict = self.strict
        build = _build
        learn = _learn_head
        heads = _HEADS
        unseen = _UNSEEN
        new = _tuple_new
        info: _HeadInfo | None
        rejected: list[int] | None = None  # start, end, flag of each non-_OK candidate
        r = 0
        s = e = 0
        for line in fr.lines:
            # The common case, _make inlined: the checksum matched (a line starting with '*'
            # is no body and no address field), the address field is known and there are
            # enough fields.
            parts = line.split(",")
            cls, talker, stype, least = heads.get(parts[0], unseen)
            if len(parts) > least:
                del parts[0]
                append(new(cls, (talker, stype, parts, True)))
                continue
            if line[:1] != "*":  # checksum ok: a new or a bad address field, or too few fields
                try:
                    append(build(line, True))
                except FrameError as exc:
                    stats.malformed += 1
                    stats.bytes_skipped += len(line) + 4  # '$', body, '*HH'
                    self._reject(exc)
                    continue
                learn(parts[0])  # the next one takes the table (if the field is plausible)
                continue
            if verbose:  # the line's record, for the message
                if rejected is None:
                    recs = fr.rec.reshape(-1, 3)
                    rejected = recs[recs[:, 2] != _OK].ravel().tolist()
                s = rejected[r]
                e = rejected[r + 1]
                fl = rejected[r + 2]
                r += 3
                if fl != _NO_CHECKSUM:  # '**': a checksum mismatch, truncated or overlong
                    if fl == _BAD_CHECKSUM:
                        stats.bytes_skipped += e + 3 - s
                        stats.checksum_failures += 1
                        self._reject(ChecksumError(f"checksum mismatch in {buf[s:e + 3]!r}"))
                    else:
                        stats.bytes_skipped += e - s
                        stats.truncated += 1
                        kind = "overlong" if fl == _OVERLONG else "truncated"
                        self._reject(FrameError(f"{kind} sentence {buf[s:e][:80]!r}"))
                    continue
            # '*' and the body of a candidate without checksum (len(line): '$' and body)
            if not strict:
                head = parts[0][1:]
                info = heads.get(head)
                if info is not None and len(parts) > info[3]:  # _make(line[1:], False) inlined
                    del parts[0]
                    append(new(info[0], (info[1], info[2], parts, False)))
                else:
                    try:
                        append(build(line[1:], False))
                    except FrameError as exc:
                        stats.malformed += 1
                        stats.bytes_skipped += len(line)
                        self._reject(exc)
                        continue
                    learn(head)
                stats.missing_checksum += 1
                continue
            stats.checksum_failures += 1
            stats.bytes_skipped += len(line)
            if verbose:
                self._reject(ChecksumError(f"checksum missing (strict mode) in {buf[s:e]!r}"))
        stats.sentences += len(out)  # every sentence appended is a valid one
        self._partial = buf[fr.consumed:]
        if len(self._partial) > self.max_length + 3:  # cannot become a sentence any more
            stats.truncated += 1
            stats.bytes_skipped += len(self._partial)
            self._partial = b""
        return out

# --------------------------------------------------------------------------- fix assembler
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


@dataclass
class Epoch:
    """Everything one epoch's sentences said, merged.

    Attributes:
        time: time of day, s since midnight UTC (None if no sentence carried one).
        date: UTC date from RMC or ZDA.
        status: fix status; NO_FIX means latitude/longitude are None.
        quality: GGA fix quality (None without GGA).
        fix_type: GSA fix type (1 none, 2 2D, 3 3D).
        latitude, longitude: degrees, None without a valid fix.
        altitude: above mean sea level, m.
        geoid_separation: geoid above the ellipsoid, m.
        satellites_used: from GGA/GNS, else the number of GSA PRNs.
        hdop, vdop, pdop: dilutions of precision.
        speed: over ground, m/s. course: over ground, rad clockwise from true north.
        latitude_error, longitude_error, altitude_error: 1-sigma errors from GST, m.
        sentences: types that contributed, in arrival order.
        positions: the valid position each source sentence type gave (receivers round GGA,
            RMC and GLL positions differently, some even report different positions).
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
    _source_rank: int = 0

    @property
    def has_fix(self) -> bool:
        """True when the epoch holds a valid position."""
        return self.status != NavSatStatus.STATUS_NO_FIX and self.latitude is not None

    @property
    def timestamp(self) -> _dt.datetime | None:
        """UTC date and time, when both the date and the time of day are known."""
        if self.date is None or self.time is None:
            return None
        midnight = _dt.datetime(self.date.year, self.date.month, self.date.day,
                                tzinfo=_dt.UTC)
        return midnight + _dt.timedelta(seconds=self.time)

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
        """A JSON-ready summary (the ``mssr gps decode`` line)."""
        return {
            "time": format_time_of_day(self.time),
            "date": None if self.date is None else self.date.isoformat(),
            "lat": round(self.latitude, 9) if self.has_fix and self.latitude is not None
            else None,
            "lon": round(self.longitude, 9) if self.has_fix and self.longitude is not None
            else None,
            "alt": self.altitude if self.has_fix else None,
            "status": self.status.name,
            "quality": self.quality,
            "fix_type": self.fix_type,
            "satellites_used": self.satellites_used,
            "hdop": self.hdop,
            **self._other_positions(),
        }

    def _other_positions(self) -> dict[str, object]:
        if not self.has_fix:
            return {}
        main = (self.latitude, self.longitude)
        others = {k: [round(v[0], 9), round(v[1], 9)] for k, v in self.positions.items()
                  if v != main}
        return {"other_positions": others} if others else {}


class FixAssembler:
    """Merge the sentences of each epoch into an :class:`Epoch`.

    An epoch is the run of sentences sharing one time of day; sentences without a time
    (GSA, GSV, VTG, GLL of NMEA 1.5) join the current epoch. :meth:`add` returns the epoch a
    new time of day closes (or ``None``); :meth:`flush` returns the last one.

    The position comes from the most authoritative sentence that has one, GGA, then GNS, then
    RMC, then GLL. Status: GGA quality when a GGA came (quality 0 is no fix), else GNS mode,
    else RMC/GLL validity ('A' is a fix, 'V' is not). With NO_FIX the position is None.

    GSV sentences are collected in :attr:`satellites` (the last complete sky view). A
    sentence with a field that cannot be decoded is dropped and counted in :attr:`malformed`.
    """

    def __init__(self) -> None:
        self.malformed = 0
        self._cur: Epoch | None = None
        self._sky: dict[tuple[str, str | None], list[GSV]] = {}
        self._sky_done: dict[tuple[str, str | None], tuple[GSV, ...]] = {}
        self._sky_cache: tuple[SatelliteInView, ...] | None = ()
        self.sky_version = 0
        """Incremented each time a complete GSV set arrives."""
        self._last_date: _dt.date | None = None
        self._last_date_tod: float | None = None

    def add(self, s: Sentence) -> Epoch | None:
        """Take one sentence; return the epoch it closed, if any."""
        if isinstance(s, RawSentence):
            return None
        st = s.sentence_type
        try:
            t = getattr(s, "time", None) if st in _TIMED else None
        except FrameError:
            self.malformed += 1
            return None
        done: Epoch | None = None
        cur = self._cur
        if t is not None and cur is not None and cur.time is not None and t != cur.time:
            done = self._finish(cur)
            cur = None
        if cur is None:
            if isinstance(s, GSV):
                try:
                    self._gsv(s)
                except FrameError:
                    self.malformed += 1
                return done
            cur = self._cur = Epoch(time=t)
        elif cur.time is None and t is not None:
            cur.time = t
        try:
            self._merge(cur, s)
        except FrameError:
            self.malformed += 1
        return done

    def flush(self) -> Epoch | None:
        """Return the epoch being assembled (end of stream), if any."""
        cur, self._cur = self._cur, None
        return None if cur is None else self._finish(cur)

    def _finish(self, e: Epoch) -> Epoch:
        if e.date is None and self._last_date is not None:
            # An epoch without RMC/ZDA takes the last date, a day later if midnight passed.
            e.date = self._last_date
            if (e.time is not None and self._last_date_tod is not None
                    and e.time < self._last_date_tod - 43200.0):
                e.date = self._last_date + _dt.timedelta(days=1)
        elif e.date is not None:
            self._last_date, self._last_date_tod = e.date, e.time
        if e.status == NavSatStatus.STATUS_NO_FIX:
            e.latitude = e.longitude = None
            e.positions.clear()
        self._cur = None
        return e

    def _gsv(self, s: GSV) -> None:
        # One sky per talker and signal (multi-GNSS receivers send a GSV set for each).
        number, count = s.message_number, s.message_count
        key = (s.talker, s.signal_id)
        if number in (None, 1) or key not in self._sky:
            self._sky[key] = []
        self._sky[key].append(s)
        if number is None or number == count:
            self._sky_done[key] = tuple(self._sky[key])
            self._sky_cache = None
            self.sky_version += 1

    @property
    def satellites(self) -> tuple[SatelliteInView, ...]:
        """The satellites of the last complete GSV set of each talker (and signal), decoded
        on first access; a GSV with an undecodable satellite is left out and counted in
        :attr:`malformed`."""
        if self._sky_cache is None:
            sats: list[SatelliteInView] = []
            for msgs in self._sky_done.values():
                for msg in msgs:
                    try:
                        sats.extend(msg.satellites)
                    except FrameError:
                        self.malformed += 1
            self._sky_cache = tuple(sats)
        return self._sky_cache

    def _position(
        self, e: Epoch, rank: int, src: str, lat: float | None, lon: float | None
    ) -> None:
        if lat is None or lon is None:
            return
        e.positions[src] = (lat, lon)
        if rank >= e._source_rank:
            e.latitude, e.longitude, e._source_rank = lat, lon, rank

    def _merge(self, e: Epoch, s: Sentence) -> None:
        # Each branch decodes every field it needs before changing the epoch, so a bad
        # field (FrameError) leaves the epoch as it was.
        if isinstance(s, GGA):
            q, lat, lon = s.quality, s.latitude, s.longitude
            alt, sep, sats, hdop = s.altitude, s.geoid_separation, s.satellites_used, s.hdop
            e.quality = q
            e.status = status_from_quality(q)
            if q:
                self._position(e, 4, "GGA", lat, lon)
            if alt is not None:
                e.altitude = alt
            if sep is not None:
                e.geoid_separation = sep
            e.satellites_used = sats
            if hdop is not None:
                e.hdop = hdop
        elif isinstance(s, RMC):
            date, speed, course, valid = s.date, s.speed, s.course, s.valid
            lat, lon = (s.latitude, s.longitude) if valid else (None, None)
            if date is not None:
                e.date = date
            if speed is not None:
                e.speed = speed
            if course is not None:
                e.course = course
            if valid:
                self._position(e, 2, "RMC", lat, lon)
                if e.quality is None and "GNS" not in e.sentences:
                    e.status = max(e.status, NavSatStatus.STATUS_FIX)
        elif isinstance(s, GLL):
            if s.valid:
                lat, lon = s.latitude, s.longitude
                self._position(e, 1, "GLL", lat, lon)
                if e.quality is None and "GNS" not in e.sentences:
                    e.status = max(e.status, NavSatStatus.STATUS_FIX)
        elif isinstance(s, GNS):
            valid, mode = s.valid, s.mode
            lat, lon = (s.latitude, s.longitude) if valid else (None, None)
            alt, sep, sats, hdop = s.altitude, s.geoid_separation, s.satellites_used, s.hdop
            if valid:
                self._position(e, 3, "GNS", lat, lon)
                if e.quality is None:
                    st = NavSatStatus.STATUS_FIX
                    for c in mode or "":
                        st = max(st, _GNS_STATUS.get(c, NavSatStatus.STATUS_FIX))
                    e.status = st
            if e.altitude is None:
                e.altitude = alt
            if e.geoid_separation is None:
                e.geoid_separation = sep
            if e.satellites_used is None:
                e.satellites_used = sats
            if e.hdop is None:
                e.hdop = hdop
        elif isinstance(s, GSA):
            fix_type, hdop, pdop, vdop, prns = s.fix_type, s.hdop, s.pdop, s.vdop, s.prns
            e.fix_type = fix_type
            if e.hdop is None:
                e.hdop = hdop
            if pdop is not None:
                e.pdop = pdop
            if vdop is not None:
                e.vdop = vdop
            if e.satellites_used is None and prns:
                e.satellites_used = len(prns)
        elif isinstance(s, VTG):
            speed, course = s.speed, s.course_true
            if e.speed is None:
                e.speed = speed
            if e.course is None:
                e.course = course
        elif isinstance(s, ZDA):
            d = s.date
            if d is not None:
                e.date = d
        elif isinstance(s, GST):
            errs = (s.latitude_error, s.longitude_error, s.altitude_error)
            e.latitude_error, e.longitude_error, e.altitude_error = errs
        elif isinstance(s, GSV):
            self._gsv(s)
        e.sentences.append(s.sentence_type)

    def feed(self, sentences: Iterable[Sentence]) -> list[Epoch]:
        """Add many sentences; return the epochs they closed."""
        out = []
        for s in sentences:
            e = self.add(s)
            if e is not None:
                out.append(e)
        return out


def gpsd_delay_cookie(data: bytes) -> bytes | None:
    """The delay-cookie character a gpsd regression log declares in its header, if any.

    gpsd test logs may start with ``# Delay-Cookie: | 0.01``: the character (here ``|``)
    marks write boundaries inside the data and is not part of what the receiver sent.
    """
    for line in data.split(b"\n", 64)[:64]:
        if not line.startswith(b"#"):
            continue
        key, _, value = line[1:].partition(b":")
        if key.strip().lower() == b"delay-cookie":
            parts = value.split()
            if parts and len(parts[0]) == 1:
                return parts[0]
    return None


def decode_capture(
    data: bytes, *, strict: bool = False, max_length: int = 255
) -> tuple[list[Epoch], NmeaStreamDecoder]:
    """Decode a whole capture into fix epochs.

    A gpsd-style delay cookie declared in the header (see :func:`gpsd_delay_cookie`) is
    removed first; comment lines are skipped like any other non-NMEA bytes.

    Returns:
        the epochs in order, and the decoder (for its :attr:`~NmeaStreamDecoder.stats`).
    """
    cookie = gpsd_delay_cookie(data)
    if cookie is not None:
        data = data.replace(cookie, b"")
    dec = NmeaStreamDecoder(strict=strict, max_length=max_length)
    asm = FixAssembler()
    epochs = asm.feed(dec.decode(data))
    last = asm.flush()
    if last is not None:
        epochs.append(last)
    return epochs, dec
