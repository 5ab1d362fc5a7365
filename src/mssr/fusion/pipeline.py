"""The paper's estimator as one pipeline: odometry, the EKF with the compass, adaptive r33.

:class:`Fusion` advances two estimators by each step's wheel increments: odometry alone
(equations (3)-(5), :func:`~mssr.kinematics.integrate_odometry`) and the EKF (7)-(11)
(:class:`~mssr.fusion.DiffDriveEKF`), whose heading is updated with the compass at the
variance r33 of equation (13) (:class:`~mssr.fusion.AdaptiveR33`), and optionally its
position with GPS fixes. A live loop and a replay of recorded measurements use the same
object, so a replay gives bit-identical estimates.

A loop calls :meth:`Fusion.step` with everything of one period, or the parts in order:
:meth:`Fusion.predict`, then :meth:`Fusion.update_compass` and
:meth:`Fusion.update_position` with what arrived.

Units: metres, radians, REP-103.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mssr._validate import check_choice, check_positive
from mssr.fusion.ekf import DiffDriveEKF
from mssr.fusion.noise import AdaptiveR33
from mssr.kinematics import integrate_odometry

__all__ = ["R33_REFERENCES", "Fusion", "FusionStep"]

#: what eq. (13) compares the compass with: the encoders' heading (the paper) or the
#: EKF's predicted heading
R33_REFERENCES = ("odometry", "prediction")

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class FusionStep:
    """One step's estimates.

    Attributes:
        odometry: pose (x, y, theta) from odometry alone, m and rad.
        ekf: the EKF's pose after the step's updates, m and rad.
        r33: compass variance used, rad^2 (NaN: no compass this step).
        accepted: the compass update passed the EKF's gate.
    """

    odometry: Pose
    ekf: Pose
    r33: float
    accepted: bool


class Fusion:
    """Odometry and the EKF with compass, advanced one measurement step at a time.

    Each step integrates the wheel increments (odometry alone), predicts the EKF with them
    (Q from ``delta``, eq. (12)) and, when a compass heading is present, updates the EKF
    heading with variance r33 from :class:`AdaptiveR33` fed with the compass and the
    encoder (odometry) headings, as in eq. (13) (or, with ``r33_reference="prediction"``,
    the EKF's predicted heading). With ``gps_variance`` set (m^2) a GPS fix updates the
    position; with None fixes are ignored.

    Args:
        pose0: initial pose (x, y, theta), m and rad, known to both estimators.
        wheelbase: L, m.
        delta: Q factor, eq. (12).
        r33_window: samples in the r33 mean.
        r33_floor: lower bound of r33, rad^2.
        r33_reference: ``"odometry"`` or ``"prediction"``.
        p0_std: initial standard deviations of (x, y, theta), m, m, rad.
        gps_variance: variance of each GPS coordinate, m^2 (None: do not fuse GPS).
    """

    def __init__(
        self,
        pose0: tuple[float, float, float],
        *,
        wheelbase: float,
        delta: float,
        r33_window: int,
        r33_floor: float,
        r33_reference: str = "odometry",
        p0_std: tuple[float, float, float] = (0.001, 0.001, 0.001),
        gps_variance: float | None = None,
    ) -> None:
        check_choice(r33_reference, "r33_reference", R33_REFERENCES)
        self._use_prediction = r33_reference == "prediction"
        self.wheelbase = float(wheelbase)
        self._odo = np.array(pose0, dtype=np.float64)
        p0 = np.diag(np.square(np.asarray(p0_std, dtype=np.float64)))
        self.ekf = DiffDriveEKF(wheelbase=wheelbase, delta=delta, x0=self._odo.copy(), P0=p0)
        self.r33 = AdaptiveR33(r33_window, r33_floor)
        self.gps_r = (
            None if gps_variance is None
            else np.eye(2) * check_positive(gps_variance, "gps_variance")
        )
        self._dr = np.zeros(1)
        self._dl = np.zeros(1)

    @property
    def odometry(self) -> Pose:
        """The odometry-alone pose (x, y, theta), m and rad."""
        o = self._odo
        return float(o[0]), float(o[1]), float(o[2])

    @property
    def pose(self) -> Pose:
        """The EKF's pose (x, y, theta), m and rad."""
        x = self.ekf.x
        return float(x[0]), float(x[1]), float(x[2])

    def predict(self, d_right: float, d_left: float) -> None:
        """Advance both estimators by the wheel increments (right, left), m."""
        self._dr[0] = d_right
        self._dl[0] = d_left
        self._odo = integrate_odometry(self._odo, self._dr, self._dl, wheelbase=self.wheelbase)[0]
        self.ekf.predict(d_right, d_left)

    def update_compass(self, compass_yaw: float) -> tuple[float, bool]:
        """Fuse a compass heading, rad (NaN: none); returns (r33 used rad^2, accepted)."""
        if not math.isfinite(compass_yaw):
            return math.nan, False
        ref = float(self.ekf.x[2]) if self._use_prediction else float(self._odo[2])
        r33 = self.r33.update(compass_yaw, ref)
        return float(r33), bool(self.ekf.update_heading(compass_yaw, r33).accepted)

    def update_position(self, gps_xy: tuple[float, float] | None) -> None:
        """Fuse a GPS fix (east, north), m, when GPS fusion is on (else nothing)."""
        if gps_xy is not None and self.gps_r is not None:
            self.ekf.update_position(np.asarray(gps_xy, dtype=np.float64), self.gps_r)

    def step(
        self,
        d_right: float,
        d_left: float,
        compass_yaw: float,
        gps_xy: tuple[float, float] | None = None,
    ) -> FusionStep:
        """Predict by wheel increments (m); fuse the compass yaw (rad, NaN: none) and GPS."""
        self.predict(d_right, d_left)
        r33, accepted = self.update_compass(compass_yaw)
        self.update_position(gps_xy)
        return FusionStep(self.odometry, self.pose, r33, accepted)
