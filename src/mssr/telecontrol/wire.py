"""What goes over the wire besides the recorded topics: the commands and their attachment.

A command is a plain ``geometry_msgs/Twist`` in CDR (what ``ros2 topic pub`` or a teleop
node behind zenoh-bridge-ros2dds sends; :func:`mssr.record.convert.twist` encodes it).
:func:`decode_twist` reads it strictly: the encapsulation header (CDR little- or big-endian)
and exactly six float64, all finite; anything else is a :class:`~mssr.errors.FrameError`.
A differential drive uses ``linear.x`` (m/s) and ``angular.z`` (rad/s); the other four
components are ignored, as ROS 2's diff-drive controllers do.

The mssr operator client adds a Zenoh attachment to each command (:func:`encode_attachment`),
ASCII ``key=value`` pairs separated by ``;``: ``op=<its session id>`` (the operator whose
liveliness token ``<prefix>/operators/<id>`` the robot watches), ``t=<monotonic ns>`` when it
was sent (for the latency benchmark; CLOCK_MONOTONIC is one clock for every process of a
machine), ``take=1`` to ask for control held by another operator, ``release=1`` to give
control back. The attachment is a claim, not a credential: the robot believes an ``op`` only
while that operator's liveliness token is alive (which the access control lets only the
operator role declare).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Final

from mssr.errors import FrameError

__all__ = ["CommandMeta", "decode_attachment", "decode_twist", "encode_attachment"]

_LE: Final = struct.Struct("<6d")
_BE: Final = struct.Struct(">6d")
_TWIST_SIZE: Final = 4 + 48
_MAX_ATTACHMENT: Final = 256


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


@dataclass(frozen=True, slots=True)
class CommandMeta:
    """A command's attachment: the operator's session id (``""``: none), its send time
    (monotonic ns, or None), and whether it asks for, or gives back, control."""

    operator: str = ""
    sent_ns: int | None = None
    take_over: bool = False
    release: bool = False


def encode_attachment(meta: CommandMeta) -> bytes:
    """The attachment bytes of ``meta`` (see the module docstring)."""
    parts = [f"op={meta.operator}"]
    if meta.sent_ns is not None:
        parts.append(f"t={int(meta.sent_ns)}")
    if meta.take_over:
        parts.append("take=1")
    if meta.release:
        parts.append("release=1")
    return ";".join(parts).encode("ascii")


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
    op, sent, take, release = "", None, False, False
    for item in text.split(";"):
        key, sep, value = item.partition("=")
        if not sep:
            raise FrameError(f"attachment item {item!r} is not key=value")
        if key == "op":
            if not value.isalnum():
                raise FrameError(f"attachment op={value!r} is not a session id")
            op = value
        elif key == "t":
            if not value.isdigit():
                raise FrameError(f"attachment t={value!r} is not a time in ns")
            sent = int(value)
        elif key in ("take", "release") and value in ("0", "1"):
            if key == "take":
                take = value == "1"
            else:
                release = value == "1"
        else:
            raise FrameError(f"attachment item {item!r} is unknown")
    return CommandMeta(op, sent, take, release)
