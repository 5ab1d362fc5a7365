"""A recording cut short (crash, SIGKILL, power loss): ``mssr record recover`` writes a
complete file every MCAP reader opens; ``mssr record info`` names the command; the writer
bounds what a cut loses (its chunks close at least every ``flush_period``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from mssr.cli import main
from mssr.messages import Header, LaserScan
from mssr.record import convert
from mssr.record.reader import RecordingFile
from mssr.record.recover import recover
from mssr.record.writer import Recorder
from mssr.timing import poll_until

SCAN = LaserScan(Header(0, "laser"), -math.pi / 2, math.pi / 2, math.pi / 360, 0.0, 1 / 75,
                 0.0, 81.91, np.linspace(0.5, 10.0, 361))
T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def cut(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A complete recording of 200 scans, /tf_static and /cmd_vel in chunks of 8 KiB, and
    the same file cut in the middle of a chunk (no summary, no footer)."""
    d = tmp_path_factory.mktemp("cut")
    full = d / "full.mcap"
    with Recorder(full, chunk_size=8192, metadata={"mssr/fusion": {"json": "{}"}}) as rec:
        rec.tf_static(T0, [("base_link", "laser", 0.1, 0.0, 0.3, 0.0)])
        for k in range(200):
            t = T0 + k * 13_333_333
            rec.write("/scan", "sensor_msgs/msg/LaserScan", convert.laser_scan(SCAN, t), t)
            if k % 7 == 0:
                rec.cmd_vel(t, 0.2, 0.01 * k)
    data = full.read_bytes()
    part = d / "cut.mcap"
    part.write_bytes(data[: int(len(data) * 0.6)])
    return full, part


def _stream_messages(path: Path) -> list[tuple[int, int, bytes]]:
    out = []
    with path.open("rb") as fh:
        try:
            for rec in StreamReader(fh).records:
                if type(rec).__name__ == "Message":
                    out.append((rec.channel_id, rec.log_time, bytes(rec.data)))
        except Exception:  # the cut: the stream ends inside a record
            pass
    return out


def test_the_indexed_readers_read_nothing_of_a_cut_file(cut: tuple[Path, Path]) -> None:
    _, part = cut
    with part.open("rb") as fh, pytest.raises(Exception):  # noqa: B017, PT011 - mcap's own
        list(make_reader(fh).iter_messages())


def test_recover_writes_a_complete_file_every_reader_opens(
    cut: tuple[Path, Path], tmp_path: Path
) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    full, part = cut
    intact = _stream_messages(part)
    assert 0 < len(intact) < len(_stream_messages(full))
    fixed = tmp_path / "fixed.mcap"
    res = recover(part, fixed)
    assert res.problem is not None
    assert res.problem.startswith("cut short")
    assert res.messages == len(intact)
    with fixed.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics is not None
        assert summary.statistics.message_count == len(intact)
        assert summary.chunk_indexes  # indexed
        got = [(m.log_time, bytes(m.data)) for _, _, m in reader.iter_messages()]
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        static = [c for c in summary.channels.values() if c.topic == "/tf_static"]
    assert got == [(t, d) for _, t, d in intact]  # every intact message, bytes and times
    assert meta == {"mssr/fusion": {"json": "{}"}}
    assert "durability: 1" in static[0].metadata["offered_qos_profiles"]  # latched, kept
    with fixed.open("rb") as fh:
        assert make_reader(fh).get_header().profile == "ros2"
    with AnyReader([fixed], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as bag:
        assert bag.message_count == len(intact)
        scans = [c for c in bag.connections if c.topic == "/scan"]
        last = [bag.deserialize(raw, c.msgtype) for c, _, raw in bag.messages(scans)][-1]
        np.testing.assert_array_equal(last.ranges, SCAN.ranges)
    info = RecordingFile(fixed).info()
    assert info.complete
    assert info.recover_command is None


def test_record_info_says_cut_short_and_names_recover(
    cut: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, part = cut
    assert main(["record", "info", str(part)]) == 0
    out = capsys.readouterr().out
    assert "INCOMPLETE: cut short" in out
    assert f"mssr record recover {part} " in out
    fixed = tmp_path / "f.mcap"
    assert main(["record", "recover", str(part), str(fixed)]) == 0
    assert f"wrote {fixed}" in capsys.readouterr().out
    assert main(["record", "info", str(fixed)]) == 0
    out = capsys.readouterr().out
    assert "State:             complete" in out
    assert "Recover:" not in out
    # a second time: the output exists
    assert main(["record", "recover", str(part), str(fixed)]) == 2
    assert "exists (--force replaces it)" in capsys.readouterr().err
    assert main(["record", "recover", str(part), str(fixed), "--force"]) == 0
    capsys.readouterr()
    assert main(["record", "recover", str(part), str(part), "--force"]) == 2
    assert "is the file to recover" in capsys.readouterr().err
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_bytes(b"hello")
    assert main(["record", "recover", str(not_mcap), str(tmp_path / "y.mcap")]) == 2
    assert not (tmp_path / "y.mcap").exists()


def test_a_quiet_recording_still_closes_its_chunk(tmp_path: Path) -> None:
    """No write after the last messages: the flush timer finishes their chunk anyway, so a
    cut then loses nothing of them (was: they stayed in the open chunk until the next write)."""
    path = tmp_path / "quiet.mcap"
    with Recorder(path, flush_period=0.1) as rec:
        for k in range(3):
            rec.cmd_vel(T0 + k, 0.1, 0.0)
        on_disk = poll_until(lambda: len(_stream_messages(path)) == 3 or None, 20.0, 0.02)
        assert on_disk, "the chunk was not finished while the recording went quiet"
        # and synced to the disk by the timer (a power loss loses at most ~2 flush periods)
        assert poll_until(lambda: rec.syncs or None, 20.0, 0.02)


def test_the_timer_syncs_the_file_not_the_writers_thread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os
    import threading

    synced: list[tuple[int, str]] = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(
        (fd, threading.current_thread().name)), real(fd))[1])
    with Recorder(tmp_path / "s.mcap", flush_period=0.05) as rec:
        for k in range(50):
            rec.cmd_vel(T0 + k, 0.1, 0.0)
        assert poll_until(lambda: synced or None, 20.0, 0.02)
    assert {name for _, name in synced} == {"mssr-record-flush"}


def test_the_default_flush_period_bounds_the_loss_to_a_second() -> None:
    import inspect

    assert inspect.signature(Recorder).parameters["flush_period"].default == 1.0
