"""The robot runtime's configuration: one TOML file (stdlib :mod:`tomllib`).

Layout (see :func:`paper_config_text` for the paper's MSSR with every key commented)::

    [loop]      rate_hz, status_period
    [robot]     wheel_diameter, wheelbase, ticks_per_rev, gear_ratio, initial_pose, footprint
    [noise]     delta, compass_std, adaptive_r33, r33_window, gps_variance
    [limits]    max_wheel_speed, max_speed, max_turn_rate,
                watchdog
    [sim]       seed, room, gps_noise_std, compass_noise_std, world, obstacles
                (used by ``port = "sim"``)
    [navigation]  map, resolution, size, inflation, goal and recovery parameters
    [monitor]   the collision monitor: stop and slowdown zones, approach time (s)
    [devices.NAME]  kind = "mssr_board" | "gps" | "lms2xx" | "lms_pitching" | "omni" |
                    "cmps03", port = ..., and the kind's keys

Every device table has a ``kind`` and a ``port``: a device path (``/dev/ttyUSB0``), any
pyserial URL (``socket://host:4001``, ``rfc2217://...``) or ``"sim"`` (the runtime starts a
simulator on a virtual serial pair, driven by one simulated robot). A device that is not
listed is absent: the runtime runs with what is there. Sensors carry a mounting pose
``mount = {x, y, z, yaw}`` relative to ``base_link`` (m, rad; REP-103: x forward, y left,
yaw counter-clockwise).

Every value is checked when the file is read. A bad one raises
:class:`~mssr.errors.ConfigurationError` with one line naming the table, the key and the
value (``devices.gps.baud = 'fast': must be an int >= 1``), before any device is opened.

Units: metres, seconds, radians, m/s, rad/s, Hz; angles of the LMS variant in degrees (the
scanner's own unit), GPS datum in degrees (latitude/longitude).
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Final, Generic, TypedDict, TypeVar, overload

from mssr._validate import check_bool, check_finite, check_int, check_str
from mssr.errors import ConfigurationError, MssrError

__all__ = [
    "DEVICE_KINDS",
    "SIM_PORT",
    "BoardDevice",
    "CompassDevice",
    "DeviceConfig",
    "GeometryConfig",
    "GpsDevice",
    "LandmarkSpec",
    "LimitsConfig",
    "LmsDevice",
    "LoopConfig",
    "MonitorConfig",
    "Mount",
    "NavigationConfig",
    "NoiseConfig",
    "OmniDevice",
    "PitchingLmsDevice",
    "RobotConfig",
    "SimConfig",
    "check_ports_exist",
    "config_text",
    "load_config",
    "paper_config",
    "paper_config_text",
    "parse_config",
]

#: the ``port`` value that asks the runtime for a simulated device
SIM_PORT: Final = "sim"


# -- field machinery -----------------------------------------------------------------------
# Each dataclass field carries metadata: "doc" (a comment for --print-config, with units)
# and "check" (value, where) -> canonical value; "where" is the dotted key for messages.

Check = Callable[[Any, str], Any]


def _bad(where: str, value: Any, reason: str) -> ConfigurationError:
    return ConfigurationError(f"{where} = {value!r}: {reason}")


def _wrap(fn: Callable[[Any, str], Any]) -> Check:
    """Run a mssr._validate check; re-word its message as ``key = value: reason``."""

    def check(value: Any, where: str) -> Any:
        try:
            return fn(value, where)
        except MssrError as exc:
            text = str(exc)
            prefix = f"{where} "
            reason = text[len(prefix):] if text.startswith(prefix) else text
            reason = reason.split(", got ")[0]
            raise _bad(where, value, reason) from None

    return check


def _float(*, lo: float | None = None, hi: float | None = None, positive: bool = False) -> Check:
    def fn(v: Any, w: str) -> float:
        x = check_finite(v, w, min=lo, max=hi)
        if positive and not x > 0:
            raise ConfigurationError(f"{w} must be a finite number > 0")
        return x

    return _wrap(fn)


def _int(*, lo: int | None = None, hi: int | None = None) -> Check:
    return _wrap(lambda v, w: check_int(v, w, min=lo, max=hi))


def _bool() -> Check:
    return _wrap(check_bool)


def _str() -> Check:
    return _wrap(check_str)


def _floats(n: int) -> Check:
    def check(value: Any, where: str) -> tuple[float, ...]:
        if not isinstance(value, list | tuple) or len(value) != n:
            raise _bad(where, value, f"must be a list of {n} numbers")
        return tuple(_float()(v, f"{where}[{i}]") for i, v in enumerate(value))

    return check


#: The MSSR's body: 0.7 m x 0.7 m around base_link (the sonars sit on its edges), m.
MSSR_FOOTPRINT: Final = ((0.35, 0.35), (-0.35, 0.35), (-0.35, -0.35), (0.35, -0.35))


def _footprint(value: Any, where: str) -> tuple[tuple[float, float], ...]:
    form = "must be a polygon: a list of >= 3 [x, y] points in base_link, m"
    if not isinstance(value, list | tuple) or len(value) < 3:
        raise _bad(where, value, form)
    pts: list[tuple[float, float]] = []
    for i, p in enumerate(value):
        if not isinstance(p, list | tuple) or len(p) != 2:
            raise _bad(f"{where}[{i}]", p, "must be [x, y] (m)")
        x, y = _float(lo=-_MOUNT_REACH, hi=_MOUNT_REACH)(p[0], f"{where}[{i}][0]"), \
            _float(lo=-_MOUNT_REACH, hi=_MOUNT_REACH)(p[1], f"{where}[{i}][1]")
        pts.append((x, y))
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts]
    n = len(pts)
    area = 0.5 * sum(xs[i] * ys[(i + 1) % n] - xs[(i + 1) % n] * ys[i] for i in range(n))
    if not abs(area) > 1e-6:
        raise _bad(where, value, "encloses no area (" + form.removeprefix("must be ") + ")")
    for i in range(n):  # a simple polygon: no two non-adjacent edges cross
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _edges_cross(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                raise _bad(where, value, f"edges {i} and {j} cross (not a simple polygon)")
    return tuple(pts)


def _edges_cross(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float],
                 d: tuple[float, float]) -> bool:
    def side(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    return (side(a, b, c) * side(a, b, d) < 0) and (side(c, d, a) * side(c, d, b) < 0)


def _path(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise _bad(where, value, 'must be a file path (or "" for none)')
    return value


def _datum(value: Any, where: str) -> tuple[float, ...]:
    lat, lon, h = _floats(3)(value, where)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise _bad(where, value, "must be [lat deg in -90..90, lon deg in -180..180, h m]")
    return (lat, lon, h)


def _port(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _bad(where, value, 'must be a device path, a pyserial URL or "sim"')
    return value


def _opt(doc: str, default: Any, check: Check) -> Any:
    if hasattr(default, "__dataclass_fields__"):  # a table value: one instance per config
        return field(default_factory=lambda: default, metadata={"doc": doc, "check": check})
    return field(default=default, metadata={"doc": doc, "check": check})


# -- sections ------------------------------------------------------------------------------


#: How far from base_link a sensor may be mounted, m (a robot, not a building).
_MOUNT_REACH = 100.0


@dataclass(frozen=True)
class Mount:
    """A sensor's pose relative to ``base_link``: x, y, z in m, yaw in rad (REP-103)."""

    x: float = _opt("forward offset, m", 0.0, _float(lo=-_MOUNT_REACH, hi=_MOUNT_REACH))
    y: float = _opt("leftward offset, m", 0.0, _float(lo=-_MOUNT_REACH, hi=_MOUNT_REACH))
    z: float = _opt("height above base_link, m", 0.0, _float(lo=-_MOUNT_REACH, hi=_MOUNT_REACH))
    yaw: float = _opt("rotation about z, rad, counter-clockwise", 0.0,
                      _float(lo=-2 * math.pi, hi=2 * math.pi))


def _mount(value: Any, where: str) -> Mount:
    if not isinstance(value, Mapping):
        raise _bad(where, value, "must be a table {x, y, z, yaw} (m, rad)")
    mount: Mount = _build(Mount, value, where)
    return mount


@dataclass(frozen=True)
class LoopConfig:
    """The control loop."""

    rate_hz: float = _opt("cycles per second (the paper's dT = 100 ms)", 10.0,
                          _float(lo=0.1, hi=1000.0))
    status_period: float = _opt("seconds between status lines", 1.0, _float(positive=True))

    @property
    def period(self) -> float:
        """Seconds per cycle."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class GeometryConfig:
    """The robot's drive geometry."""

    wheel_diameter: float = _opt("drive wheel diameter, m", 0.10, _float(positive=True))
    wheelbase: float = _opt("distance between the wheels, m", 0.6, _float(positive=True))
    ticks_per_rev: int = _opt("encoder counts per encoder-shaft revolution", 500, _int(lo=1))
    gear_ratio: float = _opt("encoder-shaft revolutions per wheel revolution", 1.0,
                             _float(positive=True))
    initial_pose: tuple[float, float, float] = _opt(
        "start pose [x m, y m, yaw rad] in the world frame", (0.0, 0.0, 0.0), _floats(3))
    footprint: tuple[tuple[float, float], ...] = _opt(
        "the body's outline [[x, y], ...] in base_link, m (collision monitor, planner, "
        "the simulated bumper)", MSSR_FOOTPRINT, _footprint)


@dataclass(frozen=True)
class NoiseConfig:
    """The filter's noise model."""

    delta: float = _opt("input-noise factor of Q, eq. (12)", 0.01, _float(positive=True))
    compass_std: float = _opt("compass accuracy, rad (the floor of r33)",
                              round(math.radians(0.5), 6), _float(positive=True))
    adaptive_r33: bool = _opt("adapt the compass variance r33 as eq. (13)", True, _bool())
    r33_window: int = _opt("samples in the mean of eq. (13)", 10, _int(lo=1))
    gps_variance: float = _opt("variance of each GPS coordinate, m^2 (0: do not fuse GPS)",
                               0.0, _float(lo=0.0))


@dataclass(frozen=True)
class LimitsConfig:
    """Safety limits; every command is clamped to them."""

    max_wheel_speed: float = _opt("each wheel's ground speed, m/s", 0.5, _float(positive=True))
    max_speed: float = _opt("forward/backward speed of the robot, m/s", 0.3,
                            _float(positive=True))
    max_turn_rate: float = _opt("turn rate, rad/s", 1.0, _float(positive=True))
    watchdog: float = _opt("the motor boards' command watchdog, s", 0.5,
                           _float(lo=0.02, hi=60.0))


@dataclass(frozen=True)
class SimConfig:
    """The simulated robot behind ``port = "sim"`` devices."""

    seed: int = _opt("seed of every simulated random process", 0, _int(lo=0))
    room: tuple[float, float] = _opt("width and height of the simulated room, m", (8.0, 6.0),
                                     _floats(2))
    gps_noise_std: float = _opt("simulated GPS error per axis, 1 sigma, m", 1.5, _float(lo=0.0))
    compass_noise_std: float = _opt("simulated compass noise, rad", round(math.radians(0.5), 6),
                                    _float(lo=0.0))
    world: str = _opt(
        'a map_server map (YAML) to simulate instead of the room: its occupied cells are '
        'obstacles ("": the room; relative to this file)', "", _path)
    obstacles: int = _opt(
        "seeded random boxes and cylinders in the world, some below the laser's plane",
        0, _int(lo=0, hi=1000))


@dataclass(frozen=True)
class NavigationConfig:
    """Navigation to a goal: the occupancy grid, the planners and recovery."""

    map: str = _opt('a prior map_server map (YAML; "": none; relative to this file)', "",
                    _path)
    resolution: float = _opt("occupancy grid cell size, m", 0.05, _float(lo=0.005, hi=5.0))
    size: tuple[float, float] = _opt(
        "the grid's extent [x m, y m] around the start pose (without a prior map)",
        (20.0, 20.0), _floats(2))
    inflation: float = _opt("clearance the planner keeps beyond the footprint, m", 0.1,
                            _float(lo=0.0, hi=10.0))
    replan_period: float = _opt("longest time between two global plans, s", 1.0,
                                _float(lo=0.05, hi=60.0))
    goal_tolerance: float = _opt("reached within this distance of the goal, m", 0.15,
                                 _float(lo=0.01, hi=10.0))
    yaw_tolerance: float = _opt("and within this of a goal's yaw, rad", 0.2,
                                _float(lo=0.001, hi=math.pi))
    horizon: float = _opt("local planner: time each candidate command is simulated, s", 1.5,
                          _float(lo=0.1, hi=10.0))
    progress_timeout: float = _opt("no progress for this long starts a recovery, s", 5.0,
                                   _float(lo=0.5, hi=600.0))
    progress_distance: float = _opt("progress: this much closer to the goal, m", 0.1,
                                    _float(lo=0.001, hi=10.0))
    recoveries: int = _opt("recoveries (turn, back off, replan) before navigation fails", 3,
                           _int(lo=0, hi=100))
    timeout: float = _opt("navigation fails after this long without reaching the goal, s "
                          "(0: never)", 0.0, _float(lo=0.0))
    map_period: float = _opt("seconds between /map messages (<= 1: at least 1 Hz)", 1.0,
                             _float(lo=0.05, hi=1.0))
    sonar_range: float = _opt(
        "sonar echoes nearer than this enter the map, m (a far echo's cone is too wide to "
        "place it)", 1.2, _float(lo=0.0, hi=10.0))


@dataclass(frozen=True)
class MonitorConfig:
    """The collision monitor that filters every command (Nav2 collision_monitor's zones)."""

    stop_margin: float = _opt(
        "stop zone: the footprint grown by this, m (a command that brings the body closer "
        "to an obstacle in it is stopped)", 0.05, _float(lo=0.0, hi=5.0))
    slowdown_margin: float = _opt(
        "slowdown zone: the footprint grown by this, m (>= stop_margin)", 0.3,
        _float(lo=0.0, hi=10.0))
    slowdown_ratio: float = _opt("speed factor inside the slowdown zone", 0.5,
                                 _float(lo=0.0, hi=1.0))
    time_before_collision: float = _opt(
        "approach check: each command is simulated this far ahead and scaled so that the "
        "footprint touches nothing within it, s (0: off)", 1.5, _float(lo=0.0, hi=10.0))
    simulation_dt: float = _opt("step of that simulation, s", 0.1, _float(lo=0.001, hi=1.0))
    min_points: int = _opt("obstacle points needed in a zone before it acts", 1,
                           _int(lo=1, hi=10000))
    sonar: bool = _opt("sonar ranges enter the obstacles (cones)", True, _bool())
    laser: bool = _opt("laser points (2D scan and 3D sweep) enter the obstacles", True, _bool())
    max_height: float = _opt("3D points above this height are not obstacles, m", 1.5,
                             _float(positive=True, hi=100.0))
    min_height: float = _opt("3D points below this height are the floor, m", 0.05,
                             _float(lo=0.0, hi=100.0))


# -- devices -------------------------------------------------------------------------------


@dataclass(frozen=True)
class DeviceConfig:
    """What every device table has. ``name`` is the table's name under ``[devices]``."""

    name: str
    kind: str
    port: str

    @property
    def simulated(self) -> bool:
        """True for ``port = "sim"``."""
        return self.port == SIM_PORT


@dataclass(frozen=True)
class BoardDevice(DeviceConfig):
    """The MSSR board set (two motor controllers, the sensor board) on one RS-485 line."""

    baud: int = _opt("line rate, bit/s", 115200, _int(lo=1))
    timeout: float = _opt("reply timeout per MODBUS transaction, s", 0.1,
                          _float(positive=True, hi=60.0))
    retries: int = _opt("repeats of a failed transaction", 1, _int(lo=0, hi=10))
    right_id: int = _opt("MODBUS id of the right motor controller", 1, _int(lo=1, hi=247))
    left_id: int = _opt("MODBUS id of the left motor controller", 2, _int(lo=1, hi=247))
    sensor_id: int = _opt("MODBUS id of the sensor board", 3, _int(lo=1, hi=247))
    frame_id: str = _opt("frame of the odometry", "base_link", _str())
    declination: float = _opt("magnetic declination at the site, rad, east positive", 0.0,
                              _float(lo=-math.pi, hi=math.pi))

    @property
    def line(self) -> _BoardLine:
        """The line's rate and the three device ids, as the keywords that the driver
        (:class:`~mssr.drivers.board.MssrBoard`) and the simulator
        (:class:`~mssr.sim.board.SimulatedBoard`) both take."""
        return _BoardLine(baudrate=self.baud, right_id=self.right_id, left_id=self.left_id,
                          sensor_id=self.sensor_id)


class _BoardLine(TypedDict):
    """A board set's RS-485 line as constructor keywords (:attr:`BoardDevice.line`)."""

    baudrate: int
    right_id: int
    left_id: int
    sensor_id: int


@dataclass(frozen=True)
class GpsDevice(DeviceConfig):
    """An NMEA GPS receiver (the paper's HOLUX UB-93)."""

    baud: int = _opt("line rate, bit/s", 4800, _int(lo=1))
    frame_id: str = _opt("frame of the fixes", "gps", _str())
    mount: Mount = _opt("antenna position on the robot", Mount(z=0.5), _mount)  # noqa: RUF009
    datum: tuple[float, float, float] = _opt(
        "[lat deg, lon deg, h m] of the world frame's origin ([0, 0, 0]: the first fix)",
        (0.0, 0.0, 0.0), _datum)
    uere: float = _opt("user equivalent range error, m (1 sigma)", 5.0, _float(positive=True))
    stale_after: float = _opt("no fix for this long: stale, s", 3.0, _float(positive=True))
    fail_after: float = _opt("no data for this long: failed (closed, reopened), s", 5.0,
                             _float(positive=True))


@dataclass(frozen=True)
class LmsDevice(DeviceConfig):
    """A SICK LMS 2xx laser scanner (the paper's LMS 221)."""

    baud: int = _opt("session line rate, bit/s (9600, 19200, 38400, 500000)", 38400,
                     _int(lo=1))
    frame_id: str = _opt("frame of the scans", "laser", _str())
    mount: Mount = _opt(  # noqa: RUF009
        "scanner position on the robot", Mount(x=0.2, z=0.4), _mount)
    angle_deg: int = _opt("scan angle, deg (100 or 180)", 180, _int(lo=100, hi=180))
    resolution_deg: float = _opt("angular resolution, deg (0.25, 0.5, 1)", 1.0,
                                 _float(positive=True))
    stream: bool = _opt("continuous output (else one scan on request per period)", False,
                        _bool())
    rate_hz: float = _opt("scans per second requested when not streaming", 5.0,
                          _float(lo=0.1, hi=75.0))
    stale_after: float = _opt("no scan for this long: stale, s", 1.0, _float(positive=True))
    fail_after: float = _opt("no data for this long: failed (closed, reopened), s", 2.0,
                             _float(positive=True))


def _offset(value: Any, where: str) -> tuple[float, ...]:
    xyz: tuple[float, ...] = _floats(3)(value, where)
    if any(abs(v) > 10.0 for v in xyz):
        raise _bad(where, value, "must be [dx, dy, dz] of at most 10 m each")
    return xyz


@dataclass(frozen=True)
class PitchingLmsDevice(LmsDevice):
    """The paper's 3D laser scanner: a SICK LMS 2xx on a pitching mount (180 deg across,
    ``sweep_deg`` up and down). Its scans are pitched planes: they are not used as level
    scans; each whole sweep becomes a point cloud in ``base_link`` (``/points``).

    The pitch follows a known triangular profile from ``center_deg - sweep_deg / 2`` to
    ``center_deg + sweep_deg / 2`` and back every ``period`` s (positive: nose down),
    starting at its bottom when the runtime first opens the scanner (on the robot: the
    drive, e.g. the MSSR board's servo output, runs the profile from then on; with ``port =
    "sim"`` the simulated mount runs it on the simulated clock and the pitch of each scan is
    the mount's when it was sent). ``mount`` is where the pitch axis sits on the robot.
    """

    baud: int = _opt("session line rate, bit/s (9600, 19200, 38400, 500000)", 500000,
                     _int(lo=1))
    frame_id: str = _opt("frame of the scanner (its pitch axis)", "laser_3d", _str())
    stream: bool = _opt("continuous output (else scans on request at rate_hz)", True,
                        _bool())
    stale_after: float = _opt("no whole sweep for this long: stale, s", 6.0,
                              _float(positive=True))
    fail_after: float = _opt("no whole sweep for this long: failed (closed, reopened), s",
                             10.0, _float(positive=True))
    sweep_deg: float = _opt("vertical span of a sweep, deg (the paper: 25)", 25.0,
                            _float(lo=0.5, hi=90.0))
    center_deg: float = _opt("pitch in the middle of the sweep, deg (positive: nose down)",
                             0.0, _float(lo=-45.0, hi=45.0))
    period: float = _opt("seconds for a full up-and-down cycle (two sweeps)", 4.0,
                         _float(lo=0.1, hi=600.0))
    mirror_offset: tuple[float, float, float] = _opt(
        "[dx, dy, dz] of the mirror centre from the pitch axis in the pitching frame, m "
        "(the simulated mount: 0)", (0.0, 0.0, 0.0), _offset)


@dataclass(frozen=True)
class LandmarkSpec:
    """A known landmark the omnidirectional camera sees: a coloured pole.

    Attributes:
        label: its name (unique).
        x, y: its position in the world frame, m.
        color: its colour as (B, G, R) bytes (the detector looks for that hue).
    """

    label: str
    x: float
    y: float
    color: tuple[int, int, int]


def _landmarks(value: Any, where: str) -> tuple[LandmarkSpec, ...]:
    if not isinstance(value, list):
        raise _bad(where, value, "must be a list of tables {label, x, y, color = [B, G, R]}")
    out: list[LandmarkSpec] = []
    for i, t in enumerate(value):
        w = f"{where}[{i}]"
        if not isinstance(t, Mapping):
            raise _bad(w, t, "must be a table {label, x, y, color = [B, G, R]}")
        unknown = set(t) - {"label", "x", "y", "color"}
        if unknown:
            k = sorted(unknown)[0]
            raise _bad(f"{w}.{k}", t[k], "unknown key (known: color, label, x, y)")
        for k in ("label", "x", "y", "color"):
            if k not in t:
                raise ConfigurationError(f"{w}: missing key {k!r}")
        color = t["color"]
        if not isinstance(color, list) or len(color) != 3:
            raise _bad(f"{w}.color", color, "must be [B, G, R], three ints 0..255")
        out.append(LandmarkSpec(
            _str()(t["label"], f"{w}.label"), _float()(t["x"], f"{w}.x"),
            _float()(t["y"], f"{w}.y"),
            tuple(_int(lo=0, hi=255)(c, f"{w}.color[{j}]") for j, c in enumerate(color)),
        ))
    labels = [lm.label for lm in out]
    if len(set(labels)) != len(labels):
        raise _bad(where, labels, "labels must be unique")
    return tuple(out)


@dataclass(frozen=True)
class OmniDevice(DeviceConfig):
    """An omnidirectional camera (the paper's Hyper-Omni Vision SOIOS 55): landmark bearings.

    ``port``: a video device path (``/dev/video0``), a device index (``"0"``), a file, a
    URL, or ``"sim"``. Bearings are taken as seen from the robot's centre (the camera's
    ``mount`` x, y are not used for them; its ``yaw`` is the image's mounting yaw).
    """

    frame_id: str = _opt("frame of the images", "omnicam", _str())
    mount: Mount = _opt(  # noqa: RUF009
        "camera position on the robot (yaw: the image's +x axis)", Mount(z=0.8), _mount)
    cx: float = _opt("mirror centre column, px", 159.5, _float(lo=0.0))
    cy: float = _opt("mirror centre row, px", 119.5, _float(lo=0.0))
    r_inner: float = _opt("inner radius of the usable ring, px", 24.0, _float(positive=True))
    r_outer: float = _opt("outer radius of the usable ring, px", 100.8, _float(positive=True))
    handedness: int = _opt("+1: image as seen from above, -1: mirrored", 1, _int(lo=-1, hi=1))
    panorama_width: int = _opt("panorama columns, px", 720, _int(lo=8, hi=8192))
    rate_hz: float = _opt("frames processed per second", 5.0, _float(lo=0.1, hi=100.0))
    image_rate_hz: float = _opt(
        "JPEG images per second recorded / published (0: no images)", 5.0,
        _float(lo=0.0, hi=100.0))
    image_quality: int = _opt("JPEG quality of those images, 1..100", 80, _int(lo=1, hi=100))
    stale_after: float = _opt("no frame for this long: stale, s", 1.0, _float(positive=True))
    fail_after: float = _opt("no data for this long: failed (closed, reopened), s", 3.0,
                             _float(positive=True))
    landmarks: tuple[LandmarkSpec, ...] = _opt(
        "known landmarks [{label, x m, y m, color = [B, G, R]}] (sim: the room's poles)",
        (), _landmarks)


@dataclass(frozen=True)
class CompassDevice(DeviceConfig):
    """A CMPS03 compass read directly on an I2C bus (instead of the sensor board's relay).

    ``port``: the I2C adapter (``/dev/i2c-1``) or ``"sim"``. Read in the loop every cycle;
    while it fails the board's relayed bearing is used.
    """

    address: int = _opt("7-bit I2C address (0x60)", 0x60, _int(lo=0x03, hi=0x77))
    declination: float = _opt("magnetic declination at the site, rad, east positive", 0.0,
                              _float(lo=-math.pi, hi=math.pi))
    frame_id: str = _opt("frame of the headings", "compass", _str())
    timeout: float = _opt("seconds a read retries a busy module", 0.02,
                          _float(positive=True, hi=60.0))


#: kind -> the table's dataclass
DEVICE_KINDS: Final[dict[str, type[DeviceConfig]]] = {
    "mssr_board": BoardDevice,
    "gps": GpsDevice,
    "lms2xx": LmsDevice,
    "lms_pitching": PitchingLmsDevice,
    "omni": OmniDevice,
    "cmps03": CompassDevice,
}

_D = TypeVar("_D", bound=DeviceConfig)


class _DeviceOf(Generic[_D]):
    """A read-only :class:`RobotConfig` attribute: its device of one table class (looked up
    by that class's kind), or None when absent."""

    def __init__(self, cls: type[_D], doc: str) -> None:
        self.cls = cls
        self.kind = next(k for k, c in DEVICE_KINDS.items() if c is cls)
        self.__doc__ = doc

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> _DeviceOf[_D]: ...

    @overload
    def __get__(self, obj: RobotConfig, owner: type | None = None) -> _D | None: ...

    def __get__(self, obj: RobotConfig | None, owner: type | None = None) -> Any:
        if obj is None:
            return self
        d = obj.device(self.kind)
        return d if isinstance(d, self.cls) else None


# -- the whole file ------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotConfig:
    """The whole configuration (see the module docstring)."""

    loop: LoopConfig = field(default_factory=LoopConfig)
    robot: GeometryConfig = field(default_factory=GeometryConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    devices: tuple[DeviceConfig, ...] = ()

    def device(self, kind: str) -> DeviceConfig | None:
        """The device of ``kind``, or None when absent."""
        for d in self.devices:
            if d.kind == kind:
                return d
        return None

    board = _DeviceOf(BoardDevice, "The board set, or None.")
    gps = _DeviceOf(GpsDevice, "The GPS, or None.")
    lms = _DeviceOf(LmsDevice, "The laser scanner, or None.")
    pitching_lms = _DeviceOf(PitchingLmsDevice, "The pitching 3D laser scanner, or None.")
    compass = _DeviceOf(CompassDevice, "The directly read CMPS03, or None (the board's relay).")
    omni = _DeviceOf(OmniDevice, "The omnidirectional camera, or None.")

    @property
    def simulated(self) -> bool:
        """True when any device is simulated."""
        return any(d.simulated for d in self.devices)

    def all_simulated(self) -> RobotConfig:
        """This configuration with every device's port set to ``"sim"`` (``mssr run --sim``)."""
        return replace(self, devices=tuple(replace(d, port=SIM_PORT) for d in self.devices))

    def without(self, *names: str) -> RobotConfig:
        """This configuration without the named devices."""
        unknown = set(names) - {d.name for d in self.devices}
        if unknown:
            raise ConfigurationError(f"no device named {sorted(unknown)[0]!r} in the config")
        return replace(self, devices=tuple(d for d in self.devices if d.name not in names))


_SECTIONS: Final[dict[str, type]] = {
    "loop": LoopConfig,
    "robot": GeometryConfig,
    "noise": NoiseConfig,
    "limits": LimitsConfig,
    "sim": SimConfig,
    "navigation": NavigationConfig,
    "monitor": MonitorConfig,
}


#: keys that are gone, and what took their place
_REPLACED: Final = {
    "limits.stop_distance": "the sonar guard is gone: the collision monitor's [monitor] "
                            "stop_margin (m around the footprint) took its place",
    "limits.clear_distance": "the sonar guard is gone: the collision monitor's [monitor] "
                             "slowdown_margin (m around the footprint) took its place",
}


def _build(cls: type, table: Mapping[str, Any], where: str, **fixed: Any) -> Any:
    """``cls(**checked values)``; unknown keys and bad values name ``where.key = value``."""
    opts = {f.name: f for f in fields(cls) if "check" in f.metadata}
    kw: dict[str, Any] = dict(fixed)
    for key, value in table.items():
        if key in fixed:
            continue
        f = opts.get(key)
        if f is None and f"{where}.{key}" in _REPLACED:
            raise _bad(f"{where}.{key}", value, _REPLACED[f"{where}.{key}"])
        if f is None:
            known = ", ".join(sorted(set(opts) | set(fixed)))
            raise _bad(f"{where}.{key}", value, f"unknown key (known: {known})")
        kw[key] = f.metadata["check"](value, f"{where}.{key}")
    return cls(**kw)


def _device(name: str, table: Any) -> DeviceConfig:
    where = f"devices.{name}"
    if not isinstance(table, Mapping):
        raise _bad(where, table, "must be a table with kind and port")
    kind = table.get("kind")
    if kind is None:
        raise ConfigurationError(
            f"{where}: missing key 'kind' (one of {', '.join(DEVICE_KINDS)})"
        )
    cls = DEVICE_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise _bad(f"{where}.kind", kind, f"unknown kind (one of {', '.join(DEVICE_KINDS)})")
    if "port" not in table:
        raise ConfigurationError(
            f'{where}: missing key \'port\' (a device path, a pyserial URL or "sim")'
        )
    port = _port(table["port"], f"{where}.port")
    dev: DeviceConfig = _build(cls, table, where, name=name, kind=kind, port=port)
    if isinstance(dev, BoardDevice):
        ids = (dev.right_id, dev.left_id, dev.sensor_id)
        if len(set(ids)) != 3:
            raise _bad(f"{where}.right_id/left_id/sensor_id", list(ids), "must differ")
    if isinstance(dev, LmsDevice):
        ok = {(180, 1.0), (180, 0.5), (100, 1.0), (100, 0.5), (100, 0.25)}
        if (dev.angle_deg, dev.resolution_deg) not in ok:
            raise _bad(f"{where}.resolution_deg", dev.resolution_deg,
                       f"not a variant of a {dev.angle_deg} deg scan (180: 1 or 0.5; "
                       "100: 1, 0.5 or 0.25)")
        if dev.baud not in (9600, 19200, 38400, 500000):
            raise _bad(f"{where}.baud", dev.baud, "must be 9600, 19200, 38400 or 500000")
    if isinstance(dev, OmniDevice):
        if dev.r_outer <= dev.r_inner:
            raise _bad(f"{where}.r_outer", dev.r_outer, f"must be > r_inner ({dev.r_inner})")
        if dev.handedness == 0:
            raise _bad(f"{where}.handedness", 0, "must be 1 or -1")
    return dev


def parse_config(
    text: str, *, source: str = "<config>", base_dir: str | None = None
) -> RobotConfig:
    """A :class:`RobotConfig` from TOML text; relative file paths in it (``sim.world``,
    ``navigation.map``) are taken from ``base_dir`` (default: the working directory).

    Raises:
        ConfigurationError: not TOML, an unknown table or key, a value of the wrong type or
            out of range, a device without kind or port; one line naming ``source``, the key
            and the value.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{source}: not valid TOML: {exc}") from None
    try:
        return _resolve_paths(_from_tables(data), base_dir if base_dir is not None
                              else os.getcwd())
    except ConfigurationError as exc:
        raise ConfigurationError(f"{source}: {exc}") from None


def _from_tables(data: Mapping[str, Any]) -> RobotConfig:
    kw: dict[str, Any] = {}
    for key, value in data.items():
        if key == "devices":
            if not isinstance(value, Mapping):
                raise _bad("devices", value, "must be a table of device tables")
            devs = tuple(_device(name, t) for name, t in value.items())
            seen: dict[str, str] = {}
            for d in devs:
                if d.kind in seen:
                    raise _bad(f"devices.{d.name}.kind", d.kind,
                               f"a second {d.kind} (devices.{seen[d.kind]} is one)")
                seen[d.kind] = d.name
            kw["devices"] = devs
        elif key in _SECTIONS:
            if not isinstance(value, Mapping):
                raise _bad(key, value, "must be a table")
            kw[key] = _build(_SECTIONS[key], value, key)
        else:
            import difflib

            known = ["devices", *_SECTIONS]
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigurationError(  # the table's name only: its content may be long
                f"unknown table {key!r} ({hint}known: {', '.join(known)})")
    cfg = RobotConfig(**kw)
    mon = cfg.monitor
    if mon.slowdown_margin < mon.stop_margin:
        raise _bad("monitor.slowdown_margin", mon.slowdown_margin,
                   f"must be >= monitor.stop_margin ({mon.stop_margin})")
    if mon.max_height <= mon.min_height:
        raise _bad("monitor.max_height", mon.max_height,
                   f"must be > monitor.min_height ({mon.min_height})")
    nav = cfg.navigation
    if not all(v > 0 for v in nav.size) or nav.size[0] * nav.size[1] / nav.resolution ** 2 > 4e7:
        raise _bad("navigation.size", list(nav.size),
                   f"must be two positive extents, m, of at most 4e7 cells of "
                   f"{nav.resolution} m")
    return cfg


def _resolve_paths(cfg: RobotConfig, base: str) -> RobotConfig:
    """The config with its file paths (``sim.world``, ``navigation.map``) taken relative to
    the directory ``base`` and checked to exist."""
    def fix(value: str, where: str) -> str:
        if not value:
            return value
        path = value if os.path.isabs(value) else os.path.normpath(os.path.join(base, value))
        if not os.path.isfile(path):
            raise _bad(where, value, f"no such file ({path})")
        return path

    return replace(
        cfg,
        sim=replace(cfg.sim, world=fix(cfg.sim.world, "sim.world")),
        navigation=replace(cfg.navigation, map=fix(cfg.navigation.map, "navigation.map")),
    )


def load_config(path: str | os.PathLike[str]) -> RobotConfig:
    """Read a TOML file (see :func:`parse_config`).

    Raises:
        ConfigurationError: the file cannot be read, or a bad value.
    """
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ConfigurationError(f"cannot read config {name!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigurationError(f"config {name!r} is not UTF-8 text: {exc}") from None
    return parse_config(text, source=name, base_dir=os.path.dirname(os.path.abspath(name)))


def check_ports_exist(cfg: RobotConfig) -> None:
    """Refuse a device path that does not exist (URLs and ``"sim"`` are not checked here,
    nor a camera source that is not under ``/dev/``).

    Raises:
        ConfigurationError: ``devices.NAME.port = '/dev/...': no such device``.
    """
    for d in cfg.devices:
        if d.simulated or "://" in d.port:
            continue
        if isinstance(d, OmniDevice) and not d.port.startswith("/dev/"):
            continue  # a device index, a file or a capture pipeline: OpenCV's to judge
        if not os.path.exists(d.port):
            raise ConfigurationError(f"devices.{d.name}.port = {d.port!r}: no such device")


# -- the paper's config --------------------------------------------------------------------


def paper_config() -> RobotConfig:
    """The paper's MSSR: the board set, the GPS and the LMS 221 on USB-serial adapters."""
    return RobotConfig(
        devices=(
            BoardDevice(name="board", kind="mssr_board", port="/dev/ttyUSB0"),
            GpsDevice(name="gps", kind="gps", port="/dev/ttyUSB1"),
            LmsDevice(name="lms", kind="lms2xx", port="/dev/ttyUSB2"),
        )
    )


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, tuple) and v and isinstance(v[0], LandmarkSpec):
        return "[" + ", ".join(
            f"{{ label = {_toml_value(lm.label)}, x = {lm.x!r}, y = {lm.y!r}, "
            f"color = [{', '.join(str(c) for c in lm.color)}] }}" for lm in v) + "]"
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mount):
        return "{ " + ", ".join(f"{f.name} = {_toml_value(getattr(v, f.name))}"
                                for f in fields(v)) + " }"
    raise TypeError(f"no TOML form for {v!r}")  # pragma: no cover - every field type is above


def _table_lines(obj: Any) -> list[str]:
    lines = []
    for f in fields(obj):
        if "doc" not in f.metadata:
            continue
        lines.append(f"{f.name} = {_toml_value(getattr(obj, f.name))}  # {f.metadata['doc']}")
    return lines


def config_text(cfg: RobotConfig, *, header: str = "") -> str:
    """``cfg`` as commented TOML that :func:`parse_config` reads back to ``cfg``."""
    out = [header] if header else []
    for key, cls in _SECTIONS.items():
        obj = getattr(cfg, key)
        out += [f"[{key}]  # {(cls.__doc__ or '').strip().splitlines()[0]}"]
        out += [*_table_lines(obj), ""]
    for d in cfg.devices:
        doc = (type(d).__doc__ or "").strip().splitlines()[0]
        out += [f"[devices.{d.name}]  # {doc}",
                f"kind = {_toml_value(d.kind)}",
                f"port = {_toml_value(d.port)}  # device path, pyserial URL, or \"sim\""]
        out += [*_table_lines(d), ""]
    return "\n".join(out)


def paper_config_text() -> str:
    """The paper's MSSR config as commented TOML (``mssr run --print-config``)."""
    header = (
        "# mssr run: the paper's MSSR (Fig. 1) on USB-serial adapters.\n"
        "# Units: m, s, rad, m/s, rad/s, Hz. Remove a [devices.*] table to run without\n"
        '# that device; set port = "sim" to simulate it (mssr run --sim simulates all).\n'
    )
    omni = config_text(RobotConfig(devices=(OmniDevice(name="omni", kind="omni",
                                                        port="/dev/video0"),)))
    block = omni[omni.index("[devices.omni]"):].strip().splitlines()
    footer = (
        "\n# The paper's omnidirectional camera, off by default (its landmark bearings update"
        "\n# the EKF when the landmarks are known; simulated, the room's four poles):\n"
        + "\n".join("# " + line for line in block) + "\n"
    )
    return config_text(paper_config(), header=header) + footer
