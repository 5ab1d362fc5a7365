"""The pitched 3D laser scanner in the runtime (``kind = "lms_pitching"``): one short run on
the simulated clock, its whole sweeps on the cycle records (``points``, base_link) and as
``/points`` (sensor_msgs/PointCloud2) in a recording that rosbags reads; a box lower than
the scan plane shows in the sweep."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from mssr.errors import ConfigurationError
from mssr.robot.config import parse_config
from mssr.robot.loop import Runtime
from mssr.robot.outputs import CycleRecord
from mssr.sim.world import Box, World

CONFIG = """
[devices.board]
kind = "mssr_board"
port = "sim"

[devices.lms3d]
kind = "lms_pitching"
port = "sim"
period = 2.0          # a whole sweep (25 deg) every second
mount = { x = 0.2, y = 0.0, z = 0.4, yaw = 0.0 }
"""
#: a box 0.2 m high, 1.5 m ahead of the scanner: below the 0.4 m scan plane
BOX = Box(1.7, 0.0, 0.4, 0.6, height=0.2)


@pytest.fixture(scope="module")
def pitched_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[CycleRecord], Path]:
    from mssr.record.robot import open_runtime_recorder

    cfg = parse_config(CONFIG)
    world = World(World.rectangle(6.0, 4.0, origin=(-2.0, -2.0)).walls, obstacles=[BOX])
    path = tmp_path_factory.mktemp("pitch") / "pitched.mcap"
    records: list[CycleRecord] = []
    with Runtime(cfg, simulated_clock=True, sim_world=world,
                 publishers=[records.append]) as rt:
        recorder, publisher = open_runtime_recorder(rt, str(path), None)
        with recorder:
            rt.publishers.append(publisher)
            rt.run(2.3)
    return records, path


def test_whole_sweeps_reach_the_cycle_records_in_base_link(
    pitched_run: tuple[list[CycleRecord], Path],
) -> None:
    records, _ = pitched_run
    sweeps = [r.points for r in records if r.points is not None]
    assert 1 <= len(sweeps) <= 2  # at 1 s and 2 s (the second as the reader thread keeps up)
    assert all(r.scan is None for r in records)  # pitched planes are not level scans
    for pts in sweeps:
        assert pts.dtype == np.float64
        assert pts.ndim == 2
        assert pts.shape[1] == 3
        assert pts.shape[0] > 5000
        assert not pts.flags.writeable
        z = pts[:, 2]
        assert z.min() > -0.03  # the floor is z = 0 in base_link (each scan's own pitch)
        assert np.sum(np.abs(z) < 0.02) > 200  # nose-down beams meet the floor
        assert z.max() < 0.4 + 4.5 * math.tan(math.radians(12.5)) + 0.05
        on_box = (np.abs(pts[:, 0] - BOX.x) < 0.25) & (np.abs(pts[:, 1]) < 0.3) \
            & (z > 0.05) & (z < BOX.height + 0.02)
        assert on_box.sum() > 20  # the low box, which the level scan plane passes over


def test_sweeps_are_recorded_as_pointcloud2_that_rosbags_reads(
    pitched_run: tuple[list[CycleRecord], Path],
) -> None:
    records, path = pitched_run
    ts = get_typestore(Stores.ROS2_HUMBLE)
    clouds = []
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=["/points"]):
            assert schema is not None
            assert schema.name == "sensor_msgs/msg/PointCloud2"
            assert channel.message_encoding == "cdr"
            msg = ts.deserialize_cdr(message.data, schema.name)
            assert msg.header.frame_id == "base_link"
            assert [f.name for f in msg.fields] == ["x", "y", "z"]
            assert msg.height == 1
            clouds.append(np.frombuffer(bytes(msg.data), dtype="<f4")
                          .reshape(msg.width, 3))
    expected = [r.points for r in records if r.points is not None]
    assert len(clouds) == len(expected)
    for got, want in zip(clouds, expected, strict=True):
        assert np.array_equal(got, want.astype(np.float32))


def test_a_pitching_scanner_config_is_checked() -> None:
    cfg = parse_config(CONFIG)
    dev = cfg.pitching_lms
    assert dev is not None
    assert (dev.sweep_deg, dev.period, dev.stream, dev.baud) == (25.0, 2.0, True, 500000)
    assert cfg.lms is None  # not a planar scanner
    with pytest.raises(ConfigurationError, match=r"devices\.lms3d\.sweep_deg = 0: "):
        parse_config(CONFIG + "sweep_deg = 0\n")
    with pytest.raises(ConfigurationError, match=r"devices\.lms3d\.mirror_offset = "):
        parse_config(CONFIG + "mirror_offset = [0, 0, 20]\n")
