"""Message types, shaped after ROS 2 messages.

All messages are frozen dataclasses. Units are SI (metres, seconds, radians); frames follow
ROS REP-103 (x forward, y left, z up; yaw counter-clockwise from east, ENU for geographic
frames); invalid ranges follow REP-117 (NaN erroneous, +inf no return, -inf too close).

Arrays inside a message are made read-only when the message is built, so a message really
is immutable; take a copy (``np.array(msg.ranges)``) to modify values. Covariances are
``(n, n)`` float64 arrays.

ROS 2 counterparts:

=================  ===================================
mssr               ROS 2
=================  ===================================
Header             std_msgs/Header
LaserScan          sensor_msgs/LaserScan
PointCloud         sensor_msgs/PointCloud2 (xyz only)
Range              sensor_msgs/Range
NavSatStatus       sensor_msgs/NavSatStatus
NavSatFix          sensor_msgs/NavSatFix
SatelliteInView    (one satellite of an NMEA GSV sentence)
Heading            (compass yaw with variance)
WheelTicks         (raw encoder counters)
Pose2D             geometry_msgs/PoseWithCovariance (planar)
Image              sensor_msgs/Image
CompressedImage    sensor_msgs/CompressedImage
LandmarkBearing    (a landmark's bearing in a camera image)
=================  ===================================
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError

__all__ = [
    "BoardPoll",
    "CompressedImage",
    "CovarianceType",
    "Header",
    "Heading",
    "Image",
    "LandmarkBearing",
    "LaserScan",
    "MotorFault",
    "MotorSample",
    "MotorStatus",
    "NavSatFix",
    "NavSatService",
    "NavSatStatus",
    "PointCloud",
    "Pose2D",
    "RadiationType",
    "Range",
    "SatelliteInView",
    "SonarSweep",
    "WheelTicks",
    "now_ns",
]

FloatArray = npt.NDArray[np.float64]


def now_ns() -> int:
    """Current time from ``time.monotonic_ns()``, in integer nanoseconds."""
    return time.monotonic_ns()


def _frozen_array(value: Any, dtype: Any, name: str, ndim: int | None = None) -> np.ndarray:
    arr = np.array(value, dtype=dtype, copy=True, order="C")
    if ndim is not None and arr.ndim != ndim:
        raise ConfigurationError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def _covariance(value: Any, n: int, name: str) -> FloatArray:
    arr = _frozen_array(value, np.float64, name)
    if arr.shape != (n, n):
        raise ConfigurationError(f"{name} must have shape ({n}, {n}), got {arr.shape}")
    return arr


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True, slots=True)
class Header:
    """Time stamp and coordinate frame of a measurement.

    Attributes:
        stamp_ns: acquisition time in integer nanoseconds. From ``time.monotonic_ns()``
            unless the device reports its own time (then the driver documents the clock).
        frame_id: the coordinate frame the data is expressed in, e.g. ``"laser"``.
    """

    stamp_ns: int
    frame_id: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.stamp_ns, int) or isinstance(self.stamp_ns, bool):
            raise ConfigurationError(f"stamp_ns must be an int, got {self.stamp_ns!r}")

    @classmethod
    def now(cls, frame_id: str = "") -> Header:
        """A header stamped with ``time.monotonic_ns()``."""
        return cls(now_ns(), frame_id)

    @property
    def stamp(self) -> float:
        """The stamp in seconds (float)."""
        return self.stamp_ns * 1e-9


@dataclass(frozen=True, slots=True, eq=False)
class LaserScan:
    """One planar laser scan (sensor_msgs/LaserScan).

    Angles in radians in the sensor frame, 0 straight ahead, counter-clockwise positive.
    Ranges in metres: NaN for an erroneous or dazzled reading, +inf for no return (REP-117).

    Attributes:
        header: stamp and frame.
        angle_min: angle of the first range, rad.
        angle_max: angle of the last range, rad.
        angle_increment: angular step between ranges, rad.
        time_increment: time between measurements, s.
        scan_time: time between scans, s.
        range_min: minimum valid range, m.
        range_max: maximum valid range, m.
        ranges: (N,) float32 ranges, m.
        intensities: (N,) float32 intensities (empty when the device gives none).
        flags: (N,) uint8 per-beam device flags (for the SICK LMS: bit 0 field A,
            bit 1 field B, bit 2 field C / dazzle); empty when the device gives none.
    """

    header: Header
    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: npt.NDArray[np.float32]
    intensities: npt.NDArray[np.float32] = field(
        default_factory=lambda: np.zeros(0, dtype=np.float32)
    )
    flags: npt.NDArray[np.uint8] = field(default_factory=lambda: np.zeros(0, dtype=np.uint8))

    def __post_init__(self) -> None:
        ranges = _frozen_array(self.ranges, np.float32, "ranges", ndim=1)
        intensities = _frozen_array(self.intensities, np.float32, "intensities", ndim=1)
        flags = _frozen_array(self.flags, np.uint8, "flags", ndim=1)
        n = ranges.shape[0]
        for name, arr in (("intensities", intensities), ("flags", flags)):
            if arr.shape[0] not in (0, n):
                raise ConfigurationError(
                    f"{name} has {arr.shape[0]} values but ranges has {n}"
                )
        if not self.angle_increment or not math.isfinite(self.angle_increment):
            raise ConfigurationError(
                f"angle_increment must be finite and non-zero, got {self.angle_increment!r}"
            )
        _set(self, "ranges", ranges)
        _set(self, "intensities", intensities)
        _set(self, "flags", flags)

    @property
    def angles(self) -> FloatArray:
        """The angle of every range, rad."""
        n = self.ranges.shape[0]
        return self.angle_min + self.angle_increment * np.arange(n, dtype=np.float64)

    def __len__(self) -> int:
        return int(self.ranges.shape[0])


@dataclass(frozen=True, slots=True, eq=False)
class PointCloud:
    """A set of 3D points (sensor_msgs/PointCloud2 with x, y, z fields only).

    Attributes:
        header: stamp and frame.
        points: (N, 3) float32 coordinates in metres.
    """

    header: Header
    points: npt.NDArray[np.float32]

    def __post_init__(self) -> None:
        pts = _frozen_array(self.points, np.float32, "points")
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ConfigurationError(f"points must have shape (N, 3), got {pts.shape}")
        _set(self, "points", pts)

    def __len__(self) -> int:
        return int(self.points.shape[0])


class RadiationType(IntEnum):
    """sensor_msgs/Range radiation types."""

    ULTRASOUND = 0
    INFRARED = 1


@dataclass(frozen=True, slots=True)
class Range:
    """One range reading of a single-beam ranger (sensor_msgs/Range).

    Attributes:
        header: stamp and frame (the ranger's own frame).
        radiation_type: ULTRASOUND or INFRARED.
        field_of_view: full cone angle, rad.
        min_range: minimum valid range, m.
        max_range: maximum valid range, m.
        range: the reading, m; +inf no object, -inf too close, NaN erroneous (REP-117).
        valid: True when ``min_range <= range <= max_range``.
    """

    header: Header
    radiation_type: RadiationType
    field_of_view: float
    min_range: float
    max_range: float
    range: float

    @property
    def valid(self) -> bool:
        """True when the reading lies within [min_range, max_range]."""
        return bool(self.min_range <= self.range <= self.max_range)


class NavSatStatus(IntEnum):
    """sensor_msgs/NavSatStatus status values."""

    STATUS_NO_FIX = -1
    STATUS_FIX = 0
    STATUS_SBAS_FIX = 1
    STATUS_GBAS_FIX = 2


class NavSatService(IntEnum):
    """sensor_msgs/NavSatStatus service bits."""

    SERVICE_GPS = 1
    SERVICE_GLONASS = 2
    SERVICE_COMPASS = 4
    SERVICE_GALILEO = 8


class CovarianceType(IntEnum):
    """sensor_msgs/NavSatFix position covariance types."""

    COVARIANCE_TYPE_UNKNOWN = 0
    COVARIANCE_TYPE_APPROXIMATED = 1
    COVARIANCE_TYPE_DIAGONAL_KNOWN = 2
    COVARIANCE_TYPE_KNOWN = 3


def _nan_cov3() -> FloatArray:
    return np.zeros((3, 3))


@dataclass(frozen=True, slots=True, eq=False)
class NavSatFix:
    """A satellite navigation fix (sensor_msgs/NavSatFix).

    Attributes:
        header: stamp and frame (``"gps"``).
        status: fix status; with STATUS_NO_FIX, latitude/longitude/altitude are NaN.
        service: bitmask of NavSatService values.
        latitude: WGS84 latitude, degrees, north positive.
        longitude: WGS84 longitude, degrees, east positive.
        altitude: height above the WGS84 ellipsoid, m (NaN when unknown).
        position_covariance: (3, 3) ENU covariance, m^2.
        position_covariance_type: how the covariance was obtained.
    """

    header: Header
    status: NavSatStatus
    latitude: float
    longitude: float
    altitude: float
    position_covariance: FloatArray = field(default_factory=_nan_cov3)
    position_covariance_type: CovarianceType = CovarianceType.COVARIANCE_TYPE_UNKNOWN
    service: int = NavSatService.SERVICE_GPS

    def __post_init__(self) -> None:
        _set(
            self,
            "position_covariance",
            _covariance(self.position_covariance, 3, "position_covariance"),
        )

    @property
    def has_fix(self) -> bool:
        """True when the status is a fix and the position is finite."""
        return self.status != NavSatStatus.STATUS_NO_FIX and math.isfinite(self.latitude)


@dataclass(frozen=True, slots=True)
class SatelliteInView:
    """One satellite in view, as an NMEA GSV sentence reports it.

    Attributes:
        prn: the satellite's PRN (or slot) number; numbers repeat across systems.
        elevation: above the horizon, rad (None when not given).
        azimuth: clockwise from true north, rad (None when not given).
        snr: carrier-to-noise density, dB-Hz (None when not tracked).
        talker: the GSV's talker id (GP GPS, GL GLONASS, GA Galileo, GB/BD BeiDou, ...).
    """

    prn: int
    elevation: float | None
    azimuth: float | None
    snr: float | None
    talker: str = ""


@dataclass(frozen=True, slots=True)
class Heading:
    """A heading measurement in REP-103 yaw.

    Attributes:
        header: stamp and frame.
        yaw: counter-clockwise from east, rad, wrapped into (-pi, pi].
        variance: variance of yaw, rad^2.
    """

    header: Header
    yaw: float
    variance: float


@dataclass(frozen=True, slots=True)
class WheelTicks:
    """Raw wheel encoder counters as the hardware reports them.

    Attributes:
        header: stamp and frame (``"base_link"``).
        left: left wheel counter, ticks (raw, may wrap).
        right: right wheel counter, ticks (raw, may wrap).
        bits: counter width in bits (16 or 32), so consumers unwrap correctly.
    """

    header: Header
    left: int
    right: int
    bits: int = 32

    def __post_init__(self) -> None:
        if self.bits not in (16, 32, 64):
            raise ConfigurationError(f"bits must be 16, 32 or 64, got {self.bits!r}")


@dataclass(frozen=True, slots=True, eq=False)
class Pose2D:
    """A planar pose with covariance (geometry_msgs/PoseWithCovariance, planar).

    Attributes:
        header: stamp and frame (``"odom"`` or ``"map"``).
        x: m.
        y: m.
        theta: yaw, rad, counter-clockwise.
        covariance: (3, 3) covariance of (x, y, theta), in m^2, m*rad, rad^2.
    """

    header: Header
    x: float
    y: float
    theta: float
    covariance: FloatArray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        _set(self, "covariance", _covariance(self.covariance, 3, "covariance"))

    def as_array(self) -> FloatArray:
        """``[x, y, theta]`` as a float64 array."""
        return np.array([self.x, self.y, self.theta], dtype=np.float64)


_CHANNELS = {"mono8": 1, "mono16": 1, "bgr8": 3, "rgb8": 3, "bgra8": 4, "rgba8": 4}


@dataclass(frozen=True, slots=True, eq=False)
class Image:
    """A camera image (sensor_msgs/Image).

    Attributes:
        header: stamp and frame.
        data: (H, W) or (H, W, C) array, row-major, read-only.
        encoding: ``"bgr8"`` (OpenCV's order), ``"rgb8"``, ``"mono8"``, ``"mono16"``, ...
    """

    header: Header
    data: np.ndarray
    encoding: str = "bgr8"

    def __post_init__(self) -> None:
        if self.encoding not in _CHANNELS:
            raise ConfigurationError(
                f"unknown encoding {self.encoding!r}; expected one of {sorted(_CHANNELS)}"
            )
        arr = np.array(self.data, copy=True, order="C")
        channels = 1 if arr.ndim == 2 else (arr.shape[2] if arr.ndim == 3 else -1)
        if channels != _CHANNELS[self.encoding]:
            raise ConfigurationError(
                f"image of shape {arr.shape} does not match encoding {self.encoding!r}"
            )
        arr.setflags(write=False)
        _set(self, "data", arr)

    @property
    def height(self) -> int:
        """Rows, pixels."""
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        """Columns, pixels."""
        return int(self.data.shape[1])


@dataclass(frozen=True, slots=True)
class CompressedImage:
    """A compressed camera image (sensor_msgs/CompressedImage).

    Attributes:
        header: stamp (the frame's capture time) and frame.
        format: the compression, ``"jpeg"`` or ``"png"``.
        data: the compressed bytes.
    """

    header: Header
    format: str
    data: bytes

    def __post_init__(self) -> None:
        _set(self, "data", bytes(self.data))  # (a bytearray or memoryview: copied)


@dataclass(frozen=True, slots=True)
class LandmarkBearing:
    """One landmark detected in an omnidirectional camera's panorama
    (:class:`mssr.drivers.omnicam.LandmarkDetector`).

    Attributes:
        label: the key of the matching colour range.
        bearing: robot-frame bearing of the blob's centre, rad, REP-103 (counter-clockwise
            seen from above, 0 = robot forward), wrapped into (-pi, pi]. Not a compass
            bearing: :func:`mssr.units.yaw_to_bearing_deg` converts a world yaw to one.
        variance: variance of ``bearing``, rad^2.
        column: fractional panorama column of the centre, px in [0, W).
        row: fractional panorama row of the centre, px.
        width: blob width, columns (px).
        area: blob area, px.
    """

    label: str
    bearing: float
    variance: float
    column: float
    row: float
    width: int
    area: int

    @property
    def sigma(self) -> float:
        """Standard deviation of the bearing, rad."""
        return math.sqrt(self.variance)


# -- the MSSR boards (mssr.drivers.board) ------------------------------------------------


class MotorStatus(IntFlag):
    """A motor controller's status bits (register map: MotorInput.STATUS)."""

    ENABLED = 1 << 0  #: H-bridge enabled
    MOVING = 1 << 1  #: |measured speed| > 50 mrad/s
    AT_SETPOINT = 1 << 2  #: measured speed within 5 % (or 50 mrad/s) of the setpoint
    WATCHDOG_TRIPPED = 1 << 3  #: no setpoint write within WATCHDOG_MS: setpoint forced to 0
    FAULT = 1 << 4  #: any bit of FAULTS set


class MotorFault(IntFlag):
    """A motor controller's latched fault bits (register map: MotorInput.FAULTS)."""

    OVERCURRENT = 1 << 0
    OVERTEMPERATURE = 1 << 1
    ENCODER = 1 << 2  #: encoder signal lost (no edges while driven)
    UNDERVOLTAGE = 1 << 3
    WATCHDOG = 1 << 4  #: the command watchdog tripped at least once


@dataclass(frozen=True, slots=True)
class MotorSample:
    """One motor controller poll.

    Attributes:
        loop_counter: speed-loop period counter (u16, wraps).
        count: raw encoder count (u32, wraps).
        speed: measured wheel angular speed, rad/s.
        status: MotorStatus bits.
        faults: MotorFault bits.
    """

    loop_counter: int
    count: int
    speed: float
    status: MotorStatus
    faults: MotorFault


@dataclass(frozen=True, slots=True)
class SonarSweep:
    """One reading of the MSSR sensor board's sonar array.

    Attributes:
        header: stamp and frame (``base_link``).
        ranges: one Range per sonar, index i = sonar i (frame: the mount's name):
            +inf no object, NaN not measured yet, ``valid`` False outside its limits, m.
        sweep_counter: the board's sweep counter for these values.
        stale: True when the counter had not advanced since the previous reading.
    """

    header: Header
    ranges: tuple[Range, ...]
    sweep_counter: int
    stale: bool

    @property
    def distances(self) -> tuple[float, ...]:
        """The ranges, m."""
        return tuple(r.range for r in self.ranges)

    def __iter__(self) -> Iterator[Range]:
        return iter(self.ranges)

    def __len__(self) -> int:
        return len(self.ranges)


@dataclass(frozen=True, slots=True)
class BoardPoll:
    """Everything one full poll of the MSSR boards returns (three transactions).

    A motor controller that does not answer fails the poll (no odometry without both
    counters). The sensor board is reported one way only: ``sonar`` and ``heading`` are
    ``None`` when it did not answer this poll, and ``heading`` is ``None`` when the board
    answered but its CMPS03 does not; the poll never raises for them.

    Attributes:
        ticks: both encoder counters.
        right, left: the motor samples (measured wheel speeds in rad/s, status, faults).
        sonar: the sonar sweep, or None (sensor board not answering).
        heading: the compass heading (REP-103 yaw), or None (sensor board or compass not
            answering).
    """

    ticks: WheelTicks
    right: MotorSample
    left: MotorSample
    sonar: SonarSweep | None
    heading: Heading | None
