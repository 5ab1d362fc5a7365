"""Pose histories as a ROS 2 MCAP recording (``examples/mrclam.py``: a dataset's EKF, dead
reckoning and ground truth side by side in Foxglove)."""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from mssr.record.types import BASE_FRAME, ODOM_FRAME
from mssr.record.writer import Recorder

__all__ = ["write_poses"]


def write_poses(
    path: str | os.PathLike[str],
    series: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]],
    *,
    commands: tuple[npt.ArrayLike, npt.ArrayLike, npt.ArrayLike] | None = None,
    tf_from: str | None = "/odometry/filtered",
    overwrite: bool = False,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
) -> None:
    """Write pose histories as ``nav_msgs/Odometry`` topics (e.g. ``examples/mrclam.py``:
    ``/odometry/filtered`` the EKF, ``/odom`` dead reckoning, ``/ground_truth`` the motion
    capture), in time order across topics.

    Args:
        path: the ``.mcap`` file.
        series: topic -> (times (N,) in s of the recording's clock, e.g. UNIX time; poses
            (N, 3) x, y m, theta rad in the ``odom`` frame).
        commands: (times s, v m/s, omega rad/s) written as ``/cmd_vel``.
        tf_from: the topic whose poses also go to ``/tf`` (odom -> base_link), or None.
        overwrite: replace an existing file.
        metadata: MCAP metadata records.
    """
    events: list[tuple[int, int, str, tuple[float, float, float]]] = []
    for order, (topic, (times, poses)) in enumerate(series.items()):
        ts = np.asarray(times, dtype=np.float64).reshape(-1)
        ps = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if ts.shape[0] != ps.shape[0]:
            from mssr.errors import ConfigurationError

            raise ConfigurationError(f"{topic}: {ts.shape[0]} times but {ps.shape[0]} poses")
        for when, pose in zip(ts, ps, strict=True):
            events.append((round(float(when) * 1e9), order, topic,
                           (float(pose[0]), float(pose[1]), float(pose[2]))))
    cmd: list[tuple[int, int, str, tuple[float, float, float]]] = []
    if commands is not None:
        ct, cv, cw = (np.asarray(c, dtype=np.float64).reshape(-1) for c in commands)
        cmd = [(round(float(when) * 1e9), len(series), "/cmd_vel", (float(v), float(w), 0.0))
               for when, v, w in zip(ct, cv, cw, strict=True)]
    with Recorder(path, overwrite=overwrite, metadata=metadata) as out:
        for t, _order, topic, value in sorted(events + cmd, key=lambda e: (e[0], e[1])):
            if topic == "/cmd_vel":
                out.cmd_vel(t, value[0], value[1])
                continue
            child = "base_link_truth" if topic == "/ground_truth" else BASE_FRAME
            out.odometry(topic, t, value, child_frame_id=child)
            if topic == tf_from:
                out.tf(t, [(ODOM_FRAME, BASE_FRAME, value[0], value[1], 0.0, value[2])])
