"""Recording files: ``mssr record info``, a recording cut by SIGKILL, damaged and foreign files."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from mssr.cli import main
from mssr.errors import ConfigurationError
from mssr.messages import Header, LaserScan
from mssr.record.reader import RecordingFile
from mssr.record.writer import Recorder

SCAN = LaserScan(Header(0, "laser"), -math.pi / 2, math.pi / 2, math.pi / 360, 0.0, 1 / 75,
                 0.0, 81.91, np.linspace(0.5, 10.0, 361))


def _scans_at(rec: Recorder, n: int, rate_hz: float, t0_ns: int = 0) -> None:
    from mssr.record import convert

    for k in range(n):
        t = t0_ns + round(k * 1e9 / rate_hz)
        rec.write("/scan", "sensor_msgs/msg/LaserScan", convert.laser_scan(SCAN, t), t)


def test_info_counts_rates_duration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, metadata={"mssr/fusion": {"json": "{}"}}) as rec:
        _scans_at(rec, 76, 75.0, 1_000_000_000)  # 1 s of scans at 75 Hz
        for k in range(11):
            rec.cmd_vel(1_000_000_000 + k * 100_000_000, 0.1, 0.0)
    info = RecordingFile(path).info()
    assert info.complete
    assert info.problem is None
    assert info.profile == "ros2"
    assert info.messages == 87
    assert info.duration_s == pytest.approx(1.0)
    scan, cmd = info.topic("/scan"), info.topic("/cmd_vel")
    assert scan is not None
    assert cmd is not None
    assert (scan.type, scan.count, scan.encoding) == ("sensor_msgs/msg/LaserScan", 76,
                                                      "cdr/ros2msg")
    assert scan.rate_hz == pytest.approx(75.0, rel=1e-6)
    assert (cmd.count, cmd.rate_hz) == (11, pytest.approx(10.0))
    assert info.metadata == ("mssr/fusion",)

    assert main(["record", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Duration:          1.000 s" in out
    assert "State:             complete" in out
    assert any(line.split()[-5:] == ["76", "msgs", "75.00", "Hz", "cdr/ros2msg"]
               for line in out.splitlines() if "/scan" in line)
    assert main(["record", "info", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["messages"] == 87
    assert data["complete"] is True
    assert {t["topic"]: t["count"] for t in data["topics"]} == {"/scan": 76, "/cmd_vel": 11}


_CHILD = textwrap.dedent("""
    import sys
    from tests.test_record_files import SCAN
    from mssr.record import convert
    from mssr.record.writer import Recorder

    rec = Recorder(sys.argv[1], chunk_size=16384, flush_period=0.05,
                   metadata={"mssr/fusion": {"json": "{}"}})
    k = 0
    while True:
        t = k * 13_333_333
        rec.write("/scan", "sensor_msgs/msg/LaserScan", convert.laser_scan(SCAN, t), t)
        k += 1
        if k == 300:
            rec.flush()
            print("flushed", k, flush=True)
""")


def test_a_recording_cut_by_sigkill_reads_up_to_its_last_chunk(tmp_path: Path) -> None:
    path = tmp_path / "cut.mcap"
    repo = Path(__file__).resolve().parent.parent
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path)], cwd=repo,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        line = child.stdout.readline()  # the child flushed 300 scans: now it keeps writing
        assert line.split() == ["flushed", "300"], child.stderr.read() if child.stderr else ""
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(10)
        for f in (child.stdout, child.stderr):
            if f is not None:
                f.close()
    assert child.returncode == -signal.SIGKILL
    info = RecordingFile(path).info()
    assert not info.complete
    assert info.problem
    assert info.metadata == ("mssr/fusion",)  # written at the start: a cut file keeps it
    scan = info.topic("/scan")
    assert scan is not None
    assert scan.count >= 300
    assert info.chunks >= 300 * 1500 // 16384
    # the independent reader agrees: every message up to the cut, then the end
    n = 0
    with path.open("rb") as fh:
        try:
            for rec in StreamReader(fh).records:
                n += type(rec).__name__ == "Message"
        except (McapError, EOFError, ValueError):
            pass
    assert n == scan.count
    decoded = list(RecordingFile(path).messages(["/scan"]))
    assert len(decoded) == n
    np.testing.assert_array_equal(decoded[-1].msg.ranges, SCAN.ranges)


def _chunked(path: Path, n: int = 40) -> None:
    with Recorder(path, chunk_size=4096) as rec:
        _scans_at(rec, n, 75.0)


def test_a_truncated_file_reads_its_complete_chunks(tmp_path: Path) -> None:
    full = tmp_path / "full.mcap"
    _chunked(full)
    data = full.read_bytes()
    whole = RecordingFile(full).info()
    assert whole.complete
    assert whole.messages == 40
    assert whole.chunks > 5
    cut = tmp_path / "cut.mcap"
    counts = []
    for size in (len(data) - 30, len(data) // 2, len(data) // 5):
        cut.write_bytes(data[:size])
        info = RecordingFile(cut).info()
        assert not info.complete
        assert info.problem
        counts.append(info.messages)
        assert "INCOMPLETE: cut short" in info.text()
    assert counts[0] == 40  # only the summary was cut
    assert 40 > counts[1] > counts[2] > 0


def _chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of each Chunk record's content, from the MCAP framing (opcode, length)."""
    spans, i = [], 8  # after the magic
    while i + 9 <= len(data):
        op, length = data[i], int.from_bytes(data[i + 1 : i + 9], "little")
        if op == 0x06:
            spans.append((i + 9, i + 9 + length))
        if op == 0x0F:  # DataEnd: the summary follows
            break
        i += 9 + length
    return spans


@pytest.mark.parametrize("which", [0, 2])
def test_a_damaged_chunk_is_skipped_and_the_chunks_after_it_are_read(
    tmp_path: Path, which: int
) -> None:
    full = tmp_path / "full.mcap"
    _chunked(full)
    data = bytearray(full.read_bytes())
    spans = _chunk_spans(bytes(data))
    assert len(spans) == RecordingFile(full).info().chunks
    _, end = spans[which]
    data[end - 20] ^= 0xFF  # inside the chunk's records: its CRC (or decompression) fails
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    info = RecordingFile(bad).info()
    assert not info.complete
    assert info.problem is not None
    assert info.problem.startswith("1 damaged chunk(s) skipped (")
    assert "cut short" not in info.problem  # the footer is there
    assert info.chunks == len(spans) - 1
    lost = 40 - info.messages
    assert 0 < lost < 40 // 2  # one chunk's worth, not everything after it
    last = list(RecordingFile(bad).messages(["/scan"]))[-1]  # from the last chunk
    np.testing.assert_array_equal(last.msg.ranges, SCAN.ranges)


def _error(capsys: pytest.CaptureFixture[str], path: Path | str) -> tuple[int, str]:
    status = main(["record", "info", str(path)])
    err = capsys.readouterr().err
    return status, err


@pytest.mark.parametrize(("content", "message"), [
    (b"", "is empty, not an MCAP recording"),
    (b"hello, world\n", "is not an MCAP file (no MCAP magic)"),
    (b"PK\x03\x04old npz", "a .npz recording of an older mssr"),
    (b"\x89MCAP0\r\n\x01\x00", "nothing readable"),
])
def test_bad_files_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       content: bytes, message: str) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    status, err = _error(capsys, path)
    assert status == 2
    assert err.count("\n") == 1
    assert err.startswith("mssr record info: error: ")
    assert message in err


def test_missing_file_and_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, err = _error(capsys, tmp_path / "nope.mcap")
    assert status == 2
    assert "does not exist" in err
    assert err.count("\n") == 1
    status, err = _error(capsys, tmp_path)
    assert status == 2
    assert "is a directory" in err


def _foreign(path: Path, *, schema_name: str, schema_encoding: str, data: bytes,
             message_encoding: str, topic: str = "/thing") -> None:
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema(schema_name, schema_encoding, data)
        cid = w.register_channel(topic, message_encoding, sid)
        w.add_message(cid, 5, b"\x00\x01\x00\x00\x07\x00\x00\x00", 5)
        w.finish()


def test_unknown_types(tmp_path: Path) -> None:
    # a ros2msg type no typestore knows: its definition in the file is enough
    path = tmp_path / "own.mcap"
    _foreign(path, schema_name="foo_msgs/msg/Bar", schema_encoding="ros2msg",
             data=b"uint32 value\n", message_encoding="cdr")
    info = RecordingFile(path).info()
    assert info.topic("/thing") is not None
    assert info.topic("/thing").type == "foo_msgs/msg/Bar"
    (m,) = RecordingFile(path).messages()
    assert m.msg.value == 7
    # a type with a protobuf schema and a JSON channel: listed, not decoded
    for enc, menc, match in (("protobuf", "cdr", "only ros2msg definitions are read"),
                             ("jsonschema", "json", "only ROS 2 CDR")):
        path = tmp_path / f"{enc}.mcap"
        _foreign(path, schema_name="x.Y", schema_encoding=enc, data=b"{}",
                 message_encoding=menc)
        assert RecordingFile(path).info().messages == 1
        with pytest.raises(ConfigurationError, match=match) as exc:
            list(RecordingFile(path).messages())
        assert "\n" not in str(exc.value)
    # a definition that does not parse
    path = tmp_path / "broken.mcap"
    _foreign(path, schema_name="foo_msgs/msg/Baz", schema_encoding="ros2msg",
             data=b"this is not a field\n", message_encoding="cdr")
    with pytest.raises(ConfigurationError, match="definition does not parse"):
        list(RecordingFile(path).messages())


def test_a_message_that_does_not_decode(tmp_path: Path) -> None:
    path = tmp_path / "short.mcap"
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        from mssr.record.types import msgdef

        sid = w.register_schema("sensor_msgs/msg/LaserScan", "ros2msg",
                                msgdef("sensor_msgs/msg/LaserScan"))
        cid = w.register_channel("/scan", "cdr", sid)
        w.add_message(cid, 5, b"\x00\x01\x00\x00\x07", 5)
        w.finish()
    with pytest.raises(ConfigurationError, match="does not decode"):
        list(RecordingFile(path).messages())


def test_reading_closes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    _chunked(path, 5)
    before = len(os.listdir("/proc/self/fd"))
    it = RecordingFile(path).messages()
    next(it)
    it.close()  # an abandoned iteration closes its file
    assert len(os.listdir("/proc/self/fd")) == before
