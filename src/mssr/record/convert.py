"""mssr messages as ROS 2 messages, serialized as CDR bytes.

Every function takes the message's stamp as integer nanoseconds of the recording's clock
(the measurement time; the :class:`~mssr.record.Recorder` adds its clock offset) and returns
the CDR bytes (little-endian, with the 4-byte encapsulation header) that ROS 2, rosbag2 and
Foxglove read. Serialization is rosbags' typestore (:func:`mssr.record.types.typestore`),
except for the types that come at the scanner's rate with big arrays (``LaserScan``,
``PointCloud2``) or several times every cycle (``Odometry``, ``Range``, the sonar cones'
``MarkerArray``): their fixed layout is packed directly with :mod:`struct` (byte-identical
to rosbags' output, tested; ``benchmarks/bench_record.py`` measures both ways).

Conventions: REP-103 (m, rad), REP-117 ranges as they are, REP-145 for the compass as
``sensor_msgs/Imu`` (orientation only: angular velocity and linear acceleration covariances
have element 0 at -1; roll and pitch unknown, variance :data:`UNKNOWN_VARIANCE`).
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

from mssr._validate import check_int
from mssr.errors import ConfigurationError, FrameError
from mssr.messages import (
    Heading,
    Image,
    LandmarkBearing,
    LaserScan,
    NavSatFix,
    PointCloud,
    Range,
)
from mssr.record.types import typestore

if TYPE_CHECKING:
    from mssr.perception.boundaries import Boundaries
    from mssr.perception.grid import GridMap
    from mssr.robot.health import DeviceHealth

__all__ = [
    "UNKNOWN_VARIANCE",
    "Transform",
    "bearings",
    "compass_imu",
    "compressed",
    "compressed_image",
    "diagnostics",
    "encode_jpeg",
    "joint_states",
    "laser_scan",
    "laser_scan_rosbags",
    "nav_path",
    "nav_sat_fix",
    "obstacle_markers",
    "occupancy_grid",
    "odometry",
    "odometry_rosbags",
    "point_cloud",
    "point_cloud_rosbags",
    "quaternion_yaw",
    "range_msg",
    "range_msg_rosbags",
    "sonar_cones",
    "sonar_cones_rosbags",
    "tf_message",
    "tf_transforms",
    "twist",
    "yaw_quaternion",
]

#: variance given to a quantity that is not measured (roll and pitch of the compass), rad^2
UNKNOWN_VARIANCE: Final = 1.0e6
_ENCAPSULATION: Final = b"\x00\x01\x00\x00"  # CDR little-endian
_FLOAT32: Final = 7  # sensor_msgs/PointField.FLOAT32

#: (parent frame, child frame, x, y, z, yaw): a planar transform, m and rad
Transform = tuple[str, str, float, float, float, float]


def _ts() -> Any:
    return typestore()


def _types() -> Any:
    return _ts().types


def _stamp(stamp_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nsec


def _header(stamp_ns: int, frame_id: str) -> Any:
    T = _types()
    sec, nsec = _stamp(stamp_ns)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id
    )


def _serialize(msg: Any, msgtype: str) -> bytes:
    return bytes(_ts().serialize_cdr(msg, msgtype))


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a rotation by ``yaw`` rad about z."""
    h = 0.5 * float(yaw)
    return 0.0, 0.0, math.sin(h), math.cos(h)


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """The yaw (rad, about z, in (-pi, pi]) of a unit quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# -- the fixed-layout packers (the scanner's rate) -----------------------------------------


def _cdr_string(s: str, offset: int) -> tuple[bytes, int]:
    """A CDR string at ``offset`` (4-aligned): u32 length with NUL, bytes, NUL."""
    raw = s.encode()
    out = struct.pack("<I", len(raw) + 1) + raw + b"\x00"
    return out, offset + len(out)


def _pad4(offset: int) -> bytes:
    return b"\x00" * (-offset % 4)


def _cdr_header(stamp_ns: int, frame_id: str) -> tuple[list[bytes], int]:
    sec, nsec = _stamp(stamp_ns)
    if not -(2**31) <= sec < 2**31:
        raise ConfigurationError(f"stamp {stamp_ns} ns does not fit a ROS 2 time (int32 s)")
    parts = [_ENCAPSULATION, struct.pack("<iI", sec, nsec)]
    s, offset = _cdr_string(frame_id, 8)
    parts += [s, _pad4(offset)]
    return parts, offset + (-offset % 4)


class _Cdr:
    """A little-endian CDR buffer for the fixed-layout packers: each value aligned to its
    size, counted from the end of the 4-byte encapsulation header (as rosbags and ROS 2 do).
    """

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)

    def _align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += b"\x00" * pad

    def u8(self, v: int) -> None:
        self.buf.append(v)

    def i32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<i", v)

    def u32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", v)

    def f32s(self, *v: float) -> None:
        self._align(4)
        self.buf += struct.pack(f"<{len(v)}f", *v)

    def f64s(self, *v: float) -> None:
        self._align(8)
        self.buf += struct.pack(f"<{len(v)}d", *v)

    def f64_array(self, a: npt.NDArray[np.float64]) -> None:
        self._align(8)
        self.buf += np.ascontiguousarray(a, dtype="<f8").tobytes()

    def string(self, s: str) -> None:
        raw = s.encode()
        self.u32(len(raw) + 1)
        self.buf += raw
        self.buf.append(0)

    def header(self, stamp_ns: int, frame_id: str) -> None:
        sec, nsec = _stamp(stamp_ns)
        self.i32(sec)
        self.u32(nsec)
        self.string(frame_id)

    def bytes(self) -> bytes:
        return bytes(self.buf)


_SCAN_FIELDS = struct.Struct("<7f")


def laser_scan(scan: LaserScan, stamp_ns: int) -> bytes:
    """``sensor_msgs/LaserScan`` CDR of ``scan`` (fixed-layout packer)."""
    parts, _ = _cdr_header(stamp_ns, scan.header.frame_id)
    ranges = np.ascontiguousarray(scan.ranges, dtype="<f4")
    inten = np.ascontiguousarray(scan.intensities, dtype="<f4")
    parts.append(_SCAN_FIELDS.pack(
        scan.angle_min, scan.angle_max, scan.angle_increment, scan.time_increment,
        scan.scan_time, scan.range_min, scan.range_max))
    parts += [struct.pack("<I", ranges.shape[0]), ranges.tobytes(),
              struct.pack("<I", inten.shape[0]), inten.tobytes()]
    return b"".join(parts)


def laser_scan_rosbags(scan: LaserScan, stamp_ns: int) -> bytes:
    """The same bytes as :func:`laser_scan`, through rosbags' generic serializer."""
    T = _types()
    msg = T["sensor_msgs/msg/LaserScan"](
        header=_header(stamp_ns, scan.header.frame_id),
        angle_min=scan.angle_min, angle_max=scan.angle_max,
        angle_increment=scan.angle_increment, time_increment=scan.time_increment,
        scan_time=scan.scan_time, range_min=scan.range_min, range_max=scan.range_max,
        ranges=np.asarray(scan.ranges, dtype=np.float32),
        intensities=np.asarray(scan.intensities, dtype=np.float32),
    )
    return _serialize(msg, "sensor_msgs/msg/LaserScan")


def _point_fields(offset: int) -> tuple[list[bytes], int]:
    parts = [struct.pack("<I", 3)]
    offset += 4
    for i, name in enumerate("xyz"):
        s, offset = _cdr_string(name, offset)
        parts += [s, _pad4(offset)]
        offset += -offset % 4
        parts.append(struct.pack("<IBxxxI", 4 * i, _FLOAT32, 1))
        offset += 12
    return parts, offset


def point_cloud(cloud: PointCloud, stamp_ns: int) -> bytes:
    """``sensor_msgs/PointCloud2`` CDR of ``cloud``: one row of float32 x, y, z (fixed-layout
    packer); ``is_dense`` False when a coordinate is not finite."""
    pts = np.ascontiguousarray(cloud.points, dtype="<f4")
    n = int(pts.shape[0])
    parts, offset = _cdr_header(stamp_ns, cloud.header.frame_id)
    parts.append(struct.pack("<II", 1, n))
    fields, offset = _point_fields(offset + 8)
    parts += fields
    dense = bool(np.isfinite(pts).all())
    # is_bigendian (u8) at offset, then point_step (u32, aligned), row_step, data, is_dense
    parts.append(b"\x00" + _pad4(offset + 1))
    parts += [struct.pack("<III", 12, 12 * n, 12 * n), pts.tobytes(),
              b"\x01" if dense else b"\x00"]
    return b"".join(parts)


def point_cloud_rosbags(cloud: PointCloud, stamp_ns: int) -> bytes:
    """The same bytes as :func:`point_cloud`, through rosbags' generic serializer."""
    T = _types()
    pts = np.ascontiguousarray(cloud.points, dtype="<f4")
    n = int(pts.shape[0])
    pf = T["sensor_msgs/msg/PointField"]
    msg = T["sensor_msgs/msg/PointCloud2"](
        header=_header(stamp_ns, cloud.header.frame_id), height=1, width=n,
        fields=[pf(name=c, offset=4 * i, datatype=_FLOAT32, count=1)
                for i, c in enumerate("xyz")],
        is_bigendian=False, point_step=12, row_step=12 * n,
        data=np.frombuffer(pts.tobytes(), dtype=np.uint8),
        is_dense=bool(np.isfinite(pts).all()),
    )
    return _serialize(msg, "sensor_msgs/msg/PointCloud2")


# -- the other types through rosbags -------------------------------------------------------


def range_msg(r: Range, stamp_ns: int) -> bytes:
    """``sensor_msgs/Range`` CDR of one sonar reading (REP-117 values as they are);
    fixed-layout packer (the bytes of :func:`range_msg_rosbags`)."""
    c = _Cdr()
    c.header(stamp_ns, r.header.frame_id)
    c.u8(int(r.radiation_type))
    c.f32s(r.field_of_view, r.min_range, r.max_range, r.range)
    return c.bytes()


def range_msg_rosbags(r: Range, stamp_ns: int) -> bytes:
    """The same bytes as :func:`range_msg`, through rosbags' generic serializer."""
    msg = _types()["sensor_msgs/msg/Range"](
        header=_header(stamp_ns, r.header.frame_id), radiation_type=int(r.radiation_type),
        field_of_view=r.field_of_view, min_range=r.min_range, max_range=r.max_range,
        range=r.range,
    )
    return _serialize(msg, "sensor_msgs/msg/Range")


_CONE_SEGMENTS = 8


@functools.lru_cache(maxsize=16)
def _unit_fan(field_of_view: float) -> npt.NDArray[np.float64]:
    """The vertices (x, y, z, ...) of a unit-radius fan ``field_of_view`` rad wide."""
    a = np.linspace(-0.5 * field_of_view, 0.5 * field_of_view, _CONE_SEGMENTS + 1)
    tri = np.zeros((_CONE_SEGMENTS, 3, 3))
    tri[:, 1, 0], tri[:, 1, 1] = np.cos(a[:-1]), np.sin(a[:-1])
    tri[:, 2, 0], tri[:, 2, 1] = np.cos(a[1:]), np.sin(a[1:])
    out = tri.reshape(-1)
    out.setflags(write=False)
    return out


def _cone(r: Range) -> tuple[bool, tuple[float, float, float, float], npt.NDArray[np.float64]]:
    """(drawn, rgba, fan vertices x, y, z, ... in m) of one sonar's cone."""
    drawn = not math.isnan(r.range)
    dist = r.range if r.valid else r.max_range
    xyz = _unit_fan(float(r.field_of_view)) * dist if drawn else np.zeros(0)
    color = (0.1, 0.8, 0.2, 0.5) if r.valid else (0.6, 0.6, 0.6, 0.15)
    return drawn, color, xyz


def sonar_cones(ranges: Sequence[Range], stamp_ns: int) -> bytes:
    """``visualization_msgs/MarkerArray`` CDR: one flat cone (a triangle fan in the sonar's
    frame, ``field_of_view`` wide, out to the range) per sonar, for the 3D view
    (fixed-layout packer, the bytes of :func:`sonar_cones_rosbags`).

    Green: a valid range; grey out to ``max_range``: no echo (+inf) or out of limits;
    no marker (DELETE) for a NaN (not measured)."""
    c = _Cdr()
    c.u32(len(ranges))
    for i, r in enumerate(ranges):
        drawn, color, xyz = _cone(r)
        c.header(stamp_ns, r.header.frame_id)
        c.string("sonar")
        c.i32(i)
        c.i32(11)  # TRIANGLE_LIST
        c.i32(0 if drawn else 2)  # ADD / DELETE
        c.f64s(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)  # pose: origin, identity
        c.f64s(1.0, 1.0, 1.0)  # scale
        c.f32s(*color)
        c.i32(1)  # lifetime 1 s
        c.u32(0)
        c.u8(1)  # frame_locked
        c.u32(len(xyz) // 3)
        if len(xyz):
            c.f64_array(xyz)
        c.u32(0)  # colors
        c.string("")  # texture_resource
        c.header(0, "")  # texture: empty CompressedImage
        c.string("")
        c.u32(0)
        c.u32(0)  # uv_coordinates
        c.string("")  # text
        c.string("")  # mesh_resource
        c.string("")  # mesh_file.filename
        c.u32(0)  # mesh_file.data
        c.u8(0)  # mesh_use_embedded_materials
    return c.bytes()


def _marker(header: Any, ns: str, ident: int, kind: int, action: int, pts: list[Any],
            pos: tuple[float, float], scale: tuple[float, float, float],
            color: tuple[float, float, float, float], *, frame_locked: bool = False) -> Any:
    """One ``visualization_msgs/Marker`` (rosbags' class) at ``pos`` (x, y m, no rotation)
    with ``pts`` (geometry_msgs/Point), a 1 s lifetime and no texture or mesh."""
    T = _types()
    return T["visualization_msgs/msg/Marker"](
        header=header, ns=ns, id=ident, type=kind, action=action,
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=pos[0], y=pos[1], z=0.0),
            orientation=_quat(0.0)),
        scale=_vec3(*scale),
        color=T["std_msgs/msg/ColorRGBA"](r=color[0], g=color[1], b=color[2], a=color[3]),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=1, nanosec=0),
        frame_locked=frame_locked, points=pts, colors=[], texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](
            header=_header(0, ""), format="", data=np.zeros(0, dtype=np.uint8)),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="",
                                                       data=np.zeros(0, dtype=np.uint8)),
        mesh_use_embedded_materials=False)


def sonar_cones_rosbags(ranges: Sequence[Range], stamp_ns: int) -> bytes:
    """The same bytes as :func:`sonar_cones`, through rosbags' generic serializer."""
    T = _types()
    point = T["geometry_msgs/msg/Point"]
    markers = []
    for i, r in enumerate(ranges):
        ok, (cr, cg, cb, ca), xyz = _cone(r)
        pts = [point(x=float(xyz[k]), y=float(xyz[k + 1]), z=float(xyz[k + 2]))
               for k in range(0, len(xyz), 3)]
        markers.append(_marker(_header(stamp_ns, r.header.frame_id), "sonar", i, 11,
                               0 if ok else 2, pts, (0.0, 0.0), (1.0, 1.0, 1.0),
                               (cr, cg, cb, ca), frame_locked=True))
    return _serialize(T["visualization_msgs/msg/MarkerArray"](markers=markers),
                      "visualization_msgs/msg/MarkerArray")


def _cov3_to_9(cov: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return np.ascontiguousarray(cov, dtype=np.float64).reshape(9)


def nav_sat_fix(fix: NavSatFix, stamp_ns: int) -> bytes:
    """``sensor_msgs/NavSatFix`` CDR of ``fix`` (degrees, m, ENU covariance m^2)."""
    T = _types()
    msg = T["sensor_msgs/msg/NavSatFix"](
        header=_header(stamp_ns, fix.header.frame_id),
        status=T["sensor_msgs/msg/NavSatStatus"](status=int(fix.status),
                                                service=int(fix.service)),
        latitude=fix.latitude, longitude=fix.longitude, altitude=fix.altitude,
        position_covariance=_cov3_to_9(fix.position_covariance),
        position_covariance_type=int(fix.position_covariance_type),
    )
    return _serialize(msg, "sensor_msgs/msg/NavSatFix")


def _quat(yaw: float) -> Any:
    x, y, z, w = yaw_quaternion(yaw)
    return _types()["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def _vec3(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return _types()["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def compass_imu(heading: Heading, stamp_ns: int, frame_id: str | None = None) -> bytes:
    """``sensor_msgs/Imu`` CDR of a compass heading (REP-145: orientation only).

    The orientation is the yaw (roll and pitch 0, variance :data:`UNKNOWN_VARIANCE`; the
    yaw's variance is ``heading.variance``); angular velocity and linear acceleration are
    not measured: element 0 of their covariances is -1.
    """
    cov = np.zeros(9)
    cov[0] = cov[4] = UNKNOWN_VARIANCE
    cov[8] = heading.variance
    unknown = np.zeros(9)
    unknown[0] = -1.0
    msg = _types()["sensor_msgs/msg/Imu"](
        header=_header(stamp_ns, heading.header.frame_id if frame_id is None else frame_id),
        orientation=_quat(heading.yaw), orientation_covariance=cov,
        angular_velocity=_vec3(), angular_velocity_covariance=unknown,
        linear_acceleration=_vec3(), linear_acceleration_covariance=unknown.copy(),
    )
    return _serialize(msg, "sensor_msgs/msg/Imu")


def joint_states(stamp_ns: int, names: Sequence[str], positions: Sequence[float],
                 velocities: Sequence[float] = (), frame_id: str = "") -> bytes:
    """``sensor_msgs/JointState`` CDR: positions in rad, velocities in rad/s (may be empty)."""
    msg = _types()["sensor_msgs/msg/JointState"](
        header=_header(stamp_ns, frame_id), name=list(names),
        position=np.asarray(positions, dtype=np.float64),
        velocity=np.asarray(velocities, dtype=np.float64),
        effort=np.zeros(0, dtype=np.float64),
    )
    return _serialize(msg, "sensor_msgs/msg/JointState")


def _cov6(cov3: npt.ArrayLike | None) -> npt.NDArray[np.float64]:
    """A 6x6 (x, y, z, roll, pitch, yaw) covariance from a planar (x, y, yaw) one, flat."""
    out = np.zeros((6, 6))
    if cov3 is not None:
        c = np.asarray(cov3, dtype=np.float64)
        if c.shape != (3, 3):
            raise ConfigurationError(f"covariance must have shape (3, 3), got {c.shape}")
        idx = (0, 1, 5)
        out[np.ix_(idx, idx)] = c
    return out.reshape(36)


def odometry(stamp_ns: int, pose: tuple[float, float, float], *,
             covariance: npt.ArrayLike | None = None, v: float = 0.0, omega: float = 0.0,
             frame_id: str = "odom", child_frame_id: str = "base_link") -> bytes:
    """``nav_msgs/Odometry`` CDR of a planar pose (x, y m, yaw rad) with its (3, 3)
    covariance (None: zeros) and the body twist (v m/s, omega rad/s, covariance zeros).
    Planar: z, roll and pitch are 0. Fixed-layout packer (the bytes of
    :func:`odometry_rosbags`)."""
    x, y, yaw = pose
    qx, qy, qz, qw = yaw_quaternion(yaw)
    c = _Cdr()
    c.header(stamp_ns, frame_id)
    c.string(child_frame_id)
    c.f64s(float(x), float(y), 0.0, qx, qy, qz, qw)
    c.f64_array(_cov6(covariance))
    c.f64s(float(v), 0.0, 0.0, 0.0, 0.0, float(omega))
    c.f64_array(_ZEROS36)
    return c.bytes()


_ZEROS36 = np.zeros(36)


def odometry_rosbags(stamp_ns: int, pose: tuple[float, float, float], *,
                     covariance: npt.ArrayLike | None = None, v: float = 0.0,
                     omega: float = 0.0, frame_id: str = "odom",
                     child_frame_id: str = "base_link") -> bytes:
    """The same bytes as :func:`odometry`, through rosbags' generic serializer."""
    T = _types()
    x, y, yaw = pose
    msg = T["nav_msgs/msg/Odometry"](
        header=_header(stamp_ns, frame_id), child_frame_id=child_frame_id,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                orientation=_quat(yaw)),
            covariance=_cov6(covariance)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=_vec3(float(v)),
                                              angular=_vec3(0.0, 0.0, float(omega))),
            covariance=np.zeros(36)),
    )
    return _serialize(msg, "nav_msgs/msg/Odometry")


def tf_message(stamp_ns: int, transforms: Iterable[Transform]) -> bytes:
    """``tf2_msgs/TFMessage`` CDR of planar transforms (parent, child, x, y, z m, yaw rad)."""
    T = _types()
    out = []
    for parent, child, x, y, z, yaw in transforms:
        out.append(T["geometry_msgs/msg/TransformStamped"](
            header=_header(stamp_ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=_vec3(float(x), float(y), float(z)), rotation=_quat(yaw)),
        ))
    return _serialize(T["tf2_msgs/msg/TFMessage"](transforms=out), "tf2_msgs/msg/TFMessage")


def tf_transforms(data: bytes) -> list[Transform]:
    """The planar transforms (parent, child, x, y, z m, yaw rad) of ``tf2_msgs/TFMessage``
    CDR, as :func:`tf_message` takes them (the yaw of each rotation; roll and pitch dropped).

    Raises:
        FrameError: ``data`` is not a TFMessage.
    """
    try:
        msg = _ts().deserialize_cdr(bytes(data), "tf2_msgs/msg/TFMessage")
    except Exception as exc:  # rosbags raises its own errors (and struct/index errors)
        raise FrameError(f"not a tf2_msgs/TFMessage ({len(data)} bytes): {exc}") from None
    out: list[Transform] = []
    for ts in msg.transforms:
        t, q = ts.transform.translation, ts.transform.rotation
        out.append((str(ts.header.frame_id), str(ts.child_frame_id), float(t.x), float(t.y),
                    float(t.z), quaternion_yaw(q.x, q.y, q.z, q.w)))
    return out


def twist(v: float, omega: float) -> bytes:
    """``geometry_msgs/Twist`` CDR: forward speed v m/s, turn rate omega rad/s."""
    T = _types()
    msg = T["geometry_msgs/msg/Twist"](linear=_vec3(float(v)),
                                       angular=_vec3(0.0, 0.0, float(omega)))
    return _serialize(msg, "geometry_msgs/msg/Twist")


def encode_jpeg(image: Image, quality: int = 80) -> bytes:
    """``image`` as JPEG bytes (``quality`` 1..100); colour images are written as BGR,
    ``mono16`` as its high byte, alpha dropped."""
    import cv2

    q = check_int(quality, "quality", min=1, max=100)
    data = np.asarray(image.data)
    if image.encoding == "rgb8":
        data = data[:, :, ::-1]
    elif image.encoding in ("rgba8", "bgra8"):
        data = data[:, :, :3] if image.encoding == "bgra8" else data[:, :, 2::-1]
    elif image.encoding == "mono16":
        data = (data >> 8).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(data),
                           [int(cv2.IMWRITE_JPEG_QUALITY), q])
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise ConfigurationError(f"cannot encode an image of shape {data.shape} as JPEG")
    return bytes(np.asarray(buf, dtype=np.uint8).reshape(-1))


def compressed(stamp_ns: int, frame_id: str, fmt: str, data: bytes) -> bytes:
    """``sensor_msgs/CompressedImage`` CDR of already compressed ``data`` (``fmt``:
    ``"jpeg"``, ``"png"``)."""
    msg = _types()["sensor_msgs/msg/CompressedImage"](
        header=_header(stamp_ns, frame_id), format=fmt,
        data=np.frombuffer(data, dtype=np.uint8),
    )
    return _serialize(msg, "sensor_msgs/msg/CompressedImage")


def compressed_image(image: Image, stamp_ns: int, *, quality: int = 80) -> bytes:
    """``sensor_msgs/CompressedImage`` CDR of ``image`` as JPEG (``quality`` 1..100)."""
    return compressed(stamp_ns, image.header.frame_id, "jpeg", encode_jpeg(image, quality))


def bearings(stamp_ns: int, frame_id: str, seen: Iterable[LandmarkBearing]) -> bytes:
    """``mssr_msgs/LandmarkBearingArray`` CDR of one frame's landmarks (rad, px)."""
    T = _types()
    one = T["mssr_msgs/msg/LandmarkBearing"]
    msg = T["mssr_msgs/msg/LandmarkBearingArray"](
        header=_header(stamp_ns, frame_id),
        bearings=[one(label=b.label, bearing=b.bearing, variance=b.variance, column=b.column,
                      row=b.row, width=int(b.width), area=int(b.area)) for b in seen],
    )
    return _serialize(msg, "mssr_msgs/msg/LandmarkBearingArray")


#: device state -> diagnostic_msgs/DiagnosticStatus level (OK, WARN, ERROR)
DIAGNOSTIC_LEVELS: Final[dict[str, int]] = {"ok": 0, "stale": 1, "failed": 2}


def diagnostics(stamp_ns: int, devices: Mapping[str, DeviceHealth],
                extra: Iterable[tuple[str, int, str, Mapping[str, str]]] = ()) -> bytes:
    """``diagnostic_msgs/DiagnosticArray`` CDR: one status per device (level OK / WARN /
    ERROR for ok / stale / failed), its counters as key-value pairs; then each ``extra``
    status (name, level 0..3, message, key-values: the collision monitor, navigation)."""
    T = _types()
    kv = T["diagnostic_msgs/msg/KeyValue"]
    status = []
    for name, h in devices.items():
        values = [kv(key="kind", value=h.kind), kv(key="rate_hz", value=f"{h.rate_hz:.3f}"),
                  kv(key="messages", value=str(h.messages)),
                  kv(key="errors", value=str(h.errors)), kv(key="reopens", value=str(h.reopens))]
        status.append(T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=DIAGNOSTIC_LEVELS.get(h.state, 3), name=name,
            message=h.state if not h.last_error else f"{h.state}: {h.last_error}",
            hardware_id=h.kind, values=values,
        ))
    for name, level, message, kvs in extra:
        status.append(T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=int(level), name=name, message=message, hardware_id="",
            values=[kv(key=k, value=str(v)) for k, v in kvs.items()]))
    msg = T["diagnostic_msgs/msg/DiagnosticArray"](header=_header(stamp_ns, ""), status=status)
    return _serialize(msg, "diagnostic_msgs/msg/DiagnosticArray")


# -- navigation (issue 22): /map, /obstacles, /plan --------------------------------------


def occupancy_grid(grid: GridMap, stamp_ns: int) -> bytes:
    """``nav_msgs/OccupancyGrid`` CDR of ``grid`` (values -1 / 0..100, row 0 at the origin
    cell, origin the lower-left corner, frame ``grid.frame_id``: REP-105 ``map``)."""
    T = _types()
    ox, oy = grid.origin
    info = T["nav_msgs/msg/MapMetaData"](
        map_load_time=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
        resolution=float(grid.resolution), width=grid.width, height=grid.height,
        origin=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](
            x=float(ox), y=float(oy), z=0.0), orientation=_quat(0.0)))
    msg = T["nav_msgs/msg/OccupancyGrid"](header=_header(stamp_ns, grid.frame_id), info=info,
                                          data=np.ascontiguousarray(grid.data).reshape(-1))
    return _serialize(msg, "nav_msgs/msg/OccupancyGrid")


def nav_path(points: npt.ArrayLike, stamp_ns: int, frame_id: str = "map") -> bytes:
    """``nav_msgs/Path`` CDR of (N, 2) world points (m); each pose faces the next point."""
    T = _types()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    header = _header(stamp_ns, frame_id)
    poses = []
    for i in range(pts.shape[0]):
        j = min(i + 1, pts.shape[0] - 1)
        k = j - 1 if j == i and i > 0 else i
        yaw = math.atan2(pts[j, 1] - pts[k, 1], pts[j, 0] - pts[k, 0]) if j != k else 0.0
        poses.append(T["geometry_msgs/msg/PoseStamped"](header=header, pose=T[
            "geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](
                x=float(pts[i, 0]), y=float(pts[i, 1]), z=0.0), orientation=_quat(yaw))))
    return _serialize(T["nav_msgs/msg/Path"](header=header, poses=poses), "nav_msgs/msg/Path")


def obstacle_markers(bounds: Boundaries, stamp_ns: int) -> bytes:
    """``visualization_msgs/MarkerArray`` CDR of one scan's object boundaries (frame
    ``bounds.frame_id``): a DELETEALL, then the segments as one LINE_LIST (ns
    ``segments``, orange) and each cluster as a CYLINDER of its radius (ns ``clusters``)."""
    T = _types()
    point = T["geometry_msgs/msg/Point"]
    header = _header(stamp_ns, bounds.frame_id)

    def marker(ns: str, ident: int, kind: int, action: int, pts: list[Any],
               pos: tuple[float, float], scale: tuple[float, float, float],
               color: tuple[float, float, float, float]) -> Any:
        return _marker(header, ns, ident, kind, action, pts, pos, scale, color)

    markers = [marker("", 0, 0, 3, [], (0.0, 0.0), (1.0, 1.0, 1.0), (0, 0, 0, 0))]
    seg_pts = []
    for s in bounds.segments:
        seg_pts += [point(x=s.x1, y=s.y1, z=0.0), point(x=s.x2, y=s.y2, z=0.0)]
    if seg_pts:
        markers.append(marker("segments", 0, 5, 0, seg_pts, (0.0, 0.0), (0.04, 0.0, 0.0),
                              (1.0, 0.5, 0.0, 1.0)))
    for i, c in enumerate(bounds.clusters):
        d = max(2.0 * c.radius, 0.05)
        markers.append(marker("clusters", i, 3, 0, [], (c.cx, c.cy), (d, d, 0.3),
                              (0.2, 0.4, 1.0, 0.4)))
    return _serialize(T["visualization_msgs/msg/MarkerArray"](markers=markers),
                      "visualization_msgs/msg/MarkerArray")
