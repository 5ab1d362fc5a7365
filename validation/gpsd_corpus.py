"""Whole-corpus check of the NMEA decoder against gpsd's own decoding.

For every ``*.log`` in the gpsd regression data and its ``*.log.chk`` (gpsd's JSON output),
decode the log exactly as ``mssr gps decode --json`` does and compare:

* **found**: every distinct position gpsd reports in a TPV row (``lat``/``lon``, rounded to
  1e-6 deg) must be among our fix epochs. A position matches when both coordinates agree
  within 1e-6 deg (the rounding step: gpsd and we round the same NMEA minutes to degrees
  independently, so values on a rounding boundary can land one step apart). "primary" counts
  matches with each epoch's reported lat/lon; "any" also accepts the other positions an
  epoch carries (``other_positions``: receivers that put slightly different positions in
  GGA and RMC/GLL of one epoch, for which gpsd reports both).
* **extra**: our distinct primary positions that gpsd never reported.
* **time**: for gpsd TPV rows with a ``time`` and a position, whether an epoch of ours
  with that position has the same time of day (to the millisecond). Dates are not compared:
  gpsd shifts them by its GPS week-rollover handling.
* **epochs**: every distinct time of day of a gpsd TPV row (with or without a fix) must be
  the time of one of our epochs (no epoch lost).

The logs are read with :func:`gpsd_log.read_log` (gpsd's delay cookie removed: a
test-harness artefact, not receiver data) and decoded with
:func:`mssr.commands.gps.decode_capture`, as ``mssr gps decode`` decodes a file.

Usage: ``python validation/gpsd_corpus.py [DATA_DIR] [--verbose] [--json]``; the data
directory defaults to ``../shared/data/gpsd`` relative to the repository, else the
repository's ``tests/fixtures/gpsd``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gpsd_log import read_log

from mssr.commands.gps import decode_capture
from mssr.drivers.nmea import format_time_of_day

REPO = Path(__file__).resolve().parent.parent
DEFAULT_DATA = REPO.parent / "shared" / "data" / "gpsd"
if not DEFAULT_DATA.is_dir():
    DEFAULT_DATA = REPO / "tests" / "fixtures" / "gpsd"
TOL = 1.0e-6 + 1e-12  # deg


@dataclass
class LogResult:
    """Comparison of one log."""

    name: str
    gpsd_positions: int = 0
    found_primary: int = 0
    found_any: int = 0
    our_positions: int = 0
    extra: int = 0
    timed: int = 0
    time_agree: int = 0
    gpsd_epochs: int = 0
    epochs_found: int = 0
    sentences: int = 0
    checksum_failures: int = 0
    bytes_skipped: int = 0
    missing: list[tuple[float, float]] = field(default_factory=list)


def _gpsd_rows(chk: Path) -> list[dict[str, object]]:
    rows = []
    for line in chk.read_bytes().splitlines():
        if not line.startswith(b'{"class":"TPV"'):
            continue
        try:
            d = json.loads(line)
        except ValueError:
            continue
        if "lat" in d and "lon" in d:
            rows.append(d)
    return rows


def _gpsd_times(chk: Path) -> set[str]:
    """Times of day (hh:mm:ss.sss) of gpsd's TPV rows, with or without a position."""
    out = set()
    for line in chk.read_bytes().splitlines():
        if line.startswith(b'{"class":"TPV"'):
            try:
                t = json.loads(line).get("time")
            except ValueError:
                continue
            if isinstance(t, str) and "T" in t:
                out.add(t.split("T", 1)[1].rstrip("Z"))
    return out


def _near(p: tuple[float, float], pool: Sequence[tuple[float, float]]) -> bool:
    return any(abs(p[0] - q[0]) <= TOL and abs(p[1] - q[1]) <= TOL for q in pool)


def check_log(log: Path) -> LogResult:
    """Decode ``log`` and compare it with ``log.chk``."""
    res = LogResult(log.name)
    epochs, stream, _ = decode_capture(read_log(log))
    our_times = {format_time_of_day(e.time) for e in epochs}
    res.sentences = stream.sentences
    res.checksum_failures = stream.checksum_failures
    res.bytes_skipped = stream.bytes_skipped
    lines = [e.to_json() for e in epochs]  # exactly what `mssr gps decode --json` prints
    primary: list[tuple[float, float]] = []
    every: list[tuple[float, float]] = []
    by_pos: dict[tuple[float, float], set[str]] = {}
    for j in lines:
        if j["lat"] is None:
            continue
        p = (float(str(j["lat"])), float(str(j["lon"])))
        primary.append(p)
        every.append(p)
        others = j.get("other_positions", {})
        assert isinstance(others, dict)
        every.extend((float(v[0]), float(v[1])) for v in others.values())
        for q in [p, *((float(v[0]), float(v[1])) for v in others.values())]:
            by_pos.setdefault((round(q[0], 6), round(q[1], 6)), set()).add(str(j["time"]))
    chk = log.with_name(log.name + ".chk")
    rows = _gpsd_rows(chk) if chk.exists() else []
    gpsd_times = _gpsd_times(chk) if chk.exists() else set()
    res.gpsd_epochs = len(gpsd_times)
    res.epochs_found = len(gpsd_times & our_times)
    want = sorted({(round(float(str(r["lat"])), 6), round(float(str(r["lon"])), 6))
                   for r in rows})
    res.gpsd_positions = len(want)
    for p in want:
        hit_p = _near(p, primary)
        hit_a = hit_p or _near(p, every)
        res.found_primary += hit_p
        res.found_any += hit_a
        if not hit_a:
            res.missing.append(p)
    ours = sorted({(round(p[0], 6), round(p[1], 6)) for p in primary})
    res.our_positions = len(ours)
    res.extra = sum(1 for p in ours if not _near(p, want))
    for r in rows:
        t = r.get("time")
        if not isinstance(t, str) or "T" not in t:
            continue
        tod = t.split("T", 1)[1].rstrip("Z")
        p = (round(float(str(r["lat"])), 6), round(float(str(r["lon"])), 6))
        times: set[str] = set()
        for (la, lo), ts in by_pos.items():
            if abs(la - p[0]) <= TOL and abs(lo - p[1]) <= TOL:
                times |= ts
        res.timed += 1
        res.time_agree += tod in times
    return res


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check over a directory; print a table (or JSON). Returns 0 when every gpsd
    position and every gpsd epoch was found, else 1."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", type=Path, default=DEFAULT_DATA, help="gpsd log dir")
    ap.add_argument("--verbose", action="store_true", help="list missing positions")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    logs = sorted(args.data.glob("*.log"))
    if not logs:
        print(f"no *.log files in {args.data}", file=sys.stderr)
        return 2
    results = [check_log(p) for p in logs]
    if args.json:
        print(json.dumps([asdict(r) for r in results], indent=1))
    else:
        hdr = (f"{'log':36s} {'gpsd':>5s} {'found':>6s} {'any':>5s} {'ours':>5s} "
               f"{'extra':>5s} {'time':>9s} {'epochs':>9s} {'sent':>5s} {'csum':>4s} "
               f"{'skip':>6s}")
        print(hdr)
        for r in results:
            print(f"{r.name:36s} {r.gpsd_positions:5d} {r.found_primary:6d} {r.found_any:5d} "
                  f"{r.our_positions:5d} {r.extra:5d} {r.time_agree:4d}/{r.timed:<4d} "
                  f"{r.epochs_found:4d}/{r.gpsd_epochs:<4d} "
                  f"{r.sentences:5d} {r.checksum_failures:4d} {r.bytes_skipped:6d}")
            if args.verbose and r.missing:
                print(f"    missing: {r.missing}")
        tot = {k: sum(getattr(r, k) for r in results) for k in (
            "gpsd_positions", "found_primary", "found_any", "our_positions", "extra", "timed",
            "time_agree", "gpsd_epochs", "epochs_found", "sentences", "checksum_failures",
            "bytes_skipped")}
        print(f"{'TOTAL (' + str(len(results)) + ' logs)':36s} {tot['gpsd_positions']:5d} "
              f"{tot['found_primary']:6d} {tot['found_any']:5d} {tot['our_positions']:5d} "
              f"{tot['extra']:5d} {tot['time_agree']:4d}/{tot['timed']:<4d} "
              f"{tot['epochs_found']:4d}/{tot['gpsd_epochs']:<4d} "
              f"{tot['sentences']:5d} {tot['checksum_failures']:4d} {tot['bytes_skipped']:6d}")
    return 0 if all(r.found_any == r.gpsd_positions and r.epochs_found == r.gpsd_epochs
                    for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
