"""rmw_zenoh's wire format without a network: keys, tokens, QoS, attachments, GIDs, type
hashes, the setting, and the ROS 2 operator in the command arbiter.

Golden strings are the examples of rmw_zenoh's docs/design.md (cited in docs/ros2.md); the
XXH3-128 vectors were computed with the xxhash package (the reference C implementation).
"""

from __future__ import annotations

import struct
from typing import Any

import pytest

from mssr.errors import ConfigurationError, FrameError
from mssr.record.types import TOPIC_TYPES
from mssr.telecontrol import ros2
from mssr.telecontrol.ros2 import (
    HUMBLE_TYPE_HASH,
    Entity,
    QoS,
    data_key,
    dds_type_name,
    decode_attachment,
    encode_attachment,
    entity_gid,
    load_ros2_settings,
    parse_data_key,
    parse_token,
    ros_topic_name,
    ros_type_name,
    type_hash,
    xxh3_128,
)

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
ADD_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
STRING_DDS = "std_msgs::msg::dds_::String_"

#: docs/design.md's liveliness examples
LISTENER = "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
LISTENER_SUB = ("@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
                f"{STRING_DDS}/{STRING_HASH}/::,10:,:,:,,")
TALKER_PUB = ("@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
              f"{STRING_DDS}/{STRING_HASH}/::,7:,:,:,,")
SERVER = ("@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/"
          "%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/"
          f"{ADD_HASH}/::,10:,:,:,,")
CLIENT = ("@ros2_lv/2/e1dc8d1b45ae8717fce78689cc655685/0/10/SC/%/%/add_two_ints_client/"
          "%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/"
          f"{ADD_HASH}/::,10:,:,:,,")


def test_data_keys_of_the_design_doc() -> None:
    assert type_hash("std_msgs/msg/String") == STRING_HASH
    assert data_key(0, "/chatter", "std_msgs/msg/String", type_hash("std_msgs/msg/String")) \
        == f"0/chatter/{STRING_DDS}/{STRING_HASH}"
    assert data_key(0, "/robot1/chatter", STRING_DDS, STRING_HASH) \
        == f"0/robot1/chatter/{STRING_DDS}/{STRING_HASH}"
    key = data_key(2, "add_two_ints", "example_interfaces/srv/AddTwoInts", ADD_HASH)
    assert key == f"2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/{ADD_HASH}"
    parsed = parse_data_key(f"0/robot1/chatter/{STRING_DDS}/{STRING_HASH}")
    assert (parsed.domain_id, parsed.topic, parsed.type_name, parsed.type_hash) == (
        0, "/robot1/chatter", STRING_DDS, STRING_HASH)
    assert parsed.msgtype == "std_msgs/msg/String"
    assert str(parsed) == f"0/robot1/chatter/{STRING_DDS}/{STRING_HASH}"
    assert parse_data_key(f"0/chatter/{STRING_DDS}/{HUMBLE_TYPE_HASH}").type_hash \
        == HUMBLE_TYPE_HASH
    for bad in ["chatter", f"x/chatter/{STRING_DDS}/{STRING_HASH}",
                f"0/chatter/std_msgs/String/{STRING_HASH}", f"0/chatter/{STRING_DDS}/RIHS01_12",
                f"0//{STRING_DDS}/{STRING_HASH}"]:
        with pytest.raises(FrameError):
            parse_data_key(bad)


def test_tokens_of_the_design_doc_built_and_parsed() -> None:
    node = Entity(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 0, "NN", "/", "listener")
    assert node.keyexpr() == LISTENER
    sub = Entity(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 10, "MS", "/", "listener",
                 topic="/chatter", type_name=STRING_DDS, type_hash=STRING_HASH,
                 qos=QoS(depth=10))
    assert sub.keyexpr() == LISTENER_SUB
    pub = Entity(2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "MP", "/", "talker",
                 topic="/chatter", type_name=dds_type_name("std_msgs/msg/String"),
                 type_hash=STRING_HASH, qos=QoS(depth=7))
    assert pub.keyexpr() == TALKER_PUB
    for text in (LISTENER, LISTENER_SUB, TALKER_PUB, SERVER, CLIENT):
        assert parse_token(text).keyexpr() == text
    server = parse_token(SERVER)
    assert (server.kind, server.node, server.namespace, server.topic, server.qos) == (
        "SS", "add_two_ints_server", "/", "/add_two_ints", QoS(depth=10))
    assert parse_token(LISTENER).node_fqn == "/listener"
    # a namespace and an enclave are mangled; newer rmw_zenoh's optional part is ignored
    ns = Entity(0, "ab", 0, 3, "MP", "/mssr1", "mssr", enclave="/secure", topic="/mssr1/odom",
                type_name="nav_msgs::msg::dds_::Odometry_", type_hash=HUMBLE_TYPE_HASH,
                qos=QoS(depth=10))
    assert ns.keyexpr() == ("@ros2_lv/0/ab/0/3/MP/%secure/%mssr1/mssr/%mssr1%odom/"
                            "nav_msgs::msg::dds_::Odometry_/TypeHashNotSupported/::,10:,:,:,,")
    assert parse_token(ns.keyexpr() + "/backends:shm:x") == ns
    assert ns.node_fqn == "/mssr1/mssr"
    for bad in ["@ros2_lv/0/ab/0/0/NN/%/%", "@other/0/ab/0/0/NN/%/%/n",
                "@ros2_lv/0/ab/0/0/XX/%/%/n", "@ros2_lv/x/ab/0/0/NN/%/%/n",
                "@ros2_lv/0/ab/0/1/MP/%/%/n/%t/T/H", LISTENER_SUB.replace("::,10:", "::10:"),
                "@ros2_lv/0/ab//0/NN/%/%/n"]:
        with pytest.raises(FrameError):
            parse_token(bad)
    with pytest.raises(ConfigurationError, match="needs a topic"):
        Entity(0, "ab", 0, 1, "MP", "/", "n").keyexpr()


def test_qos_as_qos_to_keyexpr_writes_it() -> None:
    assert QoS().to_keyexpr() == "::,:,:,:,,"  # rmw_zenoh's defaults: every part empty
    assert QoS(depth=10).to_keyexpr() == "::,10:,:,:,,"
    assert ros2.LATCHED_QOS.to_keyexpr() == ":1:,1:,:,:,,"
    assert ros2.SENSOR_QOS.to_keyexpr() == "2::,5:,:,:,,"
    full = QoS(2, 1, 2, 3, (1, 2), (3, 4), 3, (5, 6))
    assert full.to_keyexpr() == "2:1:2,3:1,2:3,4:3,5,6"
    assert QoS.from_keyexpr(full.to_keyexpr()) == full
    assert QoS.from_keyexpr("::,:,:,:,,") == QoS()
    for bad in ["", "::,10:,:,:", "::,10:,:,:,", "::,x:,:,:,,", ":::,:,:,,"]:
        with pytest.raises(FrameError):
            QoS.from_keyexpr(bad)
    assert ros2.qos_for_topic("/tf_static") == ros2.LATCHED_QOS
    assert ros2.qos_for_topic("/sonar/3") == ros2.SENSOR_QOS
    assert ros2.qos_for_topic("/tf").depth == 100
    assert ros2.qos_for_topic("/odometry/filtered") == ros2.DEFAULT_QOS


def test_attachment_layout_is_zenoh_ext_serialization() -> None:
    from zenoh.ext import Int64, z_serialize

    gid = bytes(range(16))
    data = encode_attachment(7, 1_700_000_000_123_456_789, gid)
    assert len(data) == 33
    assert data == z_serialize((Int64(7), Int64(1_700_000_000_123_456_789), gid)).to_bytes()
    assert struct.unpack("<qqB16s", data) == (7, 1_700_000_000_123_456_789, 16, gid)
    att = decode_attachment(data)
    assert (att.sequence, att.timestamp_ns, att.gid) == (7, 1_700_000_000_123_456_789, gid)
    for bad in [None, data[:-1], data + b"\0", data[:16] + b"\x0f" + data[17:]]:
        with pytest.raises(FrameError):
            decode_attachment(bad)
    with pytest.raises(ValueError, match="16 bytes"):
        encode_attachment(1, 0, b"short")


@pytest.mark.parametrize(("data", "digest"), [
    (b"", "99aa06d3014798d86001c324468d497f"),
    (b"a", "a96faf705af16834e6c632b61e964e1f"),
    (b"abc", "06b05ab6733a618578af5f94892f3950"),
    (b"abcd", "8d6b60383dfa90c21be79eecd1b1353d"),
    (b"abcdefgh", "dac23237af37353342b702b313880f12"),
    (b"abcdefghi", "b43ff5bc5ff2e0adc0646b2d7986db98"),
    (b"x" * 16, "ceb3fbd8af7001ac76ba55acf0be061e"),
    (b"x" * 17, "9e8a29b5dfc13013416e526dfb687d89"),
    (b"x" * 128, "fd990d088a9365ae7813452547ab9912"),
    (b"x" * 129, "e7f1abc92bce4135ae9ec8f29e5baa27"),
    (b"x" * 240, "bfede978870834bedf2b586ca80bb7aa"),
    (b"x" * 241, "586c2f1b13edf30f14da9e5c301a6a1d"),
    (bytes(range(256)) * 5, "d92ab3a1cb0542a74844b009e164352e"),
])
def test_xxh3_128_reference_vectors(data: bytes, digest: str) -> None:
    lo, hi = xxh3_128(data)
    assert f"{hi:016x}{lo:016x}" == digest  # the canonical (big-endian) digest


def test_gid_is_the_hash_of_the_token() -> None:
    # low 64 bits then high 64 bits, each little-endian (rmw_zenoh's memcpy on x86/arm)
    assert entity_gid(LISTENER).hex() == "49877999dacb858702d11ac823785912"
    node = parse_token(LISTENER)
    assert node.gid == entity_gid(LISTENER)
    assert parse_token(TALKER_PUB).gid != parse_token(LISTENER_SUB).gid


def test_type_hashes_and_names() -> None:
    # golden values of the issue; Odometry nests Header, Time, PoseWithCovariance, Pose,
    # Point, Quaternion, TwistWithCovariance, Twist, Vector3: a hash that dropped any of
    # those transitive dependencies would differ
    assert type_hash("geometry_msgs/msg/Twist") == (
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a")
    assert type_hash("nav_msgs/msg/Odometry") == (
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0")
    assert type_hash("nav_msgs/msg/Odometry", "humble") == HUMBLE_TYPE_HASH
    for msgtype in set(TOPIC_TYPES.values()):
        assert ros2._HASH.match(type_hash(msgtype)), msgtype
        assert ros_type_name(dds_type_name(msgtype)) == msgtype
    with pytest.raises(ConfigurationError, match="not in rosbags"):
        type_hash("nope_msgs/msg/Nope")
    with pytest.raises(ConfigurationError, match="distro"):
        type_hash("std_msgs/msg/String", "foxy")
    with pytest.raises(ConfigurationError):
        dds_type_name("Twist")
    with pytest.raises(FrameError):
        ros_type_name("geometry_msgs::msg::Twist")
    assert ros_topic_name("/sonar/0") == "/sonar/sonar_0"
    assert ros_topic_name("omni/image/compressed") == "/omni/image/compressed"
    assert ros2.fully_qualified("/", "/scan") == "/scan"
    assert ros2.fully_qualified("/mssr1", "/sonar/7") == "/mssr1/sonar/sonar_7"


#: RIHS01 hashes of Jazzy's installed message packages (their type-description JSON under
#: /opt/ros/jazzy/share/<pkg>/msg, or `ros2 topic info -v` on Jazzy), as published in
#: public sources; every type the robot publishes or subscribes to, nested ones included
JAZZY_HASHES = {
    "geometry_msgs/msg/Twist": "9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "geometry_msgs/msg/PoseStamped":
        "10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "nav_msgs/msg/Odometry": "3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "nav_msgs/msg/OccupancyGrid":
        "8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    "nav_msgs/msg/Path": "1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    "sensor_msgs/msg/LaserScan":
        "64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
    "sensor_msgs/msg/JointState":
        "a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "sensor_msgs/msg/NavSatFix":
        "62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404",
    "sensor_msgs/msg/PointCloud2":
        "9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
    "sensor_msgs/msg/Imu": "7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    "sensor_msgs/msg/Range": "b42b62562e93cbfe9d42b82fe5994dfa3d63d7d5c90a317981703f7388adff3a",
    "sensor_msgs/msg/CompressedImage":
        "15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
    "tf2_msgs/msg/TFMessage": "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "visualization_msgs/msg/MarkerArray":
        "86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
    "diagnostic_msgs/msg/DiagnosticArray":
        "5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
    "std_msgs/msg/Header": "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
}


def test_type_hashes_equal_jazzys_installed_packages() -> None:
    for msgtype, digest in JAZZY_HASHES.items():
        assert type_hash(msgtype) == f"RIHS01_{digest}", msgtype
    ours = {t for t in TOPIC_TYPES.values() if not t.startswith("mssr_msgs/")}
    assert ours <= set(JAZZY_HASHES), sorted(ours - set(JAZZY_HASHES))


def test_a_namespace_of_several_levels() -> None:
    ns = "/lab/floor2/mssr1"
    assert ros2.check_namespace(ns) == ns
    fqn = ros2.fully_qualified(ns, "/sonar/3")
    assert fqn == "/lab/floor2/mssr1/sonar/sonar_3"
    assert data_key(0, fqn, "sensor_msgs/msg/Range", HUMBLE_TYPE_HASH) == (
        "0/lab/floor2/mssr1/sonar/sonar_3/sensor_msgs::msg::dds_::Range_/TypeHashNotSupported")
    e = Entity(0, "ab", 0, 2, "MP", ns, "mssr", topic=fqn,
               type_name="sensor_msgs::msg::dds_::Range_", type_hash=HUMBLE_TYPE_HASH,
               qos=ros2.SENSOR_QOS)
    assert e.keyexpr() == ("@ros2_lv/0/ab/0/2/MP/%/%lab%floor2%mssr1/mssr/"
                           "%lab%floor2%mssr1%sonar%sonar_3/sensor_msgs::msg::dds_::Range_/"
                           "TypeHashNotSupported/2::,5:,:,:,,")
    assert parse_token(e.keyexpr()) == e
    assert e.node_fqn == "/lab/floor2/mssr1/mssr"
    with pytest.raises(ConfigurationError):
        ros2.check_namespace("/lab//mssr1")


def test_a_type_whose_layout_changed_after_humble_is_reencoded() -> None:
    from mssr.record import convert
    from mssr.record.types import typestore

    # sensor_msgs/Range gained `float32 variance` after Humble: a Jazzy subscriber needs it
    sonar: Any = typestore().types["sensor_msgs/msg/Range"]
    header = typestore().types["std_msgs/msg/Header"]
    stamp = typestore().types["builtin_interfaces/msg/Time"](sec=1, nanosec=2)
    msg = sonar(header=header(stamp=stamp, frame_id="sonar_0"), radiation_type=0,
                field_of_view=0.5, min_range=0.1, max_range=5.0, range=1.25)
    humble = bytes(typestore().serialize_cdr(msg, "sensor_msgs/msg/Range"))
    jazzy = ros2.convert_cdr(humble, "sensor_msgs/msg/Range", "jazzy")
    back = ros2._store("jazzy").deserialize_cdr(jazzy, "sensor_msgs/msg/Range")
    assert (back.range, back.variance, back.header.frame_id) == (1.25, 0.0, "sonar_0")
    assert ros2.convert_cdr(humble, "sensor_msgs/msg/Range", "humble") is humble
    odom = convert.odometry(0, (1.0, 2.0, 0.5))
    assert ros2.convert_cdr(odom, "nav_msgs/msg/Odometry", "jazzy") is odom


def test_the_setting() -> None:
    assert load_ros2_settings(None, "mssr1") is None
    s = load_ros2_settings({}, "mssr1")
    assert s is not None
    assert (s.domain_id, s.namespace, s.distro, s.node, s.commands) == (
        0, "/mssr1", "jazzy", "mssr", True)
    s = load_ros2_settings({"domain_id": 7, "namespace": "/lab/r2", "distro": "humble",
                            "node": "robot", "commands": False}, "x")
    assert s is not None
    assert (s.domain_id, s.namespace, s.distro, s.node, s.commands) == (
        7, "/lab/r2", "humble", "robot", False)
    cases = [
        ([], "must be an object"), ({"domian_id": 0}, "unknown key 'domian_id'"),
        ({"domain_id": -1}, "domain_id"), ({"domain_id": 233}, "domain_id"),
        ({"domain_id": True}, "domain_id"), ({"distro": "iron"}, "distro"),
        ({"namespace": "mssr1"}, "namespace"), ({"namespace": "/mssr1/"}, "namespace"),
        ({"namespace": "/1robot"}, "'1robot'"), ({"node": "my-node"}, "node"),
        ({"commands": "yes"}, "commands"),
    ]
    for table, match in cases:
        with pytest.raises(ConfigurationError, match=match):
            load_ros2_settings(table, "mssr1")
    with pytest.raises(ConfigurationError, match="set one"):
        load_ros2_settings({}, "mssr-1")  # a valid robot name, not a ROS 2 namespace
    assert load_ros2_settings({"namespace": "/"}, "mssr-1") is not None


def test_settings_read_the_ros2_table() -> None:
    import json

    import zenoh

    from mssr.telecontrol.settings import load_settings

    cfg = zenoh.Config.from_json5(json.dumps(
        {"metadata": {"mssr": {"robot": "r7", "ros2": {"distro": "humble"}}}}))
    s = load_settings(cfg)
    assert s.ros2 is not None
    assert (s.ros2.namespace, s.ros2.distro) == ("/r7", "humble")
    assert load_settings(zenoh.Config.from_json5("{}")).ros2 is None
    bad = zenoh.Config.from_json5(json.dumps({"metadata": {"mssr": {"ros2": {"x": 1}}}}))
    with pytest.raises(ConfigurationError, match=r"metadata\.mssr\.ros2: unknown key 'x'"):
        load_settings(bad)


def test_the_ros2_operator_in_the_arbiter() -> None:
    from mssr.record.convert import twist
    from mssr.telecontrol.robot import RemoteCommands
    from mssr.telecontrol.wire import CommandMeta, decode_attachment, sign_command

    t = [0.0]
    rc = RemoteCommands(command_timeout=0.5, clock=lambda: t[0])
    ros = CommandMeta(operator="ros2:/mssr1/cmd_vel")
    assert not rc.offer(0.2, 0.0, ros)  # no MP token on cmd_vel in the graph
    assert "no liveliness token" in str(rc.stats.last_refusal)
    rc.operator_alive(ros.operator)
    assert rc.offer(0.2, 0.0, ros)
    assert rc.holder == ros.operator
    rc.operator_alive("abc123")
    # an mssr operator (a lease, signed commands: docs/telecontrol.md) waits
    assert "held by ros2:" in str(rc.grant("abc123", "L1", bytes(32)))
    t[0] = 0.6  # the ROS 2 commands stopped: the watchdog, and control lapses
    assert rc.command(0.0) is None
    assert rc.holder is None
    assert rc.grant("abc123", "L1", bytes(32)) is None  # now the mssr operator
    payload = twist(0.1, 0.0)
    att = sign_command(CommandMeta("abc123", lease="L1", seq=1), payload, bytes(32))
    assert rc.offer_signed(0.1, 0.0, decode_attachment(att), att, payload)
    assert not rc.offer(0.2, 0.0, ros)  # and ROS 2 is refused while it holds control
    assert "held by abc123" in str(rc.stats.last_refusal)
    rc.operator_gone("abc123")
    assert rc.offer(0.2, 0.0, ros)
    rc.operator_gone(ros.operator)  # the last ROS 2 publisher's token vanished: stop now
    assert rc.command(0.0) is None
    assert rc.holder is None


def test_the_shipped_ros2_configs_load() -> None:
    from pathlib import Path

    from mssr.telecontrol.settings import load_settings, load_zenoh_config

    docs = Path(__file__).resolve().parent.parent / "docs" / "zenoh"
    files = sorted(docs.glob("robot-ros2-*.json5"))
    assert len(files) == 2
    for path in files:
        s = load_settings(load_zenoh_config(path))
        assert s.ros2 is not None, path
        assert (s.ros2.namespace, s.ros2.distro, s.ros2.domain_id) == ("/mssr1", "jazzy", 0)
