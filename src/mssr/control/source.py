"""What a control loop's measurement source hands out, and the protocol of a source.

:class:`Reading` is what the sensors report at the end of one step (raw encoder counters,
compass, GPS fix, laser scan, sonars); :class:`MeasurementSource` is the protocol of a
source that takes wheel speed commands and returns a reading per step (the experiment's
in-process simulation, :class:`mssr.experiment.InProcessSource`). A robot's drivers run
through :class:`mssr.robot.Runtime` (``mssr run``, and ``mssr demo`` on simulated devices).

Units: metres, seconds, radians, REP-103 (x east/forward, yaw counter-clockwise from east).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

__all__ = ["ENCODER_BITS", "MeasurementSource", "Reading"]

FloatArray = npt.NDArray[np.float64]

#: width of the MSSR motor controllers' encoder counters
ENCODER_BITS = 32


@dataclass(frozen=True)
class Reading:
    """What the sensors report at the end of one step.

    Attributes:
        t: time since the start, s.
        ticks_left, ticks_right: raw encoder counters (wrapping at the counter width).
        compass_yaw: heading from the compass, rad (REP-103), NaN when none was read.
        truth: the true (x, y, theta) at ``t``, m and rad, where a simulation knows it
            (for the metrics only; the fusion never sees it); None on a real robot.
        gps_xy: (east, north) position fix in the world frame, m, or None (no new fix).
        laser: ranges of a scan in the robot frame, m (+inf: no return), or None.
        sonar: the sonar ranges of the latest sweep, m (+inf: no echo), or None.
    """

    t: float
    ticks_left: int
    ticks_right: int
    compass_yaw: float
    truth: tuple[float, float, float] | None = None
    gps_xy: tuple[float, float] | None = None
    laser: FloatArray | None = None
    sonar: tuple[float, ...] | None = None


@runtime_checkable
class MeasurementSource(Protocol):
    """A robot plus its sensors as a control loop sees them.

    ``reset()`` returns the readings at t = 0 (the encoder baseline); each ``step(v_right,
    v_left)`` commands the wheel speeds (m/s) for one period, waits for its end and returns
    the readings then. ``laser_angles`` are the beam angles of a scan in the robot frame
    (rad) or None; ``encoder_bits`` the width of the encoder counters. ``close()`` stops
    the robot and releases what the source owns.
    """

    name: str
    laser_angles: FloatArray | None
    encoder_bits: int

    def reset(self) -> Reading: ...

    def step(self, v_right: float, v_left: float) -> Reading: ...

    def close(self) -> None: ...
