"""The live view's wire format: what a Foxglove WebSocket client receives.

The live view is served by foxglove-sdk (:class:`mssr.record.Recorder` with ``live=``):
the Foxglove WebSocket protocol, subprotocol :data:`SUBPROTOCOL` (foxglove-sdk 0.30 refuses
the older servers' ``foxglove.websocket.v1`` with HTTP 400). A client receives the JSON
``serverInfo`` and ``advertise`` messages (each channel: ``id``, ``topic``, ``encoding``
``"cdr"``, ``schemaName`` the ROS 2 type, ``schemaEncoding`` ``"ros2msg"``, ``schema`` the
definition), sends :func:`subscribe_request`, and gets each message as a binary frame that
:func:`decode_message_data` splits: the CDR bytes are those of the recording.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from typing import Final

from mssr.errors import FrameError

__all__ = ["MESSAGE_DATA", "SUBPROTOCOL", "decode_message_data", "subscribe_request"]

#: the WebSocket subprotocol foxglove-sdk 0.30 serves
SUBPROTOCOL: Final = "foxglove.sdk.v1"
#: opcode of a server's binary message-data frame
MESSAGE_DATA: Final = 0x01
_HEAD = struct.Struct("<BIQ")


def subscribe_request(subscriptions: Mapping[int, int]) -> str:
    """The JSON ``subscribe`` request for {subscription id: channel id}."""
    return json.dumps({"op": "subscribe", "subscriptions": [
        {"id": int(sid), "channelId": int(cid)} for sid, cid in subscriptions.items()]})


def decode_message_data(frame: bytes) -> tuple[int, int, bytes]:
    """A binary message-data frame -> (subscription id, log time ns, CDR payload).

    Raises:
        FrameError: the frame is shorter than its 13-byte head or not message data.
    """
    if len(frame) < _HEAD.size:
        raise FrameError(f"message-data frame of {len(frame)} bytes, need at least "
                         f"{_HEAD.size}")
    op, sid, t = _HEAD.unpack_from(frame)
    if op != MESSAGE_DATA:
        raise FrameError(f"binary frame opcode 0x{op:02x} is not message data (0x01)")
    return sid, t, bytes(frame[_HEAD.size:])
