"""``mssr lms``: decode captures (hex and raw), follow the measuring mode, scan the simulator."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mssr.commands import lms as lms_cmd
from mssr.drivers.sick_lms import (
    LmsConfig,
    Mode,
    build_reply,
    encode_measured_values,
    mode_request,
    read_config_request,
    status_request,
)
from mssr.errors import ConfigurationError


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="mssr")
    sub = parser.add_subparsers(dest="command")
    lms_cmd.register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


def _capture() -> tuple[bytes, list[bytes]]:
    frames = [
        mode_request(Mode.ON_REQUEST),
        build_reply(0xA0, b"\x00"),
        encode_measured_values([100, 2000, 8183, 8191, 500], unit="mm", flags=[0, 1, 0, 0, 4]),
        status_request(),
    ]
    bad = bytearray(frames[2])
    bad[-1] ^= 0x55
    stream = (
        frames[0] + b"\x06" + frames[1] + b"junk!" + bytes(bad) + b"\x06" + frames[2] + frames[3]
        + b"\x02\x80"
    )
    return stream, frames


def _json_lines(out: str) -> list[dict[str, Any]]:
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def test_decode_hex_text_with_any_whitespace(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    stream, _ = _capture()
    hex_words = [f"{b:02X}" for b in stream]
    text = "\n".join(" ".join(hex_words[i : i + 13]) for i in range(0, len(hex_words), 13))
    path = tmp_path / "cap.txt"
    path.write_text(text.replace(" ", "\t", 5) + "\n")
    assert _run(["lms", "decode", str(path), "--json"]) == 0
    items = _json_lines(capsys.readouterr().out)
    *telegrams, summary = items
    assert [t["command"] for t in telegrams] == ["0x20", "0xA0", "0xB0", "0x31"]
    scan = telegrams[2]
    assert scan["type"] == "measured_values"
    assert scan["unit"] == "mm"
    assert scan["status"] == 0x10
    assert scan["flags"] == [0, 1, 0, 0, 4]
    assert scan["ranges"][:2] == pytest.approx([0.1, 2.0])
    assert scan["ranges"][2:] == [None, None, None]  # no return, error code, dazzle
    assert scan["values"] == [100, 2000, 8183, 8191, 500]
    assert telegrams[1]["accepted"] is True
    assert summary["summary"] is True
    assert summary["telegrams"] == 4
    assert summary["crc_failures"] == 1
    assert summary["acks"] >= 2
    assert summary["bytes_skipped"] >= len(b"junk!") + 2
    assert summary["bytes"] == len(stream)


def test_decode_raw_bytes_text_output(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    stream, _ = _capture()
    path = tmp_path / "cap.bin"
    path.write_bytes(stream)
    assert _run(["lms", "decode", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 5
    assert "5 values in mm" in lines[2]
    assert "0.100..2.000 m" in lines[2]
    assert lines[-1].startswith("summary: 4 telegrams")
    assert "1 CRC failures" in lines[-1]


def test_decode_follows_the_capture_measuring_mode(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    cfg = LmsConfig.default().replace(measuring_mode=0x0F)
    capture = (
        read_config_request() + b"\x06" + build_reply(0xF4, cfg.raw)
        + b"\x06" + encode_measured_values([40000, 12], mode=0x0F)
    )
    path = tmp_path / "mode.bin"
    path.write_bytes(capture)
    assert _run(["lms", "decode", str(path), "--json"]) == 0
    items = _json_lines(capsys.readouterr().out)
    assert items[1]["type"] == "config"
    assert items[1]["measuring_mode"] == 0x0F
    assert items[2]["values"] == [40000, 12]
    assert items[2]["ranges"] == pytest.approx([40.0, 0.012])
    # Forcing mode 0 splits the same words into 13 bits + flags.
    assert _run(["lms", "decode", str(path), "--json", "--measuring-mode", "0"]) == 0
    forced = _json_lines(capsys.readouterr().out)
    assert forced[2]["values"] == [40000 & 0x1FFF, 12]


def test_decode_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="nothere' does not exist"):  # exit 2
        _run(["lms", "decode", str(tmp_path / "nothere")])
    path = tmp_path / "x.bin"
    path.write_bytes(b"")
    with pytest.raises(ConfigurationError, match="measuring mode"):
        _run(["lms", "decode", str(path), "--measuring-mode", "9"])
    with pytest.raises(ConfigurationError, match="measuring mode"):
        list(lms_cmd.decode_capture(b"", measuring_mode=9))


def test_read_capture_tells_hex_from_raw(tmp_path: Path) -> None:
    p = tmp_path / "h.txt"
    p.write_text("0x02 0x00\n01 00 31 15 12\n")
    assert lms_cmd.read_capture(p) == status_request()
    p.write_text("0x02, 0x00, 0x01, 0x00,\r\n0x31, 0x15, 0x12")
    assert lms_cmd.read_capture(p) == status_request()
    p.write_text("020001003115 12")
    assert lms_cmd.read_capture(p) == status_request()
    p.write_bytes(b"\x02\x00\x01")
    assert lms_cmd.read_capture(p) == b"\x02\x00\x01"
    p.write_text("not hex at all")
    assert lms_cmd.read_capture(p) == b"not hex at all"
    p.write_text("# status request, by hand\n02 00 01 00 31 15 12  # CRC\n")
    assert lms_cmd.read_capture(p) == status_request()
    p.write_text("02 00 01 00 31 15 12 0")  # a dump cut inside its last byte
    assert lms_cmd.read_capture(p) == status_request()
    p.write_text("02 00 1 00 31 15 12")
    with pytest.raises(ConfigurationError, match=r"hex word 3 \('1'\) is one digit, not a b"):
        lms_cmd.read_capture(p)
    dump = status_request().hex() * 3
    p.write_text("\n".join(dump[i : i + 15] for i in range(0, len(dump), 15)))  # odd wrap
    assert lms_cmd.read_capture(p) == status_request() * 3


def test_decode_capture_of_a_long_stream_in_chunks() -> None:
    rng = np.random.default_rng(5)
    frames = [encode_measured_values(rng.integers(0, 8000, 361)) for _ in range(12)]
    data = b"".join(b"\x06" + f for f in frames)
    items = list(lms_cmd.decode_capture(data, chunk=97))
    assert len(items) == 13
    assert items[-1]["telegrams"] == 12
    assert all(len(i["ranges"]) == 361 for i in items[:-1])


def test_scan_sim_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["lms", "scan", "--sim", "--count", "2", "--json"]) == 0
    items = _json_lines(capsys.readouterr().out)
    assert len(items) == 2
    for item in items:
        assert len(item["ranges"]) == 361
        assert item["angle_min"] == pytest.approx(-math.pi / 2)
        assert all(r is None or 0.0 < r < 10.0 for r in item["ranges"])


def test_scan_sim_text_on_request_with_variant(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["lms", "scan", "--sim", "--on-request", "--variant", "100:0.25",
                 "--units", "cm"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("scan 0: 401 beams -50.0..+50.0 deg")
    with pytest.raises(ConfigurationError, match="ANGLE:RESOLUTION"):
        _run(["lms", "scan", "--sim", "--variant", "wide"])
    with pytest.raises(ConfigurationError, match="count"):
        _run(["lms", "scan", "--sim", "--count", "0"])


def test_lms_without_action_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["lms"]) == 2
    assert "decode" in capsys.readouterr().out


def test_sweep_sim_writes_a_ply(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "sweep.ply"
    assert _run(["lms", "sweep", "--sim", "--ply", str(path), "--period", "1.0",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["span_deg"] >= 24.0
    data = path.read_bytes()
    assert data.startswith(b"ply\nformat binary_little_endian 1.0\n")
    end = data.index(b"end_header\n") + len(b"end_header\n")
    assert len(data) - end == 12 * summary["points"]
    with pytest.raises(ConfigurationError, match="sweep-deg"):
        _run(["lms", "sweep", "--sim", "--ply", str(path), "--sweep-deg", "0"])
