"""The NMEA byte-stream decoder: every valid sentence in a raw stream, garbage counted.

Framing and checksums run in one numba kernel pass per chunk
(:func:`~mssr.drivers.nmea.framing.frame_kernel`); the bodies it copies out become
sentences through the shared :data:`~mssr.drivers.nmea.parser.ADDRESS_TABLE`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from mssr._validate import check_bool, check_int
from mssr.drivers.nmea.framing import BAD_CHECKSUM, NO_CHECKSUM, OK, OVERLONG, frame
from mssr.drivers.nmea.parser import (
    ADDRESS_TABLE,
    AddressTable,
    HeadInfo,
    bare_address_ok,
    build_sentence,
)
from mssr.drivers.nmea.sentences import ChecksumError, NmeaSentence
from mssr.errors import ConfigurationError, FrameError

__all__ = ["NmeaStreamDecoder", "StreamStats"]

_tuple_new = tuple.__new__


@dataclass(frozen=True, slots=True)
class StreamStats:
    """A snapshot of a :class:`NmeaStreamDecoder`'s counters.

    Attributes:
        sentences: valid sentences decoded.
        checksum_failures: sentences whose checksum did not match (or was missing, strict).
        malformed: sentences framed correctly but with a bad address field or too few fields.
        truncated: candidates cut off by a new ``$``, a non-text byte or the end of the
            stream (no checksum and no line end), or overlong.
        bytes_skipped: bytes that were not part of any valid sentence (CR/LF excluded).
        missing_checksum: valid sentences accepted without a checksum.
    """

    sentences: int = 0
    checksum_failures: int = 0
    malformed: int = 0
    truncated: int = 0
    bytes_skipped: int = 0
    missing_checksum: int = 0

    @property
    def messages(self) -> int:
        """Valid sentences decoded (the same as :attr:`sentences`)."""
        return self.sentences

    @property
    def errors(self) -> int:
        """Candidates rejected: checksum failures, malformed and truncated ones."""
        return self.checksum_failures + self.malformed + self.truncated


class _Counts:
    """The decoder's running counters (mutable; :class:`StreamStats` is their snapshot)."""

    __slots__ = ("bytes_skipped", "checksum_failures", "malformed", "missing_checksum",
                 "sentences", "truncated")

    def __init__(self) -> None:
        self.sentences = 0
        self.checksum_failures = 0
        self.malformed = 0
        self.truncated = 0
        self.bytes_skipped = 0
        self.missing_checksum = 0

    def snapshot(self) -> StreamStats:
        return StreamStats(self.sentences, self.checksum_failures, self.malformed,
                           self.truncated, self.bytes_skipped, self.missing_checksum)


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
        self.strict = check_bool(strict, "strict")
        self.max_length = check_int(max_length, "max_length", min=6)
        self.on_error = on_error
        self._counts = _Counts()
        self._partial = b""

    @property
    def stats(self) -> StreamStats:
        """The counters so far (a frozen snapshot)."""
        return self._counts.snapshot()

    def reset(self) -> None:
        """Forget any partial sentence (its bytes count as skipped)."""
        self._counts.bytes_skipped += len(self._partial)
        self._partial = b""

    def feed(self, data: bytes | bytearray | memoryview) -> list[NmeaSentence]:
        """Consume ``data``; return the sentences completed by it, in order.

        Raises:
            ConfigurationError: ``data`` is not bytes-like.
        """
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise ConfigurationError(f"data must be bytes, got {type(data).__name__}")
        return self._run(self._partial + bytes(data) if self._partial else bytes(data),
                         final=False)

    def flush(self) -> list[NmeaSentence]:
        """End of stream: decode a final sentence that lacked its line end (one that lacks
        its checksum too is cut off: counted in ``truncated``, not returned)."""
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
        stats = self._counts
        verbose = self.on_error is not None  # then every rejected candidate is reported
        fr = frame(buf, final, self.max_length, verbose)
        stats.bytes_skipped += fr.skipped
        if not verbose:  # candidates that can be no sentence have no line: counted here
            stats.checksum_failures += fr.mismatches
            stats.truncated += fr.cut
            stats.bytes_skipped += fr.cut_bytes
        out: list[NmeaSentence] = []
        append = out.append
        strict = self.strict
        build = build_sentence
        bare_ok = bare_address_ok
        table = ADDRESS_TABLE
        learn = table.learn
        heads = table.entries
        unseen = AddressTable.UNSEEN
        new = _tuple_new
        info: HeadInfo | None
        rejected: list[int] | None = None  # start, end, flag of each non-OK candidate
        r = 0
        s = e = 0
        for line in fr.lines:
            # The common case, AddressTable.make inlined: the checksum matched (a line
            # starting with '*' is no body and no address field), the address field is known
            # and there are enough fields.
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
                    rejected = recs[recs[:, 2] != OK].ravel().tolist()
                s = rejected[r]
                e = rejected[r + 1]
                fl = rejected[r + 2]
                r += 3
                if fl != NO_CHECKSUM:  # '**': a checksum mismatch, truncated or overlong
                    if fl == BAD_CHECKSUM:
                        stats.bytes_skipped += e + 3 - s
                        stats.checksum_failures += 1
                        self._reject(ChecksumError(f"checksum mismatch in {buf[s:e + 3]!r}"))
                    else:
                        stats.bytes_skipped += e - s
                        stats.truncated += 1
                        kind = "overlong" if fl == OVERLONG else "truncated"
                        self._reject(FrameError(f"{kind} sentence {buf[s:e][:80]!r}"))
                    continue
            # '*' and the body of a candidate without checksum (len(line): '$' and body)
            if not strict:
                head = parts[0][1:]
                info = heads.get(head) if bare_ok(head) else None
                if info is not None and len(parts) > info[3]:  # table.make(line[1:], False)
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
