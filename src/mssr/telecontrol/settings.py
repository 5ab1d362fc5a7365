"""Telecontrol settings: a standard Zenoh config file, and our few settings inside it.

The robot and the operator each open their Zenoh session from an ordinary Zenoh JSON5 config
(endpoints, mode, TLS, ``transport/auth/usrpwd``, ``access_control``: the ecosystem's way,
documented by Zenoh). Zenoh refuses unknown top-level keys, so our settings live in the one
free-form section it has, ``metadata``, under ``mssr`` (read by :func:`load_settings`)::

    metadata: { mssr: { robot: "mssr1", command_timeout: 0.5, take_over: false } }

Keys (all optional):

* ``robot``: the robot's name (default ``"mssr"``); the key prefix is ``mssr/<robot>``;
* ``prefix``: another key prefix;
* ``command_timeout``: s without a valid command before the robot stops (default 0.5);
* ``take_over``: an operator may take control from another by asking explicitly (default
  false: a second operator is refused while one holds control);
* ``anonymous_commands``: obey a plain ``geometry_msgs/Twist`` that names no operator
  session (what a ROS 2 teleop node behind zenoh-bridge-ros2dds sends); default: true
  unless the config enables ``access_control`` (then only identified operators drive);
* ``image_rate_hz``: most camera images per second put on the network (default 1.0);
* ``diagnostics_period``: s between two ``diagnostics`` messages (default 1.0);
* ``ros2``: ``{domain_id, namespace, distro, node, commands}``: the robot is also a ROS 2
  node in rmw_zenoh's wire format (:mod:`mssr.telecontrol.ros2`, ``docs/ros2.md``).

Key names follow zenoh-bridge-ros2dds: ROS 2 topic ``/scan`` is key ``<prefix>/scan``,
``/odometry/filtered`` is ``<prefix>/odometry/filtered`` (:func:`topic_key`).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

from mssr._validate import check_bool, check_nonnegative, check_positive, check_str
from mssr.errors import ConfigurationError
from mssr.telecontrol.ros2 import Ros2Settings, load_ros2_settings

if TYPE_CHECKING:
    import zenoh

__all__ = [
    "DEFAULT_ROBOT",
    "TelecontrolSettings",
    "config_value",
    "load_settings",
    "load_zenoh_config",
    "short_error",
    "topic_key",
]

#: the robot's name when the config names none
DEFAULT_ROBOT: Final = "mssr"
_KEYS: Final = frozenset({"robot", "prefix", "command_timeout", "take_over",
                          "anonymous_commands", "image_rate_hz", "diagnostics_period",
                          "ros2"})
_BAD_KEY_CHARS: Final = frozenset("*$?#/ ")


@dataclass(frozen=True, slots=True)
class TelecontrolSettings:
    """Our settings (see the module docstring; times in s, rates in Hz)."""

    robot: str = DEFAULT_ROBOT
    prefix: str = f"mssr/{DEFAULT_ROBOT}"
    command_timeout: float = 0.5
    take_over: bool = False
    anonymous_commands: bool = True
    image_rate_hz: float = 1.0
    diagnostics_period: float = 1.0
    #: the config enables Zenoh's access control
    access_control: bool = False
    #: the robot is also an rmw_zenoh ROS 2 node (None: not)
    ros2: Ros2Settings | None = None

    def key(self, topic: str) -> str:
        """The Zenoh key of ROS 2 topic ``topic`` under this robot's prefix."""
        return topic_key(self.prefix, topic)


def check_robot_name(name: object, what: str = "robot") -> str:
    """A robot name usable as one key chunk (no ``/``, ``*``, ``$``, ``?``, ``#``, space)."""
    s = check_str(name, what)
    bad = sorted(set(s) & _BAD_KEY_CHARS)
    if bad:
        raise ConfigurationError(f"{what} {s!r} must be one key chunk: no {' '.join(bad)!r}")
    return s


def _check_prefix(prefix: object) -> str:
    s = check_str(prefix, "prefix")
    if s.startswith("/") or s.endswith("/") or "//" in s or set(s) & (_BAD_KEY_CHARS - {"/"}):
        raise ConfigurationError(f"prefix {s!r} is not a plain Zenoh key (no wildcards, no "
                                 "leading, trailing or double '/')")
    return s


def topic_key(prefix: str, topic: str) -> str:
    """``<prefix>/<topic without its leading />`` (zenoh-bridge-ros2dds' mapping).

    >>> topic_key("mssr/r1", "/odometry/filtered")
    'mssr/r1/odometry/filtered'
    """
    t = topic.strip("/")
    if not t:
        raise ConfigurationError(f"topic {topic!r} has no name")
    return f"{prefix}/{t}"


def load_zenoh_config(source: str | os.PathLike[str] | zenoh.Config) -> zenoh.Config:
    """A Zenoh config from a JSON5 file (or a config as it is).

    Raises:
        ConfigurationError: the file does not exist or Zenoh refuses it (its message).
    """
    import zenoh

    if isinstance(source, zenoh.Config):
        return source
    name = os.fspath(source)
    if not os.path.isfile(name):
        what = "is a directory, not a file" if os.path.isdir(name) else "no such file"
        raise ConfigurationError(f"Zenoh config {name!r}: {what}")
    try:
        return zenoh.Config.from_file(name)
    except zenoh.ZError as exc:
        raise ConfigurationError(f"Zenoh config {name!r}: {short_error(exc)}") from None


_RUST_WHERE: Final = re.compile(r"\s+at \S+\.rs:\d+\.?")
_EXPECTED: Final = re.compile(r",?\s*expected (one of )?`.*$")
_SINGLE: Final = re.compile(r"Single\(([^()]*)\)")
_SHORT: Final = 200


def short_error(exc: BaseException | str) -> str:
    """One short line of a Zenoh error: its first line without the Rust source location
    (`` at /root/.cargo/.../orchestrator.rs:447.``) and without serde's list of every
    field it expected, at most 200 characters."""
    text = str(exc).strip()
    text = text.splitlines()[0].strip() if text else type(exc).__name__
    text = _RUST_WHERE.sub("", text)
    text = _SINGLE.sub(r"\1", text)  # "[Single(tcp/host:7447)]" -> "[tcp/host:7447]"
    text = _EXPECTED.sub("", text).rstrip(" !.,")
    if len(text) > _SHORT:
        text = text[:_SHORT - 3].rstrip() + "..."
    return text or type(exc).__name__


def config_value(config: zenoh.Config, key: str) -> Any:
    """The JSON value at ``key`` (``"listen/endpoints"``) of a Zenoh config, or None."""
    return _get(config, key)


def _get(config: zenoh.Config, key: str) -> Any:
    try:
        raw = config.get_json(key)
    except Exception:  # zenoh raises on a key that is not set in some versions
        return None
    if isinstance(raw, str):
        return json.loads(raw)
    return raw


def load_settings(config: zenoh.Config, *, robot: str | None = None) -> TelecontrolSettings:
    """Our settings from ``metadata/mssr`` of ``config``; ``robot`` overrides the name
    (and the default prefix).

    Raises:
        ConfigurationError: an unknown key or a bad value, naming it.
    """
    meta = _get(config, "metadata")
    table: dict[str, Any] = {}
    if isinstance(meta, dict) and meta.get("mssr") is not None:
        if not isinstance(meta["mssr"], dict):
            raise ConfigurationError(f"metadata.mssr must be an object, got {meta['mssr']!r}")
        table = dict(meta["mssr"])
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise ConfigurationError(f"metadata.mssr: unknown key {unknown[0]!r} (known: "
                                 f"{', '.join(sorted(_KEYS))})")
    name = check_robot_name(robot if robot is not None else table.get("robot", DEFAULT_ROBOT),
                            "robot" if robot is not None else "metadata.mssr.robot")
    if robot is not None or "prefix" not in table:
        prefix = f"mssr/{name}"
    else:
        prefix = _check_prefix(table["prefix"])
    acl = _get(config, "access_control")
    acl_on = isinstance(acl, dict) and bool(acl.get("enabled", False))
    anon = table.get("anonymous_commands")
    return TelecontrolSettings(
        robot=name,
        prefix=prefix,
        command_timeout=check_positive(table.get("command_timeout", 0.5),
                                       "metadata.mssr.command_timeout (s)"),
        take_over=check_bool(table.get("take_over", False), "metadata.mssr.take_over"),
        anonymous_commands=(not acl_on) if anon is None
        else check_bool(anon, "metadata.mssr.anonymous_commands"),
        image_rate_hz=check_nonnegative(table.get("image_rate_hz", 1.0),
                                        "metadata.mssr.image_rate_hz (Hz)"),
        diagnostics_period=check_positive(table.get("diagnostics_period", 1.0),
                                          "metadata.mssr.diagnostics_period (s)"),
        access_control=acl_on,
        ros2=load_ros2_settings(table.get("ros2"), name),
    )
