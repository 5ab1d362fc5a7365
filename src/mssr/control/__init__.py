"""Control: the paths a robot follows, the follower that steers it, velocity commands, the
sonar guard and what a measurement source hands out. Nothing here imports :mod:`mssr.sim`:
a real robot's script uses these with drivers on real ports.

- :class:`Path` (:mod:`mssr.control.path`): polylines of waypoints, the paper's rounded
  rectangle, CSV curves.
- :class:`PathFollower`, :func:`min_turn_radius`, :data:`PAPER_CRUISE_SPEED`,
  :data:`PAPER_INNER_SPEED` (:mod:`mssr.control.follower`): pure pursuit at the paper's
  wheel speeds.
- :class:`Reading`, :class:`MeasurementSource` (:mod:`mssr.control.source`): a step's
  readings and the protocol of a source of them.
- :class:`VelocityCommand`, :class:`CommandSource`, :class:`LatestCommand`,
  :class:`ScriptedCommands`, :func:`clamp_wheel_speeds` (:mod:`mssr.control.commands`):
  velocity command sources (on the loop's clock) and the limits.
- :class:`SonarGuard` (:mod:`mssr.control.guard`): the sonar obstacle guard.
- :class:`CollisionMonitor`, :class:`MonitorParams`, :class:`MonitorState`
  (:mod:`mssr.control.monitor`): stop / slowdown / approach against obstacle points.
"""

from __future__ import annotations

from mssr.control.commands import (
    CommandSource,
    LatestCommand,
    ScriptedCommands,
    VelocityCommand,
    clamp_wheel_speeds,
    command_wheel_speeds,
)
from mssr.control.follower import (
    PAPER_CRUISE_SPEED,
    PAPER_INNER_SPEED,
    PathFollower,
    min_turn_radius,
)
from mssr.control.guard import SonarGuard
from mssr.control.monitor import CollisionMonitor, MonitorParams, MonitorState
from mssr.control.path import Path
from mssr.control.source import MeasurementSource, Reading

__all__ = [
    "PAPER_CRUISE_SPEED",
    "PAPER_INNER_SPEED",
    "CollisionMonitor",
    "CommandSource",
    "LatestCommand",
    "MeasurementSource",
    "MonitorParams",
    "MonitorState",
    "Path",
    "PathFollower",
    "Reading",
    "ScriptedCommands",
    "SonarGuard",
    "VelocityCommand",
    "clamp_wheel_speeds",
    "command_wheel_speeds",
    "min_turn_radius",
]
