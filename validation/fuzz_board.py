"""Fuzz the MSSR board's register-map codec with a million inputs (issue 17), run by hand.

The register map (:mod:`mssr.drivers.board.regmap`) is the codec between the MODBUS master
and the board drivers: blocks of 16-bit registers in, typed samples out, and back. Each
input is one block drawn from a seeded generator, for one of the decoders (identity, motor
poll, sensor poll), of the right length or not, with register values that are valid words,
out of range (negative, > 0xFFFF), or not integers at all; plus scalar conversions (echo
time to range, bearing tenths to yaw, wheel speed registers).

Checked for every input:

* no exception other than an :class:`~mssr.errors.MssrError` (a wrong block is a
  ``FrameError``, a bad scalar a ``ConfigurationError``);
* every block that decodes encodes back to registers that decode to the same sample
  (the firmware's side and the host's agree);
* REP-117: an echo time maps to a finite range within the sonar's limits, +inf (no echo) or
  NaN (no measurement), never anything else.

Usage: ``python validation/fuzz_board.py [--inputs N] [--seed S] [--json]``
(default 1 000 000 inputs, seed 0).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mssr.drivers.board import regmap
from mssr.errors import MssrError

DECODERS: dict[str, tuple[Callable[[list[int]], Any], Callable[[Any], list[int]], int]] = {
    "identity": (regmap.decode_identity, regmap.encode_identity, 3),
    "motor": (regmap.decode_motor_poll, regmap.encode_motor_poll, regmap.MOTOR_POLL_COUNT),
    "sensor": (regmap.decode_sensor_poll, regmap.encode_sensor_poll, regmap.SENSOR_POLL_COUNT),
}


def _word(rng: np.random.Generator) -> Any:
    r = rng.random()
    if r < 0.90:
        return int(rng.integers(0, 0x10000))
    if r < 0.94:
        return int(rng.choice([0, 0xFFFF, 3599, 3600, regmap.COMPASS_NONE]))
    if r < 0.97:
        return int(rng.integers(-0x10000, 0x20000))
    return [1.5, "7", None, True, math.nan][int(rng.integers(0, 5))]


def _scalar(rng: np.random.Generator, fail: Callable[[str], None]) -> None:
    value = _word(rng)
    which = int(rng.integers(0, 3))
    if which == 0:
        r = regmap.echo_to_range(value)
        if not (math.isnan(r) or r == math.inf or 0.0 <= r <= regmap.SONAR_MAX_RANGE):
            fail(f"echo_to_range({value!r}) = {r!r}")
    elif which == 1:
        yaw = regmap.bearing_tenths_to_yaw(value)
        if not -math.pi < yaw <= math.pi:
            fail(f"bearing_tenths_to_yaw({value!r}) = {yaw!r}")
        elif regmap.yaw_to_bearing_tenths(yaw) != value:
            fail(f"bearing round trip of {value!r}")
    elif regmap.speed_to_register(regmap.speed_from_register(value)) != value:
        fail(f"speed register round trip of {value!r}")


def fuzz(inputs: int, seed: int = 0) -> dict[str, Any]:
    """Run ``inputs`` fuzzed inputs; returns counts and the failures found (at most 20)."""
    rng = np.random.default_rng(seed)
    outcome: Counter[str] = Counter()
    failures: list[str] = []

    def fail(what: str) -> None:
        outcome["failures"] += 1
        if len(failures) < 20:
            failures.append(what)

    names = list(DECODERS)
    for _ in range(inputs):
        if rng.random() >= 0.8:
            try:
                _scalar(rng, fail)
                outcome["scalar converted"] += 1
            except MssrError:
                outcome["scalar refused"] += 1
            except Exception as exc:  # the defect this fuzzer looks for
                fail(f"scalar: {type(exc).__name__}: {exc}")
            continue
        name = names[int(rng.integers(0, len(names)))]
        decode, encode, n = DECODERS[name]
        length = n if rng.random() < 0.85 else int(rng.integers(0, 2 * n + 2))
        regs = [_word(rng) for _ in range(length)]
        if name == "sensor" and length == n and rng.random() < 0.7:
            # mostly a plausible bearing word, so most blocks get past that check
            regs[1 + regmap.SONAR_COUNT] = int(rng.integers(0, 3600))
        try:
            sample = decode(regs)
        except MssrError:
            outcome[f"{name} refused"] += 1
            continue
        except Exception as exc:
            fail(f"{name} {regs!r}: {type(exc).__name__}: {exc}")
            continue
        outcome[f"{name} decoded"] += 1
        try:
            again = decode(encode(sample))
        except Exception as exc:
            fail(f"{name} round trip of {regs!r}: {type(exc).__name__}: {exc}")
            continue
        if again != sample:
            fail(f"{name} round trip of {regs!r}: {sample!r} != {again!r}")
    return {"inputs": inputs, "seed": seed, "counts": dict(outcome), "failures": failures}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--inputs", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    result = fuzz(args.inputs, args.seed)
    result["seconds"] = round(time.perf_counter() - t0, 1)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['inputs']} inputs, seed {result['seed']}, {result['seconds']} s")
        for key, count in sorted(result["counts"].items()):
            print(f"  {key:20s} {count}")
        for f in result["failures"]:
            print("  FAIL", f)
    return 1 if result["counts"].get("failures") else 0


if __name__ == "__main__":
    sys.exit(main())
