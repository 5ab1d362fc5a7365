"""The robot as an rmw_zenoh ROS 2 node, on loopback: plain eclipse-zenoh sessions act as a
ROS 2 node on rmw_zenoh would (its keys, tokens, attachments, and for a transient-local
subscription the zenoh-ext advanced subscriber rmw_zenoh declares).

What a ROS 2 node does is rebuilt here from rmw_zenoh's design doc with plain string
splitting and struct, and type hashes come from rosbags directly, so the checks do not
lean on the parser under test. Zenoh runs in-process; ports are chosen at run time; waits
are for events, bounded.
"""

from __future__ import annotations

import json
import struct
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import pytest

from mssr.record.convert import twist
from mssr.robot.config import paper_config
from mssr.robot.loop import Runtime
from mssr.robot.outputs import CycleRecord
from mssr.telecontrol import RobotLink
from mssr.telecontrol.ros2 import entity_gid
from mssr.timing import poll_until

T = TypeVar("T")
NS = "mssr1"
BASE: dict[str, Any] = {
    "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    "transport": {"shared_memory": {"enabled": False}},
}
TWIST_DDS = "geometry_msgs::msg::dds_::Twist_"


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def zconfig(cfg: dict[str, Any]) -> Any:
    import zenoh

    return zenoh.Config.from_json5(json.dumps(cfg))


def peer_cfg(port: int, *, listen: bool, mode: str = "peer", **mssr: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = json.loads(json.dumps(BASE))
    ep = {"endpoints": [f"tcp/127.0.0.1:{port}"]}
    cfg.update({"mode": mode, "listen" if listen else "connect": ep})
    if mssr:
        cfg["metadata"] = {"mssr": mssr}
    return cfg


def wait_for(fn: Callable[[], T | None], what: str, timeout: float = 15.0) -> T:
    value = poll_until(fn, timeout, 0.01)
    if value is None:
        pytest.fail(f"timed out waiting for {what}")
    return value


def jazzy_store() -> Any:
    """rosbags' Jazzy types with mssr_msgs, built here (not the module's cache)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from mssr.record.types import MSSR_MSG_DEFINITIONS

    ts = get_typestore(Stores.ROS2_JAZZY)
    for name, text in MSSR_MSG_DEFINITIONS.items():
        ts.register(get_types_from_msg(text, name))
    return ts


def ros_type(dds: str) -> str:
    pkg, kind, dds_, name = dds.split("::")
    assert dds_ == "dds_", dds
    assert name.endswith("_"), dds
    return f"{pkg}/{kind}/{name[:-1]}"


def split_token(key: str) -> dict[str, Any]:
    """A liveliness token's parts, as docs/design.md lists them."""
    p = key.split("/")
    out = {"domain": p[1], "zid": p[2], "nid": p[3], "id": p[4], "kind": p[5],
           "enclave": p[6], "ns": p[7], "node": p[8]}
    if p[5] != "NN":
        out.update(topic=p[9].replace("%", "/"), type=p[10], hash=p[11], qos=p[12])
    return out


class Robot:
    """The runtime with every device simulated, its RobotLink with the ros2 setting."""

    def __init__(self) -> None:
        self.port = free_port()
        # as docs/zenoh/robot-ros2-router.json5: the robot's session is the router the
        # ROS 2 nodes (peers) connect to, in rmw_zenohd's place
        self.link = RobotLink(zconfig(peer_cfg(self.port, listen=True, mode="router",
                                               robot=NS, ros2={"namespace": f"/{NS}"})))
        self.rt = Runtime(paper_config().all_simulated(), commands=self.link.commands)
        self.rt.publishers.append(self.link.publisher(self.rt))
        self.last: CycleRecord | None = None
        self.rt.publishers.append(self._keep)
        self.thread = threading.Thread(target=self.rt.run, name="test-ros2-runtime")
        self.thread.start()

    def _keep(self, record: CycleRecord) -> None:
        self.last = record

    def moving(self) -> bool | None:
        rec = self.last
        return True if rec is not None and rec.wheel_target != (0.0, 0.0) else None

    def still(self) -> bool | None:
        rec = self.last
        return True if rec is not None and rec.wheel_target == (0.0, 0.0) else None

    def close(self) -> None:
        self.rt.request_stop("test over")
        self.thread.join(10.0)
        self.rt.close()
        self.link.close()


def _sockets() -> set[str]:
    import os

    out = set()
    for name in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{name}")
        except OSError:
            continue
        if target.startswith("socket:"):
            out.add(f"{name}:{target}")
    return out


def _callback_threads() -> set[threading.Thread]:
    return {t for t in threading.enumerate() if "pyo3-closure" in t.name and t.is_alive()}


@pytest.fixture(autouse=True)
def zenoh_settled() -> Iterator[None]:
    """Zenoh closes a closed session's TCP links on its own runtime threads, and ends the
    threads of Python callbacks when the Rust side drops them, shortly after ``close()``
    or a query's end (on a loaded machine: after the leak check looked): wait, bounded, for
    the sockets and callback threads a test started to go before the leak check
    (tests/conftest.py), which still fails what remains."""
    sockets, threads = _sockets(), _callback_threads()
    yield
    poll_until(lambda: (not (_sockets() - sockets) and not (_callback_threads() - threads))
               or None, 3.0, 0.01)


@pytest.fixture(scope="module", autouse=True)
def zenoh_runtime() -> None:
    """Zenoh's runtime threads and their file descriptors start with the first listening
    and the first connecting session, then live as long as the process: start them before
    the leak checks (tests/conftest.py) take their first snapshot."""
    import zenoh

    port = free_port()
    with zenoh.open(zconfig(peer_cfg(port, listen=True))) as listener, \
            zenoh.open(zconfig(peer_cfg(port, listen=False))) as other:
        other.put("mssr/warm-up", b"")
        assert str(listener.zid()) in {str(z) for z in other.info.peers_zid()}


@pytest.fixture(scope="module")
def robot(zenoh_runtime: None) -> Iterator[Robot]:
    r = Robot()
    wait_for(lambda: r.last, "the first cycle", 20.0)
    yield r
    r.close()


@pytest.fixture
def ros_node(robot: Robot) -> Iterator[Any]:
    """A Zenoh session in rmw_zenoh's place: a peer connected to the router (the robot)."""
    import zenoh

    with zenoh.open(zconfig(peer_cfg(robot.port, listen=False))) as session:
        yield session


def tokens(session: Any) -> dict[str, dict[str, Any]]:
    return {str(r.ok.key_expr): split_token(str(r.ok.key_expr))
            for r in session.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok}


def robot_tokens(session: Any, want: set[str]) -> dict[str, dict[str, Any]] | None:
    found = {k: t for k, t in tokens(session).items() if t["ns"] == f"%{NS}"}
    topics = {t.get("topic") for t in found.values()}
    return found if want <= topics else None


def test_the_graph_shows_the_node_its_publishers_and_cmd_vel(robot: Robot,
                                                              ros_node: Any) -> None:
    want = {f"/{NS}/{t}" for t in ("odometry/filtered", "odom", "tf", "tf_static",
                                   "joint_states", "scan", "sonar/sonar_0", "diagnostics",
                                   "cmd_vel")}
    found = wait_for(lambda: robot_tokens(ros_node, want), "the robot's tokens")
    ts = jazzy_store()
    nodes = [t for t in found.values() if t["kind"] == "NN"]
    assert [(t["node"], t["enclave"], t["nid"], t["id"]) for t in nodes] == [
        ("mssr", "%", "0", "0")]
    subs = [t for t in found.values() if t["kind"] == "MS"]
    assert sorted((t["topic"], t["type"], t["qos"]) for t in subs) == [
        (f"/{NS}/cmd_vel", TWIST_DDS, "::,10:,:,:,,"),
        (f"/{NS}/goal_pose", "geometry_msgs::msg::dds_::PoseStamped_", "::,10:,:,:,,")]
    pubs = {t["topic"]: t for t in found.values() if t["kind"] == "MP"}
    assert f"/{NS}/cmd_vel" not in pubs  # the command in force is not put back
    for topic, t in pubs.items():
        assert t["hash"] == ts.hash_rihs01(ros_type(t["type"])), topic
        assert t["zid"] == nodes[0]["zid"]
        assert t["node"] == "mssr"
    assert pubs[f"/{NS}/tf_static"]["qos"] == ":1:,1:,:,:,,"  # transient local, depth 1
    assert pubs[f"/{NS}/scan"]["qos"] == "2::,5:,:,:,,"  # best effort: sensor data
    assert pubs[f"/{NS}/odometry/filtered"]["type"] == "nav_msgs::msg::dds_::Odometry_"
    ids = [int(t["id"]) for t in found.values() if t["kind"] != "NN"]
    assert len(set(ids)) == len(ids)


def test_every_sample_is_in_rmw_zenohs_format(robot: Robot, ros_node: Any) -> None:
    samples: dict[str, list[tuple[bytes, bytes | None]]] = defaultdict(list)
    lock = threading.Lock()

    def keep(sample: Any) -> None:
        att = sample.attachment
        with lock:
            samples[str(sample.key_expr)].append(
                (sample.payload.to_bytes(), None if att is None else att.to_bytes()))

    def enough() -> bool | None:
        with lock:
            n = {k.split("/")[-3]: len(v) for k, v in samples.items()}
        return True if n.get("filtered", 0) >= 5 and n.get("scan", 0) >= 2 \
            and n.get("sonar_0", 0) >= 2 else None

    sub = ros_node.declare_subscriber("0/**", keep)
    try:
        wait_for(enough, "odometry, scans and sonar ranges")
    finally:
        sub.undeclare()
    gids = {t["topic"]: entity_gid(k) for k, t in tokens(ros_node).items() if t["kind"] == "MP"}
    ts = jazzy_store()
    now = time.time_ns()
    with lock:
        seen = dict(samples)
    assert len(seen) >= 5
    for key, got in seen.items():
        parts = key.split("/")
        domain, topic, dds, hash_ = parts[0], "/" + "/".join(parts[1:-2]), parts[-2], parts[-1]
        assert domain == "0", key
        assert topic.startswith(f"/{NS}/"), key
        msgtype = ros_type(dds)
        assert hash_ == ts.hash_rihs01(msgtype), key
        seqs = []
        for payload, att in got:
            ts.deserialize_cdr(payload, msgtype)  # a Jazzy node decodes it
            assert att is not None, key
            assert len(att) == 33, key
            seq, stamp, n, gid = struct.unpack("<qqB16s", att)
            assert n == 16, key
            assert gid == gids[topic], key  # the GID of the topic's MP token
            assert abs(stamp - now) < 120e9, key  # Unix time, ns
            seqs.append(seq)
        assert seqs == sorted(set(seqs)), (key, seqs)  # rising (DROP may skip one)
        assert seqs[0] >= 1, (key, seqs)


def test_tf_static_reaches_a_late_transient_local_subscriber(robot: Robot,
                                                              ros_node: Any) -> None:
    import zenoh.ext

    got: list[Any] = []
    event = threading.Event()

    def keep(sample: Any) -> None:
        got.append(sample)
        event.set()

    ts = jazzy_store()
    msgtype = "tf2_msgs/msg/TFMessage"
    key = f"0/{NS}/tf_static/tf2_msgs::msg::dds_::TFMessage_/{ts.hash_rihs01(msgtype)}"
    # what rmw_zenoh declares for a transient-local, reliable subscription of depth 1
    sub = zenoh.ext.declare_advanced_subscriber(
        ros_node, key, keep, subscriber_detection=True,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
        recovery=zenoh.ext.RecoveryConfig(heartbeat=True))
    try:
        assert event.wait(10.0), "no /tf_static for a late subscriber"
    finally:
        sub.undeclare()
    msg = ts.deserialize_cdr(got[0].payload.to_bytes(), msgtype)
    frames = {t.child_frame_id for t in msg.transforms}
    assert {"laser", "gps"} <= frames
    assert got[0].attachment is not None
    assert len(got[0].attachment.to_bytes()) == 33


def test_a_ros2_twist_drives_the_robot_and_its_tokens_loss_stops_it(robot: Robot,
                                                                    ros_node: Any) -> None:
    zid = str(ros_node.zid())
    h = jazzy_store().hash_rihs01("geometry_msgs/msg/Twist")
    key = f"0/{NS}/cmd_vel/{TWIST_DDS}/{h}"
    mp = (f"@ros2_lv/0/{zid}/0/10/MP/%/%/teleop_twist_keyboard/%{NS}%cmd_vel/{TWIST_DDS}/"
          f"{h}/::,10:,:,:,,")
    ms = (f"@ros2_lv/0/{zid}/0/11/MS/%/%/teleop_twist_keyboard/%{NS}%odom/"
          f"nav_msgs::msg::dds_::Odometry_/{jazzy_store().hash_rihs01('nav_msgs/msg/Odometry')}"
          "/::,10:,:,:,,")
    gid = entity_gid(mp)
    link = robot.link
    seq = [0]

    def put(v: float, *, attachment: bool = True) -> None:
        seq[0] += 1
        att = struct.pack("<qqB16s", seq[0], time.time_ns(), 16, gid) if attachment else None
        ros_node.put(key, twist(v, 0.0), attachment=att)

    def control() -> dict[str, Any]:
        return dict(link.status()["control"])

    wait_for(lambda: link.status()["ros2"]["peers"] is not None or None, "status")
    before = control()
    malformed = link.status()["ros2"]["malformed"]
    put(0.2, attachment=False)  # rmw_zenoh always attaches: without one it is not a command
    wait_for(lambda: link.status()["ros2"]["malformed"] > malformed or None, "a malformed")
    put(0.2)  # no MP token yet: a put alone does not drive
    wait_for(lambda: control()["refused"] > before["refused"] or None, "a refusal")
    assert "not a live geometry_msgs/msg/Twist publisher" in str(control()["last_refusal"])
    assert robot.still()

    token = ros_node.liveliness().declare_token(mp)
    reader = ros_node.liveliness().declare_token(ms)
    try:
        def drive() -> bool | None:
            put(0.2)
            return robot.moving()

        wait_for(drive, "the robot moving on a ROS 2 Twist")
        status = link.status()
        assert status["control"]["holder"] == f"ros2:/{NS}/cmd_vel"
        peers = status["ros2"]["peers"]
        assert "/teleop_twist_keyboard" in peers["nodes"]
        assert peers["commanders"] == ["/teleop_twist_keyboard"]
        assert status["ros2"]["last_commander"] == "/teleop_twist_keyboard"
        wait_for(lambda: link.status()["ros2"]["peers"]["subscriptions"].get(f"/{NS}/odom"),
                 "the subscription in the graph")
        losses = control()["operator_losses"]
    finally:
        token.undeclare()  # teleop quits: its publisher's token goes
    wait_for(robot.still, "the robot stopping when the ROS 2 publisher vanishes", 5.0)
    assert control()["operator_losses"] == losses + 1
    assert control()["holder"] is None
    reader.undeclare()


def test_humble_keys_and_tokens_carry_the_placeholder(zenoh_runtime: None) -> None:
    import zenoh

    from mssr.record.convert import odometry
    from mssr.telecontrol.ros2 import Ros2Node, load_ros2_settings

    got: list[Any] = []
    event = threading.Event()

    def keep(sample: Any) -> None:
        got.append(sample)
        event.set()

    settings = load_ros2_settings({"distro": "humble", "domain_id": 3, "commands": False},
                                  "old")
    assert settings is not None
    port = free_port()
    data = odometry(0, (1.0, 2.0, 0.5))
    with zenoh.open(zconfig(peer_cfg(port, listen=True))) as session, \
            Ros2Node(session, settings) as node, \
            zenoh.open(zconfig(peer_cfg(port, listen=False))) as ros:
        sub = ros.declare_subscriber("3/old/**", keep)
        try:
            def sent() -> bool | None:
                node.publish("/odom", "nav_msgs/msg/Odometry", data)
                return event.wait(0.05) or None

            wait_for(sent, "a Humble-format sample")
            found = [str(r.ok.key_expr) for r in ros.liveliness().get("@ros2_lv/3/**",
                                                                    timeout=2.0) if r.ok]
        finally:
            sub.undeclare()
    assert str(got[0].key_expr) == "3/old/odom/nav_msgs::msg::dds_::Odometry_/TypeHashNotSupported"
    assert got[0].payload.to_bytes() == data  # Humble's own layout: the bytes as recorded
    assert any(k.endswith("/NN/%/%old/mssr") for k in found), found
    assert any(k.endswith("/MP/%/%old/mssr/%old%odom/nav_msgs::msg::dds_::Odometry_/"
                          "TypeHashNotSupported/::,10:,:,:,,") for k in found), found


def test_bad_input_from_the_network_is_counted(zenoh_runtime: None,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import zenoh

    from mssr.telecontrol import ros2
    from mssr.telecontrol.ros2 import Ros2Node, load_ros2_settings

    monkeypatch.setattr(ros2, "MAX_GRAPH", 2)
    settings = load_ros2_settings({"commands": False}, "r")
    assert settings is not None
    port = free_port()
    with zenoh.open(zconfig(peer_cfg(port, listen=True))) as session, \
            Ros2Node(session, settings) as node, \
            zenoh.open(zconfig(peer_cfg(port, listen=False))) as other:
        zid = str(other.zid())
        tokens = [other.liveliness().declare_token(k) for k in (
            f"@ros2_lv/0/{zid}/0/0/NN/%/%/a", f"@ros2_lv/0/{zid}/0/0/NN/%/%/b",
            f"@ros2_lv/0/{zid}/0/0/NN/%/%/c", f"@ros2_lv/0/{zid}/0/1/XX/%/%/a")]
        wait_for(lambda: node.status()["graph_errors"] >= 2 or None, "the bad tokens counted")
        assert len(node.status()["peers"]["nodes"]) == 2  # the cache is bounded
        node.publish("/odd", "nope_msgs/msg/Nope", b"\0\1\0\0")
        node.publish("/odd", "nope_msgs/msg/Nope", b"\0\1\0\0")
        assert node.status()["publish_errors"] == 1  # counted once, then skipped
        assert "nope_msgs/msg/Nope" in str(node.status()["last_error"])
        assert "/odd" not in node.publications
        for t in tokens:
            t.undeclare()
        wait_for(lambda: not node.status()["peers"]["nodes"] or None, "the tokens gone")


# -- the ROS 2 inputs against the real arbiter, without a runtime (simulated clock) -------
POSE_DDS = "geometry_msgs::msg::dds_::PoseStamped_"


class Goals:
    """A goal sink that records the calls (the runtime's part is tested elsewhere)."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def go_to(self, x: float, y: float, yaw: float | None) -> bool:
        self.calls.append(("go_to", x, y, yaw))
        return True

    def cancel_goal(self) -> None:
        self.calls.append(("cancel",))


class Publisher:
    """A ROS 2 publisher as rmw_zenoh makes one: its MP token (the GID is the hash of it),
    puts on the data key with the 33-byte attachment, sequence numbers from 1."""

    def __init__(self, session: Any, node: str, topic: str, dds: str, msgtype: str,
                 eid: int) -> None:
        h = jazzy_store().hash_rihs01(msgtype)
        zid = str(session.zid())
        self.token_key = (f"@ros2_lv/0/{zid}/0/{eid}/MP/%/%/{node}/{topic.replace('/', '%')}/"
                          f"{dds}/{h}/::,10:,:,:,,")
        self.gid = entity_gid(self.token_key)
        self.key = f"0/{topic.strip('/')}/{dds}/{h}"
        self.session = session
        self.seq = 0
        self.token: Any = session.liveliness().declare_token(self.token_key)

    def put(self, payload: bytes, *, seq: int | None = None, gid: bytes | None = None,
            attachment: bytes | None = None) -> None:
        if seq is None:
            self.seq += 1
            seq = self.seq
        att = attachment or struct.pack("<qqB16s", seq, time.time_ns(), 16, gid or self.gid)
        self.session.put(self.key, payload, attachment=att)

    def close(self) -> None:
        self.token.undeclare()


@pytest.fixture
def arbiter(zenoh_runtime: None) -> Iterator[Any]:
    """A Ros2Node (namespace /r) on a router session feeding a real RemoteCommands on a
    simulated clock and a recording goal sink, and a ROS 2 peer session."""
    import types

    import zenoh

    from mssr.telecontrol.robot import RemoteCommands
    from mssr.telecontrol.ros2 import Ros2Node, load_ros2_settings

    t = [0.0]
    rc = RemoteCommands(command_timeout=0.5, clock=lambda: t[0])
    goals = Goals()
    settings = load_ros2_settings({"namespace": "/r"}, "r")
    assert settings is not None
    port = free_port()
    robot_cfg, ros_cfg = peer_cfg(port, listen=True, mode="router"), peer_cfg(port, listen=False)
    for cfg in (robot_cfg, ros_cfg):  # open at once (no 0.5 s scouting): each test waits
        cfg["scouting"]["delay"] = 0  # for the tokens it needs before it acts
    with zenoh.open(zconfig(robot_cfg)) as session, \
            Ros2Node(session, settings, rc, goals) as node, \
            zenoh.open(zconfig(ros_cfg)) as ros:
        yield types.SimpleNamespace(rc=rc, t=t, goals=goals, node=node, ros=ros)


def speed(a: Any) -> float | None:
    cmd = a.rc.command(a.t[0])
    return None if cmd is None else float(cmd.v)


def test_a_ros2_command_needs_its_publishers_gid_and_a_rising_sequence(arbiter: Any) -> None:
    a = arbiter
    pub = Publisher(a.ros, "teleop", "/r/cmd_vel", TWIST_DDS, "geometry_msgs/msg/Twist", 1)
    wait_for(lambda: a.node.status()["peers"]["commanders"] or None, "the publisher's token")
    pub.put(twist(0.2, 0.0))
    wait_for(lambda: speed(a) == 0.2 or None, "the command obeyed")

    def refused(n: int) -> bool | None:
        return a.node.status()["refused"] >= n or None

    pub.put(twist(0.5, 0.0), seq=1)  # a replay of the sample just obeyed
    wait_for(lambda: refused(1), "the replay refused")
    assert "does not rise" in str(a.rc.stats.last_refusal)
    pub.put(twist(0.5, 0.0), seq=7, gid=bytes(16))  # a GID no publisher in the graph has
    wait_for(lambda: refused(2), "the unknown GID refused")
    assert "not a live geometry_msgs/msg/Twist publisher" in str(a.rc.stats.last_refusal)
    pub.put(twist(0.5, 0.0), attachment=bytes(range(33)))  # 33 bytes that parse, any GID
    wait_for(lambda: refused(3), "the garbled attachment refused")
    assert speed(a) == 0.2
    pub.put(twist(0.4, 0.0))  # the publisher's next message
    wait_for(lambda: speed(a) == 0.4 or None, "the fresh command obeyed")
    pub.close()


def test_the_commanding_publishers_loss_stops_though_another_remains(arbiter: Any) -> None:
    a = arbiter
    teleop = Publisher(a.ros, "teleop", "/r/cmd_vel", TWIST_DDS, "geometry_msgs/msg/Twist", 1)
    other = Publisher(a.ros, "nav", "/r/cmd_vel", TWIST_DDS, "geometry_msgs/msg/Twist", 2)
    wait_for(lambda: len(a.node.status()["peers"]["commanders"]) == 2 or None, "2 publishers")
    teleop.put(twist(0.3, 0.0))
    wait_for(lambda: speed(a) == 0.3 or None, "teleop's command obeyed")
    teleop.close()  # teleop dies while it drives: the robot stops at once
    wait_for(lambda: speed(a) is None or None, "the stop on teleop's loss")
    assert a.rc.stats.operator_losses == 1
    assert a.node.status()["peers"]["commanders"] == ["/nav"]
    other.put(twist(0.1, 0.0))  # the remaining publisher's fresh command resumes
    wait_for(lambda: speed(a) == 0.1 or None, "the other publisher's command obeyed")
    other.close()


def test_goal_pose_from_ros2_follows_the_command_rules(arbiter: Any) -> None:
    from mssr.telecontrol.wire import encode_pose_stamped

    a = arbiter
    assert a.node.status()["goal_pose"] == "/r/goal_pose"
    want = (f"/MS/%/%r/mssr/%r%goal_pose/{POSE_DDS}/"
            f"{jazzy_store().hash_rihs01('geometry_msgs/msg/PoseStamped')}/::,10:,:,:,,")
    wait_for(lambda: [k for k in (str(r.ok.key_expr) for r in a.ros.liveliness().get(
        "@ros2_lv/0/**", timeout=2.0) if r.ok) if k.endswith(want)] or None,
        "the goal_pose subscription's token")
    rviz = Publisher(a.ros, "rviz", "/r/goal_pose", POSE_DDS, "geometry_msgs/msg/PoseStamped",
                     3)
    wait_for(lambda: a.node.status()["peers"]["goal_publishers"] or None, "rviz's token")
    a.rc.offer_plain(0.1, 0.0)  # another source (a plain Twist) holds control
    rviz.put(encode_pose_stamped(1.0, 2.0, None))
    wait_for(lambda: a.rc.stats.refused >= 1 or None, "the goal refused")
    assert "control is held by anonymous" in str(a.rc.stats.last_refusal)
    a.t[0] += 1.0  # the plain source's control lapses (no command for command_timeout)
    rviz.put(encode_pose_stamped(1.0, 2.0, 0.5, frame_id="odom"))
    wait_for(lambda: a.node.status()["malformed"] >= 1 or None, "the odom-frame goal")
    rviz.put(encode_pose_stamped(1.0, 2.0, 0.5))
    wait_for(lambda: a.goals.calls or None, "the goal")
    assert a.goals.calls[0][:3] == ("go_to", 1.0, 2.0)
    assert a.goals.calls[0][3] == pytest.approx(0.5)
    assert a.node.goal_active
    assert a.node.status()["last_commander"] == "/rviz"
    rviz.close()  # RViz quits: its goal ends
    wait_for(lambda: a.goals.calls[-1] == ("cancel",) or None, "the goal cancelled")
    assert not a.node.goal_active
    # a ROS 2 velocity command takes over from a ROS 2 goal
    rviz = Publisher(a.ros, "rviz", "/r/goal_pose", POSE_DDS, "geometry_msgs/msg/PoseStamped",
                     4)
    teleop = Publisher(a.ros, "teleop", "/r/cmd_vel", TWIST_DDS, "geometry_msgs/msg/Twist", 5)
    wait_for(lambda: a.node.status()["peers"]["commanders"] or None, "teleop's token")
    wait_for(lambda: a.node.status()["peers"]["goal_publishers"] or None, "rviz's token")
    rviz.put(encode_pose_stamped(3.0, 0.0, None))
    wait_for(lambda: a.node.goal_active or None, "the second goal")
    teleop.put(twist(0.1, 0.0))
    wait_for(lambda: not a.node.goal_active or None, "teleop taking over")
    assert a.goals.calls[-1] == ("cancel",)
    assert speed(a) == 0.1
    rviz.close()
    teleop.close()


def test_a_ros2_goal_reaches_the_runtime_and_ends_with_its_publisher(robot: Robot,
                                                                    ros_node: Any) -> None:
    from mssr.telecontrol.wire import encode_pose_stamped

    link = robot.link
    rviz = Publisher(ros_node, "rviz", f"/{NS}/goal_pose", POSE_DDS,
                     "geometry_msgs/msg/PoseStamped", 30)
    wait_for(lambda: link.status()["ros2"]["peers"]["goal_publishers"] or None, "rviz")
    rec = wait_for(lambda: robot.last, "a cycle")

    def nav() -> dict[str, Any]:
        return dict(robot.rt.navigation.state.as_dict())

    rviz.put(encode_pose_stamped(rec.pose[0] + 1.0, rec.pose[1], None))
    wait_for(lambda: nav()["goal"] is not None or None, "the goal in the runtime")
    assert link.status()["ros2"]["goals"] == 1
    rviz.close()  # RViz quits: its goal ends
    wait_for(lambda: nav()["reason"] == "cancelled" or None, "the goal cancelled")
    wait_for(robot.still, "the robot standing")
