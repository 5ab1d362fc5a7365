"""numba kernels of the SICK LMS 2xx package: the codec's CRC, stream scan and value
decoding, and the 3D conversion of the pitching scanner.

Every kernel works on whole buffers in one call; the typed wrappers in :mod:`.frame`,
:mod:`.scan` and :mod:`.pitching` validate shapes and dtypes before calling them. Run with
``NUMBA_DISABLE_JIT=1`` to execute them as plain Python (for coverage).

Cache rule: every jitted function that another one calls lives in this file, and no kernel
here calls a jitted function of another file, so numba's on-disk cache (keyed by this
file's source) can never hold a kernel compiled with a stale copy of a callee.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Result codes of decode_b0_frame.
OK = 0
BAD_CRC = 1
BAD_LENGTH = 2
BAD_UNIT = 3


@njit(cache=True)
def crc16(buf: np.ndarray, start: int, stop: int) -> int:
    """SICK's CRC-16 over ``buf[start:stop]`` (uint8 array)."""
    crc = 0
    prev = 0
    for i in range(start, stop):
        b = int(buf[i])
        # Shift left; when bit 15 falls out, xor the polynomial 0x8005.
        crc = ((crc & 0x7FFF) << 1) ^ 0x8005 if crc & 0x8000 else (crc << 1) & 0xFFFF
        crc ^= b | (prev << 8)
        prev = b
    return crc & 0xFFFF


@njit(cache=True)
def decode_values(
    buf: np.ndarray,
    offset: int,
    n: int,
    value_bits: int,
    dazzle_bit: int,
    scale: float,
    values: np.ndarray,
    ranges: np.ndarray,
    flags: np.ndarray,
) -> None:
    """Split ``n`` little-endian 16-bit words at ``buf[offset:]`` into distance counts,
    flag bits and ranges in metres.

    ``values`` (uint16) get the distance counts, ``flags`` (uint8) the bits above
    ``value_bits``, ``ranges`` (float64) ``count * scale`` metres, or +inf for the
    "no return" code (full scale - 8), NaN for the other error codes (within 8 counts of
    full scale) and for a set dazzle flag (``dazzle_bit`` >= 0).
    """
    mask = (1 << value_bits) - 1
    no_return = mask - 8
    nan = math.nan
    inf = math.inf
    for i in range(n):
        j = offset + 2 * i
        word = int(buf[j]) | (int(buf[j + 1]) << 8)
        v = word & mask
        f = word >> value_bits
        values[i] = v
        flags[i] = f
        if dazzle_bit >= 0 and (f >> dazzle_bit) & 1:
            ranges[i] = nan
        elif v == no_return:
            ranges[i] = inf
        elif v > no_return:
            ranges[i] = nan
        else:
            ranges[i] = v * scale


@njit(cache=True)
def decode_b0_frame(
    buf: np.ndarray,
    value_bits: int,
    dazzle_bit: int,
    values: np.ndarray,
    ranges: np.ndarray,
    flags: np.ndarray,
) -> int:
    """Check a whole 0xB0 reply frame (length and CRC) and decode its values.

    ``values``, ``ranges`` and ``flags`` must hold at least the value count of the frame.
    Returns OK, BAD_CRC, BAD_LENGTH or BAD_UNIT; the count word is ``buf[5] | buf[6] << 8``.
    """
    total = buf.shape[0]
    if total < 10:
        return BAD_LENGTH
    length = int(buf[2]) | (int(buf[3]) << 8)
    if length + 6 != total:
        return BAD_LENGTH
    crc = int(buf[total - 2]) | (int(buf[total - 1]) << 8)
    if crc16(buf, 0, total - 2) != crc:
        return BAD_CRC
    word = int(buf[5]) | (int(buf[6]) << 8)
    n = word & 0x3FF
    if 1 + 2 + 2 * n > length or n > values.shape[0]:
        return BAD_LENGTH
    unit = word >> 14
    if unit == 0:
        scale = 0.01
    elif unit == 1:
        scale = 0.001
    else:
        return BAD_UNIT
    decode_values(buf, 7, n, value_bits, dazzle_bit, scale, values, ranges, flags)
    return OK


@njit(cache=True)
def pitching_to_xyz(
    alphas: np.ndarray,
    cos_beta: np.ndarray,
    sin_beta: np.ndarray,
    ranges: np.ndarray,
    dx: float,
    dy: float,
    dz: float,
    out: np.ndarray,
) -> int:
    """Convert a sweep of scans to points in the mount frame.

    ``alphas`` (S,) pitch per scan, rad; ``cos_beta``/``sin_beta`` (N,) of each beam's
    angle; ``ranges`` (S, N) metres; (dx, dy, dz) the mirror centre's offset from the pitch
    axis in the pitching frame, m. Point of beam j of scan i::

        u = R cos(beta) + dx;  v = R sin(beta) + dy;  w = dz
        x = cos(alpha) u + sin(alpha) w
        y = v
        z = -sin(alpha) u + cos(alpha) w

    Non-finite ranges (NaN, +inf) give no point. Writes rows of ``out`` (S*N, 3) and
    returns how many were written.
    """
    S = ranges.shape[0]
    N = ranges.shape[1]
    k = 0
    for i in range(S):
        ca = math.cos(alphas[i])
        sa = math.sin(alphas[i])
        wz_x = sa * dz
        wz_z = ca * dz
        for j in range(N):
            r = ranges[i, j]
            if not math.isfinite(r):
                continue
            u = r * cos_beta[j] + dx
            out[k, 0] = ca * u + wz_x
            out[k, 1] = r * sin_beta[j] + dy
            out[k, 2] = wz_z - sa * u
            k += 1
    return k


# -- stream decoding -----------------------------------------------------------------
# Results of frame_at (a candidate telegram at an STX).
INCOMPLETE = 0
IMPLAUSIBLE = -1
CRC_MISMATCH = -2
# Indices of the counters array of scan_stream.
C_ACKS = 0
C_NAKS = 1
C_SKIPPED = 2
C_CRC = 3
C_FRAMES = 4
#: Bytes a 0xB0 reply may carry after its values and before the status byte (real-time
#: indices of some firmware, UNCONFIRMED).
B0_EXTRA = 4


def crc_shift_table(max_bytes: int) -> np.ndarray:
    """``table[m, 0, v]`` / ``table[m, 1, v]``: X^m of the register holding ``v`` in its low /
    high byte, for m = 0 .. ``max_bytes`` (uint16, (max_bytes + 1, 2, 256)).

    The SICK CRC is linear: one step maps the register ``c`` to ``X(c) ^ t`` with
    ``X(c) = (c << 1) ^ (0x8005 if c & 0x8000)``, so the CRC of a window is a difference of
    two running registers (see :func:`scan_stream`), and X^m of a register is the xor of
    these two rows. Built with numpy (a few ms; the decoder builds it once per max_length).
    """
    rows = np.empty((max_bytes + 1, 16), np.int64)  # X^m(1 << b)
    row = np.left_shift(1, np.arange(16, dtype=np.int64))
    for m in range(max_bytes + 1):
        rows[m] = row
        top = (row & 0x8000) != 0
        row = np.where(top, ((row & 0x7FFF) << 1) ^ 0x8005, (row << 1) & 0xFFFF)
    v = np.arange(256, dtype=np.int64)
    table = np.zeros((max_bytes + 1, 2, 256), np.int64)
    for b in range(8):
        bit = ((v >> b) & 1)[None, :] != 0
        table[:, 0, :] ^= np.where(bit, rows[:, b][:, None], 0)
        table[:, 1, :] ^= np.where(bit, rows[:, b + 8][:, None], 0)
    return table.astype(np.uint16)


@njit(cache=True, inline="always")
def _shift(table: np.ndarray, m: int, v: int) -> int:
    """X^m(v): the register ``v`` after ``m`` zero steps."""
    return int(table[m, 0, v & 0xFF]) ^ int(table[m, 1, v >> 8])


@njit(cache=True, inline="always")
def _skip(buf: np.ndarray, start: int, stop: int, counts: np.ndarray) -> None:
    for i in range(start, stop):
        b = buf[i]
        if b == 0x06:
            counts[C_ACKS] += 1
        elif b == 0x15:
            counts[C_NAKS] += 1
        else:
            counts[C_SKIPPED] += 1


@njit(cache=True)
def scan_stream(
    buf: np.ndarray, address: int, max_length: int, reply_len: np.ndarray,
    request_len: np.ndarray, table: np.ndarray, frames: np.ndarray, counts: np.ndarray,
    settle: bool,
) -> int:
    """Find the telegrams in ``buf`` (uint8) in one pass, in time linear in its length.

    Writes (start, total length) of each telegram found to ``frames`` ((len(buf)//7+1, 2)
    int64) and adds to ``counts`` (ACK and NAK bytes and other bytes skipped, CRC
    mismatches of plausible candidates, telegrams found). Returns how many leading bytes
    are done; the rest starts with an incomplete plausible telegram, kept for the next call.

    A candidate at an STX is plausible when its address byte is ``address`` (+ 0x80 for a
    reply; any with ``address`` -1), LEN is 1..max_length and within the bounds of its
    command (``reply_len`` / ``request_len``: (256, 2) min and max LEN, min -1 for a code
    that is refused), and a 0xB0 reply's LEN agrees with its count word. A plausible
    complete candidate whose CRC matches is a telegram, taken whole; an implausible or
    CRC-mismatching one costs one byte (a telegram may start inside it); an incomplete one
    waits for more bytes unless a complete telegram starts later in the buffer (which proves
    it garbage: the bytes up to that telegram are skipped). A telegram found is searched for
    a complete telegram starting inside it; if there is one, the outer one was garbage that
    matched a CRC by chance (1 in 65536) and the inner one takes its place, so such a
    collision costs no valid telegram; while an inner candidate has its plausible header but
    not its body, the outer one waits for more bytes, unless ``settle`` (no more bytes are
    coming: the line is quiet, the capture ended), which takes the outer one.

    Each CRC costs O(1): with ``reg[k]`` the running register after the first k bytes (each
    step xoring ``b | prev << 8``), the CRC of ``buf[j:j+m]`` is
    ``reg[j+m] ^ X^(m-1)(X(reg[j]) ^ buf[j-1] << 8)`` (the last term because a telegram's
    first byte has prev 0), X^(m-1) looked up in ``table`` (:func:`crc_shift_table`).
    """
    n = buf.shape[0]
    reg = np.empty(n + 1, np.uint16)
    c = 0
    prev = 0
    reg[0] = 0
    for k in range(n):
        b = int(buf[k])
        c = ((c & 0x7FFF) << 1) ^ 0x8005 if c & 0x8000 else (c << 1) & 0xFFFF
        c ^= b | (prev << 8)
        prev = b
        reg[k + 1] = c
    i = 0  # bytes before i are done (taken or counted)
    pend = -1  # the first incomplete plausible candidate, while looking ahead
    cand = -1  # a telegram found, while looking inside it for one that supersedes it
    cand_end = 0
    undecided = False
    found = 0
    j = 0
    while True:
        limit = cand_end if cand >= 0 else n
        while j < limit and buf[j] != 0x02:
            j += 1
        if j >= limit:
            if cand < 0:
                break
            _skip(buf, i, cand, counts)  # garbage before it (or a superseded candidate)
            frames[found, 0] = cand
            frames[found, 1] = cand_end - cand
            found += 1
            pend = -1
            i = cand_end
            j = i
            cand = -1
            continue
        # -- the candidate at j: r > 0 its length, else INCOMPLETE/IMPLAUSIBLE/CRC_MISMATCH
        r = INCOMPLETE
        header = False  # the whole header was there and plausible (only the body missing)
        avail = n - j
        if avail >= 2:
            a = int(buf[j + 1])
            if address >= 0 and (a & 0x7F) != address:
                r = IMPLAUSIBLE
            elif avail >= 4:
                length = int(buf[j + 2]) | (int(buf[j + 3]) << 8)
                if length == 0 or length > max_length:
                    r = IMPLAUSIBLE
                elif avail >= 5:
                    cmd = int(buf[j + 4])
                    if a & 0x80:
                        lo = int(reply_len[cmd, 0])
                        hi = int(reply_len[cmd, 1])
                    else:
                        lo = int(request_len[cmd, 0])
                        hi = int(request_len[cmd, 1])
                    if lo < 0 or length < lo or length > hi:
                        r = IMPLAUSIBLE
                    elif a & 0x80 and cmd == 0xB0 and avail < 7:
                        r = INCOMPLETE
                    else:
                        if a & 0x80 and cmd == 0xB0:
                            word = int(buf[j + 5]) | (int(buf[j + 6]) << 8)
                            need = 2 * (word & 0x3FF) + 4
                            if word >> 14 > 1 or length < need or length > need + B0_EXTRA:
                                r = IMPLAUSIBLE
                        header = r != IMPLAUSIBLE
                        if r != IMPLAUSIBLE and avail >= length + 6:
                            m = length + 4
                            w = int(reg[j])
                            w = ((w & 0x7FFF) << 1) ^ 0x8005 if w & 0x8000 else (w << 1) & 0xFFFF
                            if j > 0:
                                w ^= int(buf[j - 1]) << 8
                            crc = int(reg[j + m]) ^ int(table[m - 1, 0, w & 0xFF]) ^ int(
                                table[m - 1, 1, w >> 8])
                            want = int(buf[j + m]) | (int(buf[j + m + 1]) << 8)
                            r = length + 6 if crc == want else CRC_MISMATCH
        # -- act on it
        if cand >= 0:
            # Inside a telegram found: a complete telegram starting here means the outer
            # one was garbage that matched a CRC by chance (a real telegram does not hold
            # another one); the inner one takes its place and is searched in turn. An
            # inner one whose plausible header is there but not yet its body leaves the
            # outer undecided until more bytes come (one whose header is cut by the end of
            # the buffer does not: every 256th telegram ends in an 0x02 byte).
            if r > 0:
                cand = j
                cand_end = j + r
            elif r == INCOMPLETE and header and not settle:
                _skip(buf, i, cand, counts)
                i = cand
                undecided = True
                break
            j += 1
        elif r > 0:
            cand = j
            cand_end = j + r
            j += 1
        elif r == INCOMPLETE:
            if pend < 0:
                _skip(buf, i, j, counts)
                i = j
                pend = j
            j += 1
        else:
            if pend < 0:
                if r == CRC_MISMATCH:
                    counts[C_CRC] += 1
                _skip(buf, i, j + 1, counts)
                i = j + 1
            j += 1
    if pend < 0 and not undecided:
        _skip(buf, i, n, counts)
        i = n
    counts[C_FRAMES] += found
    return i
