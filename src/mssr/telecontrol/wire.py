"""What goes over the wire besides the recorded topics: the commands and their attachment.

A command is a plain ``geometry_msgs/Twist`` in CDR (what ``ros2 topic pub`` or a teleop
node behind zenoh-bridge-ros2dds sends; :func:`mssr.record.convert.twist` encodes it).
:func:`decode_twist` reads it strictly: the encapsulation header (CDR little- or big-endian)
and exactly six float64, all finite; anything else is a :class:`~mssr.errors.FrameError`.
A differential drive uses ``linear.x`` (m/s) and ``angular.z`` (rad/s); the other four
components are ignored, as ROS 2's diff-drive controllers do.

**Leases.** Control is a lease the robot grants in a query reply (replies reach only the
querier): the operator asks ``<prefix>/lease`` with :func:`encode_lease_request` (its
id, :func:`operator_id` of its public value; whether it asks to take control over; a
Diffie-Hellman public value, the one the id hashes: an id copied from the status or a
token gives no lease), the robot answers with :func:`encode_lease_grant` (a lease id and
its own public value). Both sides derive the lease's secret (:func:`lease_secret`, RFC
3526 group 14 and SHA-256): the secret never crosses the network, so a session that
sniffs the reply (a LAN without TLS) cannot compute it either (an active man in the
middle can: that is what TLS is for).

The operator client adds a Zenoh attachment to each command (:func:`sign_command`),
ASCII ``key=value`` pairs separated by ``;``: ``op=<its session id>`` (the operator whose
liveliness token ``<prefix>/operators/<id>`` the robot watches), ``lease=<lease id>``,
``seq=<n>`` (rising within a lease: a replayed command is refused), ``t=<monotonic ns>``
when it was sent (for the latency benchmark; CLOCK_MONOTONIC is one clock for every
process of a machine), ``ka=1`` for a keep-alive (the lease's heartbeat; the payload is not
a command), ``release=1`` to give control back, and last ``mac=<hex>``: HMAC-SHA256 (first
16 bytes) with the lease's secret over the attachment before ``;mac=`` and the payload.
:func:`verify_command` checks it: a modified command fails. An attachment without ``mac``
(``op`` and ``t`` only) names a session but proves nothing: the robot refuses it.

A navigation goal is a ``geometry_msgs/PoseStamped`` (:func:`encode_pose_stamped`,
:func:`decode_pose_stamped`: Nav2's ``goal_pose``), signed the same way (its MAC covers the
PoseStamped payload; goals and cancels have a rising sequence of their own within the
lease: they travel on other keys than the commands, so the two arrive in no common order).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import secrets
import struct
from dataclasses import dataclass
from typing import Final

from mssr.errors import FrameError

__all__ = [
    "CommandMeta",
    "LeaseKey",
    "decode_attachment",
    "decode_lease_grant",
    "decode_lease_request",
    "decode_pose_stamped",
    "decode_twist",
    "encode_attachment",
    "encode_lease_grant",
    "encode_lease_request",
    "encode_pose_stamped",
    "lease_secret",
    "operator_id",
    "sign_command",
    "verify_command",
]

_LE: Final = struct.Struct("<6d")
_BE: Final = struct.Struct(">6d")
_TWIST_SIZE: Final = 4 + 48
_MAX_ATTACHMENT: Final = 512
_MAC_BYTES: Final = 16
_MAC_SEP: Final = b";mac="
#: RFC 3526 group 14: the 2048-bit MODP prime, generator 2
_P: Final = int(
    "FFFFFFFFFFFFFFFFC90FDAA22168C234C4C6628B80DC1CD129024E088A67CC74020BBEA63B139B22514A0879"
    "8E3404DDEF9519B3CD3A431B302B0A6DF25F14374FE1356D6D51C245E485B576625E7EC6F44C42E9A637ED6B"
    "0BFF5CB6F406B7EDEE386BFB5A899FA5AE9F24117C4B1FE649286651ECE45B3DC2007CB8A163BF0598DA4836"
    "1C55D39A69163FA8FD24CF5F83655D23DCA3AD961C62F356208552BB9ED529077096966D670C354E4ABC9804"
    "F1746C08CA18217C32905E462E36CE3BE39E772C180E86039B2783A2EC07A28FB5C55DF06F4C52C9DE2BCBF6"
    "955817183995497CEA956AE515D2261898FA051015728E5A8AACAA68FFFFFFFFFFFFFFFF", 16)
_G: Final = 2
_DH_BYTES: Final = 256
_MAX_LEASE_MESSAGE: Final = 2048


def decode_twist(data: bytes) -> tuple[float, float]:
    """``(v m/s, omega rad/s)`` of a ``geometry_msgs/Twist`` CDR payload.

    Raises:
        FrameError: not a Twist (wrong size or header) or a component is not finite.
    """
    if len(data) != _TWIST_SIZE:
        raise FrameError(f"a geometry_msgs/Twist is {_TWIST_SIZE} bytes of CDR, got "
                         f"{len(data)}")
    head = data[:2]
    if head == b"\x00\x01":
        vals = _LE.unpack_from(data, 4)
    elif head == b"\x00\x00":
        vals = _BE.unpack_from(data, 4)
    else:
        raise FrameError(f"not a CDR encapsulation header: {data[:4].hex()}")
    if not all(math.isfinite(x) for x in vals):
        raise FrameError(f"a Twist component is not finite: {vals}")
    return vals[0], vals[5]


_POSE_LE: Final = struct.Struct("<7d")
_POSE_BE: Final = struct.Struct(">7d")
_MAX_FRAME_ID: Final = 256


def encode_pose_stamped(x: float, y: float, yaw: float | None, *, stamp_ns: int = 0,
                        frame_id: str = "map") -> bytes:
    """A ``geometry_msgs/PoseStamped`` CDR payload (little-endian): a navigation goal at
    (x m, y m) in ``frame_id`` facing ``yaw`` rad; ``yaw`` None is the all-zero quaternion
    (no yaw asked for: what :func:`decode_pose_stamped` reads back as None)."""
    name = frame_id.encode("utf-8") + b"\x00"
    head = struct.pack("<iI", stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
    body = head + struct.pack("<I", len(name)) + name
    body += b"\x00" * (-len(body) % 8)
    q = (0.0, 0.0, 0.0, 0.0) if yaw is None else (
        0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))
    return b"\x00\x01\x00\x00" + body + _POSE_LE.pack(x, y, 0.0, *q)


def decode_pose_stamped(data: bytes) -> tuple[float, float, float | None, str]:
    """``(x m, y m, yaw rad or None, frame_id)`` of a ``geometry_msgs/PoseStamped`` CDR
    payload (Nav2's ``goal_pose``), read strictly: a CDR header, a frame id of at most 256
    bytes, exactly the pose after it, every number finite. The yaw is the quaternion's
    (normalised); the all-zero quaternion means no yaw.

    Raises:
        FrameError: not such a payload.
    """
    if len(data) < 4 + 12 + 1 + 56:
        raise FrameError(f"a geometry_msgs/PoseStamped is at least 73 bytes of CDR, got "
                         f"{len(data)}")
    head = data[:2]
    if head == b"\x00\x01":
        end, pose = "<", _POSE_LE
    elif head == b"\x00\x00":
        end, pose = ">", _POSE_BE
    else:
        raise FrameError(f"not a CDR encapsulation header: {data[:4].hex()}")
    body = data[4:]
    (n,) = struct.unpack_from(end + "I", body, 8)
    if not 1 <= n <= _MAX_FRAME_ID or 12 + n > len(body) or body[12 + n - 1] != 0:
        raise FrameError(f"a PoseStamped frame id of {n} bytes does not fit")
    try:
        frame_id = body[12:12 + n - 1].decode("utf-8")
    except UnicodeDecodeError:
        raise FrameError("the PoseStamped frame id is not UTF-8") from None
    off = 12 + n + (-(12 + n) % 8)
    if len(body) != off + 56:
        raise FrameError(f"a PoseStamped with a {n}-byte frame id is {4 + off + 56} bytes, "
                         f"got {len(data)}")
    x, y, z, qx, qy, qz, qw = pose.unpack_from(body, off)
    if not all(math.isfinite(v) for v in (x, y, z, qx, qy, qz, qw)):
        raise FrameError(f"a PoseStamped component is not finite: {(x, y, qx, qy, qz, qw)}")
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if norm == 0.0:
        return x, y, None, frame_id
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return x, y, yaw, frame_id


@dataclass(frozen=True, slots=True)
class CommandMeta:
    """A command's attachment: the operator's session id (``""``: none), its send time
    (monotonic ns, or None), whether it asks for (an unsigned command's legacy flag; take-over
    is asked for when acquiring a lease) or gives back control, and, for a signed command,
    the lease id, the sequence number, whether it is a keep-alive, and the MAC (hex)."""

    operator: str = ""
    sent_ns: int | None = None
    take_over: bool = False
    release: bool = False
    lease: str = ""
    seq: int | None = None
    keepalive: bool = False
    mac: str = ""


def encode_attachment(meta: CommandMeta) -> bytes:
    """The attachment bytes of ``meta`` (see the module docstring; ``mac`` last)."""
    parts = [f"op={meta.operator}"]
    if meta.lease:
        parts.append(f"lease={meta.lease}")
    if meta.seq is not None:
        parts.append(f"seq={int(meta.seq)}")
    if meta.sent_ns is not None:
        parts.append(f"t={int(meta.sent_ns)}")
    if meta.take_over:
        parts.append("take=1")
    if meta.keepalive:
        parts.append("ka=1")
    if meta.release:
        parts.append("release=1")
    if meta.mac:
        parts.append(f"mac={meta.mac}")
    return ";".join(parts).encode("ascii")


def _mac(secret: bytes, signed: bytes, payload: bytes) -> str:
    return hmac.new(secret, signed + b"\n" + payload, hashlib.sha256).digest()[:_MAC_BYTES].hex()


def sign_command(meta: CommandMeta, payload: bytes, secret: bytes) -> bytes:
    """The attachment of ``meta`` (its ``mac`` ignored) with the MAC of it and ``payload``
    under the lease's ``secret``."""
    from dataclasses import replace

    signed = encode_attachment(replace(meta, mac=""))
    return signed + _MAC_SEP + _mac(secret, signed, payload).encode("ascii")


def verify_command(attachment: bytes, payload: bytes, secret: bytes) -> bool:
    """Whether ``attachment`` ends with the right MAC of itself and ``payload`` under
    ``secret`` (constant-time comparison)."""
    cut = attachment.rfind(_MAC_SEP)
    if cut < 0:
        return False
    got = attachment[cut + len(_MAC_SEP):].decode("ascii", "replace")
    return hmac.compare_digest(got, _mac(secret, attachment[:cut], payload))


def decode_attachment(data: bytes | None) -> CommandMeta:
    """The :class:`CommandMeta` of an attachment (None: a plain command, no operator).

    Raises:
        FrameError: not our format (unknown key, bad value, too long, not ASCII).
    """
    if data is None:
        return CommandMeta()
    if len(data) > _MAX_ATTACHMENT:
        raise FrameError(f"attachment of {len(data)} bytes (at most {_MAX_ATTACHMENT})")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise FrameError(f"attachment is not ASCII: {data[:32]!r}") from None
    op, sent, lease, seq, mac = "", None, "", None, ""
    flags = {"take": False, "release": False, "ka": False}
    seen: set[str] = set()
    for item in text.split(";"):
        key, sep, value = item.partition("=")
        if not sep:
            raise FrameError(f"attachment item {item!r} is not key=value")
        if key in seen:
            raise FrameError(f"attachment key {key!r} twice")
        seen.add(key)
        if mac:
            raise FrameError("attachment item after mac=")
        if key == "op":
            if not value.isalnum():
                raise FrameError(f"attachment op={value!r} is not a session id")
            op = value
        elif key == "lease":
            if not (value.isalnum() and len(value) <= 64):
                raise FrameError(f"attachment lease={value!r} is not a lease id")
            lease = value
        elif key in ("t", "seq"):
            if not (value.isdigit() and len(value) <= 20):
                raise FrameError(f"attachment {key}={value!r} is not a count")
            if key == "t":
                sent = int(value)
            else:
                seq = int(value)
        elif key in flags and value in ("0", "1"):
            flags[key] = value == "1"
        elif key == "mac":
            if len(value) != 2 * _MAC_BYTES or not all(c in "0123456789abcdef" for c in value):
                raise FrameError(f"attachment mac={value[:40]!r} is not {_MAC_BYTES} bytes hex")
            mac = value
        else:
            raise FrameError(f"attachment item {item[:40]!r} is unknown")
    if (lease or seq is not None or mac) and not (lease and seq is not None and mac):
        raise FrameError("a signed attachment needs lease=, seq= and mac= together")
    return CommandMeta(op, sent, flags["take"], flags["release"], lease, seq, flags["ka"], mac)


# -- leases -------------------------------------------------------------------------------
class LeaseKey:
    """One side's Diffie-Hellman key pair for one lease (a fresh 256-bit exponent)."""

    def __init__(self) -> None:
        self._private = secrets.randbits(256) | (1 << 255)
        #: the public value, :data:`_DH_BYTES` bytes big-endian
        self.public = pow(_G, self._private, _P).to_bytes(_DH_BYTES, "big")

    def shared(self, peer_public: bytes) -> bytes:
        """The shared value with the peer's public value.

        Raises:
            FrameError: not a valid public value (wrong size, 0, 1, p - 1 or beyond).
        """
        if len(peer_public) != _DH_BYTES:
            raise FrameError(f"a lease public value is {_DH_BYTES} bytes, got "
                             f"{len(peer_public)}")
        y = int.from_bytes(peer_public, "big")
        if not 1 < y < _P - 1:
            raise FrameError("a lease public value out of range")
        return pow(y, self._private, _P).to_bytes(_DH_BYTES, "big")


def operator_id(public: bytes) -> str:
    """An operator's id: 32 hex digits of SHA-256 of its public value (:class:`LeaseKey`).

    The id names the operator's liveliness token and is public (the robot's status lists
    it); a lease request must carry the public value the id was made from, so a session
    that copies another operator's id cannot ask for a lease in its name (it lacks the
    private exponent, so it could not use the lease either way, but the robot would tie the
    lease to the other's token and name the other on its console)."""
    return hashlib.sha256(b"mssr operator\x00" + public).digest()[:16].hex()


def lease_secret(key: LeaseKey, peer_public: bytes, lease: str) -> bytes:
    """The lease's 32-byte secret: SHA-256 of the lease id and the shared value."""
    return hashlib.sha256(b"mssr lease\x00" + lease.encode("ascii") + b"\x00"
                          + key.shared(peer_public)).digest()


def _json(data: bytes, what: str) -> dict[str, object]:
    if len(data) > _MAX_LEASE_MESSAGE:
        raise FrameError(f"{what} of {len(data)} bytes (at most {_MAX_LEASE_MESSAGE})")
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, ValueError):
        raise FrameError(f"{what} is not JSON: {data[:32]!r}") from None
    if not isinstance(obj, dict):
        raise FrameError(f"{what} is not a JSON object")
    return obj


def _public(obj: dict[str, object], what: str) -> bytes:
    raw = obj.get("dh")
    if not isinstance(raw, str):
        raise FrameError(f"{what} has no dh")
    try:
        return bytes.fromhex(raw)
    except ValueError:
        raise FrameError(f"{what}'s dh is not hex") from None


def encode_lease_request(operator: str, key: LeaseKey, *, take_over: bool = False) -> bytes:
    """The payload of a lease query: the operator's session id, whether it asks to take
    control from another operator, its public value."""
    return json.dumps({"op": operator, "take": bool(take_over),
                       "dh": key.public.hex()}).encode()


def decode_lease_request(data: bytes) -> tuple[str, bool, bytes]:
    """``(operator, take_over, public value)`` of a lease query's payload.

    Raises:
        FrameError: not a lease request.
    """
    obj = _json(data, "a lease request")
    op, take = obj.get("op"), obj.get("take", False)
    if not isinstance(op, str) or not op.isalnum() or len(op) > 64:
        raise FrameError(f"a lease request's op {op!r} is not a session id")
    if not isinstance(take, bool):
        raise FrameError(f"a lease request's take {take!r} is not a boolean")
    return op, take, _public(obj, "a lease request")


def encode_lease_grant(lease: str, key: LeaseKey) -> bytes:
    """The payload of a lease reply: the lease id and the robot's public value."""
    return json.dumps({"lease": lease, "dh": key.public.hex()}).encode()


def decode_lease_grant(data: bytes) -> tuple[str, bytes]:
    """``(lease id, the robot's public value)`` of a lease reply.

    Raises:
        FrameError: not a lease grant.
    """
    obj = _json(data, "a lease grant")
    lease = obj.get("lease")
    if not isinstance(lease, str) or not lease.isalnum() or len(lease) > 64:
        raise FrameError(f"a lease grant's lease {lease!r} is not a lease id")
    return lease, _public(obj, "a lease grant")
