"""The NMEA framing kernels: every numba kernel of the codec, in this one module.

* :func:`line_kernel` checks one stripped sentence for :func:`~mssr.drivers.nmea.parse`'s
  fast path (framing characters, printable ASCII, checksum) in one compiled pass;
* :func:`frame_kernel` finds sentence candidates in a byte buffer for the stream decoder
  and copies the bodies of the good ones out, in one compiled pass per chunk;
* :func:`frame` and :func:`frame_candidates` are their typed wrappers.

The kernels are ``@njit(cache=True)`` and call only jitted functions of this module, so
numba's on-disk cache of this module can never hold code inlined from another file (editing
another module cannot leave a stale cache here, and this module's cache is invalidated by
numba whenever this file changes).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from numba import njit

from mssr._validate import check_int
from mssr.errors import ConfigurationError

__all__ = [
    "BAD_CHECKSUM",
    "LINE_NO_STAR",
    "NO_CHECKSUM",
    "OK",
    "OVERLONG",
    "TRUNCATED",
    "Framed",
    "frame",
    "frame_candidates",
    "frame_kernel",
    "line_kernel",
]

# Candidate flags written by the framing kernel.
OK = 0  # '$' ... '*HH', checksum matches
NO_CHECKSUM = 1  # '$' ... line end, no '*'
BAD_CHECKSUM = 2  # '*HH' does not match
TRUNCATED = 3  # cut by '$', a non-text byte, or a bad '*' field
OVERLONG = 4  # longer than max_length


def _hexval(c: int) -> int:
    if 48 <= c <= 57:
        return c - 48
    if 65 <= c <= 70:
        return c - 55
    if 97 <= c <= 102:
        return c - 87
    return -1


_hexval_jit = njit(cache=True)(_hexval)


LINE_NO_STAR = -2  # line_kernel: a well-formed line without '*'


@njit(cache=True)
def line_kernel(line: bytes) -> int:
    """Check one stripped sentence for :func:`parse`'s fast path.

    Returns the index of its ``*`` when the line starts with ``$`` or ``!``, holds only
    printable ASCII (32..126), ends ``*HH`` at its only-or-last ``*`` and the checksum
    matches; ``LINE_NO_STAR`` when it is such a line without any ``*``; -1 otherwise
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
        return LINE_NO_STAR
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
def frame_kernel(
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
    whose checksum matched (flag ``OK``); ``*`` and the body of one without checksum
    (``NO_CHECKSUM``); ``**`` for any other candidate when ``mark`` is true, nothing when it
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
        line = w  # the body is copied as it is scanned, and replaced unless it is OK
        x = 0
        j = i + 1
        end = -1
        flag = TRUNCATED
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
                    flag = OVERLONG
                    nxt = j
                    break
                continue
            if kd == _STAR:
                if j + 2 >= n:  # the checksum digits have not arrived yet
                    if not final:
                        return k, start, skipped, line, n_mismatch, n_cut, cut_bytes
                    end = j
                    flag = TRUNCATED
                    nxt = n
                    break
                h1 = _hexval_jit(buf[j + 1])
                h2 = _hexval_jit(buf[j + 2])
                end = j
                if h1 < 0 or h2 < 0:
                    flag = TRUNCATED
                    nxt = j + 1
                else:
                    flag = OK if (h1 * 16 + h2) == x else BAD_CHECKSUM
                    nxt = j + 3
                break
            end = j
            flag = NO_CHECKSUM if kd == _EOL else TRUNCATED
            nxt = j
            break
        if end < 0:
            if final:  # neither a checksum nor a line end: cut off, not a whole sentence
                end = n
                flag = TRUNCATED
                nxt = n
            else:  # wait for more bytes
                return k, start, skipped, line, n_mismatch, n_cut, cut_bytes
        if end - start > max_length:
            flag = OVERLONG
        rec[3 * k] = start
        rec[3 * k + 1] = end
        rec[3 * k + 2] = flag
        k += 1
        i = nxt
        if flag == NO_CHECKSUM:  # '*' before the body (all of buf[start + 1:end], copied)
            for m in range(w, line, -1):
                lines[m] = lines[m - 1]
            lines[line] = 42
            w += 1
        elif flag != OK:
            w = line
            if flag == BAD_CHECKSUM:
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


class Framed(NamedTuple):
    """What :func:`frame` found in a buffer (see :func:`frame_kernel`)."""

    rec: npt.NDArray[np.int64]  # start, body end and flag per candidate, flattened
    lines: list[str]  # the kernel's lines, without their LF
    consumed: int
    skipped: int  # bytes outside candidates (CR/LF excluded)
    mismatches: int  # candidates whose checksum did not match
    cut: int  # candidates truncated or overlong
    cut_bytes: int  # the bytes of the mismatched, truncated and overlong candidates


def frame(buf: bytes | bytearray, final: bool, max_length: int, mark: bool) -> Framed:
    """Run the framing kernel over ``buf`` (``mark``: a ``**`` line for each candidate that
    can be no sentence), see :func:`frame_kernel`."""
    arr = np.frombuffer(buf, dtype=np.uint8)
    cap = len(buf) // 16 + 16  # candidates: NMEA sentences are longer than 16 bytes
    rec = np.empty(3 * cap, dtype=np.int64)
    lines = np.empty(len(buf) + 2 * cap + 1, dtype=np.uint8)
    k, consumed, skipped, w, mismatches, cut, cut_bytes = frame_kernel(
        arr, final, max_length, mark, rec, lines
    )
    if k < 0:  # more candidates than that (runs of '$'): room for one per '$' or '!'
        cap = buf.count(b"$") + buf.count(b"!") + 1
        rec = np.empty(3 * cap, dtype=np.int64)
        lines = np.empty(len(buf) + 2 * cap + 1, dtype=np.uint8)
        k, consumed, skipped, w, mismatches, cut, cut_bytes = frame_kernel(
            arr, final, max_length, mark, rec, lines
        )
    text = lines[:w].tobytes().decode("ascii").split("\n")
    del text[-1]  # after the last LF
    return Framed(rec[: 3 * k], text, int(consumed), int(skipped), int(mismatches), int(cut),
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
    fr = frame(buf, bool(final), check_int(max_length, "max_length", min=6), False)
    rec = fr.rec
    return rec[0::3].copy(), rec[1::3].copy(), rec[2::3].copy(), fr.consumed, fr.skipped
