"""Every topic type written by the recorder, read back by independent readers: the ``mcap``
package's reader and rosbags' own typestore (not mssr's), the one mssr type parsed from
the definition the file itself carries."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from mssr.errors import ConfigurationError, FrameError, MssrError
from mssr.messages import (
    CovarianceType,
    Header,
    Heading,
    Image,
    LandmarkBearing,
    LaserScan,
    NavSatFix,
    NavSatStatus,
    PointCloud,
    RadiationType,
    Range,
    SonarSweep,
)
from mssr.record import convert
from mssr.record.writer import Recorder, parse_live_address
from mssr.robot.health import DeviceHealth

T0 = 1_797_000_000_123_456_789  # ns, a 2026 UNIX time


def _scan(n: int = 361, frame: str = "laser", stamp: int = 5, intensities: bool = False
          ) -> LaserScan:
    rng = np.random.default_rng(n)
    r = rng.uniform(0.1, 80.0, n)
    if n > 3:
        r[1], r[2], r[3] = np.nan, np.inf, -np.inf  # REP-117 values survive
    return LaserScan(Header(stamp, frame), -math.pi / 2, math.pi / 2, math.pi / max(n - 1, 1),
                     0.0, 1 / 75, 0.0, 81.91, r,
                     intensities=rng.uniform(0, 255, n) if intensities else np.zeros(0))


class FileReader:
    """The independent reader: mcap's reader + rosbags' stock Humble typestore."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        with path.open("rb") as fh:
            reader = make_reader(fh)
            self.header = reader.get_header()
            summary = reader.get_summary()
            assert summary is not None
            self.summary = summary
            self.messages: list[tuple[str, str, int, Any]] = []
            for schema, channel, msg in reader.iter_messages(log_time_order=False):
                assert schema is not None
                assert schema.encoding == "ros2msg"
                assert channel.message_encoding == "cdr"
                if schema.name not in self.ts.types:
                    self._register(schema.name, schema.data.decode())
                self.messages.append((channel.topic, schema.name, msg.log_time,
                                      self.ts.deserialize_cdr(msg.data, schema.name)))

    def _register(self, name: str, text: str) -> None:
        parts = re.split(r"^=+\s*$", text, flags=re.M)
        types = dict(get_types_from_msg(parts[0], name))
        for part in parts[1:]:
            first, _, rest = part.strip("\n").partition("\n")
            sub = first.removeprefix("MSG: ").strip().replace("/", "/msg/", 1)
            types.update(get_types_from_msg(rest, sub))
        self.ts.register({k: v for k, v in types.items() if k not in self.ts.types})

    def topic(self, name: str) -> list[tuple[str, int, Any]]:
        return [(t, log, m) for topic, t, log, m in self.messages if topic == name]


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> FileReader:
    path = tmp_path_factory.mktemp("rec") / "all.mcap"
    with Recorder(path, time_offset_ns=T0, metadata={"test": {"k": "v"}}) as rec:
        rec.tf_static(0, [("base_link", "laser", 0.2, 0.0, 0.4, 0.0),
                          ("base_link", "sonar_0", 0.35, 0.15, 0.0, math.pi / 2)])
        rec.scan(_scan(intensities=True))
        pts = np.array([[1.0, 2.0, 3.0], [4.0, np.nan, 6.0]])
        rec.points(PointCloud(Header(6, "laser"), pts))
        sweep = SonarSweep(Header(7, "base_link"), tuple(
            Range(Header(7 + i, f"sonar_{i}"), RadiationType.ULTRASOUND, 0.5, 0.04, 4.0,
                  [1.5, math.inf, math.nan][i % 3]) for i in range(8)), 3, False)
        rec.sonar(sweep)
        rec.compass(Heading(Header(20, "compass"), 2.5, 1e-4))
        cov = np.diag([1.0, 2.0, 9.0])
        rec.fix(NavSatFix(Header(21, "gps"), NavSatStatus.STATUS_FIX, 48.1, 11.5, 520.0, cov,
                          CovarianceType.COVARIANCE_TYPE_DIAGONAL_KNOWN))
        img = np.zeros((40, 60, 3), dtype=np.uint8)
        img[10:30, 20:40] = (0, 0, 255)
        assert rec.image(Image(Header(22, "omni"), img))
        assert not rec.image(Image(Header(23, "omni"), img))  # within 1/5 s: skipped
        rec.bearings(24, [LandmarkBearing("red", 0.5, 1e-3, 12.5, 3.0, 4, 20),
                          LandmarkBearing("blue", -2.0, 2e-3, 100.0, 5.5, 6, 30)])
        rec.joint_states(25, ("right_wheel_joint", "left_wheel_joint"), (1.5, -2.5), (0.1, 0.2))
        P = np.array([[0.01, 0.002, 0.003], [0.002, 0.02, 0.004], [0.003, 0.004, 0.03]])
        rec.odometry("/odometry/filtered", 26, (1.0, 2.0, -3.0), covariance=P, v=0.3,
                     omega=0.1)
        rec.odometry("/odom", 26, (1.1, 2.1, -3.1))
        rec.tf(26, [("odom", "base_link", 1.0, 2.0, 0.0, -3.0)])
        rec.cmd_vel(27, 0.25, -0.5)

        health = DeviceHealth("gps", "gps", "stale", 0.5, 12, 3, 1, "no fix", 2.0)
        rec.diagnostics(28, {"gps": health})
        stats = rec.stats()
    assert stats["/scan"].messages == 1
    assert stats["/scan"].bytes == len(convert.laser_scan(_scan(intensities=True), 5 + T0))
    return FileReader(path)


def test_layout_is_rosbag2_mcap(recorded: FileReader) -> None:
    assert recorded.header.profile == "ros2"
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for schema in recorded.summary.schemas.values():
        assert schema.encoding == "ros2msg"
        if schema.name in ts.types:  # the definition rosbag2 writes
            assert schema.data.decode() == ts.generate_msgdef(schema.name, ros_version=2)[0]
    static = [c for c in recorded.summary.channels.values() if c.topic == "/tf_static"]
    assert "durability: 1" in static[0].metadata["offered_qos_profiles"]  # latched


def test_rosbags_rosbag2_reader_opens_it(recorded: FileReader) -> None:
    """rosbags' rosbag2 reader (its MCAP storage plugin, what a rosbag2 bag holds) reads
    every message, and its AnyReader decodes our own type from the file's definition."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader

    with Reader(recorded.path) as bag:
        assert bag.message_count == len(recorded.messages)
        types = {t: i.msgtype for t, i in bag.topics.items()}
        assert types["/scan"] == "sensor_msgs/msg/LaserScan"
        assert types["/omni/bearings"] == "mssr_msgs/msg/LandmarkBearingArray"
        (static,) = [c for c in bag.connections if c.topic == "/tf_static"]
        (qos,) = static.ext.offered_qos_profiles  # type: ignore[union-attr]
        assert qos.durability.name == "TRANSIENT_LOCAL"
    with AnyReader([recorded.path],
                   default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == "/omni/bearings"]
        (msg,) = [reader.deserialize(raw, c.msgtype)
                  for c, _, raw in reader.messages(connections=conns)]
        assert [b.label for b in msg.bearings] == ["red", "blue"]


def test_stamps_are_measurement_times(recorded: FileReader) -> None:
    for topic, _type, log, msg in recorded.messages:
        if hasattr(msg, "header"):
            assert _stamp(msg) == log, topic
    (_, log, _), = recorded.topic("/scan")
    assert log == T0 + 5


def test_laser_scan(recorded: FileReader) -> None:
    (t, _, m), = recorded.topic("/scan")
    src = _scan(intensities=True)
    assert t == "sensor_msgs/msg/LaserScan"
    assert m.header.frame_id == "laser"
    np.testing.assert_array_equal(m.ranges, src.ranges)  # NaN, +inf, -inf kept
    np.testing.assert_array_equal(m.intensities, src.intensities)
    assert m.angle_min == np.float32(src.angle_min)
    assert m.range_max == np.float32(81.91)


def test_point_cloud(recorded: FileReader) -> None:
    (_t, _, m), = recorded.topic("/points")
    assert (m.height, m.width, m.point_step, m.row_step) == (1, 2, 12, 24)
    assert [(f.name, f.offset, f.datatype, f.count) for f in m.fields] == [
        ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)]
    xyz = np.frombuffer(m.data.tobytes(), dtype="<f4").reshape(-1, 3)
    np.testing.assert_array_equal(xyz, np.array([[1, 2, 3], [4, np.nan, 6]], dtype=np.float32))
    assert not m.is_dense
    assert not m.is_bigendian


def test_sonars(recorded: FileReader) -> None:
    for i in range(8):
        (t, _, m), = recorded.topic(f"/sonar/{i}")
        assert t == "sensor_msgs/msg/Range"
        assert m.header.frame_id == f"sonar_{i}"
        assert m.radiation_type == 0
        assert m.field_of_view == np.float32(0.5)
        want = [1.5, math.inf, math.nan][i % 3]
        assert (math.isnan(m.range) if math.isnan(want) else m.range == np.float32(want))


def test_sonar_cones(recorded: FileReader) -> None:
    (t, _, m), = recorded.topic("/sonar/cones")
    assert t == "visualization_msgs/msg/MarkerArray"
    assert [x.header.frame_id for x in m.markers] == [f"sonar_{i}" for i in range(8)]
    assert [x.action for x in m.markers] == [0, 0, 2] * 2 + [0, 0]  # NaN: no cone
    cone = m.markers[0]
    assert cone.type == 11  # TRIANGLE_LIST
    far = max(math.hypot(p.x, p.y) for p in cone.points)
    assert far == pytest.approx(1.5)  # out to the range
    spread = [math.atan2(p.y, p.x) for p in cone.points if p.x or p.y]
    assert max(spread) == pytest.approx(0.25)  # half the field of view
    no_echo = m.markers[1]
    assert max(math.hypot(p.x, p.y) for p in no_echo.points) == pytest.approx(4.0)


def test_foxglove_layout_is_current_and_names_recorded_topics() -> None:
    import json

    from mssr.record.layout import foxglove_layout
    from mssr.record.types import TOPIC_TYPES

    text = foxglove_layout()
    path = Path(__file__).resolve().parent.parent / "docs" / "foxglove-layout.json"
    assert path.read_text() == text, "regenerate: python -m mssr.record.layout > " \
        "docs/foxglove-layout.json"
    layout = json.loads(text)
    assert layout["version"] == 1

    def strings(node: Any) -> list[str]:
        if isinstance(node, dict):
            return [s for k, v in node.items() for s in strings(k) + strings(v)]
        if isinstance(node, list):
            return [s for v in node for s in strings(v)]
        return [node] if isinstance(node, str) else []

    topics = {s.split(".")[0] for s in strings(layout) if s.startswith("/")}
    assert topics == {"/scan", "/points", "/sonar/cones", "/odometry/filtered", "/odom",
                      "/ground_truth", "/compass", "/omni/image/compressed", "/fix"}
    assert topics <= set(TOPIC_TYPES)
    panels = [s for s in strings(layout) if s in ("ThreeDee", "Plot", "Image", "Map")]
    assert sorted(panels) == ["Image", "Map", "Plot", "Plot", "ThreeDee"]


def test_compass_is_imu_per_rep145(recorded: FileReader) -> None:
    (t, _, m), = recorded.topic("/compass")
    assert t == "sensor_msgs/msg/Imu"
    q = m.orientation
    assert math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2)) == \
        pytest.approx(2.5, abs=1e-15)
    assert m.orientation_covariance[8] == 1e-4
    assert m.angular_velocity_covariance[0] == -1.0
    assert m.linear_acceleration_covariance[0] == -1.0


def test_fix(recorded: FileReader) -> None:
    (_, _, m), = recorded.topic("/fix")
    assert (m.latitude, m.longitude, m.altitude) == (48.1, 11.5, 520.0)
    assert m.status.status == 0
    assert m.status.service == 1
    np.testing.assert_array_equal(m.position_covariance, [1, 0, 0, 0, 2, 0, 0, 0, 9])
    assert m.position_covariance_type == 2


def test_compressed_image(recorded: FileReader) -> None:
    import cv2

    (_, _, m), = recorded.topic("/omni/image/compressed")
    assert m.format == "jpeg"
    img = cv2.imdecode(np.asarray(m.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (40, 60, 3)
    assert img[20, 30, 2] > 200
    assert img[20, 30, 0] < 60


def test_bearings_type_is_self_describing(recorded: FileReader) -> None:
    (t, _, m), = recorded.topic("/omni/bearings")
    assert t == "mssr_msgs/msg/LandmarkBearingArray"
    assert m.header.frame_id == "omni"
    got = [(b.label, b.bearing, b.variance, b.column, b.row, b.width, b.area)
           for b in m.bearings]
    assert got == [("red", 0.5, 1e-3, 12.5, 3.0, 4, 20), ("blue", -2.0, 2e-3, 100.0, 5.5, 6, 30)]


def test_joint_states_odometry_tf_twist(recorded: FileReader) -> None:
    (_, _, js), = recorded.topic("/joint_states")
    assert list(js.name) == ["right_wheel_joint", "left_wheel_joint"]
    assert list(js.position) == [1.5, -2.5]
    assert list(js.velocity) == [0.1, 0.2]
    (_, _, od), = recorded.topic("/odometry/filtered")
    assert (od.header.frame_id, od.child_frame_id) == ("odom", "base_link")
    assert (od.pose.pose.position.x, od.pose.pose.position.y) == (1.0, 2.0)
    c = np.asarray(od.pose.covariance).reshape(6, 6)
    assert c[0, 0] == 0.01
    assert c[1, 1] == 0.02
    assert c[5, 5] == 0.03
    assert c[0, 1] == c[1, 0] == 0.002
    assert c[0, 5] == c[5, 0] == 0.003
    assert c[1, 5] == 0.004
    assert od.twist.twist.linear.x == 0.3
    assert od.twist.twist.angular.z == 0.1
    (_, _, tf), = recorded.topic("/tf")
    (tr,) = tf.transforms
    assert (tr.header.frame_id, tr.child_frame_id) == ("odom", "base_link")
    assert tr.transform.rotation.z == pytest.approx(math.sin(-1.5))
    (_, _, st), = recorded.topic("/tf_static")
    assert [x.child_frame_id for x in st.transforms] == ["laser", "sonar_0"]
    assert st.transforms[0].transform.translation.z == 0.4
    (_, log, tw), = recorded.topic("/cmd_vel")
    assert (tw.linear.x, tw.angular.z, log) == (0.25, -0.5, T0 + 27)


def test_diagnostics(recorded: FileReader) -> None:
    (_, _, d), = recorded.topic("/diagnostics")
    (s,) = d.status
    assert (s.level, s.name, s.message, s.hardware_id) == (1, "gps", "stale: no fix", "gps")
    assert {kv.key: kv.value for kv in s.values}["errors"] == "3"


def test_metadata_record(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    with Recorder(path, metadata={"mssr/x": {"json": "{}"}}) as rec:
        rec.cmd_vel(1, 0.0, 0.0)
    with path.open("rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert meta == {"mssr/x": {"json": "{}"}}


def test_fixed_layout_packers_match_rosbags() -> None:
    for frame in ("", "l", "la", "las", "laser", "laser_front_12"):  # every CDR padding
        for n in (0, 1, 2, 361):
            _packers_match(frame, n)


def _packers_match(frame: str, n: int) -> None:
    stamp = T0 + 987
    for inten in (False, True):
        s = _scan(n, frame, intensities=inten)
        assert convert.laser_scan(s, stamp) == convert.laser_scan_rosbags(s, stamp)
    cloud = PointCloud(Header(1, frame), np.random.default_rng(n).normal(size=(n, 3)))
    assert convert.point_cloud(cloud, stamp) == convert.point_cloud_rosbags(cloud, stamp)
    values = [1.5, math.inf, math.nan, 0.01, -math.inf]
    ranges = [Range(Header(i, frame + str(i) * (i % 3)), RadiationType.ULTRASOUND, 0.2 + i,
                    0.04, 4.0, values[i % 5]) for i in range(n % 9)]
    for r in ranges:
        assert convert.range_msg(r, stamp) == convert.range_msg_rosbags(r, stamp)
    assert convert.sonar_cones(ranges, stamp) == convert.sonar_cones_rosbags(ranges, stamp)
    cov = np.arange(9.0).reshape(3, 3) if n % 2 else None
    for child in ("", frame[:1], "base_link"):
        kw: dict[str, Any] = {"covariance": cov, "v": 0.25, "omega": -1.5, "frame_id": frame,
                              "child_frame_id": child}
        assert convert.odometry(stamp, (1.0, -2.0, 3.0), **kw) == \
            convert.odometry_rosbags(stamp, (1.0, -2.0, 3.0), **kw)


def test_a_topic_keeps_its_type(tmp_path: Path) -> None:
    with Recorder(tmp_path / "a.mcap") as rec:
        rec.cmd_vel(1, 0.1, 0.0)
        with pytest.raises(ConfigurationError, match="'/cmd_vel' carries geometry_msgs/msg/Twist"):
            rec.write("/cmd_vel", "sensor_msgs/msg/Imu", b"\x00\x01\x00\x00", 2)
    with pytest.raises(MssrError, match="closed"):
        rec.cmd_vel(3, 0.0, 0.0)


def test_bad_recorder_arguments(tmp_path: Path) -> None:
    (tmp_path / "exists.mcap").write_bytes(b"x")
    with pytest.raises(ConfigurationError, match="the file exists"):
        Recorder(tmp_path / "exists.mcap")
    with pytest.raises(ConfigurationError, match="is not a directory"):
        Recorder(tmp_path / "missing" / "a.mcap")
    with pytest.raises(ConfigurationError, match="is a directory"):
        Recorder(tmp_path)
    with pytest.raises(ConfigurationError, match="a file, a live view, or both"):
        Recorder()
    with pytest.raises(ConfigurationError, match="compression"):
        Recorder(tmp_path / "c.mcap", compression="gzip")
    with pytest.raises(ConfigurationError, match="flush_period"):
        Recorder(tmp_path / "c.mcap", flush_period=0)
    assert not (tmp_path / "c.mcap").exists()


@pytest.mark.parametrize(("text", "want"), [
    (None, ("127.0.0.1", 8765)), ("0.0.0.0:9000", ("0.0.0.0", 9000)),
    (":9001", ("127.0.0.1", 9001)), ("localhost", ("localhost", 8765)),
    ("[::1]:9002", ("::1", 9002)), ("::1", ("::1", 8765)),
])
def test_live_addresses(text: str | None, want: tuple[str, int]) -> None:
    assert parse_live_address(text) == want


@pytest.mark.parametrize("text", ["host:port", "host:70000", "host:-1"])
def test_bad_live_addresses(text: str) -> None:
    with pytest.raises(ConfigurationError, match="live address"):
        parse_live_address(text)


def test_tf_transforms_reads_back_what_tf_message_wrote() -> None:
    mounts = [("base_link", "laser", 0.25, -0.05, 0.4, 0.0),
              ("base_link", "sonar_front", 0.3, 0.0, 0.0, math.radians(20.0)),
              ("base_link", "camera", 0.0, 0.0, 1.2, -3.0)]
    data = convert.tf_message(7_000, mounts)
    back = convert.tf_transforms(data)
    assert [b[:2] for b in back] == [m[:2] for m in mounts]
    for b, m in zip(back, mounts, strict=True):
        assert b[2:] == pytest.approx(m[2:], abs=1e-12)
    assert convert.tf_transforms(convert.tf_message(0, [])) == []
    with pytest.raises(FrameError, match="not a tf2_msgs/TFMessage \\(5 bytes\\)"):
        convert.tf_transforms(b"\x00\x01\x00\x00\xff")
