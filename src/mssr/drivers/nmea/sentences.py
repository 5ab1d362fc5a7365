"""NMEA 0183 sentences: the typed sentence classes, the checksum and the framing helper.

Sentences are tuples underneath (talker, sentence type, field texts, checksum present);
their typed fields decode lazily, when read, and a field that cannot be decoded raises
:class:`~mssr.errors.FrameError` naming it. Units: positions in degrees (WGS84, north and
east positive), altitudes and errors in metres, speeds in m/s, angles of satellites and
courses in radians (clockwise from true north, as NMEA gives them), times of day in seconds
since midnight UTC.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Callable, Sequence
from typing import Any, Generic, Self, TypeVar, cast, overload

from mssr._validate import check_str
from mssr.errors import ConfigurationError, FrameError
from mssr.messages import SatelliteInView

__all__ = [
    "GGA",
    "GLL",
    "GNS",
    "GSA",
    "GST",
    "GSV",
    "KNOT",
    "RMC",
    "SENTENCE_TYPES",
    "VTG",
    "ZDA",
    "ChecksumError",
    "NmeaSentence",
    "RawSentence",
    "Sentence",
    "checksum",
    "format_sentence",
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
    elif isinstance(body, (bytes, bytearray, memoryview)):
        data = bytes(body)
    else:
        raise ConfigurationError(f"body must be str or bytes, got {type(body).__name__}")
    return _xor_bytes(data)


def format_sentence(body: str) -> bytes:
    """Frame ``body`` (e.g. ``"GPGGA,..."``) as ``$body*HH\\r\\n`` bytes."""
    check_str(body, "body", empty=True)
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


class _FixFields(NmeaSentence):
    """The fields GGA and GNS share, at the same places."""

    __slots__ = ()
    time = _Field(_tod, 0)
    latitude = _Field(_lat, 1, 2)
    longitude = _Field(_lon, 3, 4)
    satellites_used = _Field(_i, 6)
    hdop = _Field(_f, 7)
    altitude = _Field(_f, 8)


class GGA(_FixFields):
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
    quality = _Field(_i, 5)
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


class GNS(_FixFields):
    """Multi-constellation fix: time (s since midnight UTC), latitude/longitude (degrees),
    mode (one letter per system: N no fix, A autonomous, D differential, P precise, R RTK,
    F float RTK, E estimated, M manual, S simulator), satellites_used, hdop, altitude (MSL,
    m), geoid_separation (m), dgps_age (s), dgps_station, nav_status (NMEA 4.1)."""

    __slots__ = ()
    MIN_FIELDS = 8
    FIELDS = ("time", "latitude", "longitude", "mode", "satellites_used", "hdop", "altitude",
              "geoid_separation", "dgps_age", "dgps_station", "nav_status")
    mode = _Field(_c, 5)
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

SENTENCE_TYPES: dict[str, type[NmeaSentence]] = {
    "GGA": GGA, "RMC": RMC, "GSA": GSA, "GSV": GSV, "VTG": VTG, "GLL": GLL, "ZDA": ZDA,
    "GNS": GNS, "GST": GST,
}
"""The typed sentence classes by sentence type (do not modify)."""
