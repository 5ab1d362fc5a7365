"""Scoring a run: :class:`Metrics` of each estimator against the truth, :class:`Tracking` of
the true trajectory against the planned path, and :class:`ExperimentResult` with its table."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError
from mssr.experiment.recording import Recording
from mssr.fusion.pipeline import FusionStep
from mssr.kinematics import wrap_angles

__all__ = ["Estimates", "ExperimentResult", "Metrics", "Tracking", "distance_to_path"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Estimates:
    """The estimators' outputs over a recording: (N+1, 3) poses, r33 and gate verdicts."""

    odometry: FloatArray
    ekf: FloatArray
    r33: FloatArray
    accepted: npt.NDArray[np.bool_]

    @classmethod
    def from_steps(
        cls, pose0: tuple[float, float, float], steps: Sequence[FusionStep]
    ) -> Estimates:
        """Row 0 the start pose (r33 NaN, not accepted), then one row per step."""
        n = len(steps) + 1
        odo = np.empty((n, 3))
        ekf = np.empty((n, 3))
        r33 = np.full(n, np.nan)
        acc = np.zeros(n, dtype=bool)
        odo[0] = ekf[0] = pose0
        for k, st in enumerate(steps, start=1):
            odo[k], ekf[k], r33[k], acc[k] = st.odometry, st.ekf, st.r33, st.accepted
        return cls(odo, ekf, r33, acc)



def distance_to_path(xy: FloatArray, points: FloatArray, *, closed: bool) -> FloatArray:
    """Distance of each of the (N, 2) positions to the polyline ``points`` (M, 2), m."""
    p = np.vstack([points, points[:1]]) if closed else points
    a = p[:-1]
    e = p[1:] - a
    len2 = np.sum(e * e, axis=1)
    best = np.full(xy.shape[0], np.inf)
    for start in range(0, xy.shape[0], 512):  # chunks bound the (chunk, M) temporaries
        q = xy[start : start + 512, None, :] - a[None, :, :]
        f = np.clip(np.sum(q * e[None], axis=2) / len2[None, :], 0.0, 1.0)
        d = q - f[:, :, None] * e[None]
        best[start : start + 512] = np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))
    return best


@dataclass(frozen=True)
class Tracking:
    """How closely the robot's true trajectory followed the path (Fig. 11), m."""

    rmse_m: float
    max_m: float

    @classmethod
    def compute(cls, rec: Recording) -> Tracking:
        """From the recording's truth and path."""
        d = distance_to_path(
            rec.truth[:, :2], rec.path_points, closed=bool(rec.meta.get("path_closed", False))
        )
        return cls(float(np.sqrt(np.mean(d * d))), float(np.max(d)))


@dataclass(frozen=True)
class Metrics:
    """Errors of one estimator against the truth (rows 1..N).

    Attributes:
        position_rmse_m: sqrt(mean(dx^2 + dy^2)), m.
        heading_rmse_rad: sqrt(mean(wrap(dtheta)^2)), rad.
        final_position_error_m: distance at the last step, m.
        x_rmse_m, y_rmse_m: per-axis RMSE, m.
        final_x_error_m, final_y_error_m: signed errors at the last step, m.
        final_heading_error_rad: wrapped signed heading error at the last step, rad.
    """

    position_rmse_m: float
    heading_rmse_rad: float
    final_position_error_m: float
    x_rmse_m: float
    y_rmse_m: float
    final_x_error_m: float
    final_y_error_m: float
    final_heading_error_rad: float

    @classmethod
    def compute(cls, estimate: FloatArray, truth: FloatArray) -> Metrics:
        """Metrics of ``estimate`` (N+1, 3) against ``truth`` (N+1, 3)."""
        e = estimate[1:] - truth[1:]
        if e.shape[0] == 0:
            raise ConfigurationError("a run needs at least one step to compute metrics")
        dth = wrap_angles(np.ascontiguousarray(e[:, 2]))
        return cls(
            position_rmse_m=float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
            heading_rmse_rad=float(np.sqrt(np.mean(dth**2))),
            final_position_error_m=float(math.hypot(e[-1, 0], e[-1, 1])),
            x_rmse_m=float(np.sqrt(np.mean(e[:, 0] ** 2))),
            y_rmse_m=float(np.sqrt(np.mean(e[:, 1] ** 2))),
            final_x_error_m=float(e[-1, 0]),
            final_y_error_m=float(e[-1, 1]),
            final_heading_error_rad=float(dth[-1]),
        )

    def to_dict(self) -> dict[str, float]:
        """The metrics as a dict of floats."""
        return asdict(self)


@dataclass(frozen=True)
class ExperimentResult:
    """A finished run: its recording, both estimators' outputs and their metrics."""

    recording: Recording
    estimates: Estimates
    odometry: Metrics
    ekf: Metrics
    wall_time_s: float = 0.0

    @property
    def tracking(self) -> Tracking:
        """How well the true trajectory followed the path."""
        return Tracking.compute(self.recording)

    @classmethod
    def from_estimates(
        cls, rec: Recording, est: Estimates, wall_time_s: float = 0.0
    ) -> ExperimentResult:
        """Score ``est`` against the recording's truth."""
        return cls(
            rec,
            est,
            Metrics.compute(est.odometry, rec.truth),
            Metrics.compute(est.ekf, rec.truth),
            wall_time_s,
        )

    def to_json_dict(self) -> dict[str, Any]:
        """``{"odometry": {...}, "ekf": {...}, "steps", "simulated_time_s", ...}``."""
        rec = self.recording
        return {
            "odometry": self.odometry.to_dict(),
            "ekf": self.ekf.to_dict(),
            "steps": len(rec) - 1,
            "simulated_time_s": float(rec.t[-1] - rec.t[0]),
            "source": rec.meta.get("source", "unknown"),
            "path": rec.meta.get("path", "unknown"),
            "completed": bool(rec.meta.get("completed", True)),
            "steer_by": rec.config.steer_by,
            "path_tracking": asdict(self.tracking),
            "seed": rec.config.seed,
        }

    def table(self) -> str:
        """A text table of RMSE and final errors of x, y, theta for both estimators."""
        rows = [
            ("position RMSE [m]", "position_rmse_m", 1.0),
            ("x RMSE [m]", "x_rmse_m", 1.0),
            ("y RMSE [m]", "y_rmse_m", 1.0),
            ("heading RMSE [deg]", "heading_rmse_rad", 180.0 / math.pi),
            ("final position error [m]", "final_position_error_m", 1.0),
            ("final x error [m]", "final_x_error_m", 1.0),
            ("final y error [m]", "final_y_error_m", 1.0),
            ("final heading error [deg]", "final_heading_error_rad", 180.0 / math.pi),
        ]
        out = [f"{'':28s}{'odometry':>12s}{'EKF':>12s}{'EKF/odo':>10s}"]
        for label, key, scale in rows:
            a = getattr(self.odometry, key) * scale
            b = getattr(self.ekf, key) * scale
            ratio = f"{abs(b) / abs(a):10.3f}" if a != 0 else f"{'-':>10s}"
            out.append(f"{label:28s}{a:12.4f}{b:12.4f}{ratio}")
        rec = self.recording
        tr = self.tracking
        out.append(
            f"true path vs planned (steered by {rec.config.steer_by}): RMS {tr.rmse_m:.4f} m, "
            f"max {tr.max_m:.4f} m"
        )
        out.append(
            f"{len(rec) - 1} steps of {rec.config.dt * 1e3:.0f} ms "
            f"({rec.t[-1] - rec.t[0]:.1f} s simulated, source {rec.meta.get('source', '?')}, "
            f"path {rec.meta.get('path', '?')}, seed {rec.config.seed})"
        )
        return "\n".join(out)

