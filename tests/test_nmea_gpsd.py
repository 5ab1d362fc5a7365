"""The NMEA decoder on the gpsd project's receiver logs (tests/fixtures/gpsd), against
gpsd's own decoding of each (the ``.log.chk`` files); the whole corpus is checked by
validation/gpsd_corpus.py."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from mssr.commands.gps import decode_capture
from mssr.drivers import nmea

REPO = Path(__file__).resolve().parent.parent
FIXTURES = REPO / "tests" / "fixtures" / "gpsd"


def _load_gpsd_log():  # type: ignore[no-untyped-def]
    """validation/gpsd_log.py (the corpus helpers live beside the corpus check)."""
    spec = importlib.util.spec_from_file_location("gpsd_log", REPO / "validation" / "gpsd_log.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gpsd_log = _load_gpsd_log()


def _chk_positions(chk: Path) -> set[tuple[float, float]]:
    out = set()
    for line in chk.read_bytes().splitlines():
        if line.startswith(b'{"class":"TPV"'):
            d = json.loads(line)
            if "lat" in d:
                out.add((round(d["lat"], 6), round(d["lon"], 6)))
    return out


def _our_positions(epochs: list[nmea.Epoch]) -> list[tuple[float, float]]:
    return [p for e in epochs if e.has_fix for p in e.positions.values()]


@pytest.mark.parametrize("name", sorted(p.name for p in FIXTURES.glob("*.log")))
def test_fixture_logs_match_gpsd(name: str) -> None:
    log = FIXTURES / name
    epochs, stream, _ = decode_capture(gpsd_log.read_log(log))
    ours = _our_positions(epochs)
    for p in _chk_positions(log.with_name(name + ".chk")):
        assert any(abs(p[0] - q[0]) <= 1.0e-6 + 1e-12 and abs(p[1] - q[1]) <= 1.0e-6 + 1e-12
                   for q in ours), (name, p)
    assert stream.sentences > 0


def test_delay_cookie_log_equals_plain_log() -> None:
    torture = (FIXTURES / "tcp-torture.log").read_bytes()
    assert gpsd_log.delay_cookie(torture) == b"|"
    epochs = decode_capture(gpsd_log.strip_delay_cookie(torture)).epochs
    assert [e.time for e in epochs if e.has_fix] == [19 * 3600 + 32 * 60 + 21.0]


def test_coldboot_and_binary_logs_are_counted() -> None:
    cold = decode_capture((FIXTURES / "gp-320fw-2019-04-07-coldboot.log").read_bytes()).stream
    assert cold.checksum_failures > 10
    assert cold.truncated > 0
    binary = decode_capture((FIXTURES / "ac12_binary.log").read_bytes()).stream
    assert binary.truncated > 0
    bare = decode_capture((FIXTURES / "hp58534a.log").read_bytes()).stream
    assert bare.missing_checksum == bare.sentences


def test_simulation_quality_8_is_a_fix_despite_rmc_void() -> None:
    epochs = decode_capture((FIXTURES / "GPSmap-76S.log").read_bytes()).epochs
    assert any(e.has_fix and e.quality == 8 for e in epochs)


