"""The live view: a WebSocket client (subprotocol foxglove.sdk.v1) on an in-process
foxglove-sdk server on a free port subscribes to /scan and /odometry/filtered and decodes
what arrives with rosbags (the same CDR bytes as the file)."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import websockets
from rosbags.typesys import Stores, get_typestore

from mssr.errors import DeviceError, FrameError
from mssr.messages import Header, LaserScan
from mssr.record import convert
from mssr.record.live import SUBPROTOCOL, decode_message_data, subscribe_request
from mssr.record.reader import RecordingFile
from mssr.record.writer import Recorder

SCAN = LaserScan(Header(1_000, "laser"), -math.pi / 2, math.pi / 2, math.pi / 360, 0.0,
                 1 / 75, 0.0, 81.91, np.linspace(0.5, 10.0, 361))
POSE = (1.25, -0.5, 0.75)
COV = np.diag([0.01, 0.02, 0.003])


@pytest.fixture(scope="module", autouse=True)
def _foxglove_runtime() -> None:
    """foxglove-sdk starts its network runtime (6 descriptors: epoll, eventfd, a socket
    pair) with the first server of the process and keeps it for the process's lifetime:
    start it before the tests' descriptor check, so that each test's own leaks show."""
    Recorder(live="127.0.0.1:0").close()


def _publish(rec: Recorder) -> None:
    rec.scan(SCAN)
    rec.odometry("/odometry/filtered", 2_000, POSE, covariance=COV)


async def _client(rec: Recorder) -> tuple[dict[str, Any], dict[str, tuple[int, bytes]]]:
    url = f"ws://127.0.0.1:{rec.live_port}"
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:  # type: ignore[list-item]
        assert ws.subprotocol == SUBPROTOCOL
        channels: dict[str, Any] = {}
        while not {"/scan", "/odometry/filtered"} <= set(channels):
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10.0))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        topics = {1: "/scan", 2: "/odometry/filtered"}
        await ws.send(subscribe_request({sid: channels[t]["id"] for sid, t in topics.items()}))
        got: dict[str, tuple[int, bytes]] = {}
        for _ in range(500):  # the server takes the subscription asynchronously: log until
            _publish(rec)     # data arrives (bounded; no sleeping)
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.05)
            except TimeoutError:
                continue
            if isinstance(frame, bytes):
                sid, t, payload = decode_message_data(frame)
                got[topics[sid]] = (t, payload)
                if len(got) == 2:
                    break
        return channels, got


def test_live_view_serves_the_recorded_bytes(tmp_path: Path) -> None:
    with Recorder(tmp_path / "live.mcap", live="127.0.0.1:0") as rec:
        assert rec.live_port is not None
        assert rec.live_port > 0
        _publish(rec)  # the channels exist (are advertised) once something was logged
        channels, got = asyncio.run(_client(rec))
    scan_ch = channels["/scan"]
    assert (scan_ch["encoding"], scan_ch["schemaName"], scan_ch["schemaEncoding"]) == (
        "cdr", "sensor_msgs/msg/LaserScan", "ros2msg")
    assert "float32[] ranges" in scan_ch["schema"]
    assert set(got) == {"/scan", "/odometry/filtered"}
    ts = get_typestore(Stores.ROS2_HUMBLE)
    t, data = got["/scan"]
    assert t == 1_000
    assert data == convert.laser_scan(SCAN, 1_000)
    scan = ts.deserialize_cdr(data, "sensor_msgs/msg/LaserScan")
    np.testing.assert_array_equal(scan.ranges, SCAN.ranges)
    t, data = got["/odometry/filtered"]
    odo = ts.deserialize_cdr(data, "nav_msgs/msg/Odometry")
    assert (t, odo.pose.pose.position.x, odo.pose.pose.position.y) == (2_000, 1.25, -0.5)
    assert np.asarray(odo.pose.covariance).reshape(6, 6)[5, 5] == 0.003


def test_a_taken_port_is_one_error() -> None:
    with Recorder(live="127.0.0.1:0") as rec:
        port = rec.live_port
        with pytest.raises(DeviceError, match=f"cannot serve the live view on 127.0.0.1:{port}"):
            Recorder(live=f"127.0.0.1:{port}")


def test_message_data_frames() -> None:
    assert decode_message_data(b"\x01" + (7).to_bytes(4, "little") +
                               (9).to_bytes(8, "little") + b"cdr") == (7, 9, b"cdr")
    with pytest.raises(FrameError, match="13"):
        decode_message_data(b"\x01\x00")
    with pytest.raises(FrameError, match="opcode 0x02"):
        decode_message_data(b"\x02" + bytes(12))



async def _subscriber(rec: Recorder, topic: str, quiet: float, most: int = 1) -> list[bytes]:
    """Connect to the live view, subscribe to ``topic`` and return the payloads that arrive
    (nothing is written meanwhile): ``most`` of them, or fewer when none has come for
    ``quiet`` s."""
    url = f"ws://127.0.0.1:{rec.live_port}"
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:  # type: ignore[list-item]
        channels: dict[str, Any] = {}
        while topic not in channels:
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10.0))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        await ws.send(subscribe_request({1: channels[topic]["id"]}))
        got: list[bytes] = []
        while len(got) < most:
            try:
                frame = await asyncio.wait_for(ws.recv(), quiet)
            except TimeoutError:
                break
            if isinstance(frame, bytes):
                got.append(decode_message_data(frame)[2])
        return got


def test_a_late_subscriber_gets_tf_static_and_the_file_holds_it_once(tmp_path: Path) -> None:
    mounts = [("base_link", "laser", 0.2, 0.0, 0.3, 0.0),
              ("base_link", "gps", -0.1, 0.0, 0.9, 0.0)]
    path = tmp_path / "late.mcap"
    with Recorder(path, live="127.0.0.1:0") as rec:
        rec.tf_static(5_000, mounts)  # written once, before any client is there
        _publish(rec)  # /scan too
        # each client that subscribes later is sent /tf_static at once, as it was written
        for _ in range(2):
            assert asyncio.run(_subscriber(rec, "/tf_static", 10.0)) == [
                convert.tf_message(5_000, mounts)]
        # an ordinary topic is not latched: a late subscriber waits for new data
        assert asyncio.run(_subscriber(rec, "/scan", 0.3)) == []
    counts = {t.topic: t.count for t in RecordingFile(path).info().topics}
    assert counts["/tf_static"] == 1  # the live view's re-sends stay out of the file
    assert counts["/scan"] == 1
