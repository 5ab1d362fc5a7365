"""Record, replay and watch live: ROS 2 messages in MCAP files and on a Foxglove live view.

* :mod:`mssr.record.types`: rosbags' typestore (ROS 2 Humble) with the one documented
  type of our own, the topics and frames (REP-105);
* :mod:`mssr.record.convert`: mssr messages as ROS 2 messages, serialized as CDR;
* :mod:`mssr.record.writer`: :class:`Recorder`, one ``log`` to an MCAP file laid out like a
  rosbag2 MCAP and to the Foxglove WebSocket live view (foxglove-sdk), chunked with a flush
  policy so a cut file reads up to its last chunk;
* :mod:`mssr.record.reader`: :class:`RecordingFile` (``mssr record info``, a cut file);
* :mod:`mssr.record.replay`: :func:`replay_recording` (``mssr replay FILE.mcap``);
* :mod:`mssr.record.robot`: the runtime's publisher (``mssr run --record/--live``);
* :mod:`mssr.record.poses`: pose histories as a recording (``examples/mrclam.py``);
* :mod:`mssr.record.live`: the live view's wire format (for clients and tests).

See ``docs/recording.md``. Names load on first use: importing the package loads neither
rosbags nor foxglove.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mssr._lazy import lazy_attributes

if TYPE_CHECKING:
    from mssr.record.poses import write_poses
    from mssr.record.reader import RecordingFile, RecordingInfo, TopicInfo
    from mssr.record.replay import FusionSettings, ReplayResult, replay_recording
    from mssr.record.robot import RuntimePublisher, open_runtime_recorder
    from mssr.record.writer import DEFAULT_LIVE, Recorder, parse_live_address

_HOMES = {
    "write_poses": "poses",
    "RecordingFile": "reader",
    "RecordingInfo": "reader",
    "TopicInfo": "reader",
    "FusionSettings": "replay",
    "ReplayResult": "replay",
    "replay_recording": "replay",
    "RuntimePublisher": "robot",
    "open_runtime_recorder": "robot",
    "DEFAULT_LIVE": "writer",
    "Recorder": "writer",
    "parse_live_address": "writer",
}

__all__ = [
    "DEFAULT_LIVE",
    "FusionSettings",
    "Recorder",
    "RecordingFile",
    "RecordingInfo",
    "ReplayResult",
    "RuntimePublisher",
    "TopicInfo",
    "open_runtime_recorder",
    "parse_live_address",
    "replay_recording",
    "write_poses",
]


__getattr__, __dir__ = lazy_attributes(__name__, _HOMES)
