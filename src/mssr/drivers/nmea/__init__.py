"""NMEA 0183 codec: sentences, a byte-stream decoder and a fix assembler. No I/O.

Three layers, each usable on its own (the GPS driver, the GPS simulator, the ``mssr gps
decode`` command, the corpus check and the fuzz tests all share them); every public name is
importable from this package:

* :func:`parse` (:mod:`.parser`) turns one sentence (``str`` or ``bytes``) into a typed
  sentence (:mod:`.sentences`): :class:`GGA`, :class:`RMC`, :class:`GSA`, :class:`GSV`,
  :class:`VTG`, :class:`GLL`, :class:`ZDA`, :class:`GNS` or :class:`GST`; any other
  well-formed sentence (``$GPRMB``, proprietary ``$PGRME``, ...) becomes a
  :class:`RawSentence` with its talker, type and fields. Every talker id is accepted (GP,
  GN, GL, GA, GB, GQ, BD, QZ, ...). The checksum is verified whenever present (upper- or
  lowercase hex); a missing checksum is accepted and marked (``checksum_present=False``)
  unless ``strict=True``. Empty fields become ``None``. :func:`format_sentence` is the
  inverse framing helper (adds ``$``, ``*HH`` and CRLF). Sentences are tuples underneath;
  their typed fields decode lazily, when read.
* :class:`NmeaStreamDecoder` (:mod:`.stream`) takes raw bytes in chunks of any size and
  yields every valid sentence. It skips and counts garbage (NUL bytes, binary protocols,
  comments, truncated or overlong sentences, bad checksums) and never loses a valid
  sentence that follows garbage. Framing and checksums run in one numba kernel pass per
  chunk (:mod:`.framing`, the only module with kernels: :func:`frame_candidates`).
* :class:`FixAssembler` (:mod:`.epoch`) merges the sentences of one epoch into an
  :class:`Epoch`, which converts to a :class:`~mssr.messages.NavSatFix`.

Units: positions in degrees (WGS84, north and east positive), altitudes and errors in
metres, speeds in m/s, angles of satellites and courses in radians (azimuth and course
clockwise from true north, as NMEA gives them), times of day in seconds since midnight UTC.
"""

from __future__ import annotations

from mssr.drivers.nmea import sentences
from mssr.drivers.nmea.epoch import (
    AssemblerStats,
    Epoch,
    FixAssembler,
    fill_dates,
    format_time_of_day,
    status_from_quality,
    time_of,
)
from mssr.drivers.nmea.framing import frame_candidates
from mssr.drivers.nmea.parser import parse
from mssr.drivers.nmea.sentences import *  # noqa: F403  (its __all__, re-exported below)
from mssr.drivers.nmea.stream import NmeaStreamDecoder, StreamStats
from mssr.errors import FrameError
from mssr.messages import SatelliteInView

__all__ = [
    "AssemblerStats",
    "Epoch",
    "FixAssembler",
    "FrameError",
    "NmeaStreamDecoder",
    "SatelliteInView",
    "StreamStats",
    "fill_dates",
    "format_time_of_day",
    "frame_candidates",
    "parse",
    "status_from_quality",
    "time_of",
]
__all__ += sentences.__all__
