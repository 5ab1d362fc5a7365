"""Benchmark: NMEA sentences per second over the gpsd corpus, mssr beside pynmea2.

Both parsers get the same sentences (every line of every ``*.log`` that starts with ``$``,
line ends stripped) and verify checksums (``pynmea2.parse(line, check=True)``;
:func:`mssr.drivers.nmea.parse` always checks a checksum that is present). Sentences either
parser rejects still count: rejecting is work too. Also timed: the mssr stream decoder over
the raw capture bytes (framing + parsing) and the stream decoder plus fix assembly.

Run: ``python benchmarks/bench_nmea.py [--data DIR] [--repeat N] [--json]`` (the data
defaults to ``../shared/data/gpsd``, else the repository's ``tests/fixtures/gpsd``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from mssr.commands.gps import decode_capture
from mssr.drivers import nmea

REPO = Path(__file__).resolve().parent.parent
DEFAULT_DATA = REPO.parent / "shared" / "data" / "gpsd"
if not DEFAULT_DATA.is_dir():  # a plain clone: the logs the repository carries
    DEFAULT_DATA = REPO / "tests" / "fixtures" / "gpsd"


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

    def run_mssr() -> int:  # one sentence at a time, like the baseline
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
            n += len(decode_capture(blob).epochs)
        return n

    cases: list[tuple[str, Callable[[], int]]] = []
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

        cases.append(("pynmea2.parse (baseline)", run_pynmea2))
    cases += [
        ("mssr nmea.parse", run_mssr),
        ("mssr NmeaStreamDecoder (raw bytes)", run_stream),
        ("mssr decode_capture (+ fix epochs)", run_epochs),
    ]
    for _, fn in cases:  # warm up: numba cache load, imports
        fn()
    best = {name: float("inf") for name, _ in cases}
    counts = {name: 0 for name, _ in cases}
    for _ in range(args.repeat):  # rounds interleave the cases, so load hits all alike
        for name, fn in cases:
            t, counts[name] = _best(fn, 1)
            best[name] = min(best[name], t)
    base = best[cases[0][0]] if pynmea2 is not None else float("nan")
    rows: list[dict[str, object]] = [
        {"case": name, "sentences": len(lines), "accepted": counts[name],
         "seconds": best[name], "per_s": len(lines) / best[name], "ratio": base / best[name]}
        for name, _ in cases
    ]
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
