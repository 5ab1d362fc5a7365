"""numba kernels of the SICK LMS 2xx package (the codec's CRC and value decoding, the 3D
conversion of the pitching scanner).

Every kernel works on whole buffers in one call; the typed wrappers in :mod:`.codec` and
:mod:`.pitching` validate shapes and dtypes before calling them. Run with
``NUMBA_DISABLE_JIT=1`` to execute them as plain Python (for coverage).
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
