"""Internet telecontrol over Eclipse Zenoh: drive and watch the robot from another machine.

* :mod:`mssr.telecontrol.settings`: the Zenoh config file and our settings in its
  ``metadata/mssr``; ROS 2 topic -> Zenoh key (zenoh-bridge-ros2dds' mapping);
* :mod:`mssr.telecontrol.wire`: the command payload (``geometry_msgs/Twist`` CDR) and the
  operator client's attachment;
* :mod:`mssr.telecontrol.robot`: :class:`RobotLink` (``mssr run --zenoh``): the runtime's
  topics, the command subscriber, the watchdog and arbiter :class:`RemoteCommands`, the
  liveliness token and the ``status``/``config`` queryables;
* :mod:`mssr.telecontrol.ros2`: the robot as a ROS 2 node in rmw_zenoh's wire format
  (``metadata.mssr.ros2``, ``docs/ros2.md``);
* :mod:`mssr.telecontrol.operator`: :class:`Operator`, the library API for remote
  controllers (``mssr teleop``), and :func:`list_robots`.

See ``docs/telecontrol.md``. Names load on first use: importing the package loads neither
zenoh nor rosbags.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mssr._lazy import lazy_attributes

if TYPE_CHECKING:
    from mssr.telecontrol.operator import ControlLostError, Operator, list_robots
    from mssr.telecontrol.robot import CommandStats, RemoteCommands, RobotLink
    from mssr.telecontrol.settings import TelecontrolSettings, load_settings, topic_key

_HOMES = {
    "ControlLostError": "operator",
    "Operator": "operator",
    "list_robots": "operator",
    "CommandStats": "robot",
    "RemoteCommands": "robot",
    "RobotLink": "robot",
    "TelecontrolSettings": "settings",
    "load_settings": "settings",
    "topic_key": "settings",
}

__all__ = [
    "CommandStats",
    "ControlLostError",
    "Operator",
    "RemoteCommands",
    "RobotLink",
    "TelecontrolSettings",
    "list_robots",
    "load_settings",
    "topic_key",
]


__getattr__, __dir__ = lazy_attributes(__name__, _HOMES)
