"""The experiment's recording (``mssr demo --record FILE.mcap``) and live view.

:func:`write_experiment` writes a :class:`~mssr.experiment.Recording` (every
measurement the experiment's fusion consumed, with the truth) as a ROS 2 MCAP recording. It
runs the recording's own :class:`~mssr.fusion.pipeline.Fusion` step by step while writing
(the fusion is deterministic: the same estimates as the run, now with their covariances),
in the order it consumes them: ``/joint_states`` (the unwrapped encoder counts as wheel
angles), ``/compass`` (when the step had one), ``/fix`` (the step's ENU fix as latitude and
longitude about :data:`GPS_DATUM`), then ``/odom``, ``/odometry/filtered``, ``/tf``,
``/ground_truth``; ``/scan`` and the sonars ``/sonar/<n>`` where the step had them.

Stamps: the step's simulated time plus ``time_offset_ns`` (default: the wall clock when the
file is written, so tools show a real date).

``mssr demo`` (``--source devices``) records the run itself through the runtime's publisher
(:class:`mssr.record.RuntimePublisher`, the topics and frames of ``mssr run``) and adds the
``mssr/experiment`` record at the end (:func:`experiment_metadata`); this module's
:func:`write_experiment` writes ``--source inprocess`` runs and ``mssr replay --record``.

The file also holds, in the ``mssr/experiment`` metadata record (JSON), the experiment's
settings and the measurement table its fusion consumed, exactly (times, encoder counts,
compass headings, GPS fixes, truth, path), with the log time of each row's messages and
which ``/scan`` message each kept scan is: :func:`read_experiment` gives the
:class:`~mssr.experiment.Recording` back, so ``mssr replay`` scores a demo run bit for
bit as the run did (the ROS 2 topics carry the headings as quaternions, whose yaw comes
back to the last bit only almost always).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

from mssr.record.replay import FusionSettings
from mssr.record.types import BASE_FRAME, ODOM_FRAME
from mssr.record.writer import Recorder

if TYPE_CHECKING:
    from mssr.control.source import Reading
    from mssr.experiment import ExperimentConfig, Recording
    from mssr.fusion.pipeline import FusionStep

__all__ = [
    "EXPERIMENT_METADATA",
    "GPS_DATUM",
    "ExperimentFile",
    "ExperimentLive",
    "chain",
    "experiment_metadata",
    "experiment_settings",
    "read_experiment",
    "write_experiment",
]

#: the ENU origin the experiment's fixes are given in (that of the simulated GPS), deg, m
GPS_DATUM: Final = (48.1371, 11.5754, 520.0)
#: the metadata record holding the experiment's settings and exact measurement table
EXPERIMENT_METADATA: Final = "mssr/experiment"
#: the Recording arrays kept exactly in that record (the laser and sonars are the topics)
_EXACT = ("t", "ticks_left", "ticks_right", "compass_yaw", "gps_xy", "truth", "laser_steps",
          "laser_angles", "path_points")
_JOINTS = ("right_wheel_joint", "left_wheel_joint")
#: the sonars' limits when a recording does not say (the MSSR's SRF sonars), m and rad
_SONAR_LIMITS = (0.04, 4.0, math.radians(30.0))


@dataclass(frozen=True)
class ExperimentFile:
    """What :func:`read_experiment` finds: the ``recording`` and the ``time_offset_ns`` its
    stamps carry (simulated time + offset = the file's clock)."""

    recording: Recording
    time_offset_ns: int


def read_experiment(path: str | os.PathLike[str]) -> ExperimentFile | None:
    """The :class:`~mssr.experiment.Recording` a :func:`write_experiment` file holds
    (None when it holds none: another producer): the settings and the measurements the
    fusion consumed exactly (``mssr/experiment`` metadata, so a replay scores the run bit
    for bit), the laser scans and sonars from ``/scan`` and ``/sonar/<n>`` (float32).

    Raises:
        ConfigurationError: not an MCAP recording, or a damaged ``mssr/experiment`` record.
    """
    from mssr.errors import ConfigurationError
    from mssr.experiment import ExperimentConfig, Recording
    from mssr.record.reader import RecordingFile

    f = RecordingFile(path)
    data = f.json_metadata(EXPERIMENT_METADATA)
    if data is None:
        return None
    arrays: dict[str, Any]
    try:
        offset = int(data["time_offset_ns"])
        arrays = {name: np.array(data[name], dtype=np.int64 if name.startswith(
            ("ticks", "laser_steps")) else np.float64) for name in _EXACT}
        n, width = arrays["t"].shape[0], int(data["sonars"])
        arrays["gps_xy"] = arrays["gps_xy"].reshape(n, 2)
        arrays["truth"] = arrays["truth"].reshape(n, 3)
        arrays["path_points"] = arrays["path_points"].reshape(-1, 2)
        config = ExperimentConfig.from_dict(data["config"])
        p = data["pose0"]
        pose0 = (float(p[0]), float(p[1]), float(p[2]))
        meta = dict(data["meta"])
        # the log time of each row's messages (else: its time) and the /scan message each
        # kept scan is (else: every one, in order)
        stamps = [int(v) for v in data.get("stamps_ns", [round(float(t) * 1e9)
                                                         for t in arrays["t"]])]
        wanted = data.get("laser_scans")
        picks = None if wanted is None else [int(i) for i in wanted]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ConfigurationError(
            f"{f.path!r}: damaged {EXPERIMENT_METADATA!r} metadata ({exc!r})") from None
    every: list[npt.NDArray[np.float64]] = []
    sonar = np.full((n, width), np.nan)
    step_of = {stamp + offset: k for k, stamp in enumerate(stamps)}
    for m in f.messages(["/scan", *(f"/sonar/{i}" for i in range(width))]):
        if m.topic == "/scan":
            every.append(np.asarray(m.msg.ranges, dtype=np.float64))
            continue
        k = step_of.get(m.log_time_ns)
        if k is not None:
            sonar[k, int(m.topic.rsplit("/", 1)[1])] = float(m.msg.range)
    scans = every if picks is None else [every[i] for i in picks if 0 <= i < len(every)]
    beams = arrays["laser_angles"].shape[0]
    if len(scans) != arrays["laser_steps"].shape[0] or any(len(r) != beams for r in scans):
        why = "" if f.problem is None else f" (the file is incomplete: {f.problem})"
        raise ConfigurationError(
            f"{f.path!r}: /scan holds {len(scans)} scans, the experiment "
            f"{arrays['laser_steps'].shape[0]} of {beams} beams{why}")
    return ExperimentFile(Recording(
        config=config, pose0=pose0,
        laser_ranges=np.array(scans, dtype=np.float64).reshape(len(scans), beams),
        sonar=sonar, meta=meta, **arrays), offset)


def experiment_settings(config: ExperimentConfig, pose0: tuple[float, float, float],
                        producer: str = "mssr demo") -> FusionSettings:
    """The fusion settings of an experiment run with ``config`` from ``pose0``."""
    c = config
    f = c.fusion(pose0)
    P0 = np.array(f.ekf.P, dtype=np.float64)
    return FusionSettings(
        pose0=pose0, P0=tuple(tuple(float(v) for v in row) for row in P0),
        wheelbase=c.wheelbase, delta=c.delta, r33_window=c.r33_window,
        r33_floor=c.r33_floor, r33_reference=c.r33_reference, adaptive_r33=True,
        fixed_r33=c.r33_floor, gps_variance=c.gps_variance or 0.0, gps_datum=GPS_DATUM,
        gps_mount=(0.0, 0.0), wheel_radius=c.wheel_radius, ticks_per_rev=c.ticks_per_rev,
        gear_ratio=c.gear_ratio, joints=_JOINTS, producer=producer,
    )


def experiment_metadata(rec: Recording, time_offset_ns: int, *,
                        stamps_ns: Sequence[int] | None = None,
                        laser_scans: Sequence[int] | None = None) -> dict[str, str]:
    """The ``mssr/experiment`` metadata record of ``rec``: its settings and exact table.

    Args:
        rec: the run's recording.
        time_offset_ns: what the file adds to a stamp to make its log time, ns.
        stamps_ns: each row's stamp in the file, ns (None: ``round(t * 1e9)``).
        laser_scans: for each kept scan, the index of its message among the file's
            ``/scan`` messages (None: the file holds exactly the kept scans).
    """
    data: dict[str, Any] = {
        "config": rec.config.to_dict(), "pose0": list(rec.pose0), "meta": rec.meta,
        "sonars": int(rec.sonar.shape[1]), "time_offset_ns": int(time_offset_ns),
        **{name: np.asarray(getattr(rec, name)).tolist() for name in _EXACT}}
    if stamps_ns is not None:
        if len(stamps_ns) != len(rec):
            raise ValueError(f"{len(stamps_ns)} stamps for {len(rec)} rows")
        data["stamps_ns"] = [int(v) for v in stamps_ns]
    if laser_scans is not None:
        data["laser_scans"] = [int(i) for i in laser_scans]
    return {"json": json.dumps(data)}


def write_experiment(
    rec: Recording,
    path: str | os.PathLike[str],
    *,
    time_offset_ns: int | None = None,
    overwrite: bool = False,
    producer: str = "mssr demo",
) -> FusionSettings:
    """Write ``rec`` as an MCAP recording at ``path`` (see the module docstring); returns
    the settings stored in it."""
    from mssr.drivers.board.regmap import SONAR_MOUNTS
    from mssr.fusion.geodesy import LocalTangentPlane
    from mssr.kinematics import DiffDriveGeometry
    from mssr.messages import (
        CovarianceType,
        Header,
        Heading,
        LaserScan,
        NavSatFix,
        NavSatStatus,
        RadiationType,
        Range,
        SonarSweep,
    )

    settings = experiment_settings(rec.config, rec.pose0, producer)
    offset = time.time_ns() if time_offset_ns is None else int(time_offset_ns)
    meta = settings.metadata()
    meta[EXPERIMENT_METADATA] = experiment_metadata(rec, offset)
    c = rec.config
    geo = c.geometry
    bits = c.encoder_bits
    fusion = c.fusion(rec.pose0)
    k_rad = 2.0 * math.pi / (c.ticks_per_rev * c.gear_ratio)
    laser_at = {int(s): i for i, s in enumerate(rec.laser_steps)}
    angles = rec.laser_angles
    lo, hi, fov = _SONAR_LIMITS
    plane = LocalTangentPlane(*GPS_DATUM)
    with Recorder(path, time_offset_ns=offset, overwrite=overwrite, metadata=meta) as out:
        out.tf_static(0, [(BASE_FRAME, "laser", 0.0, 0.0, 0.0, 0.0),
                          (BASE_FRAME, "compass", 0.0, 0.0, 0.0, 0.0),
                          (BASE_FRAME, "gps", 0.0, 0.0, 0.0, 0.0),
                          *((BASE_FRAME, m.name, m.x, m.y, 0.0, m.yaw)
                            for m in SONAR_MOUNTS)])
        counts = (int(rec.ticks_right[0]), int(rec.ticks_left[0]))
        prev = rec.reading(0)
        for k in range(len(rec)):
            r = rec.reading(k)
            t_ns = round(r.t * 1e9)
            if k > 0:
                counts = (counts[0] + DiffDriveGeometry.tick_delta(prev.ticks_right,
                                                                   r.ticks_right, bits),
                          counts[1] + DiffDriveGeometry.tick_delta(prev.ticks_left,
                                                                   r.ticks_left, bits))
            out.joint_states(t_ns, _JOINTS, (counts[0] * k_rad, counts[1] * k_rad))
            if k in laser_at and angles.shape[0] > 1:
                out.scan(LaserScan(
                    Header(t_ns, "laser"), float(angles[0]), float(angles[-1]),
                    float(angles[1] - angles[0]), 0.0, c.dt, 0.0, 80.0,
                    rec.laser_ranges[laser_at[k]]))
            if rec.sonar.shape[1] and np.isfinite(rec.sonar[k]).any():
                out.sonar(SonarSweep(Header(t_ns, BASE_FRAME), tuple(
                    Range(Header(t_ns, SONAR_MOUNTS[i].name), RadiationType.ULTRASOUND, fov,
                          lo, hi, float(d)) for i, d in enumerate(rec.sonar[k])), k, False))
            if k == 0:
                prev = r
                continue
            d_right, d_left = geo.increments(prev.ticks_left, prev.ticks_right,
                                             r.ticks_left, r.ticks_right, bits)
            fusion.predict(d_right, d_left)
            if math.isfinite(r.compass_yaw):
                r33, _ = fusion.update_compass(r.compass_yaw)
                out.compass(Heading(Header(t_ns, "compass"), r.compass_yaw, r33))
            if r.gps_xy is not None:
                lat, lon, h = plane.to_geodetic(r.gps_xy[0], r.gps_xy[1], 0.0)
                out.fix(NavSatFix(Header(t_ns, "gps"), NavSatStatus.STATUS_FIX, float(lat),
                                  float(lon), float(h), np.eye(3) * (c.gps_variance or 1.0),
                                  CovarianceType.COVARIANCE_TYPE_APPROXIMATED))
                fusion.update_position(r.gps_xy)
            out.odometry("/odom", t_ns, fusion.odometry)
            out.odometry("/odometry/filtered", t_ns, fusion.pose,
                         covariance=np.array(fusion.ekf.P, dtype=np.float64))
            x, y, th = fusion.pose
            out.tf(t_ns, [(ODOM_FRAME, BASE_FRAME, x, y, 0.0, th)])
            if r.truth is not None:
                out.odometry("/ground_truth", t_ns, r.truth, child_frame_id="base_link_truth")
            prev = r
    return settings


class ExperimentLive:
    """The experiment's steps on a live view while it runs (``mssr demo --live``): a
    progress callback ``(step, reading, fusion step)`` writing ``/joint_states``,
    ``/compass``, ``/scan``, ``/sonar/<n>``, ``/odom``, ``/odometry/filtered`` (the pose;
    the covariance is not part of a step), ``/tf`` and ``/ground_truth``, stamped with the
    simulated time plus the wall clock at the start.

    Args:
        recorder: the live view (and/or file) to write to.
        config: the experiment's settings (geometry, laser).
        laser_angles: the scans' beam angles in the robot frame, rad (None, or not as many
            as a scan's ranges: the scan spans 180 deg, -pi/2 to pi/2, as the experiment's).
    """

    def __init__(self, recorder: Recorder, config: ExperimentConfig,
                 laser_angles: npt.NDArray[np.float64] | None = None) -> None:
        self.recorder = recorder
        self.config = config
        self.laser_angles = laser_angles
        self._offset = time.time_ns()
        self._k_rad = 2.0 * math.pi / (config.ticks_per_rev * config.gear_ratio)
        self._started = False

    def __call__(self, k: int, r: Reading, st: FusionStep) -> None:
        """Publish step ``k``."""
        from mssr.messages import Header, Heading, LaserScan

        out = self.recorder
        t = round(r.t * 1e9) + self._offset - out.time_offset_ns
        if not self._started:
            out.tf_static(t, [(BASE_FRAME, "laser", 0.0, 0.0, 0.0, 0.0),
                              (BASE_FRAME, "compass", 0.0, 0.0, 0.0, 0.0)])
            self._started = True
        out.joint_states(t, _JOINTS, (r.ticks_right * self._k_rad, r.ticks_left * self._k_rad))
        if math.isfinite(r.compass_yaw):
            out.compass(Heading(Header(t, "compass"), r.compass_yaw,
                                st.r33 if math.isfinite(st.r33) else 0.0))
        a = self.laser_angles
        if r.laser is not None and (a is None or a.shape[0] != len(r.laser)):
            a = np.linspace(-0.5 * math.pi, 0.5 * math.pi, len(r.laser))
        if r.laser is not None and a is not None and a.shape[0] > 1:
            out.scan(LaserScan(Header(t, "laser"), float(a[0]), float(a[-1]),
                               float(a[1] - a[0]), 0.0, self.config.dt, 0.0, 80.0,
                               np.asarray(r.laser, dtype=np.float32)))
        out.odometry("/odom", t, st.odometry)
        out.odometry("/odometry/filtered", t, st.ekf)
        out.tf(t, [(ODOM_FRAME, BASE_FRAME, st.ekf[0], st.ekf[1], 0.0, st.ekf[2])])
        if r.truth is not None:
            out.odometry("/ground_truth", t, r.truth, child_frame_id="base_link_truth")


def chain(*callbacks: Callable[..., Any] | None) -> Callable[..., None] | None:
    """One callback calling each of ``callbacks`` that is not None, in order (None when
    there is none)."""
    live = [c for c in callbacks if c is not None]
    if not live:
        return None

    def call(*args: Any) -> None:
        for c in live:
            c(*args)

    return call
