"""Issue 22's outputs, accepted end to end: one run on the simulated clock (the 2D laser,
a pitching 3D laser, a goal) recorded to a file and served on the live view at once, as
``mssr run --record F --live :0`` does; a Foxglove WebSocket client subscribes to /map,
/plan, /obstacles, /points and /tf while it drives. What it gets and what the file holds
open in rosbags (every message of those topics deserialized), /map in the map frame at
>= 1 Hz with map -> odom in /tf, and the navigation layout names only topics the run
wrote."""

from __future__ import annotations

import asyncio
import io
import json
import math
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import websockets

from mssr.record.live import SUBPROTOCOL, decode_message_data, subscribe_request
from mssr.record.types import TOPIC_TYPES, typestore
from mssr.record.writer import Recorder

CONFIG = """
[devices.board]
kind = "mssr_board"
port = "sim"

[devices.lms]
kind = "lms2xx"
port = "sim"

[devices.lms3d]
kind = "lms_pitching"
port = "sim"
frame_id = "laser3d"
period = 2.0
mount = { x = 0.1, y = 0.0, z = 0.6, yaw = 0.0 }
"""
#: what the live client waits for (each arrives more than once while driving)
TOPICS = ("/map", "/plan", "/obstacles", "/points", "/tf")
GOAL = (3.0, 0.8, math.pi / 2)  # ~12 s of driving: the run ends long before


@pytest.fixture(scope="module", autouse=True)
def _foxglove_runtime() -> None:
    """foxglove-sdk keeps its network runtime (6 descriptors) from the first server of the
    process on: start it before the tests' descriptor check (as test_record_live does)."""
    Recorder(live="127.0.0.1:0").close()


async def _live_client(port: int, done: threading.Event
                       ) -> tuple[dict[str, Any], dict[str, list[tuple[int, bytes]]]]:
    """Subscribe to each of TOPICS as it is advertised; collect (log time, payload) until
    two of each have come (or ``done`` is set: the run ended)."""
    url = f"ws://127.0.0.1:{port}"
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:  # type: ignore[list-item]
        channels: dict[str, Any] = {}
        sub: dict[int, str] = {}
        got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in TOPICS}
        retries: list[str] = []
        while not done.is_set() and not all(len(v) >= 2 for v in got.values()):
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            if isinstance(frame, bytes):
                sid, t, payload = decode_message_data(frame)
                got[sub[sid]].append((t, payload))
                continue
            msg = json.loads(frame)
            unknown = str(msg.get("message", "")) if msg["op"] == "status" else ""
            if unknown.startswith("Unknown channel ID: "):
                # foxglove-sdk 0.30 advertises a new channel a moment before it can be
                # subscribed: a client that subscribes at once is refused; ask again
                cid = int(unknown.rsplit(" ", 1)[1])
                topic = next(t for t, c in channels.items() if c["id"] == cid)
                sid = len(sub) + 1
                sub[sid] = topic
                await ws.send(subscribe_request({sid: cid}))
                retries.append(topic)
                continue
            if msg["op"] != "advertise":
                continue
            new = {}
            for c in msg["channels"]:
                channels[c["topic"]] = c
                if c["topic"] in TOPICS and c["topic"] not in sub.values():
                    sid = len(sub) + 1
                    sub[sid] = c["topic"]
                    new[sid] = c["id"]
            if new:
                await ws.send(subscribe_request(new))
        return channels, got


@pytest.fixture(scope="module")
def nav_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from mssr.commands._recording import runtime_recording
    from mssr.robot.config import parse_config
    from mssr.robot.loop import Runtime
    from mssr.sim.world import Box, World

    path = tmp_path_factory.mktemp("navout") / "nav.mcap"
    world = World.rectangle(6.0, 4.0, origin=(-1.0, -2.0)).with_obstacles(
        [Box(1.5, -0.8, 0.4, 0.4, height=0.25)])  # below the 2D plane, seen in 3D
    summary: list[Any] = []
    done = threading.Event()
    with Runtime(parse_config(CONFIG), simulated_clock=True, pace=4.0,
                 sim_world=world) as rt, \
            runtime_recording(rt, str(path), "127.0.0.1:0", status=io.StringIO()) as rec:
        assert rec is not None
        assert rec.live_port is not None
        rt.go_to(*GOAL)

        def run() -> None:
            try:
                summary.append(rt.run(6.0))  # 6 /map at least
            finally:
                done.set()

        runner = threading.Thread(target=run)
        runner.start()
        try:
            channels, got = asyncio.run(_live_client(rec.live_port, done))
        except BaseException:
            rt.request_stop("test failed")
            raise
        finally:
            runner.join(60.0)
    return {"path": path, "channels": channels, "live": got, "summary": summary[0]}


def _file_messages(path: Path, topics: tuple[str, ...]) -> dict[str, list[tuple[int, Any, bytes]]]:
    """Every message of ``topics`` in the recording, deserialized by rosbags' AnyReader:
    (log time ns, message, raw CDR)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, Any, bytes]]] = {t: [] for t in topics}
    with AnyReader([path], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for c in conns:
            assert c.msgtype == TOPIC_TYPES[c.topic]
        for c, t, raw in reader.messages(connections=conns):
            out[c.topic].append((t, reader.deserialize(raw, c.msgtype), bytes(raw)))
    return out


def test_the_live_view_serves_map_plan_obstacles_points_and_map_to_odom(
        nav_run: dict[str, Any]) -> None:
    channels, live = nav_run["channels"], nav_run["live"]
    for topic in TOPICS:
        ch = channels[topic]
        assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == (
            "cdr", TOPIC_TYPES[topic], "ros2msg")
        assert len(live[topic]) >= 2, (topic, {t: len(v) for t, v in live.items()})
    ts = typestore()
    msgs = {t: [ts.deserialize_cdr(p, TOPIC_TYPES[t]) for _, p in live[t]] for t in TOPICS}
    for m in msgs["/map"]:
        assert m.header.frame_id == "map"
        assert m.info.width * m.info.height == len(m.data) > 0
    for m in msgs["/plan"]:
        assert m.header.frame_id == "map"
        end = m.poses[-1].pose.position
        assert (end.x, end.y) == pytest.approx(GOAL[:2])
    for m in msgs["/obstacles"]:
        assert {mk.header.frame_id for mk in m.markers} == {"map"}
    for m in msgs["/points"]:
        assert m.header.frame_id == "base_link"
        assert m.width * m.height > 100
    frames = {(t.header.frame_id, t.child_frame_id) for m in msgs["/tf"] for t in m.transforms}
    assert ("odom", "base_link") in frames
    # the same bytes as the file, at the same log times
    stored = _file_messages(nav_run["path"], TOPICS)
    for topic in ("/map", "/plan", "/obstacles", "/points"):
        in_file = {(t, raw) for t, _, raw in stored[topic]}
        assert set(live[topic]) <= in_file, topic


def test_the_recording_opens_in_rosbags_with_the_map_at_1_hz(nav_run: dict[str, Any]
                                                             ) -> None:
    assert nav_run["summary"].collisions == 0
    stored = _file_messages(nav_run["path"], (*TOPICS, "/odometry/filtered"))
    assert all(stored[t] for t in TOPICS)
    maps = [m for _, m, _ in stored["/map"]]
    assert {m.header.frame_id for m in maps} == {"map"}
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in maps])
    poses = stored["/odometry/filtered"]
    span = (poses[-1][0] - poses[0][0]) * 1e-9
    assert len(maps) >= math.floor(span)  # one at the start, then every second
    assert np.diff(stamps).max() <= 1.0 + 1e-6  # was 1.1 s: a cycle late in rounding
    diag = [t for t, _, _ in _file_messages(nav_run["path"], ("/diagnostics",))["/diagnostics"]]
    assert np.diff(diag).max() <= 1.0e9 + 1e3  # /diagnostics once a second too
    g = maps[-1]
    data = np.asarray(g.data)
    assert (data > 65).any()
    assert ((data >= 0) & (data < 35)).any()
    # map -> odom in /tf with each /map, the identity (REP-105: the EKF's world is the map)
    tf_map = [(t, tr) for t, m, _ in stored["/tf"] for tr in m.transforms
              if (tr.header.frame_id, tr.child_frame_id) == ("map", "odom")]
    assert {t for t, _ in tf_map} >= {t for t, _, _ in stored["/map"]}
    for _, tr in tf_map:
        q, p = tr.transform.rotation, tr.transform.translation
        assert (p.x, p.y, p.z, q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    clouds = [m for _, m, _ in stored["/points"]]
    fields = {f.name for f in clouds[0].fields}
    assert {"x", "y", "z"} <= fields
    plans = [m for _, m, _ in stored["/plan"]]
    assert all(m.header.frame_id == "map" and len(m.poses) >= 2 for m in plans)


def test_the_navigation_layout_is_a_foxglove_layout_of_topics_the_run_wrote(
        nav_run: dict[str, Any]) -> None:
    from mssr.record.reader import RecordingFile

    docs = Path(__file__).resolve().parent.parent / "docs"
    base = json.loads((docs / "foxglove-layout.json").read_text())
    nav = json.loads((docs / "foxglove-navigation.json").read_text())
    assert set(nav) == set(base) == {"version", "content"}
    assert nav["version"] == base["version"]

    def panels(node: dict[str, Any]) -> list[dict[str, Any]]:
        if node["type"] == "panel":
            return [node]
        assert node["type"] in ("split", "tabs", "stack"), node["type"]
        return [p for item in node["items"] for p in panels(item["content"])]

    for layout in (base, nav):
        for p in panels(layout["content"]):
            assert {"panelType", "config", "title"} <= set(p)
    three = [p["config"] for p in panels(nav["content"]) if p["panelType"] == "ThreeDee"]
    assert len(three) == 2
    written = {t.topic for t in RecordingFile(nav_run["path"]).info().topics}
    for config in three:
        assert config["fixedFrame"] == "map"
        topics = set(config["topics"])
        assert {"/map", "/plan", "/obstacles"} <= topics
        assert topics <= written, topics - written  # the layout names nothing unwritten
