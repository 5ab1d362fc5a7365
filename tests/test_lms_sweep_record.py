"""`mssr lms sweep --record FILE.mcap`: the pitching scanner's sweep as ROS 2 messages, every
scan on /scan and the finished cloud on /points, read back by an independent reader (the
mcap reader and rosbags' deserializer, not our code)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from mssr.cli import main
from mssr.errors import ConfigurationError


def test_sweep_recorded_as_scans_and_a_point_cloud(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "sweep.mcap"
    assert main(["lms", "sweep", "--sim", "--record", str(path), "--period", "1.0",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["record"] == str(path)
    assert summary["ply"] is None
    ts = get_typestore(Stores.ROS2_HUMBLE)
    scans, clouds = [], []
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert channel.message_encoding == "cdr"
            assert schema is not None
            assert schema.encoding == "ros2msg"
            msg = ts.deserialize_cdr(message.data, schema.name)
            if channel.topic == "/scan":
                scans.append(msg)
            elif channel.topic == "/points":
                clouds.append(msg)
    assert len(scans) == summary["scans"]
    assert len(clouds) == 1
    cloud = clouds[0]
    assert cloud.width * cloud.height == summary["points"] > 1000
    assert [f.name for f in cloud.fields][:3] == ["x", "y", "z"]
    xyz = np.frombuffer(bytes(cloud.data), dtype=np.float32).reshape(-1, cloud.point_step // 4)
    assert np.all(np.isfinite(xyz[:, :3]))
    assert np.ptp(xyz[:, 2]) > 0.1  # a pitched sweep spans heights, not one plane


def test_sweep_needs_an_output() -> None:
    with pytest.raises(ConfigurationError, match=r"--ply FILE\.ply and/or --record"):
        main(["--debug", "lms", "sweep", "--sim"])
    assert main(["lms", "sweep", "--sim", "--record", "/nonexistent/d/s.mcap"]) == 2
