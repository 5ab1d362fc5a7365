"""ROS 2 without a bridge: the robot speaks rmw_zenoh's wire format.

rmw_zenoh (``RMW_IMPLEMENTATION=rmw_zenoh_cpp``) is ROS 2's Zenoh middleware. A ROS 2 node on
it puts each message on a Zenoh key built from the topic and its type, with a 33-byte
attachment, and announces itself and each publisher and subscription with a liveliness
token. This module builds and parses those keys, tokens and attachments (pure functions, no
I/O) and :class:`Ros2Node` makes the robot one such node on its own Zenoh session (see
``docs/ros2.md``; every format below is checked against rmw_zenoh's source, cited there):

* data key ``<domain_id>/<fully qualified topic, no leading />/<DDS type>/<type hash>``
  (:func:`data_key`), e.g. ``0/mssr1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc9...``;
* type hash: REP-2016 RIHS01 from rosbags (:func:`type_hash`, Jazzy and later) or
  ``TypeHashNotSupported``, what rmw_zenoh's Humble branch writes in its place;
* liveliness token ``@ros2_lv/<domain>/<session id>/<node id>/<entity id>/<kind>/<enclave>/
  <namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`` with ``/`` mangled to ``%``
  (:class:`Entity`, :func:`parse_token`), kinds ``NN`` node, ``MP`` publisher, ``MS``
  subscription, ``SS`` service server, ``SC`` service client; the QoS in rmw_zenoh's compact
  form (:class:`QoS`, ``qos_to_keyexpr``);
* attachment: int64 sequence number, int64 source timestamp (ns since the Unix epoch),
  one byte 16, the 16-byte GID, little-endian (:func:`encode_attachment`), the layout of
  zenoh-ext's serializer for ``(int64, int64, uint8[16])``;
* GID of an entity: XXH3-128 of its token's key expression, low 64 bits then high 64 bits,
  little-endian (:func:`entity_gid`), as rmw_zenoh computes it, so the GID in each
  message's attachment is the one ``ros2 topic info -v`` shows for the publisher.

ROS 2 names: a topic token may not start with a digit, so ``/sonar/0`` is ``/sonar/sonar_0``
on the ROS 2 side (:func:`ros_topic_name`); every topic lives under the robot's namespace.
"""

from __future__ import annotations

import functools
import re
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final, Protocol

from mssr._validate import check_bool, check_choice, check_int, check_str
from mssr.errors import ConfigurationError, FrameError
from mssr.resource import Resource

if TYPE_CHECKING:
    import zenoh

__all__ = [
    "ADMIN_SPACE",
    "ATTACHMENT_SIZE",
    "DISTROS",
    "HUMBLE_TYPE_HASH",
    "KINDS",
    "MAX_GRAPH",
    "ROS2_OPERATOR_PREFIX",
    "Attachment",
    "CommandSink",
    "DataKey",
    "Entity",
    "GoalSink",
    "QoS",
    "Ros2Node",
    "Ros2Settings",
    "data_key",
    "dds_type_name",
    "decode_attachment",
    "demangle",
    "encode_attachment",
    "entity_gid",
    "load_ros2_settings",
    "mangle",
    "parse_data_key",
    "parse_token",
    "qos_for_topic",
    "ros_topic_name",
    "ros_type_name",
    "type_hash",
    "xxh3_128",
]

#: the distributions the setting accepts (Jazzy and later carry type hashes; Humble none)
DISTROS: Final = ("jazzy", "humble")
#: what rmw_zenoh's Humble branch writes where a type hash would be
HUMBLE_TYPE_HASH: Final = "TypeHashNotSupported"
#: the hermetic prefix of rmw_zenoh's liveliness tokens
ADMIN_SPACE: Final = "@ros2_lv"
#: entity kinds of a token: node, message publisher/subscription, service server/client
KINDS: Final = ("NN", "MP", "MS", "SS", "SC")
#: bytes of an rmw_zenoh attachment
ATTACHMENT_SIZE: Final = 33
#: most ROS 2 entities the graph cache holds (a flood of tokens cannot exhaust memory)
MAX_GRAPH: Final = 10000
#: the holder name of ROS 2 commands in :class:`~mssr.telecontrol.robot.RemoteCommands`
#: (followed by the command topic; a ``:`` no mssr operator session id can contain)
ROS2_OPERATOR_PREFIX: Final = "ros2:"

_ATTACHMENT: Final = struct.Struct("<qqB16s")
_GID_SIZE: Final = 16
_NAME_TOKEN: Final = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_MSGTYPE: Final = re.compile(r"([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/([A-Za-z][A-Za-z0-9_]*)\Z")
_DDS_TYPE: Final = re.compile(
    r"([A-Za-z][A-Za-z0-9_]*)::(msg|srv|action)::dds_::([A-Za-z][A-Za-z0-9_]*)_\Z")
_HASH: Final = re.compile(r"RIHS01_[0-9a-f]{64}\Z")


# -- names ------------------------------------------------------------------------------
def mangle(name: str) -> str:
    """``name`` with each ``/`` replaced by ``%`` (rmw_zenoh's ``mangle_name``)."""
    return name.replace("/", "%")


def demangle(name: str) -> str:
    """The inverse of :func:`mangle`."""
    return name.replace("%", "/")


def dds_type_name(msgtype: str) -> str:
    """The DDS form of a ROS 2 type name, as rmw_zenoh writes it in keys.

    >>> dds_type_name("geometry_msgs/msg/Twist")
    'geometry_msgs::msg::dds_::Twist_'

    Raises:
        ConfigurationError: not ``<package>/msg|srv|action/<Type>``.
    """
    m = _MSGTYPE.match(msgtype)
    if m is None:
        raise ConfigurationError(f"ROS 2 type {msgtype!r} is not <package>/msg/<Type>")
    return f"{m[1]}::{m[2]}::dds_::{m[3]}_"


def ros_type_name(dds: str) -> str:
    """The inverse of :func:`dds_type_name`.

    Raises:
        FrameError: not ``<package>::msg::dds_::<Type>_``.
    """
    m = _DDS_TYPE.match(dds)
    if m is None:
        raise FrameError(f"{dds!r} is not a DDS type name <package>::msg::dds_::<Type>_")
    return f"{m[1]}/{m[2]}/{m[3]}"


def check_namespace(namespace: object, what: str = "namespace") -> str:
    """A ROS 2 node namespace: ``/`` or ``/a/b`` with name tokens (letters, digits, ``_``,
    not starting with a digit, no ``__``)."""
    s = check_str(namespace, what)
    if s == "/":
        return s
    if not s.startswith("/") or s.endswith("/"):
        raise ConfigurationError(f"{what} {s!r} must start with '/' and not end with one")
    for token in s[1:].split("/"):
        if not _NAME_TOKEN.match(token) or "__" in token:
            raise ConfigurationError(
                f"{what} {s!r}: {token!r} is not a ROS 2 name token (letters, digits and "
                "'_', not starting with a digit, no '__')")
    return s


def ros_topic_name(topic: str) -> str:
    """The ROS 2 name of a runtime topic: a token that starts with a digit (not allowed
    in ROS 2 names) is prefixed with the token before it.

    >>> ros_topic_name("/sonar/0")
    '/sonar/sonar_0'
    >>> ros_topic_name("/odometry/filtered")
    '/odometry/filtered'
    """
    tokens = [t for t in topic.split("/") if t]
    if not tokens:
        raise ConfigurationError(f"topic {topic!r} has no name")
    out: list[str] = []
    for i, t in enumerate(tokens):
        if t[0].isdigit():
            t = f"{tokens[i - 1] if i else 'topic'}_{t}"
        if not _NAME_TOKEN.match(t) or "__" in t:
            raise ConfigurationError(f"topic {topic!r}: {t!r} is not a ROS 2 name token")
        out.append(t)
    return "/" + "/".join(out)


def fully_qualified(namespace: str, topic: str) -> str:
    """``namespace`` + the ROS 2 name of ``topic`` (``/mssr1`` + ``/sonar/0`` ->
    ``/mssr1/sonar/sonar_0``)."""
    return namespace.rstrip("/") + ros_topic_name(topic)


# -- type hashes --------------------------------------------------------------------------
def _store(distro: str) -> Any:
    """rosbags' typestore of ``distro`` with the mssr_msgs types registered (the
    recordings' one, :func:`mssr.record.types.typestore`)."""
    from mssr.record.types import typestore

    return typestore(distro)


@functools.cache
def type_hash(msgtype: str, distro: str = "jazzy") -> str:
    """The type hash rmw_zenoh puts in keys and tokens for ``msgtype`` on ``distro``:
    REP-2016 ``RIHS01_<sha256>`` of the type description (rosbags' ``hash_rihs01``, nested
    types included) on Jazzy, :data:`HUMBLE_TYPE_HASH` on Humble. Cached.

    Raises:
        ConfigurationError: an unknown distro or a type rosbags does not know.
    """
    check_choice(distro, "distro", DISTROS)
    if distro == "humble":
        return HUMBLE_TYPE_HASH
    ts = _store(distro)
    if msgtype not in ts.fielddefs:
        raise ConfigurationError(f"ROS 2 type {msgtype!r} is not in rosbags' {distro} types")
    return str(ts.hash_rihs01(msgtype))


def _layout(ts: Any, msgtype: str) -> tuple[Any, ...]:
    """The field structure of ``msgtype`` in ``ts``, nested types expanded (constants left
    out: they do not change the CDR bytes)."""
    def desc(d: Any) -> Any:
        kind, detail = d
        if kind.name == "NAME":
            return ("NAME", _layout(ts, detail))
        if kind.name in ("ARRAY", "SEQUENCE"):
            return (kind.name, desc(detail[0]), detail[1])
        return (kind.name, detail)
    return tuple((name, desc(d)) for name, d in ts.fielddefs[msgtype][1])


@functools.cache
def _needs_conversion(msgtype: str, distro: str) -> bool:
    """Whether ``msgtype``'s CDR in the recording's (Humble) types differs from
    ``distro``'s (e.g. sensor_msgs/Range gained ``variance`` after Humble)."""
    if distro == "humble":
        return False
    from mssr.record.types import typestore

    return _layout(typestore(), msgtype) != _layout(_store(distro), msgtype)


def _default(ts: Any, d: Any) -> Any:
    import numpy as np

    kind, detail = d
    if kind.name == "NAME":
        return _default_msg(ts, detail)
    if kind.name == "BASE":
        name = detail[0]
        return "" if name in ("string", "wstring") else False if name == "bool" else \
            0.0 if name.startswith("float") else 0
    sub_kind, sub = detail[0]
    count = detail[1] if kind.name == "ARRAY" else 0
    if sub_kind.name == "BASE" and sub[0] not in ("string", "wstring"):
        dtype = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8}.get(sub[0], sub[0])
        return np.zeros(count, dtype=dtype)
    return [_default(ts, detail[0]) for _ in range(count)]


def _default_msg(ts: Any, msgtype: str) -> Any:
    cls = ts.types[msgtype]
    return cls(**{name: _default(ts, d) for name, d in ts.fielddefs[msgtype][1]})


def _convert(src_ts: Any, dst_ts: Any, obj: Any, msgtype: str) -> Any:
    """``obj`` (a ``src_ts`` message) as a ``dst_ts`` message: same-named fields carried
    over (recursively), fields only ``dst_ts`` has at their default (0, "", empty)."""
    out: dict[str, Any] = {}
    src_fields = dict(src_ts.fielddefs[msgtype][1])
    for name, d in dst_ts.fielddefs[msgtype][1]:
        if name not in src_fields:
            out[name] = _default(dst_ts, d)
            continue
        value = getattr(obj, name)
        kind, detail = d
        if kind.name == "NAME":
            value = _convert(src_ts, dst_ts, value, detail)
        elif kind.name in ("ARRAY", "SEQUENCE") and detail[0][0].name == "NAME":
            value = [_convert(src_ts, dst_ts, v, detail[0][1]) for v in value]
        out[name] = value
    return dst_ts.types[msgtype](**out)


def convert_cdr(data: bytes, msgtype: str, distro: str) -> bytes:
    """The recording's CDR ``data`` of ``msgtype`` re-encoded for ``distro`` when the two
    layouts differ (fields ``distro`` added at their defaults), else ``data`` itself."""
    if not _needs_conversion(msgtype, distro):
        return data
    from mssr.record.types import typestore

    src, dst = typestore(), _store(distro)
    msg = _convert(src, dst, src.deserialize_cdr(data, msgtype), msgtype)
    return bytes(dst.serialize_cdr(msg, msgtype))


# -- data keys ----------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class DataKey:
    """A parsed data key: ``topic`` is the fully qualified ROS 2 name (leading ``/``),
    ``type_name`` the DDS form."""

    domain_id: int
    topic: str
    type_name: str
    type_hash: str

    @property
    def msgtype(self) -> str:
        """The ROS 2 form of :attr:`type_name` (``pkg/msg/Type``)."""
        return ros_type_name(self.type_name)

    def __str__(self) -> str:
        return data_key(self.domain_id, self.topic, self.type_name, self.type_hash)


def data_key(domain_id: int, topic: str, type_name: str, hash_: str) -> str:
    """``<domain_id>/<topic without leading or trailing />/<type_name>/<hash_>``: the key
    rmw_zenoh puts a topic's messages on (``type_name`` in DDS form, or a ROS 2
    ``pkg/msg/Type`` which is converted).

    >>> data_key(0, "/chatter", "std_msgs::msg::dds_::String_", "RIHS01_df66")
    '0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66'
    """
    if "/" in type_name:
        type_name = dds_type_name(type_name)
    name = topic.strip("/")
    if not name:
        raise ConfigurationError(f"topic {topic!r} has no name")
    return f"{int(domain_id)}/{name}/{type_name}/{hash_}"


def parse_data_key(key: str) -> DataKey:
    """The parts of an rmw_zenoh data key.

    Raises:
        FrameError: not ``<int>/<topic>/<DDS type>/<hash>``.
    """
    parts = str(key).split("/")
    if len(parts) < 4 or not parts[0].isdigit() or not all(parts[1:-2]):
        raise FrameError(f"{key!r} is not an rmw_zenoh data key")
    ros_type_name(parts[-2])  # raises on a bad type
    h = parts[-1]
    if h != HUMBLE_TYPE_HASH and not _HASH.match(h):
        raise FrameError(f"{key!r}: {h!r} is not a type hash")
    return DataKey(int(parts[0]), "/" + "/".join(parts[1:-2]), parts[-2], h)


# -- QoS ------------------------------------------------------------------------------------
# rmw's enums (rmw/types.h): reliability 1 reliable 2 best effort; durability 1 transient
# local 2 volatile; history 1 keep last 2 keep all; liveliness 1 automatic
RELIABLE: Final = 1
BEST_EFFORT: Final = 2
TRANSIENT_LOCAL: Final = 1
VOLATILE: Final = 2
KEEP_LAST: Final = 1
KEEP_ALL: Final = 2
AUTOMATIC: Final = 1
#: rmw's infinite duration (s, ns)
INFINITE: Final = (9223372036, 854775807)


@dataclass(frozen=True, slots=True)
class QoS:
    """A QoS profile as rmw_zenoh's tokens carry it; the defaults are rmw_zenoh's own
    (reliable, volatile, keep last 42, infinite deadline, lifespan and lease, automatic
    liveliness), which its compact form leaves out. Durations are (s, ns)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: int = AUTOMATIC
    liveliness_lease: tuple[int, int] = INFINITE

    def to_keyexpr(self) -> str:
        """rmw_zenoh's ``qos_to_keyexpr``: ``rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:
        live,lease_s,lease_ns``, each value left empty when it is the default.

        >>> QoS(depth=10).to_keyexpr()
        '::,10:,:,:,,'
        """
        d = _DEFAULT_QOS

        def v(value: int, default: int) -> str:
            return "" if value == default else str(value)

        return (f"{v(self.reliability, d.reliability)}:{v(self.durability, d.durability)}:"
                f"{v(self.history, d.history)},{v(self.depth, d.depth)}:"
                f"{v(self.deadline[0], d.deadline[0])},{v(self.deadline[1], d.deadline[1])}:"
                f"{v(self.lifespan[0], d.lifespan[0])},{v(self.lifespan[1], d.lifespan[1])}:"
                f"{v(self.liveliness, d.liveliness)},"
                f"{v(self.liveliness_lease[0], d.liveliness_lease[0])},"
                f"{v(self.liveliness_lease[1], d.liveliness_lease[1])}")

    @classmethod
    def from_keyexpr(cls, text: str) -> QoS:
        """The inverse of :meth:`to_keyexpr` (rmw_zenoh's ``keyexpr_to_qos``).

        Raises:
            FrameError: not six ``:``-separated parts with 1, 2, 2, 2, 3 ``,`` fields.
        """
        parts = text.split(":")
        if len(parts) != 6:
            raise FrameError(f"QoS {text!r} has {len(parts)} ':' parts, not 6")
        fields = [parts[0], parts[1], *parts[2].split(","), *parts[3].split(","),
                  *parts[4].split(","), *parts[5].split(",")]
        if [len(p.split(",")) for p in parts[2:]] != [2, 2, 2, 3]:
            raise FrameError(f"QoS {text!r} is not rmw_zenoh's compact form")
        d = _DEFAULT_QOS
        defaults = [d.reliability, d.durability, d.history, d.depth, *d.deadline,
                    *d.lifespan, d.liveliness, *d.liveliness_lease]
        vals: list[int] = []
        for f, default in zip(fields, defaults, strict=True):
            if f == "":
                vals.append(default)
            elif f.isdigit():
                vals.append(int(f))
            else:
                raise FrameError(f"QoS {text!r}: {f!r} is not a number")
        return cls(vals[0], vals[1], vals[2], vals[3], (vals[4], vals[5]), (vals[6], vals[7]),
                   vals[8], (vals[9], vals[10]))


_DEFAULT_QOS: Final = QoS()
#: rclcpp's default profile (reliable, volatile, keep last 10)
DEFAULT_QOS: Final = QoS(depth=10)
#: ``rclcpp::SensorDataQoS`` (best effort, keep last 5)
SENSOR_QOS: Final = QoS(reliability=BEST_EFFORT, depth=5)
#: a latched topic (tf2's static broadcaster: reliable, transient local, keep last 1)
LATCHED_QOS: Final = QoS(durability=TRANSIENT_LOCAL, depth=1)
#: tf2's broadcaster (keep last 100)
TF_QOS: Final = QoS(depth=100)
#: transient local on the ROS 2 side too (map_server's /map: a late RViz gets the map)
_TRANSIENT_TOPICS: Final = frozenset({"/map"})
_SENSOR_TOPICS: Final = ("/scan", "/points", "/sonar", "/compass", "/fix", "/omni")


def qos_for_topic(topic: str) -> QoS:
    """The QoS the robot announces for a runtime topic: latched topics (the recorder's
    ``LATCHED_TOPICS``) and ``/map`` transient local (depth 1), ``/tf`` as tf2, sensor streams as
    ``SensorDataQoS``, anything else rclcpp's default."""
    from mssr.record.writer import LATCHED_TOPICS

    if topic in LATCHED_TOPICS or topic in _TRANSIENT_TOPICS:
        return LATCHED_QOS
    if topic == "/tf":
        return TF_QOS
    if any(topic == s or topic.startswith(s + "/") for s in _SENSOR_TOPICS):
        return SENSOR_QOS
    return DEFAULT_QOS


# -- liveliness tokens ----------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Entity:
    """A node, publisher, subscription, service server or client as its rmw_zenoh liveliness
    token describes it. ``namespace`` ``/`` or ``/a/b``, ``enclave`` ``""`` (none) or ``/x``;
    ``topic``, ``type_name`` (DDS form), ``type_hash`` and ``qos`` only for kinds other
    than ``NN``."""

    domain_id: int
    session_id: str
    node_id: int
    entity_id: int
    kind: str
    namespace: str
    node: str
    enclave: str = ""
    topic: str | None = None
    type_name: str | None = None
    type_hash: str | None = None
    qos: QoS | None = None

    def keyexpr(self) -> str:
        """The token's key expression (rmw_zenoh's ``Entity`` constructor): the parts
        joined with ``/``, enclave, namespace, node, topic, type and hash mangled, an
        empty enclave or namespace ``%``."""
        if self.kind not in KINDS:
            raise ConfigurationError(f"entity kind {self.kind!r} is not one of {KINDS}")
        parts = [ADMIN_SPACE, str(self.domain_id), self.session_id, str(self.node_id),
                 str(self.entity_id), self.kind, mangle(self.enclave) or "%",
                 mangle(self.namespace) or "%", mangle(self.node)]
        if self.kind != "NN":
            if self.topic is None or self.type_name is None or self.type_hash is None \
                    or self.qos is None:
                raise ConfigurationError(f"a {self.kind} token needs a topic, type, hash "
                                         "and QoS")
            parts += [mangle(self.topic), mangle(self.type_name), mangle(self.type_hash),
                      self.qos.to_keyexpr()]
        return "/".join(parts)

    @property
    def gid(self) -> bytes:
        """The entity's 16-byte GID (:func:`entity_gid` of :meth:`keyexpr`)."""
        return entity_gid(self.keyexpr())

    @property
    def node_fqn(self) -> str:
        """The node's fully qualified name (``/ns/node``)."""
        return self.namespace.rstrip("/") + "/" + self.node


def parse_token(keyexpr: str) -> Entity:
    """The :class:`Entity` of an rmw_zenoh liveliness token (rmw_zenoh's
    ``Entity::make(keyexpr)``; an optional part after the QoS, newer rmw_zenoh's buffer
    backends, is ignored).

    Raises:
        FrameError: not a token (prefix, part count, an empty part, kind, numbers, QoS).
    """
    parts = str(keyexpr).split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE:
        raise FrameError(f"{keyexpr!r} is not an rmw_zenoh liveliness token")
    if not all(parts):
        raise FrameError(f"token {keyexpr!r} has an empty part")
    kind = parts[5]
    if kind not in KINDS:
        raise FrameError(f"token {keyexpr!r}: kind {kind!r} is not one of {KINDS}")
    if not (parts[1].isdigit() and parts[3].isdigit() and parts[4].isdigit()):
        raise FrameError(f"token {keyexpr!r}: domain, node and entity ids must be numbers")

    def name(p: str) -> str:
        return "" if p == "%" else demangle(p)

    base: dict[str, Any] = {
        "domain_id": int(parts[1]), "session_id": parts[2], "node_id": int(parts[3]),
        "entity_id": int(parts[4]), "kind": kind, "enclave": name(parts[6]),
        "namespace": name(parts[7]) or "/", "node": demangle(parts[8])}
    if kind == "NN":
        return Entity(**base)
    if len(parts) < 13:
        raise FrameError(f"a {kind} token needs a topic, type, hash and QoS: {keyexpr!r}")
    return Entity(**base, topic=demangle(parts[9]), type_name=demangle(parts[10]),
                  type_hash=demangle(parts[11]), qos=QoS.from_keyexpr(parts[12]))


# -- attachment -----------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Attachment:
    """An rmw_zenoh attachment: the publisher's sequence number (from 1), the source
    timestamp (ns since the Unix epoch) and the publisher's 16-byte GID."""

    sequence: int
    timestamp_ns: int
    gid: bytes


def encode_attachment(sequence: int, timestamp_ns: int, gid: bytes) -> bytes:
    """The 33 attachment bytes (``<q q B 16s>``: the GID's length 16 before it)."""
    if len(gid) != _GID_SIZE:
        raise ValueError(f"a GID is {_GID_SIZE} bytes, got {len(gid)}")
    return _ATTACHMENT.pack(sequence, timestamp_ns, _GID_SIZE, gid)


def decode_attachment(data: bytes | None) -> Attachment:
    """The :class:`Attachment` of ``data``.

    Raises:
        FrameError: none, not 33 bytes, or a GID length other than 16.
    """
    if data is None:
        raise FrameError("no attachment (rmw_zenoh puts one on every message)")
    if len(data) != ATTACHMENT_SIZE:
        raise FrameError(f"an rmw_zenoh attachment is {ATTACHMENT_SIZE} bytes, got "
                         f"{len(data)}")
    seq, ts, n, gid = _ATTACHMENT.unpack(data)
    if n != _GID_SIZE:
        raise FrameError(f"attachment GID length {n}, not {_GID_SIZE}")
    return Attachment(seq, ts, bytes(gid))


# -- XXH3-128 (the GID hash) ------------------------------------------------------------------
_M64: Final = (1 << 64) - 1
_P32_1, _P32_2, _P32_3 = 0x9E3779B1, 0x85EBCA77, 0xC2B2AE3D
_P64_1, _P64_2, _P64_3 = 0x9E3779B185EBCA87, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9
_P64_4, _P64_5 = 0x85EBCA77C2B2AE63, 0x27D4EB2F165667C5
_PMX1, _PMX2 = 0x165667919E3779F9, 0x9FB21C651E98DF25
#: XXH3's default secret (192 bytes)
_SECRET: Final = bytes.fromhex(
    "b8fe6c3923a44bbe7c01812cf721ad1cded46de9839097db7240a4a4b7b3671f"
    "cb79e64eccc0e578825ad07dccff7221b8084674f743248ee03590e6813a264c"
    "3c2852bb91c300cb88d0658b1b532ea371644897a20df94e3819ef46a9deacd8"
    "a8fa763fe39c343ff9dcbbc7c70b4f1d8a51e04bcdb45931c89f7ec9d9787364"
    "eac5ac8334d3ebc3c581a0fffa1363eb170ddd51b7f0da49d316552629d4689e"
    "2b16be587d47a1fc8ff8b8d17ad031ce45cb3a8f95160428afd7fbcabb4b407e")


def _r64(b: bytes, i: int) -> int:
    return int.from_bytes(b[i:i + 8], "little")


def _r32(b: bytes, i: int) -> int:
    return int.from_bytes(b[i:i + 4], "little")


def _fold(a: int, b: int) -> int:
    p = a * b
    return (p & _M64) ^ (p >> 64)


def _avalanche(h: int) -> int:
    h ^= h >> 37
    h = (h * _PMX1) & _M64
    return h ^ (h >> 32)


def _avalanche64(h: int) -> int:
    h ^= h >> 33
    h = (h * _P64_2) & _M64
    h ^= h >> 29
    h = (h * _P64_3) & _M64
    return h ^ (h >> 32)


def _mix16(d: bytes, i: int, s: int) -> int:
    return _fold(_r64(d, i) ^ _r64(_SECRET, s), _r64(d, i + 8) ^ _r64(_SECRET, s + 8))


def _mix32(acc: list[int], d: bytes, i1: int, i2: int, s: int) -> None:
    acc[0] = ((acc[0] + _mix16(d, i1, s)) & _M64) ^ ((_r64(d, i2) + _r64(d, i2 + 8)) & _M64)
    acc[1] = ((acc[1] + _mix16(d, i2, s + 16)) & _M64) ^ (
        (_r64(d, i1) + _r64(d, i1 + 8)) & _M64)


def _finish_mid(acc: list[int], n: int) -> tuple[int, int]:
    lo = _avalanche((acc[0] + acc[1]) & _M64)
    hi = (acc[0] * _P64_1 + acc[1] * _P64_4 + n * _P64_2) & _M64
    return lo, (-_avalanche(hi)) & _M64


def _xxh3_short(d: bytes, n: int) -> tuple[int, int]:
    if n == 0:
        return (_avalanche64(_r64(_SECRET, 64) ^ _r64(_SECRET, 72)),
                _avalanche64(_r64(_SECRET, 80) ^ _r64(_SECRET, 88)))
    if n <= 3:
        lo32 = (d[0] << 16) | (d[n >> 1] << 24) | d[n - 1] | (n << 8)
        sw = int.from_bytes(lo32.to_bytes(4, "little"), "big")
        hi32 = ((sw << 13) | (sw >> 19)) & 0xFFFFFFFF
        return (_avalanche64(lo32 ^ (_r32(_SECRET, 0) ^ _r32(_SECRET, 4))),
                _avalanche64(hi32 ^ (_r32(_SECRET, 8) ^ _r32(_SECRET, 12))))
    if n <= 8:
        keyed = (_r32(d, 0) + (_r32(d, n - 4) << 32)) ^ (_r64(_SECRET, 16) ^ _r64(_SECRET, 24))
        p = keyed * ((_P64_1 + (n << 2)) & _M64)
        lo, hi = p & _M64, p >> 64
        hi = (hi + (lo << 1)) & _M64
        lo ^= hi >> 3
        lo ^= lo >> 35
        lo = (lo * _PMX2) & _M64
        return lo ^ (lo >> 28), _avalanche(hi)
    flip_lo = _r64(_SECRET, 32) ^ _r64(_SECRET, 40)
    flip_hi = _r64(_SECRET, 48) ^ _r64(_SECRET, 56)
    in_hi = _r64(d, n - 8)
    p = (_r64(d, 0) ^ in_hi ^ flip_lo) * _P64_1
    mlo, mhi = p & _M64, p >> 64
    mlo = (mlo + ((n - 1) << 54)) & _M64
    in_hi ^= flip_hi
    mhi = (mhi + in_hi + (in_hi & 0xFFFFFFFF) * (_P32_2 - 1)) & _M64
    mlo ^= int.from_bytes(mhi.to_bytes(8, "little"), "big")
    p = mlo * _P64_2
    hlo, hhi = p & _M64, ((p >> 64) + mhi * _P64_2) & _M64
    return _avalanche(hlo), _avalanche(hhi)


def _xxh3_long(d: bytes, n: int) -> tuple[int, int]:
    acc = [_P32_3, _P64_1, _P64_2, _P64_3, _P64_4, _P32_2, _P64_5, _P32_1]

    def stripe(i: int, s: int) -> None:
        for lane in range(8):
            v = _r64(d, i + 8 * lane)
            k = v ^ _r64(_SECRET, s + 8 * lane)
            acc[lane ^ 1] = (acc[lane ^ 1] + v) & _M64
            acc[lane] = (acc[lane] + (k & 0xFFFFFFFF) * (k >> 32)) & _M64

    per_block = (len(_SECRET) - 64) // 8
    block = 64 * per_block
    blocks = (n - 1) // block
    for b in range(blocks):
        for s in range(per_block):
            stripe(b * block + 64 * s, 8 * s)
        for lane in range(8):
            a = acc[lane]
            a = (a ^ (a >> 47)) ^ _r64(_SECRET, len(_SECRET) - 64 + 8 * lane)
            acc[lane] = (a * _P32_1) & _M64
    for s in range(((n - 1) - block * blocks) // 64):
        stripe(blocks * block + 64 * s, 8 * s)
    stripe(n - 64, len(_SECRET) - 64 - 7)

    def merge(s: int, start: int) -> int:
        r = start
        for i in range(4):
            r = (r + _fold(acc[2 * i] ^ _r64(_SECRET, s + 16 * i),
                           acc[2 * i + 1] ^ _r64(_SECRET, s + 16 * i + 8))) & _M64
        return _avalanche(r)

    return (merge(11, (n * _P64_1) & _M64),
            merge(len(_SECRET) - 64 - 11, (~(n * _P64_2)) & _M64))


def xxh3_128(data: bytes) -> tuple[int, int]:
    """XXH3-128 of ``data`` with seed 0 and the default secret: (low 64 bits, high 64 bits).
    A plain-Python port of the algorithm for the short key expressions of tokens."""
    n = len(data)
    if n <= 16:
        return _xxh3_short(data, n)
    acc = [(n * _P64_1) & _M64, 0]
    if n <= 128:
        if n > 32:
            if n > 64:
                if n > 96:
                    _mix32(acc, data, 48, n - 64, 96)
                _mix32(acc, data, 32, n - 48, 64)
            _mix32(acc, data, 16, n - 32, 32)
        _mix32(acc, data, 0, n - 16, 0)
        return _finish_mid(acc, n)
    if n <= 240:
        for i in range(32, 160, 32):
            _mix32(acc, data, i - 32, i - 16, i - 32)
        acc = [_avalanche(acc[0]), _avalanche(acc[1])]
        for i in range(160, n + 1, 32):
            _mix32(acc, data, i - 32, i - 16, 3 + i - 160)
        _mix32(acc, data, n - 16, n - 32, 136 - 17 - 16)
        return _finish_mid(acc, n)
    return _xxh3_long(data, n)


@functools.lru_cache(maxsize=1024)
def entity_gid(keyexpr: str) -> bytes:
    """An entity's GID as rmw_zenoh computes it: XXH3-128 of its token's key expression,
    the low 64 bits then the high 64 bits, each little-endian."""
    lo, hi = xxh3_128(keyexpr.encode())
    return lo.to_bytes(8, "little") + hi.to_bytes(8, "little")


# -- the setting ------------------------------------------------------------------------------
_SETTING_KEYS: Final = frozenset({"domain_id", "namespace", "distro", "node", "commands"})


@dataclass(frozen=True, slots=True)
class Ros2Settings:
    """``metadata.mssr.ros2`` of the robot's Zenoh config (see ``docs/ros2.md``).

    Attributes:
        domain_id: ``ROS_DOMAIN_ID`` of the ROS 2 side (0-232).
        namespace: the robot's node and topics live under it (default ``/<robot>``).
        distro: ``jazzy`` (RIHS01 type hashes; also Kilted and Rolling, same format) or
            ``humble`` (no type hashes).
        node: the robot's node name (default ``mssr``): ``ros2 node list`` shows
            ``<namespace>/<node>``.
        commands: obey ``geometry_msgs/Twist`` on ``<namespace>/cmd_vel`` (default true);
            false: the ROS 2 side only watches.
    """

    domain_id: int = 0
    namespace: str = "/mssr"
    distro: str = "jazzy"
    node: str = "mssr"
    commands: bool = True


def load_ros2_settings(table: object, robot: str) -> Ros2Settings | None:
    """The :class:`Ros2Settings` of ``metadata.mssr.ros2`` (None: absent, no ROS 2 side).

    Raises:
        ConfigurationError: not an object, an unknown key or a bad value, naming it.
    """
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ConfigurationError(f"metadata.mssr.ros2 must be an object, got {table!r}")
    unknown = sorted(set(table) - _SETTING_KEYS)
    if unknown:
        raise ConfigurationError(f"metadata.mssr.ros2: unknown key {unknown[0]!r} (known: "
                                 f"{', '.join(sorted(_SETTING_KEYS))})")
    if "namespace" in table:
        ns = check_namespace(table["namespace"], "metadata.mssr.ros2.namespace")
    else:
        ns = check_namespace(f"/{robot}", f"metadata.mssr.ros2.namespace (default /{robot}, "
                             "from the robot's name; set one)")
    node = check_str(table.get("node", "mssr"), "metadata.mssr.ros2.node")
    if not _NAME_TOKEN.match(node) or "__" in node:
        raise ConfigurationError(f"metadata.mssr.ros2.node {node!r} is not a ROS 2 node name "
                                 "(letters, digits and '_', not starting with a digit)")
    return Ros2Settings(
        domain_id=check_int(table.get("domain_id", 0), "metadata.mssr.ros2.domain_id",
                            min=0, max=232),
        namespace=ns,
        distro=check_choice(table.get("distro", "jazzy"), "metadata.mssr.ros2.distro",
                            DISTROS),
        node=node,
        commands=check_bool(table.get("commands", True), "metadata.mssr.ros2.commands"))


# -- the robot as a ROS 2 node ----------------------------------------------------------------
class CommandSink(Protocol):
    """What :class:`Ros2Node` calls on the runtime's command source
    (:class:`~mssr.telecontrol.robot.RemoteCommands`)."""

    def offer(self, v: float, omega: float, meta: Any = None, *,
              arrived_ns: int | None = None) -> bool: ...

    def authorize(self, meta: Any, attachment: bytes | None, payload: bytes) -> bool: ...

    def malformed(self, why: str) -> None: ...

    def refuse(self, why: str) -> None: ...

    def operator_alive(self, operator: str) -> None: ...

    def operator_gone(self, operator: str) -> None: ...


class GoalSink(Protocol):
    """Where :class:`Ros2Node` sends navigation goals from ROS 2 ``goal_pose``
    (:class:`~mssr.telecontrol.robot.RobotLink` forwards them to the runtime)."""

    def go_to(self, x: float, y: float, yaw: float | None) -> bool:
        """Navigate to (x m, y m) in the map frame, facing ``yaw`` rad if given; False:
        no runtime to navigate."""

    def cancel_goal(self) -> None:
        """Stop navigating (the robot stands still)."""


@dataclass(slots=True)
class _Input:
    """A topic the robot subscribes to for commands (``cmd_vel``, ``goal_pose``): its
    subscription entity, the live ROS 2 publishers on it (GID -> their token), the newest
    sequence number seen from each, and the publisher whose message is in force."""

    topic: str
    msgtype: str
    type_hash: str
    key: str
    operator: str
    entity: Entity | None = None
    publishers: dict[bytes, str] = field(default_factory=dict)
    last_seq: dict[bytes, int] = field(default_factory=dict)
    driver: bytes | None = None

    def matches(self, e: Entity) -> bool:
        return (e.kind == "MP" and e.topic == self.topic
                and e.type_name == dds_type_name(self.msgtype) and e.type_hash == self.type_hash)


@dataclass(slots=True)
class _Publication:
    entity: Entity
    key: str
    publisher: Any
    token: Any
    msgtype: str
    gid: bytes
    sequence: int = 0
    bytes: int = 0
    converted: bool = False


class Ros2Node(Resource):
    """The robot as one rmw_zenoh ROS 2 node on an open Zenoh session.

    * the node's ``NN`` token, declared at once;
    * :meth:`publish` (the runtime's topics, called by the Zenoh sink for each message):
      on a topic's first message, a publisher on its data key and its ``MP`` token (QoS
      :func:`qos_for_topic`); each put carries the attachment (sequence from 1, the Unix
      time, the publisher's GID); a latched topic (``/tf_static``) through a zenoh-ext
      advanced publisher with a one-sample cache and publisher detection, which is how
      rmw_zenoh serves a transient-local topic to late subscribers;
    * with ``commands``: a subscriber on ``<namespace>/cmd_vel`` (``geometry_msgs/Twist``)
      and its ``MS`` token; a command counts only with a valid attachment whose GID is that
      of a ROS 2 publisher's ``MP`` token on that topic (same type and hash) in the graph
      now, and whose sequence number rises for that publisher (else refused and counted);
      it is offered to the :class:`~mssr.telecontrol.robot.RemoteCommands` as one
      operator, ``ros2:<cmd_vel topic>``, alive while such a token is in the graph; the
      token's loss of the publisher whose command is in force stops the robot at once
      (like an mssr operator's token), even while other publishers remain;
    * with ``commands`` and ``goals``: ``<namespace>/goal_pose``
      (``geometry_msgs/PoseStamped``, the ``map`` frame) under the same rules, its own
      operator ``ros2:<goal_pose topic>`` authorized by the arbiter
      (:meth:`~mssr.telecontrol.robot.RemoteCommands.authorize`), the goal sent to
      ``goals`` and cancelled when its publisher's token vanishes (:meth:`end_goal` for
      the runtime's other reasons);
    * the graph cache: every rmw_zenoh token of the domain but its own (who is there, who
      subscribes to the robot's topics, who publishes its commands): :meth:`status`.

    Args:
        session: the robot's Zenoh session (not owned).
        settings: the ROS 2 setting.
        commands: where commands go (None: the ROS 2 side only watches).
        goals: where navigation goals go (None: ``goal_pose`` is not subscribed).
    """

    def __init__(self, session: zenoh.Session, settings: Ros2Settings,
                 commands: CommandSink | None = None, goals: GoalSink | None = None) -> None:
        super().__init__()
        self.settings = settings
        self._session = session
        self._zid = str(session.zid())
        self._lock = threading.Lock()
        self._next_id = 1
        self._pubs: dict[str, _Publication] = {}
        self._graph: dict[str, Entity] = {}
        self._gids: dict[bytes, str] = {}  # GID of a peer's publisher -> its node
        self._skipped: set[str] = set()  # topics that cannot be published (their error kept)
        self._n = {"published": 0, "commands": 0, "goals": 0, "malformed": 0, "refused": 0,
                   "graph_errors": 0, "publish_errors": 0}
        self._last_error: str | None = None
        self._last_commander: str | None = None
        self._commands: CommandSink | None = commands if settings.commands else None
        self._goals: GoalSink | None = goals if self._commands is not None else None
        s = settings
        self.node = Entity(s.domain_id, self._zid, 0, 0, "NN", s.namespace, s.node)
        self._on_close(self._undeclare_publications)
        self._token(self.node)
        self._cmd = self._input("/cmd_vel", "geometry_msgs/msg/Twist")
        self.cmd_vel_topic, self.cmd_vel_key = self._cmd.topic, self._cmd.key
        #: the holder name of ROS 2's velocity commands in the command arbiter
        self.operator = self._cmd.operator
        self._goal = self._input("/goal_pose", "geometry_msgs/msg/PoseStamped")
        #: the ``goal_pose`` publisher whose goal is in force (its token's loss cancels it)
        self._goal_gid: bytes | None = None
        self._inputs = [self._cmd] + ([self._goal] if self._goals is not None else [])
        if self._commands is not None:
            for inp, callback in ((self._cmd, self._on_command), (self._goal, self._on_goal)):
                if inp is self._goal and self._goals is None:
                    continue
                sub = session.declare_subscriber(inp.key, callback)
                self._on_close(sub.undeclare)
                inp.entity = self._entity("MS", inp.topic, inp.msgtype, DEFAULT_QOS)
                self._token(inp.entity)
        #: the cmd_vel subscription's entity (None: ``commands`` off)
        self.cmd_vel: Entity | None = self._cmd.entity
        #: the goal_pose subscription's entity (None: ``commands`` off or no goal sink)
        self.goal_pose: Entity | None = self._goal.entity
        graph = session.liveliness().declare_subscriber(
            f"{ADMIN_SPACE}/{s.domain_id}/**", self._on_token, history=True)
        self._on_close(graph.undeclare)

    def _input(self, topic: str, msgtype: str) -> _Input:
        s = self.settings
        fqn = fully_qualified(s.namespace, topic)
        h = type_hash(msgtype, s.distro)
        return _Input(fqn, msgtype, h, data_key(s.domain_id, fqn, msgtype, h),
                      ROS2_OPERATOR_PREFIX + fqn)

    def _resource_label(self) -> str:
        return f"Ros2Node({self.node.node_fqn})"

    def _entity(self, kind: str, topic: str, msgtype: str, qos: QoS) -> Entity:
        s = self.settings
        name, hash_ = dds_type_name(msgtype), type_hash(msgtype, s.distro)  # may raise
        with self._lock:
            eid, self._next_id = self._next_id, self._next_id + 1
        return Entity(s.domain_id, self._zid, 0, eid, kind, s.namespace, s.node,
                      topic=topic, type_name=name, type_hash=hash_, qos=qos)

    def _token(self, entity: Entity) -> Any:
        token = self._session.liveliness().declare_token(entity.keyexpr())
        self._on_close(token.undeclare)
        return token

    def _undeclare_publications(self) -> None:
        with self._lock:
            pubs, self._pubs = self._pubs, {}
        for p in pubs.values():
            p.token.undeclare()
            p.publisher.undeclare()

    # -- the runtime's topics -------------------------------------------------------------
    def publish(self, topic: str, msgtype: str, data: bytes) -> None:
        """Put CDR ``data`` (ROS 2 type ``msgtype``) of runtime topic ``topic`` on its
        rmw_zenoh data key with the attachment; never raises for a Zenoh failure (it is
        counted: ``status()["publish_errors"]``); a topic that cannot be declared (a type
        rosbags does not know) is counted once and then skipped."""
        if self.closed or topic in self._skipped:
            return
        try:
            with self._lock:
                pub = self._pubs.get(topic)
            if pub is None:
                try:
                    pub = self._declare(topic, msgtype)
                except ConfigurationError:
                    self._skipped.add(topic)
                    raise
            if pub.converted:
                data = convert_cdr(data, msgtype, self.settings.distro)
            with self._lock:
                pub.sequence += 1
                seq = pub.sequence
                pub.bytes += len(data)
                self._n["published"] += 1
            pub.publisher.put(data, attachment=_ATTACHMENT.pack(seq, time.time_ns(),
                                                                 _GID_SIZE, pub.gid))
        except Exception as exc:  # Zenoh, a type rosbags lacks, a bug: counted, never raised
            with self._lock:
                self._n["publish_errors"] += 1
                self._last_error = f"{topic}: {type(exc).__name__}: {exc}"

    def _declare(self, topic: str, msgtype: str) -> _Publication:
        import zenoh
        import zenoh.ext

        qos = qos_for_topic(topic)
        fqn = fully_qualified(self.settings.namespace, topic)
        entity = self._entity("MP", fqn, msgtype, qos)
        key = data_key(entity.domain_id, fqn, msgtype, str(entity.type_hash))
        options: dict[str, Any] = {
            "encoding": zenoh.Encoding.APPLICATION_CDR, "priority": zenoh.Priority.DATA,
            "congestion_control": zenoh.CongestionControl.DROP,
            "reliability": zenoh.Reliability.RELIABLE if qos.reliability == RELIABLE
            else zenoh.Reliability.BEST_EFFORT}
        if qos.durability == TRANSIENT_LOCAL:
            # rmw_zenoh: a cache of `depth` samples, publisher detection, and for a
            # reliable topic sporadic heartbeats (500 ms) for sample-miss detection
            publisher: Any = zenoh.ext.declare_advanced_publisher(
                self._session, key, cache=zenoh.ext.CacheConfig(max_samples=qos.depth),
                publisher_detection=True,
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=None, sporadic_heartbeat=0.5), **options)
        else:
            publisher = self._session.declare_publisher(key, **options)
        token: Any = self._session.liveliness().declare_token(entity.keyexpr())
        pub = _Publication(entity, key, publisher, token, msgtype, entity.gid,
                           converted=_needs_conversion(msgtype, self.settings.distro))
        with self._lock:
            if self.closed or topic in self._pubs:  # closed meanwhile, or a racing writer
                token.undeclare()
                publisher.undeclare()
                if self.closed:
                    raise zenoh.ZError("the ROS 2 node is closed")
                return self._pubs[topic]
            self._pubs[topic] = pub
        return pub

    # -- commands (Zenoh's thread; never raises) -------------------------------------------
    def _on_command(self, sample: zenoh.Sample) -> None:
        from mssr.telecontrol.wire import CommandMeta, decode_twist

        sink = self._commands
        if sink is None:
            return
        arrived = time.monotonic_ns()
        try:
            payload, gid, seq = self._read(sample, self._cmd)
            v, omega = decode_twist(payload)
        except (FrameError, ValueError) as exc:
            self._malformed(f"ROS 2 cmd_vel: {exc}")
            return
        # under the lock, as the graph's updates: a publisher's token loss and its
        # commands reach the arbiter in the order they happened here
        obeyed = False
        with self._lock:
            why = self._check_sender(self._cmd, gid, seq)
            if why is None:
                self._n["commands"] += 1
                self._last_commander = self._commander_of(gid)
                obeyed = sink.offer(v, omega, CommandMeta(operator=self._cmd.operator),
                                    arrived_ns=arrived)
                if obeyed:
                    self._cmd.driver = gid
            else:
                self._n["refused"] += 1
        if why is not None:
            sink.refuse(f"ROS 2 cmd_vel: {why}")
        elif obeyed and self.goal_active:
            # a velocity command takes over from ROS 2's navigation goal (as a motion key
            # of mssr teleop does): the navigator would otherwise keep the wheels
            self.end_goal(f"a cmd_vel command from {self._last_commander} took over")

    def _on_goal(self, sample: zenoh.Sample) -> None:
        """A ``geometry_msgs/PoseStamped`` on ``goal_pose`` (RViz's 2D Goal Pose, Nav2's
        topic): a navigation goal in the ``map`` frame, under the same rules as cmd_vel
        (a live publisher's GID and a rising sequence, the arbiter's consent); the goal ends
        when its publisher's token vanishes."""
        from mssr.telecontrol.wire import CommandMeta, decode_pose_stamped

        sink, goals = self._commands, self._goals
        if sink is None or goals is None:
            return
        try:
            payload, gid, seq = self._read(sample, self._goal)
            x, y, yaw, frame = decode_pose_stamped(payload)
            if frame not in ("map", ""):
                raise FrameError(f"a goal in frame {frame!r} (map expected)")
        except (FrameError, ValueError) as exc:
            self._malformed(f"ROS 2 goal_pose: {exc}")
            return
        with self._lock:
            why = self._check_sender(self._goal, gid, seq)
            if why is None:
                if not sink.authorize(CommandMeta(operator=self._goal.operator), None,
                                      payload):
                    return  # refused and counted by the arbiter
                if goals.go_to(x, y, yaw):
                    self._n["goals"] += 1
                    self._goal_gid = gid
                    self._last_commander = self._commander_of(gid)
                return
            self._n["refused"] += 1
        sink.refuse(f"ROS 2 goal_pose: {why}")

    def _read(self, sample: zenoh.Sample, inp: _Input) -> tuple[bytes, bytes, int]:
        """A command sample's payload, its publisher's GID and sequence number.

        Raises:
            FrameError: a DELETE, or no valid rmw_zenoh attachment.
        """
        import zenoh

        if sample.kind != zenoh.SampleKind.PUT:
            raise FrameError(f"a DELETE on {inp.topic}")
        key = str(sample.key_expr)
        if key != inp.key:  # a wildcard put would command every robot of the domain at once
            raise FrameError(f"a sample on {key[:80]!r}, not on {inp.key!r} (wildcard keys "
                             "are refused)")
        att = sample.attachment
        meta = decode_attachment(None if att is None else att.to_bytes())
        return sample.payload.to_bytes(), meta.gid, meta.sequence

    def _check_sender(self, inp: _Input, gid: bytes, seq: int) -> str | None:
        """Why a message from publisher ``gid`` (sequence ``seq``) on ``inp`` is refused,
        or None (then ``seq`` is its newest). Called with the lock held."""
        if gid not in inp.publishers:
            return (f"publisher GID {gid.hex()} is not a live {inp.msgtype} publisher of "
                    f"{inp.topic} in the graph")
        last = inp.last_seq.get(gid)
        if last is not None and seq <= last:
            return (f"sequence number {seq} of {self._commander_of(gid)} does not rise "
                    f"(last {last}): replayed or out of order")
        inp.last_seq[gid] = seq
        return None

    def _malformed(self, why: str) -> None:
        with self._lock:
            self._n["malformed"] += 1
        if self._commands is not None:
            self._commands.malformed(why)

    def _commander_of(self, gid: bytes) -> str:
        """The node whose publisher has ``gid`` (called with the lock held), or the GID."""
        return self._gids.get(gid) or gid.hex()

    def end_goal(self, why: str) -> None:
        """Cancel the navigation goal from ROS 2, if one is in force (``why``: for the
        record: e.g. an mssr operator took control)."""
        with self._lock:
            gid, self._goal_gid = self._goal_gid, None
            if gid is not None:
                self._last_error = f"ROS 2 goal cancelled: {why}"
        if gid is not None and self._goals is not None:
            self._goals.cancel_goal()

    def forget_goal(self) -> None:
        """A goal from elsewhere (an mssr operator) replaced ROS 2's: its publisher's
        token no longer cancels anything."""
        with self._lock:
            self._goal_gid = None

    @property
    def goal_active(self) -> bool:
        """Whether a navigation goal from ROS 2 is in force."""
        with self._lock:
            return self._goal_gid is not None

    # -- the graph cache (Zenoh's thread; never raises) ------------------------------------
    def _on_token(self, sample: zenoh.Sample) -> None:
        import zenoh

        key = str(sample.key_expr)
        try:
            entity = parse_token(key)
        except FrameError as exc:
            with self._lock:
                self._n["graph_errors"] += 1
                self._last_error = str(exc)
            return
        if entity.session_id == self._zid:
            return
        gid = entity_gid(key)  # rmw_zenoh's GID: the hash of the token as sent
        cancel_goal = False
        # the whole update under the lock, the arbiter's calls included, so that a token's
        # appearance and its loss reach the arbiter in the order they happened here
        with self._lock:
            sink = self._commands
            if sample.kind != zenoh.SampleKind.PUT:
                self._graph.pop(key, None)
                if entity.kind == "MP":
                    self._gids.pop(gid, None)
                for inp in self._inputs:
                    if inp.publishers.pop(gid, None) is None:
                        continue
                    inp.last_seq.pop(gid, None)
                    driving = inp.driver == gid
                    if driving:
                        inp.driver = None
                    if sink is not None and (driving or not inp.publishers):
                        # the link of the publisher in force is lost: stop at once (the
                        # others, if any, may command again with a fresh message)
                        sink.operator_gone(inp.operator)
                        if inp.publishers:
                            sink.operator_alive(inp.operator)
                    if inp is self._goal and self._goal_gid == gid:
                        self._goal_gid = None
                        cancel_goal = True
            elif key in self._graph or len(self._graph) < MAX_GRAPH:
                self._graph[key] = entity
                if entity.kind == "MP":
                    self._gids[gid] = entity.node_fqn
                for inp in self._inputs:
                    if inp.matches(entity) and gid not in inp.publishers:
                        inp.publishers[gid] = key
                        if sink is not None and len(inp.publishers) == 1:
                            sink.operator_alive(inp.operator)
            else:
                self._n["graph_errors"] += 1
                self._last_error = f"graph full ({MAX_GRAPH} entities): {key} ignored"
            if cancel_goal:
                self._last_error = (f"ROS 2 goal cancelled: its publisher "
                                    f"{entity.node_fqn} left the graph")
        if cancel_goal and self._goals is not None:
            self._goals.cancel_goal()

    def _commands_us(self, e: Entity) -> bool:
        return self._cmd.matches(e)

    # -- status ---------------------------------------------------------------------------
    @property
    def publications(self) -> dict[str, Entity]:
        """Runtime topic -> the publisher entity announced for it."""
        with self._lock:
            return {t: p.entity for t, p in self._pubs.items()}

    @property
    def graph(self) -> list[Entity]:
        """The other ROS 2 entities of the domain that the graph cache holds."""
        with self._lock:
            return list(self._graph.values())

    def status(self) -> dict[str, Any]:
        """The ROS 2 side for the robot's ``status`` (JSON-able): the node, counters, and
        the peers: their nodes, who subscribes to which of the robot's topics, who
        publishes its commands, which node sent the last one."""
        with self._lock:
            ours = {p.entity.topic for p in self._pubs.values()}
            entities = list(self._graph.values())
            n = dict(self._n)
            last_error, last = self._last_error, self._last_commander
            topics = len(self._pubs)
        nodes = sorted({e.node_fqn for e in entities})
        subs: dict[str, list[str]] = {}
        for e in entities:
            if e.kind == "MS" and e.topic in ours:
                subs.setdefault(str(e.topic), []).append(e.node_fqn)
        commanders = sorted({e.node_fqn for e in entities if self._commands_us(e)})
        goal_senders = sorted({e.node_fqn for e in entities if self._goal.matches(e)})
        return {"node": self.node.node_fqn, "domain_id": self.settings.domain_id,
                "distro": self.settings.distro,
                "cmd_vel": self.cmd_vel_topic if self._commands is not None else None,
                "goal_pose": self._goal.topic if self.goal_pose is not None else None,
                "topics": topics, **n, "last_error": last_error, "last_commander": last,
                "peers": {"nodes": nodes,
                          "subscriptions": {k: sorted(v) for k, v in sorted(subs.items())},
                          "commanders": commanders,
                          "goal_publishers": goal_senders if self.goal_pose else []}}

