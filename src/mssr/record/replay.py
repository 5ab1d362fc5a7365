"""Replay a recording through the fusion: ``mssr replay FILE.mcap``.

A recording made by the runtime (``mssr run --record``) or the experiment (``mssr demo
--record``) holds, besides the ROS 2 topics, one metadata record ``mssr/fusion``: the
:class:`FusionSettings` its estimator ran with (JSON). The replay builds the same
:class:`~mssr.fusion.pipeline.Fusion` and feeds it the recorded sensor topics **in the order
they were written**, which is the order the live estimator consumed them:

* ``/joint_states``: the wheel positions (rad, unwrapped encoder counts times
  2 pi / counts per wheel revolution) give the encoder counts back exactly; the increments
  between two predict the estimators (the first after a gap is a new baseline);
* ``/compass``: the yaw of the orientation updates the heading (adaptive r33 of eq. (13),
  or the fixed variance);
* ``/fix``: with GPS fusion on, the fix in the local ENU plane (corrected for the
  antenna's mounting offset) updates the position;
* ``/omni/bearings``: each bearing to a known landmark (the settings' map) updates the EKF
  (bearing only, its gate);
* ``/odometry/filtered``: ends one cycle; the replayed pose is compared with it.

So the replay reproduces the recorded ``/odometry/filtered`` (to float rounding of the
quaternion, far below 1e-9), and :func:`replay_recording` with other settings (``--config``)
writes a new recording with the new estimate, every other message copied byte for byte.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError
from mssr.record.convert import quaternion_yaw, tf_message
from mssr.record.reader import RecordingFile
from mssr.record.types import BASE_FRAME, ODOM_FRAME

__all__ = [
    "FUSION_METADATA",
    "REPLAY_TOPICS",
    "FusionSettings",
    "ReplayResult",
    "load_overrides",
    "replay_recording",
]

#: the metadata record holding the fusion's settings
FUSION_METADATA: Final = "mssr/fusion"
#: the topics the replay reads, and their types
REPLAY_TOPICS: Final[dict[str, str]] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/compass": "sensor_msgs/msg/Imu",
    "/fix": "sensor_msgs/msg/NavSatFix",
    "/omni/bearings": "mssr_msgs/msg/LandmarkBearingArray",
    "/odometry/filtered": "nav_msgs/msg/Odometry",
}
#: settings ``--config`` may change (the filter's tuning, not the robot's geometry)
TUNABLE: Final = ("delta", "r33_window", "r33_floor", "r33_reference", "adaptive_r33",
                  "fixed_r33", "gps_variance", "compass_std")
#: the quantisation of the compass's 0.1 deg bearings, as a variance, rad^2
_QUANTISATION: Final = math.radians(0.1) ** 2 / 12.0


@dataclass(frozen=True)
class FusionSettings:
    """Everything the estimator of a recorded run was built with (units: m, rad).

    Attributes:
        pose0: initial pose (x, y, theta). P0: its (3, 3) covariance, rows.
        wheelbase: m. delta: Q factor, eq. (12).
        r33_window, r33_floor (rad^2), r33_reference: the adaptive compass variance.
        adaptive_r33: False: every compass update uses ``fixed_r33`` (rad^2).
        gps_variance: variance of each GPS coordinate, m^2 (0: fixes are not fused).
        gps_datum: (lat deg, lon deg, h m) of the ENU origin (None: the first fused fix).
        gps_mount: the antenna's (x, y) in base_link, m.
        wheel_radius: m. ticks_per_rev, gear_ratio: encoder counts per wheel revolution =
            ticks_per_rev * gear_ratio.
        joints: the /joint_states names of the (right, left) wheels.
        landmarks: the known landmarks (label, x m, y m) whose bearings update the EKF.
        producer: what recorded it (``mssr run``, ``mssr demo``, ...).
    """

    pose0: tuple[float, float, float]
    P0: tuple[tuple[float, ...], ...]
    wheelbase: float
    delta: float
    r33_window: int
    r33_floor: float
    r33_reference: str = "odometry"
    adaptive_r33: bool = True
    fixed_r33: float = 0.0
    gps_variance: float = 0.0
    gps_datum: tuple[float, float, float] | None = None
    gps_mount: tuple[float, float] = (0.0, 0.0)
    wheel_radius: float = 0.05
    ticks_per_rev: int = 500
    gear_ratio: float = 1.0
    joints: tuple[str, str] = ("right_wheel_joint", "left_wheel_joint")
    landmarks: tuple[tuple[str, float, float], ...] = ()
    producer: str = field(default="")

    @property
    def counts_per_rad(self) -> float:
        """Encoder counts per radian of wheel rotation."""
        return self.ticks_per_rev * self.gear_ratio / (2.0 * math.pi)

    def to_json(self) -> str:
        """JSON text (exact: floats as their shortest repr)."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, data: Mapping[str, Any], where: str = "") -> FusionSettings:
        """Inverse of :meth:`to_json` (a parsed object); ConfigurationError naming a bad key."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigurationError(f"{where}: unknown fusion settings {unknown}")
        kw: dict[str, Any] = {}
        for k, v in data.items():
            kw[k] = _tuples(v)
        try:
            s = cls(**kw)
            s.fusion()
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"{where}: bad fusion settings ({exc})") from None
        return s

    def fusion(self) -> Any:
        """A fresh :class:`~mssr.fusion.pipeline.Fusion` with these settings."""
        from mssr.fusion.pipeline import Fusion

        f = Fusion(self.pose0, wheelbase=self.wheelbase, delta=self.delta,
                   r33_window=self.r33_window, r33_floor=self.r33_floor,
                   r33_reference=self.r33_reference)
        f.ekf.reset(np.array(self.pose0, dtype=np.float64), np.array(self.P0, dtype=np.float64))
        return f

    def metadata(self) -> dict[str, dict[str, str]]:
        """The recording's metadata record for these settings."""
        return {FUSION_METADATA: {"json": self.to_json()}}


def _tuples(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_tuples(x) for x in v)
    return v


def load_overrides(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Fusion settings to change, from a TOML file: keys of :data:`TUNABLE` at the top
    level, in a ``[fusion]`` table, or in a robot config's ``[noise]`` table
    (``compass_std``, rad, sets ``r33_floor`` and ``fixed_r33`` unless they are given).

    Raises:
        ConfigurationError: the file does not parse, or a key is not a tunable setting.
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigurationError(f"--config {name!r} does not exist") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"--config {name!r}: {exc}") from None
    table: dict[str, Any] = {}
    for key in ("fusion", "noise"):
        sub = data.get(key)
        if isinstance(sub, dict):
            table.update(sub)
    table.update({k: v for k, v in data.items() if not isinstance(v, dict)})
    for k in table:
        if k not in TUNABLE:
            raise ConfigurationError(
                f"--config {name!r}: {k!r} is not a fusion setting (one of "
                f"{', '.join(TUNABLE)})")
    return table


def _settings_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Overrides as :class:`FusionSettings` fields (``compass_std`` m -> ``r33_floor`` and
    ``fixed_r33``: its square plus the compass's quantisation, as the runtime sets them)."""
    out = {k: v for k, v in overrides.items() if k != "compass_std"}
    if "compass_std" in overrides:
        try:
            floor = float(overrides["compass_std"]) ** 2 + _QUANTISATION
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"compass_std must be a number, got {overrides['compass_std']!r}") from None
        out.setdefault("r33_floor", floor)
        out.setdefault("fixed_r33", floor)
    return out


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """The replayed estimate beside the recorded one.

    Attributes:
        settings: the settings replayed with.
        replayed: (N, 3) poses after each cycle, m and rad.
        recorded: (N, 3) the recording's ``/odometry/filtered`` poses.
        stamps_ns: (N,) their log times, ns.
        covariances: (N, 3, 3) the replayed covariances.
    """

    settings: FusionSettings
    replayed: npt.NDArray[np.float64]
    recorded: npt.NDArray[np.float64]
    stamps_ns: npt.NDArray[np.int64]
    covariances: npt.NDArray[np.float64]

    @property
    def max_position_diff(self) -> float:
        """Largest distance between replayed and recorded positions, m."""
        if not len(self.replayed):
            return 0.0
        d = self.replayed[:, :2] - self.recorded[:, :2]
        return float(np.max(np.hypot(d[:, 0], d[:, 1])))

    @property
    def max_heading_diff(self) -> float:
        """Largest heading difference, rad."""
        if not len(self.replayed):
            return 0.0
        d = np.angle(np.exp(1j * (self.replayed[:, 2] - self.recorded[:, 2])))
        return float(np.max(np.abs(d)))

    def text(self) -> str:
        """Two lines: cycles and the largest differences."""
        return (f"replayed {len(self.replayed)} cycles ({self.settings.producer or 'recording'})"
                f"\nlargest difference from the recorded /odometry/filtered: position "
                f"{self.max_position_diff:.3g} m, heading {self.max_heading_diff:.3g} rad")


def _settings(rec: RecordingFile) -> FusionSettings:
    data = rec.json_metadata(FUSION_METADATA)
    if data is None:
        raise ConfigurationError(
            f"{rec.path!r} has no {FUSION_METADATA!r} metadata (not recorded by mssr run or "
            "mssr demo): nothing says how to replay it")
    return FusionSettings.from_json(data, f"{rec.path!r}")


def replay_recording(
    path: str | os.PathLike[str],
    *,
    overrides: Mapping[str, Any] | None = None,
    record: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
) -> ReplayResult:
    """Feed a recording's sensor topics through its fusion (see the module docstring).

    Args:
        path: the ``.mcap`` recording.
        overrides: fusion settings to change (:data:`TUNABLE` keys).
        record: write a new recording here: every message copied, ``/odometry/filtered``
            and ``/tf`` from the replayed estimate.
        overwrite: replace an existing ``record`` file.

    Raises:
        ConfigurationError: not an MCAP recording, no ``mssr/fusion`` metadata, a needed
            topic missing or of another type, a bad override.
    """
    from mssr.fusion.geodesy import GpsPositionConverter
    from mssr.kinematics import DiffDriveGeometry
    from mssr.messages import Header, NavSatFix, NavSatStatus

    rec = RecordingFile(path)
    info = rec.info()
    settings = _settings(rec)
    if overrides:
        bad = sorted(set(overrides) - set(TUNABLE))
        if bad:
            raise ConfigurationError(f"not tunable fusion settings: {bad}")
        settings = FusionSettings.from_json(
            {**json.loads(settings.to_json()), **_settings_overrides(overrides)}, "--config")
    for topic in ("/joint_states", "/odometry/filtered"):
        if info.topic(topic) is None:
            raise ConfigurationError(f"{rec.path!r} has no {topic} topic: nothing to replay")
    for ti in info.topics:
        want = REPLAY_TOPICS.get(ti.topic)
        if want is not None and ti.type != want:
            raise ConfigurationError(f"{rec.path!r}: topic {ti.topic} has type {ti.type}, "
                                     f"expected {want}")
    fusion = settings.fusion()
    geo = DiffDriveGeometry(wheel_radius=settings.wheel_radius, wheelbase=settings.wheelbase,
                            ticks_per_rev=settings.ticks_per_rev,
                            gear_ratio=settings.gear_ratio)
    conv = GpsPositionConverter(settings.gps_datum)
    gps_r = np.eye(2) * settings.gps_variance if settings.gps_variance > 0 else None
    mx, my = settings.gps_mount
    right_name, left_name = settings.joints
    cpr = settings.counts_per_rad
    landmarks = {label: (x, y) for label, x, y in settings.landmarks}
    prev: tuple[int, int] | None = None
    joint_seen = False
    replayed: list[tuple[float, float, float]] = []
    recorded: list[tuple[float, float, float]] = []
    stamps: list[int] = []
    covs: list[npt.NDArray[np.float64]] = []
    writer = None
    if record is not None:
        from mssr.record.writer import Recorder

        writer = Recorder(record, overwrite=overwrite, metadata=settings.metadata())
    try:
        topics = None if writer is not None else list(REPLAY_TOPICS)
        for m in rec.messages(topics):
            msg = m.msg
            if m.topic == "/joint_states":
                names = list(msg.name)
                try:
                    ir, il = names.index(right_name), names.index(left_name)
                except ValueError:
                    raise ConfigurationError(
                        f"{rec.path!r}: /joint_states at {m.log_time_ns} ns names {names}, "
                        f"not the wheels {settings.joints}") from None
                right = round(float(msg.position[ir]) * cpr)
                left = round(float(msg.position[il]) * cpr)
                if prev is not None:
                    d_right, d_left = geo.increments(prev[1], prev[0], left, right, 64)
                    fusion.predict(d_right, d_left)
                prev = (right, left)
                joint_seen = True
            elif m.topic == "/compass":
                q = msg.orientation
                yaw = quaternion_yaw(q.x, q.y, q.z, q.w)
                if settings.adaptive_r33:
                    fusion.update_compass(yaw)
                else:
                    fusion.ekf.update_heading(yaw, settings.fixed_r33)
            elif m.topic == "/fix":
                if gps_r is not None and int(msg.status.status) != NavSatStatus.STATUS_NO_FIX:
                    fix = NavSatFix(
                        Header(m.log_time_ns, msg.header.frame_id),
                        NavSatStatus(int(msg.status.status)), float(msg.latitude),
                        float(msg.longitude), float(msg.altitude),
                        np.asarray(msg.position_covariance, dtype=np.float64).reshape(3, 3))
                    if fix.has_fix:
                        z, _ = conv(fix)
                        th = fusion.pose[2]
                        zb = np.array([z[0] - (math.cos(th) * mx - math.sin(th) * my),
                                       z[1] - (math.sin(th) * mx + math.cos(th) * my)])
                        fusion.ekf.update_position(zb, gps_r)
            elif m.topic == "/omni/bearings":
                for b in msg.bearings:
                    xy = landmarks.get(str(b.label))
                    if xy is not None:
                        fusion.ekf.update_bearing(float(b.bearing), float(b.variance), xy)
            elif m.topic == "/odometry/filtered":
                p = msg.pose.pose
                recorded.append((float(p.position.x), float(p.position.y),
                                 quaternion_yaw(p.orientation.x, p.orientation.y,
                                                p.orientation.z, p.orientation.w)))
                pose = fusion.pose
                replayed.append(pose)
                stamps.append(m.log_time_ns)
                P = np.array(fusion.ekf.P, dtype=np.float64)
                covs.append(P)
                if not joint_seen:  # no board poll this cycle: the next is a new baseline
                    prev = None
                joint_seen = False
                if writer is not None:
                    from mssr.record import convert

                    t = m.log_time_ns
                    tw = msg.twist.twist
                    writer.write(m.topic, m.type, convert.odometry(
                        t, pose, covariance=P, v=float(tw.linear.x),
                        omega=float(tw.angular.z), frame_id=msg.header.frame_id,
                        child_frame_id=msg.child_frame_id), t)
                    writer.write("/tf", "tf2_msgs/msg/TFMessage", tf_message(
                        t, [(ODOM_FRAME, BASE_FRAME, pose[0], pose[1], 0.0, pose[2])]), t)
                continue
            if writer is not None and m.topic != "/tf":  # /tf: the estimate's, rewritten
                writer.write(m.topic, m.type, m.data, m.log_time_ns)
    finally:
        if writer is not None:
            writer.close()
    n = len(replayed)
    return ReplayResult(
        settings=settings,
        replayed=np.array(replayed, dtype=np.float64).reshape(n, 3),
        recorded=np.array(recorded, dtype=np.float64).reshape(n, 3),
        stamps_ns=np.array(stamps, dtype=np.int64),
        covariances=np.array(covs, dtype=np.float64).reshape(n, 3, 3),
    )

