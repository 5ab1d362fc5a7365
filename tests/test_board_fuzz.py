"""The register-map fuzzer of validation/fuzz_board.py on 20 000 seeded inputs (1e6 there,
by hand): every block either decodes (and round-trips through the firmware's encoder) or is
refused with an MssrError; no other exception, no garbage sample from non-word registers."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from mssr.drivers.board import regmap
from mssr.errors import ConfigurationError, FrameError

REPO = Path(__file__).resolve().parent.parent


def _fuzzer() -> ModuleType:
    path = REPO / "validation" / "fuzz_board.py"
    spec = importlib.util.spec_from_file_location("fuzz_board", path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fuzz_board", module)
    spec.loader.exec_module(module)
    return module


def test_fuzzed_register_blocks_decode_or_are_refused() -> None:
    result = _fuzzer().fuzz(20_000, seed=1)
    assert result["failures"] == []
    counts = result["counts"]
    for name in ("identity", "motor", "sensor"):
        assert counts[f"{name} decoded"] > 500
        assert counts[f"{name} refused"] > 100


@pytest.mark.parametrize("bad", [1.5, None, "7", -1, 0x10000, True])
def test_a_register_that_is_not_a_word_is_a_frame_error(bad: object) -> None:
    regs = regmap.encode_motor_poll(regmap.decode_motor_poll([1, 0, 5, 0, 0, 0]))
    regs[4] = bad  # type: ignore[call-overload]
    with pytest.raises(FrameError, match=r"motor poll register 4 is .*not a 16-bit word"):
        regmap.decode_motor_poll(regs)


def test_scalar_conversions_refuse_what_is_not_an_int() -> None:
    with pytest.raises(ConfigurationError, match="echo time"):
        regmap.echo_to_range(None)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="gain register"):
        regmap.gain_from_register(70000)
