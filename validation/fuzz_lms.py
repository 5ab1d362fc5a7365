"""Fuzz the SICK LMS 2xx codec with a million inputs (issue 17), run by hand.

Each input is a stream of parts drawn from a seeded generator: valid telegrams of every
kind the scanner and the host send (0xB0 scans of 1-401 values in cm or mm, mode, variant,
status, type, configuration replies, host requests), garbage (random bytes, STX floods,
bytes that look like telegram headers: plausible 0xB0 headers, random lengths), valid
telegrams with a flipped bit, and telegrams cut short; ACK/NAK bytes between. The stream is
fed to :class:`~mssr.drivers.sick_lms.TelegramDecoder` in random piece sizes, and every
telegram that comes out goes through :func:`~mssr.drivers.sick_lms.parse_reply` (with a
random measuring mode) and, for 0xB0, :func:`~mssr.drivers.sick_lms.decode_measured_values`.

Checked for every input:

* no exception other than an :class:`~mssr.errors.MssrError` (from the typed parsers; the
  decoder itself never raises);
* every byte is accounted for once: taken in a telegram, skipped, an ACK/NAK, or pending;
* **lost**: every valid telegram put into the stream comes out, in order;
* **extra**: telegrams that came out although nobody put them in (garbage that is a
  plausible telegram with a matching CRC; before the plausibility check 15 in 1e6).

Usage: ``python validation/fuzz_lms.py [--inputs N] [--seed S] [--json]``
(default 1 000 000 inputs, seed 0; about 8 minutes on the project VM).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from mssr.drivers.sick_lms import (
    MEASURING_MODES,
    LmsConfig,
    Mode,
    TelegramDecoder,
    baud_request,
    build_reply,
    configure_request,
    decode_measured_values,
    encode_measured_values,
    mode_request,
    parse_reply,
    read_config_request,
    scan_request,
    status_request,
    type_request,
    variant_request,
)
from mssr.errors import MssrError

_MODES = list(MEASURING_MODES)
_REQUESTS = [
    mode_request(Mode.ON_REQUEST), mode_request(Mode.STREAM), mode_request(Mode.INSTALLATION),
    baud_request(38400), baud_request(500000), variant_request(180, 0.5),
    variant_request(100, 0.25), scan_request(), status_request(), type_request(),
    read_config_request(), configure_request(LmsConfig.default()),
]


def _valid(rng: np.random.Generator) -> bytes:
    kind = int(rng.integers(0, 8))
    if kind <= 2:
        n = int(rng.choice([181, 361, 101, 201, 401, int(rng.integers(1, 402))]))
        mode = _MODES[int(rng.integers(0, len(_MODES)))]
        full = MEASURING_MODES[mode].full_scale
        return encode_measured_values(rng.integers(0, full + 1, n), mode=mode,
                                      unit="mm" if rng.integers(0, 2) else "cm")
    status = int(rng.integers(0, 256))
    if kind == 3:
        return build_reply(0xA0, bytes((int(rng.integers(0, 3)),)), status)
    if kind == 4:
        return build_reply(0xBB, bytes((1, 180, 0, 50, 0)), status)
    if kind == 5:
        block = rng.integers(0, 256, 152).astype(np.uint8).tobytes()
        return build_reply(int(rng.choice([0xB1, 0xF4])), block[: int(rng.integers(33, 153))],
                           status)
    if kind == 6:
        return build_reply(0xBA, b"LMS221;30206;V02.10 ", status)
    return _REQUESTS[int(rng.integers(0, len(_REQUESTS)))]


def _garbage(rng: np.random.Generator) -> bytes:
    kind = int(rng.integers(0, 6))
    if kind == 0:
        return rng.integers(0, 256, int(rng.integers(1, 200))).astype(np.uint8).tobytes()
    if kind == 1:
        return b"\x02" * int(rng.integers(1, 400))
    if kind == 2:  # header-like: STX, a reply address, a random small length and code
        out = bytearray()
        for _ in range(int(rng.integers(1, 20))):
            out += bytes((0x02, int(rng.choice([0x80, 0x00, 0x81]))))
            out += rng.integers(0, 256, int(rng.integers(2, 12))).astype(np.uint8).tobytes()
        return bytes(out)
    if kind == 3:  # plausible 0xB0 headers
        n = int(rng.integers(1, 402))
        head = bytes((0x02, 0x80)) + (2 * n + 4).to_bytes(2, "little") + b"\xb0"
        return head + (n | 0x4000).to_bytes(2, "little")
    if kind == 4:
        return bytes(rng.choice([0x06, 0x15], int(rng.integers(1, 4))).tolist())
    return b""


def _damaged(rng: np.random.Generator) -> bytes:
    tg = bytearray(_valid(rng))
    if rng.integers(0, 2):
        tg[int(rng.integers(0, len(tg)))] ^= 1 << int(rng.integers(0, 8))
        return bytes(tg)
    return bytes(tg[: int(rng.integers(1, len(tg)))])


def fuzz_one(rng: np.random.Generator, totals: dict[str, int]) -> None:
    """One input: build, decode, check; adds to ``totals`` (raises AssertionError on a
    broken invariant)."""
    stream = bytearray()
    want: list[bytes] = []
    for _ in range(int(rng.integers(1, 6))):
        r = rng.random()
        if r < 0.45:
            frame = _valid(rng)
            stream += frame
            want.append(frame)
        elif r < 0.85:
            stream += _garbage(rng)
        else:
            stream += _damaged(rng)
    data = bytes(stream)
    dec = TelegramDecoder()
    chunk = int(rng.integers(1, 1024))
    got: list[bytes] = []
    for i in range(0, len(data), chunk):
        for tg in dec.feed(data[i : i + chunk]):
            got.append(tg.raw)
            mode = _MODES[int(rng.integers(0, len(_MODES)))]
            try:
                parse_reply(tg, mode)
                if tg.is_reply and tg.command == 0xB0:
                    decode_measured_values(tg.raw, mode)
            except MssrError:
                totals["parse_errors"] += 1
    got += [tg.raw for tg in dec.settle()]  # the input ended
    st = dec.stats
    assert st.bytes_in == len(data)
    assert st.bytes_skipped + st.acks + st.naks + st.pending + sum(map(len, got)) == len(data)
    # Every telegram put in comes out, in order; what else came out is "extra".
    p = 0
    for g in got:
        if p < len(want) and g == want[p]:
            p += 1
        else:
            totals["extra"] += 1
    totals["lost"] += len(want) - p
    totals["inputs"] += 1
    totals["bytes"] += len(data)
    totals["telegrams_in"] += len(want)
    totals["telegrams_out"] += len(got)
    totals["crc_failures"] += st.crc_failures


def run(inputs: int, seed: int) -> dict[str, Any]:
    """Fuzz ``inputs`` inputs from ``seed``; the totals and the time taken."""
    rng = np.random.default_rng(seed)
    totals = dict.fromkeys(
        ("inputs", "bytes", "telegrams_in", "telegrams_out", "lost", "extra", "crc_failures",
         "parse_errors"), 0)
    t0 = time.perf_counter()
    for _ in range(inputs):
        fuzz_one(rng, totals)
    return {**totals, "seed": seed, "seconds": round(time.perf_counter() - t0, 1)}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the fuzzer; exit 1 if a valid telegram was lost."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else "")
    p.add_argument("--inputs", type=int, default=1_000_000, help="inputs (default 1e6)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the totals as JSON")
    args = p.parse_args(argv)
    result = run(args.inputs, args.seed)
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"{result['inputs']} inputs, {result['bytes']} bytes in {result['seconds']} s: "
            f"{result['telegrams_in']} valid telegrams in, {result['lost']} lost, "
            f"{result['extra']} extra (garbage taken for a telegram), "
            f"{result['crc_failures']} CRC failures counted, {result['parse_errors']} "
            "typed-parser errors (MssrError, expected for random contents); no other exception"
        )
    return 1 if result["lost"] else 0


if __name__ == "__main__":
    sys.exit(main())
