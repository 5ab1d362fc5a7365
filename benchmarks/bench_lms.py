"""SICK LMS benchmark: decoding a 361-value 0xB0 telegram, and the pitching 3D conversion.

Measured in one run, each beside a plain Python or numpy version of the same work:

* ``decode 0xB0``: check the length and CRC of a 361-value (180 deg / 0.5 deg) measured
  values telegram and split it into distance counts, flag bits and ranges in metres
  (:func:`mssr.drivers.sick_lms.decode_measured_values`, one numba kernel call); beside it
  the same in plain Python (CRC loop + ``struct``), and numpy (the CRC loop in Python, the
  values vectorised). Target: <= 5 us per telegram.
* ``stream decode``: :class:`~mssr.drivers.sick_lms.TelegramDecoder` finding and
  CRC-checking back-to-back scan telegrams (ACK bytes between them) fed in 4 KiB pieces.
* ``garbage``: the same decoder on 1 MiB of garbage in 4 KiB pieces, MB/s: random bytes,
  an STX flood (0x02 only), and a flood of plausible 0xB0 headers (a candidate every 7
  bytes whose address, code and length pass, so each costs a CRC). Target: >= 20 MB/s on
  every one (issue 17: garbage costs linear time).
* ``3D conversion``: (alpha, beta, R) of a sweep of 361-beam scans to x, y, z
  (:func:`mssr.drivers.sick_lms.pitching_to_points`, one kernel call per sweep) beside the
  same maths in numpy. Target: >= 50 M points/s.

Ratios compare each mssr figure with the baseline of the same run.

Run: ``python benchmarks/bench_lms.py [--json] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import struct
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mssr.drivers.sick_lms import (
    MountGeometry,
    TelegramDecoder,
    decode_measured_values,
    encode_measured_values,
    pitching_to_points,
)

AREA = "lms"


def _best(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best time per call over ``repeat`` rounds of ``number`` calls, seconds."""
    fn()  # warm up (and compile)
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


# -- baselines ---------------------------------------------------------------------------
def _crc_python(data: bytes) -> int:
    crc = 0
    prev = 0
    for b in data:
        crc = ((crc & 0x7FFF) << 1) ^ 0x8005 if crc & 0x8000 else (crc << 1) & 0xFFFF
        crc ^= b | (prev << 8)
        prev = b
    return crc


def decode_b0_python(frame: bytes) -> tuple[list[int], list[int], list[float]]:
    """The whole 0xB0 decode in plain Python (13-bit mode 0, dazzle = flag bit 2)."""
    length = frame[2] | frame[3] << 8
    if length + 6 != len(frame):
        raise ValueError("length")
    if _crc_python(frame[:-2]) != (frame[-2] | frame[-1] << 8):
        raise ValueError("crc")
    word = frame[5] | frame[6] << 8
    n = word & 0x3FF
    scale = 0.001 if word >> 14 == 1 else 0.01
    words = struct.unpack_from(f"<{n}H", frame, 7)
    values = [w & 0x1FFF for w in words]
    flags = [w >> 13 for w in words]
    ranges = [
        math.nan if f & 4 else (math.inf if v == 8183 else (math.nan if v > 8183 else v * scale))
        for v, f in zip(values, flags, strict=True)
    ]
    return values, flags, ranges


def decode_b0_numpy(frame: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """numpy version: CRC in a Python loop (it cannot be vectorised), values vectorised."""
    if _crc_python(frame[:-2]) != (frame[-2] | frame[-1] << 8):
        raise ValueError("crc")
    word = frame[5] | frame[6] << 8
    n = word & 0x3FF
    w = np.frombuffer(frame, dtype="<u2", count=n, offset=7)
    values = w & 0x1FFF
    flags = (w >> 13).astype(np.uint8)
    ranges = values * (0.001 if word >> 14 == 1 else 0.01)
    ranges = np.where(values == 8183, np.inf, ranges)
    ranges = np.where((values > 8183) | (flags & 4 != 0), np.nan, ranges)
    return values, flags, ranges


def pitching_numpy(alphas: np.ndarray, betas: np.ndarray, ranges: np.ndarray,
                   g: MountGeometry) -> np.ndarray:
    """The 3D conversion in numpy (same formula, finite points only)."""
    ca = np.cos(alphas)[:, None]
    sa = np.sin(alphas)[:, None]
    u = ranges * np.cos(betas)[None, :] + g.dx
    v = ranges * np.sin(betas)[None, :] + g.dy
    pts = np.stack([ca * u + sa * g.dz, v + 0 * ca, ca * g.dz - sa * u], axis=-1)
    out: np.ndarray = pts.reshape(-1, 3)[np.isfinite(ranges).ravel()]
    return out


# -- the benchmark -----------------------------------------------------------------------
def run(repeat: int = 5) -> dict[str, Any]:
    """Measure everything; returns the rows and targets."""
    rng = np.random.default_rng(0)
    values = rng.integers(0, 8183, 361)
    values[::37] = 8183  # some "no return" codes
    frame = encode_measured_values(values, unit="mm", flags=rng.integers(0, 4, 361))
    # The three decoders agree.
    mv = decode_measured_values(frame)
    pv, pf, pr = decode_b0_python(frame)
    nv, nf, nr = decode_b0_numpy(frame)
    assert mv.values.tolist() == pv == nv.tolist()
    assert mv.flags.tolist() == pf == nf.tolist()
    np.testing.assert_array_equal(mv.ranges, np.array(pr))
    np.testing.assert_array_equal(mv.ranges, nr)

    t_mssr = _best(lambda: decode_measured_values(frame), 2000, repeat)
    t_py = _best(lambda: decode_b0_python(frame), 100, repeat)
    t_np = _best(lambda: decode_b0_numpy(frame), 100, repeat)

    stream = b"".join(b"\x06" + frame for _ in range(200))

    def feed_all() -> int:
        dec = TelegramDecoder()
        n = 0
        for i in range(0, len(stream), 4096):
            n += len(dec.feed(stream[i : i + 4096]))
        return n

    assert feed_all() == 200
    t_stream = _best(feed_all, 5, repeat) / 200

    mib = 1 << 20
    header = bytes((0x02, 0x80)) + (2 * 361 + 4).to_bytes(2, "little") + bytes((0xB0,))
    header += (361 | 0x4000).to_bytes(2, "little")
    garbage = {
        "random bytes": rng.integers(0, 256, mib).astype(np.uint8).tobytes(),
        "STX flood (0x02 only)": b"\x02" * mib,
        "plausible 0xB0 headers": (header * (mib // len(header) + 1))[:mib],
    }

    def feed_garbage(data: bytes) -> int:
        dec = TelegramDecoder()
        n = 0
        for i in range(0, len(data), 4096):
            n += len(dec.feed(data[i : i + 4096]))
        return n

    t_garbage = {name: _best(lambda d=data: feed_garbage(d), 1, repeat)  # type: ignore[misc]
                 for name, data in garbage.items()}

    scans, beams = 1000, 361
    alphas = np.radians(np.linspace(-12.5, 12.5, scans))
    betas = np.radians(np.linspace(-90.0, 90.0, beams))
    ranges = rng.uniform(0.5, 8.0, (scans, beams))
    ranges[:, ::50] = np.inf
    g = MountGeometry(0.05, 0.0, 0.1)
    ours = pitching_to_points(alphas, betas, ranges, g)
    np.testing.assert_allclose(ours, pitching_numpy(alphas, betas, ranges, g), atol=1e-12)
    points = ours.shape[0]
    t_3d = _best(lambda: pitching_to_points(alphas, betas, ranges, g), 20, repeat)
    t_3d_np = _best(lambda: pitching_numpy(alphas, betas, ranges, g), 5, repeat)

    rows = [
        {"case": "decode 0xB0 361 values + CRC", "impl": "plain Python", "us": t_py * 1e6,
         "ratio": 1.0},
        {"case": "decode 0xB0 361 values + CRC", "impl": "numpy (+ Python CRC)",
         "us": t_np * 1e6, "ratio": t_py / t_np},
        {"case": "decode 0xB0 361 values + CRC", "impl": "mssr (numba)", "us": t_mssr * 1e6,
         "ratio": t_py / t_mssr},
        {"case": "stream decode, per 361-value telegram", "impl": "mssr TelegramDecoder",
         "us": t_stream * 1e6, "ratio": t_py / t_stream},
        *[
            {"case": f"garbage 1 MiB: {name}", "impl": "mssr TelegramDecoder",
             "us": t * 1e6, "ratio": t_py / t, "mb_per_s": mib / t / 1e6}
            for name, t in t_garbage.items()
        ],
        {"case": f"3D conversion {scans} x {beams}", "impl": "numpy", "us": t_3d_np * 1e6,
         "ratio": 1.0, "mpts_per_s": points / t_3d_np / 1e6},
        {"case": f"3D conversion {scans} x {beams}", "impl": "mssr (numba)", "us": t_3d * 1e6,
         "ratio": t_3d_np / t_3d, "mpts_per_s": points / t_3d / 1e6},
    ]
    return {
        "area": AREA,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "rows": rows,
        "targets": {
            "decode_us": {"target": 5.0, "measured": t_mssr * 1e6, "met": t_mssr * 1e6 <= 5.0},
            "points_per_s": {"target": 50e6, "measured": points / t_3d,
                             "met": points / t_3d >= 50e6},
            "garbage_mb_per_s": {"target": 20.0,
                                 "measured": min(mib / t / 1e6 for t in t_garbage.values()),
                                 "met": all(mib / t / 1e6 >= 20.0 for t in t_garbage.values())},
        },
    }


def _table(result: dict[str, Any]) -> str:
    lines = [
        f"{'case':40s} {'implementation':24s} {'time':>12s} {'ratio':>9s} {'Mpts/s|MB/s':>8s}",
        "-" * 97,
    ]
    for r in result["rows"]:
        if "mpts_per_s" in r:
            mp = f"{r['mpts_per_s']:8.1f}"
        elif "mb_per_s" in r:
            mp = f"{r['mb_per_s']:5.0f} MB/s"
        else:
            mp = " " * 8
        lines.append(
            f"{r['case']:40s} {r['impl']:24s} {r['us']:9.2f} us {r['ratio']:8.1f}x {mp}"
        )
    t = result["targets"]
    lines.append("")
    lines.append(
        f"target decode <= 5 us: {t['decode_us']['measured']:.2f} us "
        f"({'met' if t['decode_us']['met'] else 'NOT met'}); "
        f"target >= 50 M points/s: {t['points_per_s']['measured'] / 1e6:.1f} M points/s "
        f"({'met' if t['points_per_s']['met'] else 'NOT met'}); "
        f"target garbage >= 20 MB/s: {t['garbage_mb_per_s']['measured']:.0f} MB/s at the "
        f"slowest ({'met' if t['garbage_mb_per_s']['met'] else 'NOT met'})"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print a table (or JSON with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else "")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--repeat", type=int, default=5, help="rounds per measurement")
    args = parser.parse_args(argv)
    result = run(repeat=max(1, args.repeat))
    print(json.dumps(result, indent=2) if args.json else _table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
