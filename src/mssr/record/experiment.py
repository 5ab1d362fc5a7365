"""The experiment's recording (``mssr demo --record FILE.mcap``, ``examples/mrclam.py``).

:func:`write_experiment` writes a :class:`~mssr.sim.experiment.Recording` (every
measurement the experiment's fusion consumed, with the truth) as a ROS 2 MCAP recording. It
runs the recording's own :class:`~mssr.fusion.pipeline.Fusion` step by step while writing
(the fusion is deterministic: the same estimates as the run, now with their covariances),
in the order it consumes them: ``/joint_states`` (the unwrapped encoder counts as wheel
angles), ``/compass`` (when the step had one), ``/fix`` (the step's ENU fix as latitude and
longitude about :data:`GPS_DATUM`), then ``/odom``, ``/odometry/filtered``, ``/tf``,
``/ground_truth``; ``/scan`` and the sonars ``/sonar/<n>`` where the step had them.

Stamps: the step's simulated time plus ``time_offset_ns`` (default: the wall clock when the
file is written, so tools show a real date).
"""

from __future__ import annotations

import math
import os
import time
from typing import TYPE_CHECKING, Final

import numpy as np

from mssr.record.replay import FusionSettings
from mssr.record.types import BASE_FRAME, ODOM_FRAME
from mssr.record.writer import Recorder

if TYPE_CHECKING:
    from mssr.sim.experiment import Recording

__all__ = ["GPS_DATUM", "experiment_settings", "write_experiment"]

#: the ENU origin the experiment's fixes are given in (that of the simulated GPS), deg, m
GPS_DATUM: Final = (48.1371, 11.5754, 520.0)
_JOINTS = ("right_wheel_joint", "left_wheel_joint")
#: the sonars' limits when a recording does not say (the MSSR's SRF sonars), m and rad
_SONAR_LIMITS = (0.04, 4.0, math.radians(30.0))


def experiment_settings(rec: Recording, producer: str = "mssr demo") -> FusionSettings:
    """The fusion settings of an experiment recording."""
    c = rec.config
    f = c.fusion(rec.pose0)
    P0 = np.array(f.ekf.P, dtype=np.float64)
    return FusionSettings(
        pose0=rec.pose0, P0=tuple(tuple(float(v) for v in row) for row in P0),
        wheelbase=c.wheelbase, delta=c.delta, r33_window=c.r33_window,
        r33_floor=c.r33_floor, r33_reference=c.r33_reference, adaptive_r33=True,
        fixed_r33=c.r33_floor, gps_variance=c.gps_variance or 0.0, gps_datum=GPS_DATUM,
        gps_mount=(0.0, 0.0), wheel_radius=c.wheel_radius, ticks_per_rev=c.ticks_per_rev,
        gear_ratio=c.gear_ratio, joints=_JOINTS, producer=producer,
    )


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

    settings = experiment_settings(rec, producer)
    c = rec.config
    geo = c.geometry
    bits = c.encoder_bits
    fusion = c.fusion(rec.pose0)
    offset = time.time_ns() if time_offset_ns is None else int(time_offset_ns)
    k_rad = 2.0 * math.pi / (c.ticks_per_rev * c.gear_ratio)
    laser_at = {int(s): i for i, s in enumerate(rec.laser_steps)}
    angles = rec.laser_angles
    lo, hi, fov = _SONAR_LIMITS
    plane = LocalTangentPlane(*GPS_DATUM)
    with Recorder(path, time_offset_ns=offset, overwrite=overwrite,
                  metadata=settings.metadata()) as out:
        out.tf_static(0, [(BASE_FRAME, "laser", 0.0, 0.0, 0.0, 0.0),
                          (BASE_FRAME, "compass", 0.0, 0.0, 0.0, 0.0),
                          (BASE_FRAME, "gps", 0.0, 0.0, 0.0, 0.0)])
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
                    Range(Header(t_ns, f"sonar_{i}"), RadiationType.ULTRASOUND, fov, lo, hi,
                          float(d)) for i, d in enumerate(rec.sonar[k])), k, False))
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
