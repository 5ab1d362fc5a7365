"""Fuzz the NMEA codec: parser, stream decoder, fix assembler and ``mssr gps decode``.

Each input is a short stream of sentences taken from the repository's gpsd logs and from
templates of every typed sentence (dates at the ends of the calendar, GSV signal ids,
proprietary sentences), mutated: fields replaced by garbage (huge or non-finite numbers,
bad times and dates, letters), fields dropped or repeated, characters flipped, bytes
inserted, sentences cut; most get a correct checksum again, so they reach the assembler.
The stream is fed to one long-lived decoder and assembler (their state must stay bounded
across all inputs) in random chunks. What must hold, for every input:

* ``parse`` and ``validate`` raise nothing but :class:`~mssr.errors.MssrError`;
* the stream decoder and the assembler raise nothing at all;
* every epoch converts (``to_json`` + ``json.dumps``, ``to_navsatfix``, ``timestamp``);
* the assembler's satellites and epochs stay within their documented bounds.

Run by hand: ``python validation/fuzz_nmea.py [--inputs 1000000] [--seed 0]`` (the test
suite runs :func:`fuzz` on a few thousand inputs). Exit status 0 when nothing failed.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mssr.drivers import nmea
from mssr.drivers.nmea import epoch as nmea_epoch
from mssr.errors import MssrError

REPO = Path(__file__).resolve().parent.parent
LOGS = REPO / "tests" / "fixtures" / "gpsd"

TEMPLATES = [
    "GPGGA,123519.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,",
    "GNGGA,000001.00,4807.038,S,01131.000,W,0,04,,545.4,M,46.9,M,1.2,0042",
    "GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W,A,V",
    "GNRMC,235959.99,V,4807.038,N,01131.000,E,,,311299,,,N",
    "GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1",
    "GNGSA,A,2,65,66,,,,,,,,,,,1.9,1.0,1.6,2",
    "GPGSV,3,1,10,03,41,050,46,07,60,317,49,08,34,315,45,11,35,148,45",
    "GAGSV,1,1,02,01,10,100,30,02,20,200,31,7",
    "GPVTG,054.7,T,034.4,M,005.5,N,010.2,K,A",
    "GPVTG,054.7,034.4,005.5,010.2",
    "GPGLL,4916.45,N,12311.12,W,225444,A,A",
    "GPGLL,4916.45,N,12311.12,W",
    "GPZDA,235959.00,31,12,9999,00,00",
    "GNZDA,003956.00,12,04,2019,00,00",
    "GNGNS,014035.00,4332.69262,S,17235.48549,E,RRAN,13,0.9,25.63,11.24,,,S",
    "GPGST,014035.00,1.0,,,,0.02,0.03,0.05",
    "PGRME,15.0,M,45.0,M,25.0,M",
    "PXYZ-1,a b,c",
    "GPTXT,01,01,02,ANTSTATUS=OK",
]
GARBAGE = ["", "9" * 40, "1e308", "-1e308", "nan", "inf", "-0", "0x1F", "12xx00.00", "2208-1",
           "999999", "000000", "310299", "9999", "-1", "A", "V", "N", "S", "W", "E", "..",
           "1.2.3", "+5", "99", "60.0", "235960", "246000", "18000.0", "9000.0", "é", " "]
ALPHABET = "0123456789.,-+*$!ABCDEFGNPSVWXZ \t\x00\x7f"


def corpus() -> list[str]:
    """The sentence bodies (no ``$``/``*HH``) the inputs are made of."""
    bodies = list(TEMPLATES)
    for log in sorted(LOGS.glob("*.log")):
        for line in log.read_bytes().decode("ascii", "replace").splitlines():
            if line.startswith("$") and "*" in line:
                bodies.append(line[1 : line.rindex("*")])
    return bodies


def mutate(rng: random.Random, body: str) -> bytes:
    """One mutated sentence, framed (a correct checksum in most cases)."""
    fields = body.split(",")
    for _ in range(rng.randint(0, 3)):
        k = rng.randrange(len(fields))
        op = rng.random()
        if op < 0.45:
            fields[k] = rng.choice(GARBAGE)
        elif op < 0.6 and len(fields) > 1:
            del fields[k]
        elif op < 0.7:
            fields.insert(k, fields[k])
        elif op < 0.85:
            fields[k] = "".join(rng.choice(ALPHABET) for _ in range(rng.randint(0, 12)))
        else:
            fields[k] = fields[k][::-1]
    text = ",".join(fields)
    if rng.random() < 0.1:  # change the talker
        text = rng.choice(["GN", "GA", "GB", "GQ", "GL", "BD", "QZ", "XX", "P"]) + text[2:]
    raw = text.encode("latin-1", "replace")
    r = rng.random()
    if r < 0.8:
        cs = 0
        for b in raw:
            cs ^= b
        out = b"$" + raw + b"*%02X\r\n" % cs
    elif r < 0.9:
        out = b"$" + raw + b"\r\n"  # no checksum
    else:
        out = b"$" + raw + b"*00\r\n"  # (almost always) a wrong one
    if rng.random() < 0.05:
        out = out[: rng.randrange(1, len(out))]  # cut short
    if rng.random() < 0.05:
        i = rng.randrange(len(out))
        out = out[:i] + bytes([rng.randrange(256)]) + out[i:]
    return out


@dataclass
class Report:
    """What a fuzz run found."""

    inputs: int = 0
    bytes: int = 0
    sentences: int = 0
    epochs: int = 0
    fixes: int = 0
    parse_errors: int = 0
    failures: Counter[str] = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)
    seconds: float = 0.0
    max_satellites: int = 0
    max_epoch_sentences: int = 0
    rss_growth_kib: int = 0

    def fail(self, what: str, exc: BaseException, data: bytes) -> None:
        key = f"{what}: {type(exc).__name__}"
        self.failures[key] += 1
        if len(self.examples) < 10:
            self.examples.append(f"{key}: {exc} <- {data[:200]!r}")


def _check_epoch(rep: Report, e: nmea.Epoch, data: bytes) -> None:
    rep.epochs += 1
    rep.fixes += e.has_fix
    rep.max_epoch_sentences = max(rep.max_epoch_sentences, len(e.sentences))
    try:
        json.dumps(e.to_json())
        e.to_navsatfix()
        _ = e.timestamp
    except Exception as exc:
        rep.fail("epoch", exc, data)


def fuzz(inputs: int, seed: int = 0) -> Report:
    """Run ``inputs`` fuzzed streams (seeded); return the report."""
    rng = random.Random(seed)
    bodies = corpus()
    rep = Report()
    dec = nmea.NmeaStreamDecoder()
    asm = nmea.FixAssembler()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    for _ in range(inputs):
        data = b"".join(mutate(rng, rng.choice(bodies)) for _ in range(rng.randint(1, 8)))
        rep.inputs += 1
        rep.bytes += len(data)
        for line in data.split(b"\r\n")[:2]:  # the parser on its own
            try:
                nmea.parse(line).validate()
            except MssrError:
                rep.parse_errors += 1
            except Exception as exc:
                rep.fail("parse", exc, line)
        try:
            i = 0
            sentences = []
            while i < len(data):
                n = rng.randint(1, 64)
                sentences += dec.feed(data[i : i + n])
                i += n
            rep.sentences += len(sentences)
            for s in sentences:
                e = asm.add(s)
                if e is not None:
                    _check_epoch(rep, e, data)
            if rng.random() < 0.05:
                _ = asm.satellites
        except Exception as exc:
            rep.fail("stream/assembler", exc, data)
            dec = nmea.NmeaStreamDecoder()
            asm = nmea.FixAssembler()
        if rng.random() < 0.01:
            try:
                rep.max_satellites = max(rep.max_satellites, len(asm.satellites))
            except Exception as exc:
                rep.fail("satellites", exc, data)
    last = asm.flush()
    if last is not None:
        _check_epoch(rep, last, b"")
    rep.max_satellites = max(rep.max_satellites, len(asm.satellites))
    rep.seconds = time.perf_counter() - t0
    rep.rss_growth_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0
    bound = nmea_epoch.MAX_SKIES * nmea_epoch.MAX_GSV_MESSAGES * 4
    if rep.max_satellites > bound:
        rep.failures[f"satellites beyond {bound}"] += 1
    if rep.max_epoch_sentences > nmea_epoch.MAX_EPOCH_SENTENCES:
        rep.failures["epoch beyond MAX_EPOCH_SENTENCES"] += 1
    return rep


def main(argv: Sequence[str] | None = None) -> int:
    """Run the fuzzer and print its report; 0 when nothing failed."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=1_000_000, help="fuzzed streams")
    ap.add_argument("--seed", type=int, default=0, help="random seed")
    args = ap.parse_args(argv)
    rep = fuzz(args.inputs, args.seed)
    print(f"{rep.inputs} inputs ({rep.bytes / 1e6:.1f} MB), seed {args.seed}: "
          f"{rep.sentences} sentences, {rep.epochs} epochs ({rep.fixes} with a fix), "
          f"{rep.parse_errors} lines refused by parse (MssrError), "
          f"{sum(rep.failures.values())} failures, {rep.seconds:.1f} s; "
          f"satellites at most {rep.max_satellites}, epoch sentences at most "
          f"{rep.max_epoch_sentences}, peak RSS growth {rep.rss_growth_kib} KiB")
    for k, v in rep.failures.items():
        print(f"  {k}: {v}")
    for ex in rep.examples:
        print(f"  e.g. {ex}")
    return 1 if rep.failures else 0


if __name__ == "__main__":
    sys.exit(main())
