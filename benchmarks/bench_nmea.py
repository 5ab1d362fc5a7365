"""Benchmark: NMEA sentences per second over the gpsd corpus, mssr beside pynmea2.

Both parsers get the same sentences (every line of every ``*.log`` that starts with ``$``,
line ends stripped) and verify checksums (``pynmea2.parse(line, check=True)``;
:func:`mssr.drivers.nmea.parse` always checks a checksum that is present). Sentences either
parser rejects still count: rejecting is work too. Also timed: the mssr stream decoder over
the raw capture bytes (framing + parsing) and the stream decoder plus fix assembly.

Run: ``python benchmarks/bench_nmea.py [--data DIR] [--repeat N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from mssr.drivers import nmea

DEFAULT_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "gpsd"


def _load(data_dir: Path) -> tuple[list[str], list[bytes]]:
    lines: list[str] = []
    blobs: list[bytes] = []
    for log in sorted(data_dir.glob("*.log")):
        raw = log.read_bytes()
        blobs.append(raw)
        for line in raw.decode("ascii", "replace").splitlines():
            if line.startswith("$"):
                lines.append(line)
    return lines, blobs


def _best(fn: Callable[[], int], repeat: int) -> tuple[float, int]:
    best = float("inf")
    count = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        count = fn()
        best = min(best, time.perf_counter() - t0)
    return best, count


def main(argv: Sequence[str] | None = None) -> int:
    """Print sentences/s of mssr and pynmea2 and their ratio; ``--json`` for machine output."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="gpsd log directory")
    ap.add_argument("--repeat", type=int, default=5, help="runs per case (best is kept)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args(argv)
    lines, blobs = _load(args.data)
    if not lines:
        print(f"no NMEA sentences found under {args.data}")
        return 1

    def run_mssr() -> int:
        ok = 0
        parse = nmea.parse
        for line in lines:
            try:
                parse(line)
                ok += 1
            except nmea.FrameError:
                pass
        return ok

    def run_stream() -> int:
        n = 0
        for blob in blobs:
            n += len(nmea.NmeaStreamDecoder().decode(blob))
        return n

    def run_epochs() -> int:
        n = 0
        for blob in blobs:
            n += len(nmea.decode_capture(blob)[0])
        return n

    rows: list[dict[str, object]] = []
    t_m, ok_m = _best(run_mssr, args.repeat)
    try:
        import pynmea2  # the baseline, measured in the same run
    except ImportError:
        pynmea2 = None
    if pynmea2 is not None:
        def run_pynmea2() -> int:
            ok = 0
            parse = pynmea2.parse
            for line in lines:
                try:
                    parse(line, check=True)
                    ok += 1
                except (pynmea2.ParseError, pynmea2.ChecksumError, ValueError, AttributeError,
                        TypeError, IndexError):
                    pass
            return ok

        t_p, ok_p = _best(run_pynmea2, args.repeat)
        rows.append({"case": "pynmea2.parse (baseline)", "sentences": len(lines), "accepted": ok_p,
                     "seconds": t_p, "per_s": len(lines) / t_p, "ratio": 1.0})
    else:
        t_p = float("nan")
    base = t_p
    rows.append({"case": "mssr nmea.parse", "sentences": len(lines), "accepted": ok_m,
                 "seconds": t_m, "per_s": len(lines) / t_m, "ratio": base / t_m})
    t_s, n_s = _best(run_stream, args.repeat)
    rows.append({"case": "mssr NmeaStreamDecoder (raw bytes)", "sentences": len(lines),
                 "accepted": n_s, "seconds": t_s, "per_s": len(lines) / t_s, "ratio": base / t_s})
    t_e, n_e = _best(run_epochs, args.repeat)
    rows.append({"case": "mssr decode_capture (+ fix epochs)", "sentences": len(lines),
                 "accepted": n_e, "seconds": t_e, "per_s": len(lines) / t_e, "ratio": base / t_e})
    if args.json:
        print(json.dumps({"benchmark": "nmea", "rows": rows}, indent=2))
        return 0
    print(f"{len(lines)} '$' lines from {len(blobs)} gpsd logs; best of {args.repeat} runs; "
          "ratio = pynmea2 time / case time (higher is faster)")
    print(f"{'case':38s} {'accepted':>9s} {'ms':>9s} {'sentences/s':>12s} {'ratio':>7s}")
    for r in rows:
        print(f"{r['case']!s:38s} {r['accepted']!s:>9s} {float(str(r['seconds'])) * 1e3:9.1f} "
              f"{float(str(r['per_s'])):12.0f} {float(str(r['ratio'])):7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
