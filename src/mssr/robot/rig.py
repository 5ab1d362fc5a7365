"""Open the configured devices through the real drivers, each with its identity check.

One opener per kind turns a device table into an open driver on a port (the configured
one, or the simulated rig's pty for ``port = "sim"``):

* ``mssr_board``: :class:`~mssr.drivers.board.MssrBoard` (reads every board's identity
  block; programs the command watchdog; no wheel speed is commanded);
* ``gps``: :class:`~mssr.drivers.gps.GpsReceiver`, identity = one complete NMEA epoch within
  the read timeout;
* ``lms2xx``: :class:`~mssr.drivers.sick_lms.Lms2xx` (connects, probing the baud rates,
  sets the variant; on request by default);
* ``lms_pitching``: the same scanner behind :class:`PitchingScanner`, which gathers its
  pitched scans into whole sweeps (:class:`PointSweep`, points in ``base_link``) in the
  reader thread;
* ``cmps03``: :class:`~mssr.drivers.cmps03.Cmps03` on a Linux I2C adapter (identity = its
  revision and a bearing in range);
* ``omni``: :class:`~mssr.drivers.omnicam.OmniCamera` (identity = a first frame within the
  timeout) behind :class:`OmniBearings`, which turns each frame into landmark bearings
  (:class:`~mssr.drivers.omnicam.LandmarkDetector`) in the reader thread, and JPEG-encodes
  frames there at the device's ``image_rate_hz`` (``/omni/image/compressed``).

A device that does not answer raises :class:`DeviceOpenError` naming the device, its port
and the driver's reason (``mssr run`` exits with status 1).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError, DeviceError, MssrError
from mssr.kinematics import DiffDriveGeometry
from mssr.robot.config import (
    BoardDevice,
    CompassDevice,
    DeviceConfig,
    GpsDevice,
    LimitsConfig,
    LmsDevice,
    OmniDevice,
    PitchingLmsDevice,
    RobotConfig,
)

if TYPE_CHECKING:
    from mssr.drivers.board import MssrBoard
    from mssr.drivers.cmps03 import Cmps03
    from mssr.drivers.gps import GpsReceiver
    from mssr.drivers.i2c import I2cBus
    from mssr.drivers.omnicam import LandmarkDetector
    from mssr.drivers.sick_lms import Lms2xx
    from mssr.drivers.sick_lms.pitching import PitchSource
    from mssr.messages import CompressedImage, Heading, Image, LandmarkBearing

__all__ = [
    "CompassOnBus",
    "DeviceOpenError",
    "OmniBearings",
    "OmniReading",
    "PitchingScanner",
    "PointSweep",
    "geometry_of",
    "open_board",
    "open_compass",
    "open_gps",
    "open_lms",
    "open_omni",
    "open_pitching_lms",
    "sweep_profile",
]


class DeviceOpenError(DeviceError):
    """A configured device could not be opened or failed its identity check."""

    def __init__(self, device: DeviceConfig, port: str, reason: BaseException) -> None:
        text = str(reason).strip().splitlines()[0] if str(reason).strip() else ""
        shown = device.port if device.simulated else port
        super().__init__(
            f"devices.{device.name} ({device.kind} on {shown!r}): "
            f"{text or type(reason).__name__}"
        )
        self.device = device
        self.reason = reason


def geometry_of(cfg: RobotConfig) -> DiffDriveGeometry:
    """The drive geometry of ``[robot]``."""
    g = cfg.robot
    return DiffDriveGeometry(
        wheel_radius=g.wheel_diameter / 2.0,
        wheelbase=g.wheelbase,
        ticks_per_rev=g.ticks_per_rev,
        gear_ratio=g.gear_ratio,
    )


def open_board(
    dev: BoardDevice, port: str, geometry: DiffDriveGeometry, limits: LimitsConfig
) -> MssrBoard:
    """The board set on ``port``, identity-checked, watchdog programmed, wheels untouched.

    Raises:
        DeviceOpenError: a board does not answer or is the wrong one.
    """
    from mssr.drivers.board import MssrBoard

    try:
        return MssrBoard(
            port,
            **dev.line,
            timeout=dev.timeout,
            retries=dev.retries,
            frame_id=dev.frame_id,
            geometry=geometry,
            max_wheel_speed=limits.max_wheel_speed,
            watchdog=limits.watchdog,
            declination=dev.declination,
        )
    except (MssrError, OSError) as exc:
        raise DeviceOpenError(dev, port, exc) from exc


def open_gps(
    dev: GpsDevice,
    port: str,
    datum: tuple[float, float, float] | None,
    *,
    timeout: float = 2.5,
    prime: Callable[[], object] | None = None,
) -> GpsReceiver:
    """The GPS on ``port``; its identity check is one complete epoch within ``timeout`` s
    (``prime`` is called once the port is open, before the check: a simulator's cue).

    Raises:
        DeviceOpenError: the port does not open, or no NMEA epoch arrives.
    """
    from mssr.drivers.gps import GpsReceiver

    gps = None
    try:
        gps = GpsReceiver(
            port, baudrate=dev.baud, timeout=timeout, frame_id=dev.frame_id, datum=datum,
            uere=dev.uere,
        )
        if prime is not None:
            prime()
        gps.read(timeout)
        return gps
    except (MssrError, OSError) as exc:
        if gps is not None:
            gps.close()
        raise DeviceOpenError(dev, port, exc) from exc


def open_lms(
    dev: LmsDevice, port: str, *, simulated: bool = False, probe_timeout: float = 1.0,
    tries: int = 2,
) -> Lms2xx:
    """The scanner on ``port`` at the configured rate and variant, probing 9600 Bd and
    ``dev.baud`` for ``probe_timeout`` s each, ``tries`` times.

    A simulated scanner switches rates without the real one's 250 ms settling time.

    Raises:
        DeviceOpenError: no scanner answers at any rate, or it refuses a setting.
    """
    from mssr.drivers.sick_lms import Lms2xx

    try:
        return Lms2xx(
            port,
            baudrate=dev.baud,
            timeout=0.5,
            frame_id=dev.frame_id,
            variant=(dev.angle_deg, dev.resolution_deg),
            stream=dev.stream,
            probe_rates=(9600, dev.baud),
            probe_timeout=probe_timeout,
            tries=tries,
            baud_settle=0.02 if simulated else 0.25,
            reconnect_after=None,
        )
    except (MssrError, OSError) as exc:
        raise DeviceOpenError(dev, port, exc) from exc


@dataclass(frozen=True)
class PointSweep:
    """One whole sweep of a pitching scanner.

    Attributes:
        stamp_ns: the stamp of its last scan, ns (the driver's clock).
        points: (N, 3) float64 points in ``base_link``, m (read-only): every beam of every
            scan of the sweep that met something (REP-117 invalid ranges give none).
        scans: how many scans made it.
    """

    stamp_ns: int
    points: npt.NDArray[np.float64]
    scans: int


class PitchingScanner:
    """A laser scanner on a pitching mount as one sensor of whole sweeps (:class:`PointSweep`).

    Each :meth:`read` reads scans, each with the mount's pitch at its stamp (``pitch``), until
    they cover the sweep, and returns its points in ``base_link`` (the cloud of
    :class:`~mssr.drivers.sick_lms.SweepAccumulator` in the mount frame, turned by the
    mount's yaw and moved to its position); the scans of an unfinished sweep are kept for
    the next call. It runs in whatever thread reads (the runtime's reader thread).

    Args:
        lms: the scanner (owned: closed with this).
        pitch: the mount's pitch at a stamp, rad.
        sweep: the vertical span that makes a sweep, rad.
        mount: (x, y, z, yaw) of the pitch axis in ``base_link``, m and rad.
        mirror_offset: (dx, dy, dz) of the mirror centre from the pitch axis, m.
        request_period: s between two scans requested (a scanner on request; 0: as fast as
            they come, a streaming scanner).
    """

    def __init__(self, lms: Lms2xx, pitch: PitchSource, *, sweep: float,
                 mount: tuple[float, float, float, float],
                 mirror_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 request_period: float = 0.0) -> None:
        from mssr.drivers.sick_lms.pitching import MountGeometry, SweepAccumulator

        self.lms = lms
        self.accumulator = SweepAccumulator(pitch, geometry=MountGeometry(*mirror_offset),
                                            sweep=sweep, frame_id=lms.frame_id)
        x, y, z, yaw = mount
        c, s = math.cos(yaw), math.sin(yaw)
        self._rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self._shift = np.array([x, y, z])
        self.request_period = float(request_period)
        self._next_request = 0.0

    def read(self, timeout: float | None = None) -> PointSweep:
        """The next whole sweep; MssrTimeoutError when none was finished within ``timeout``
        s (None: the scanner's timeout); the scans read meanwhile count towards it."""
        from mssr.errors import MssrTimeoutError
        from mssr.timing import Deadline

        deadline = Deadline(self.lms.default_timeout if timeout is None else timeout)
        acc = self.accumulator
        while True:
            left = deadline.remaining()
            if left <= 0:
                raise MssrTimeoutError(
                    f"no whole sweep within {timeout} s ({len(acc)} scans, "
                    f"{math.degrees(acc.span):.1f} of {math.degrees(acc.sweep):.1f} deg)")
            if self.request_period > 0:  # a scanner on request: at its rate
                wait = self._next_request - time.monotonic()
                if wait > 0:
                    time.sleep(min(wait, left))
                    continue
                self._next_request = max(self._next_request + self.request_period,
                                         time.monotonic())
            if acc.add(self.lms.read(left)):
                cloud, scans = acc.cloud(), len(acc)
                acc.reset()
                pts = cloud.points.astype(np.float64) @ self._rot.T + self._shift
                pts.flags.writeable = False
                return PointSweep(cloud.header.stamp_ns, pts, scans)

    def close(self) -> None:
        """Close the scanner."""
        self.lms.close()

    @property
    def stats(self) -> Any:
        """The scanner's counters."""
        return self.lms.stats


def sweep_profile(dev: PitchingLmsDevice, t0_ns: int = 0) -> Any:
    """The known triangular pitch profile of ``dev``, at its bottom at ``t0_ns``
    (:class:`~mssr.drivers.sick_lms.SweepProfile`)."""
    from mssr.drivers.sick_lms.pitching import SweepProfile

    half = math.radians(dev.sweep_deg) / 2.0
    mid = math.radians(dev.center_deg)
    return SweepProfile(alpha_min=mid - half, alpha_max=mid + half, period=dev.period,
                        t0_ns=t0_ns)


def open_pitching_lms(dev: PitchingLmsDevice, port: str, pitch: PitchSource, *,
                      simulated: bool = False, probe_timeout: float = 1.0,
                      tries: int = 2) -> PitchingScanner:
    """The pitching scanner on ``port`` (opened as :func:`open_lms`) with the pitch source
    ``pitch``.

    Raises:
        DeviceOpenError: no scanner answers at any rate, or it refuses a setting.
    """
    lms = open_lms(dev, port, simulated=simulated, probe_timeout=probe_timeout, tries=tries)
    m = dev.mount
    return PitchingScanner(lms, pitch, sweep=math.radians(dev.sweep_deg),
                           mount=(m.x, m.y, m.z, m.yaw), mirror_offset=dev.mirror_offset,
                           request_period=0.0 if dev.stream else 1.0 / dev.rate_hz)


@dataclass(frozen=True)
class OmniReading:
    """The landmarks found in one omnidirectional frame.

    Attributes:
        stamp_ns: the frame's stamp, ns.
        bearings: every detection (robot-frame bearings, rad, with variances, rad^2).
        image: the frame as JPEG when it was due for an image (see :class:`OmniBearings`),
            else None.
    """

    stamp_ns: int
    bearings: tuple[LandmarkBearing, ...]
    image: CompressedImage | None = None


class _FrameSource(Protocol):
    def read(self, timeout: float | None = None) -> Image: ...

    def close(self) -> None: ...

    @property
    def stats(self) -> Any: ...


class OmniBearings:
    """A frame source and a landmark detector as one sensor of :class:`OmniReading`.

    Each :meth:`read` waits for the next frame and runs the detector on it, so the
    detection runs in whatever thread reads (the runtime's reader thread, not the loop).
    Frames are also JPEG-encoded there, ``image_rate_hz`` per second, picked by their
    capture stamp on a fixed schedule: a frame at or after the due time is encoded and the
    next is due one period later (so the mean rate is ``image_rate_hz`` whatever the frame
    rate above it); after a gap of a whole period or more the schedule restarts at the
    frame.

    Args:
        frames: the frame source (owned: closed with this).
        detector: the landmark detector.
        image_rate_hz: JPEG images per second (0: none).
        image_quality: JPEG quality, 1..100.
    """

    def __init__(self, frames: _FrameSource, detector: LandmarkDetector, *,
                 image_rate_hz: float = 0.0, image_quality: int = 80) -> None:
        from mssr._validate import check_int, check_nonnegative

        self.frames = frames
        self.detector = detector
        self.image_rate_hz = check_nonnegative(image_rate_hz, "image_rate_hz")
        self.image_quality = check_int(image_quality, "image_quality", min=1, max=100)
        self._period_ns = round(1e9 / self.image_rate_hz) if self.image_rate_hz > 0 else 0
        self._due_ns: int | None = None

    def _image_due(self, stamp_ns: int) -> bool:
        if self._period_ns <= 0:
            return False
        due = self._due_ns
        if due is None or stamp_ns - due >= self._period_ns or stamp_ns < due - self._period_ns:
            self._due_ns = stamp_ns + self._period_ns  # first frame, or a gap: restart
            return True
        if stamp_ns < due:
            return False
        self._due_ns = due + self._period_ns
        return True

    def read(self, timeout: float | None = None) -> OmniReading:
        """The bearings of the next frame (waits at most ``timeout`` s for it), with its
        JPEG when an image is due."""
        img = self.frames.read(timeout)
        stamp = img.header.stamp_ns
        jpeg: CompressedImage | None = None
        if self._image_due(stamp):
            from mssr.messages import CompressedImage
            from mssr.record.convert import encode_jpeg

            jpeg = CompressedImage(img.header, "jpeg", encode_jpeg(img, self.image_quality))
        return OmniReading(stamp, tuple(self.detector.detect_image(img)), jpeg)

    def close(self) -> None:
        """Close the frame source."""
        self.frames.close()

    @property
    def stats(self) -> Any:
        """The frame source's counters (``messages``, ``errors``)."""
        return self.frames.stats


def omni_detector(dev: OmniDevice, landmarks: tuple[Any, ...]) -> LandmarkDetector:
    """The detector of ``dev``'s geometry for ``landmarks`` (each with a BGR ``color``)."""
    from mssr.drivers.omnicam import LandmarkDetector, OmniGeometry, Unwarper
    from mssr.drivers.omnicam.landmarks import hsv_range_for_bgr

    geo = OmniGeometry(dev.cx, dev.cy, dev.r_inner, dev.r_outer, dev.mount.yaw, dev.handedness)
    unwarper = Unwarper.from_geometry(geo, dev.panorama_width)
    if not landmarks:
        raise ConfigurationError(
            f"devices.{dev.name}.landmarks = []: give the landmarks the camera looks for"
        )
    return LandmarkDetector(unwarper, {lm.label: hsv_range_for_bgr(lm.color) for lm in landmarks})


def open_omni(
    dev: OmniDevice,
    detector: LandmarkDetector,
    frames: Callable[[], _FrameSource] | None = None,
    *,
    timeout: float = 2.0,
) -> OmniBearings:
    """The camera on ``dev.port`` (or the frame source ``frames()`` makes, e.g. the
    simulated camera), checked by reading a first frame within ``timeout`` s.

    Raises:
        DeviceOpenError: the source does not open or delivers no frame.
    """
    source: _FrameSource | None = None
    try:
        if frames is not None:
            source = frames()
        else:
            from mssr.drivers.omnicam import OmniCamera

            port: int | str = int(dev.port) if dev.port.isdigit() else dev.port
            source = OmniCamera(port, timeout=timeout, frame_id=dev.frame_id)
        sensor = OmniBearings(source, detector, image_rate_hz=dev.image_rate_hz,
                              image_quality=dev.image_quality)
        sensor.read(timeout)
        return sensor
    except (MssrError, OSError) as exc:
        if source is not None:
            source.close()
        raise DeviceOpenError(dev, dev.port, exc) from exc


class CompassOnBus:
    """A CMPS03 and the I2C bus it was opened on (closed with it when ``owns_bus``)."""

    def __init__(self, compass: Cmps03, bus: Any, *, owns_bus: bool) -> None:
        self.compass = compass
        self.bus = bus
        self.owns_bus = owns_bus

    def read(self, timeout: float | None = None) -> Heading:
        """One heading (REP-103 yaw, rad), retrying a busy module up to ``timeout`` s."""
        return self.compass.read(timeout)

    def close(self) -> None:
        """Close the compass (and the bus if it is ours)."""
        try:
            self.compass.close()
        finally:
            if self.owns_bus:
                self.bus.close()

    @property
    def stats(self) -> Any:
        """The compass's counters."""
        return self.compass.stats


def open_compass(dev: CompassDevice, bus: I2cBus | None = None) -> CompassOnBus:
    """The CMPS03 of ``dev`` on ``bus`` (not closed with it), or on the Linux I2C adapter
    ``dev.port`` (opened here and closed with it).

    Raises:
        DeviceOpenError: the adapter does not open, or no CMPS03 answers at the address.
    """
    from mssr.drivers.cmps03 import Cmps03
    from mssr.drivers.i2c import LinuxI2cBus

    own = bus is None
    b: Any = None
    try:
        b = LinuxI2cBus(dev.port) if bus is None else bus
        compass = Cmps03(b, address=dev.address, declination=dev.declination,
                         frame_id=dev.frame_id, timeout=dev.timeout)
        return CompassOnBus(compass, b, owns_bus=own)
    except (MssrError, OSError) as exc:
        if own and b is not None:
            b.close()
        raise DeviceOpenError(dev, dev.port, exc) from exc
