"""Parsing one NMEA sentence: :func:`parse`, the address-field table and the general path.

:func:`parse` checks a line's framing, characters and checksum in one compiled call
(:func:`~mssr.drivers.nmea.framing.line_kernel`) and builds the sentence through the
:class:`AddressTable` (one ``str.split`` and one dictionary look-up per sentence). Anything
unusual takes the general path (:func:`parse_text`, :func:`build_sentence`), which raises
the error that says what is wrong; both paths give the same result for every input.
"""

from __future__ import annotations

import re
import sys
from typing import Final

from mssr.drivers.nmea.framing import LINE_NO_STAR, line_kernel
from mssr.drivers.nmea.sentences import (
    SENTENCE_TYPES,
    ChecksumError,
    NmeaSentence,
    RawSentence,
    checksum,
)
from mssr.errors import FrameError

__all__ = [
    "ADDRESS_TABLE",
    "AddressTable",
    "HeadInfo",
    "bare_address_ok",
    "build_sentence",
    "parse",
    "parse_text",
]

_tuple_new = tuple.__new__
_HEX = frozenset("0123456789ABCDEFabcdef")

HeadInfo = tuple[type[NmeaSentence], str, str, int]
"""What an address field decodes to: (class, talker, sentence type, fewest fields)."""

# GPS, GLONASS, Galileo, BeiDou (two ids), QZSS (two ids), NavIC, multi-GNSS, integrated
# navigation, ECDIS, integrated instrumentation.
_SEED_TALKERS = ("GP", "GL", "GA", "GB", "BD", "GQ", "QZ", "GI", "GN", "IN", "EC", "II")
_SEED_OTHER = (  # common untyped address fields (all of them in the gpsd corpus)
    "GPRMB", "GPXTE", "GPBOD", "GPBWC", "GPAPB", "GPAAM", "GPRTE", "GPHDT", "GPGBS", "GNGBS",
    "GPGLC", "GPTXT", "GNTXT", "SDHDG", "SDDBT", "SDDPT", "SDVLW", "SDVHW", "SDMTW", "WIMWV",
    "WIMWD", "IIXDR", "PASHR", "PGRME", "PGRMM", "PGRMZ", "PUBX", "PSTI",
)


#: the address field a sentence without checksum needs: a talker (two letters) and a type
#: (three), or ``P``, a manufacturer (three letters) and the maker's own type
_BARE_ADDRESS: Final = re.compile(r"[A-Z]{5}|P[A-Z]{3}[A-Z0-9]*")


def bare_address_ok(head: str) -> bool:
    """True when ``head`` is an address field a sentence without checksum may carry
    (:data:`_BARE_ADDRESS`): with nothing to vouch for the framing, random bytes such as
    ``$wjj`` are no sentence."""
    return _BARE_ADDRESS.fullmatch(head) is not None


def _check_bare(head: str, present: bool) -> None:
    """Raise FrameError when a sentence without checksum has no valid address field."""
    if not present and not bare_address_ok(head):
        shown = repr(head) if len(head) <= 40 else f"{head[:40]!r}... ({len(head)} characters)"
        raise FrameError(f"bad NMEA address field {shown} for a sentence without checksum "
                         "(needs talker + type, e.g. GPGGA, or P + maker)")


def build_sentence(body: str, present: bool) -> NmeaSentence:
    """The general path: the sentence object from the text between ``$`` and ``*``.

    ``present`` says whether a checksum came (and matched). With a checksum any talker id
    is accepted and a proprietary sentence (``P`` + manufacturer + type) is a
    :class:`RawSentence` whatever its address field holds; without one the address field
    must be a talker + type (five uppercase letters, ``GPGGA``) or ``P`` + a manufacturer
    (``PGRME``, ``PUBX``, ``PMTK001``).

    Raises:
        FrameError: a bad address field, or fewer fields than the sentence type needs.
    """
    head, _, rest = body.partition(",")
    fields = rest.split(",") if rest or _ else []
    stype = head[2:]
    cls = SENTENCE_TYPES.get(stype)
    if cls is not None and head.isalnum():
        _check_bare(head, present)
        if len(fields) < cls.MIN_FIELDS:
            raise FrameError(
                f"{head} needs at least {cls.MIN_FIELDS} fields, got {len(fields)}"
            )
        return _tuple_new(cls, (head[:2], stype, fields, present))
    if head[0:1] == "P":  # proprietary: P + manufacturer + type, passed through as it is
        _check_bare(head, present)
        return _tuple_new(RawSentence, ("P", head[1:], fields, present))
    if len(head) < 3 or not head.isalnum() or not head.isascii():
        raise FrameError(f"bad NMEA address field {head!r}")
    _check_bare(head, present)
    return _tuple_new(RawSentence, (head[:2], head[2:], fields, present))


class AddressTable:
    """What each address field (``"GPGGA"``, ``"PGRME"``, ...) decodes to, for the fast paths.

    :attr:`entries` maps an address field to its :data:`HeadInfo`. Only address fields
    whose outcome in :func:`build_sentence` does not depend on the checksum being present are
    kept (a sentence without checksum also needs :func:`bare_address_ok`, checked before a
    look-up). The table starts with the talker + type combinations of the typed sentences and
    other common address fields (so garbage cannot crowd them out) and learns others as they
    arrive, up to :attr:`max_entries`, and only plausible ones: uppercase letters and digits,
    at most :attr:`max_length` characters (the longest in the gpsd corpus are 7, e.g.
    PMTK001; Quectel's PQTM... commands run to about 15), so neither the number nor the size
    of the keys can grow without limit. Any other address field takes the general path, with
    the same result.
    """

    UNSEEN: HeadInfo = (RawSentence, "", "", sys.maxsize)
    """The look-up default: fails any field count, so the caller takes the general path."""

    def __init__(self, max_entries: int = 1024, max_length: int = 16) -> None:
        self.max_entries = max_entries
        self.max_length = max_length
        self.entries: dict[str, HeadInfo] = {}

    def learn(self, head: str) -> HeadInfo | None:
        """The entry for ``head`` (same rules as :func:`build_sentence`); None for address
        fields that it rejects or treats by checksum presence. The entry is kept for a
        plausible address field while the table has room."""
        stype = head[2:]
        cls = SENTENCE_TYPES.get(stype)
        info: HeadInfo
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
        entries = self.entries
        if (len(head) <= self.max_length and head.isupper() and head.isascii()
                and len(entries) < self.max_entries):
            entries[head] = info  # (all of them alphanumeric, see above)
        return info

    def seed(self) -> None:
        """Put the typed sentences' address fields and other common ones into the table."""
        for head in (*(t + st for t in _SEED_TALKERS for st in SENTENCE_TYPES), *_SEED_OTHER):
            self.learn(head)

    def make(self, body: str, present: bool) -> NmeaSentence:
        """:func:`build_sentence` by table: one ``str.split`` and one look-up per sentence.

        Learns address fields it has not seen; falls back to :func:`build_sentence` (which
        raises its FrameError) for anything unusual. :func:`parse` and the stream decoder
        inline the case of a known address field with enough fields.
        """
        parts = body.split(",")
        info = self.entries.get(parts[0]) or self.learn(parts[0])
        if info is None or len(parts) <= info[3] or not (present or bare_address_ok(parts[0])):
            return build_sentence(body, present)  # a bad address field or too few fields
        del parts[0]  # the fields after the address field, as partition + split gives them
        return _tuple_new(info[0], (info[1], info[2], parts, present))


ADDRESS_TABLE = AddressTable()
"""The table :func:`parse` and every stream decoder share."""
ADDRESS_TABLE.seed()
_UNSEEN = AddressTable.UNSEEN


def parse_text(text: str, strict: bool) -> NmeaSentence:
    """The general path of :func:`parse` for a stripped ``str`` sentence (every check in
    Python, each failure with its own message)."""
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
        actual = checksum(body)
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
        return build_sentence(body, present)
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
        :class:`RawSentence` for any other type (other talkers' sentences, proprietary
        ``P...`` ones). Typed fields decode when read.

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
    if not text.isascii():  # (constant time) parse_text says why
        return parse_text(text, strict)
    # Fast path: one compiled pass checks the framing, the characters and the checksum.
    # Anything it does not accept as is goes through parse_text, which raises its error.
    star: int = line_kernel(text.encode("ascii"))
    if star > 0:
        body = text[1:star]
        present = True
    elif star == LINE_NO_STAR and not strict:
        body = text[1:]
        present = False
    else:
        return parse_text(text, strict)
    parts = body.split(",")  # AddressTable.make inlined for a known address field
    cls, talker, stype, least = ADDRESS_TABLE.entries.get(parts[0], _UNSEEN)
    if len(parts) > least and (present or bare_address_ok(parts[0])):
        del parts[0]
        return _tuple_new(cls, (talker, stype, parts, present))
    try:
        return ADDRESS_TABLE.make(body, present)
    except FrameError as exc:
        raise FrameError(f"{exc} in {text!r}") from None
