#!/usr/bin/env python3
"""Replay a UTIAS MRCLAM dataset through mssr's dead reckoning and EKF, score both.

The data
--------
The UTIAS Multi-Robot Cooperative Localization and Mapping dataset (K. Y. K. Leung et al.,
IJRR 30(8), 2011) has nine runs of five iRobot Create robots driving among 15 barcoded
landmark tubes in a 15 m x 8 m room. Each ``MRCLAM_DatasetN`` folder holds, per robot N:

- ``RobotN_Odometry.dat``: time (Unix s), forward speed v (m/s), yaw rate omega (rad/s) at
  67-100 Hz. These are the velocity *commands* the robot was sent, not measured wheel motion.
- ``RobotN_Measurement.dat``: time, barcode, range (m), bearing (rad) from the robot's
  camera. The second column is the barcode *read*; ``Barcodes.dat`` maps subject numbers
  (robots 1-5, landmarks 6-20) to barcodes. Sightings of other robots are skipped here
  (this replay localises against the landmark map only), and so are barcodes that are in no
  table (misreads).
- ``RobotN_Groundtruth.dat``: time, x, y, theta from a Vicon motion-capture system.
- ``Landmark_Groundtruth.dat``: subject, x, y (m) of each landmark (the known map).

The replay
----------
Time starts at the first odometry sample (the robot is parked until its first command) and
both estimators start from the ground-truth pose at that instant, the usual practice for this
dataset (should the Vicon track begin later, the replay starts where it begins, the robot
moving as its earlier commands make it). Each odometry row is a command held until the next
row (rows sharing a timestamp: the last one counts; over a gap in the log the last command
stays in force, as the Create keeps executing its last drive command).

- The robot's response: it follows a command ``response_delay_s`` = 0.1 s after the
  command's timestamp and approaches it as a first-order system with
  ``response_time_constant_s`` = 0.15 s (:func:`robot_response`), i.e. it is about 0.25 s
  behind its commands. Without this the predicted heading runs ahead of the robot by
  omega * 0.25 s (0.1 rad in a 0.4 rad/s turn) and good sightings fail the gate after turns.
- Dead reckoning: :func:`mssr.kinematics.integrate_velocity` over that response.
- EKF (default): :class:`mssr.fusion.CalibratingDiffDriveEKF`, the library's EKF with three
  odometry calibration states estimated online beside the pose: distance scale s, turn scale
  w and heading drift per metre k (priors 1 +- 0.1, 1 +- 0.1, 0 +- 0.1 rad/m; random walks of
  0.01 per sqrt(m) or sqrt(rad)). Every Create covers less than it is told (s 0.93-0.97 on
  dataset 6) and curves slightly (k -0.03 to -0.07 rad/m); the filter learns this while it
  sees landmarks and carries it through the stretches where it sees none.
- EKF with ``--no-calibration``: :class:`mssr.fusion.DiffDriveEKF`, the paper's 3-state
  filter, on the same inputs.
- Both filters take a twist (v, omega) held for dt as wheel increments
  dR = (v + omega L/2) dt, dL = (v - omega L/2) dt, with the covariance of (ds, dtheta)
  mapped through the same linear map, so the result does not depend on the wheelbase L;
  landmark rows go through ``update_landmark`` with its chi-square gate.
- Odometry and measurements are merged in time order: before each measurement the filter
  predicts exactly up to the measurement's time, then applies the landmark update with a
  chi-square gate.

The noise model (from the physics, not fitted to any dataset)
-----------------------------------------------------------
- Odometry: beyond the calibration, the Create follows commands only approximately
  (acceleration limits, its own wheel-speed loop, slip), so errors grow with the distance
  driven and the angle turned. Each is modelled as a random walk: the variance of a step's
  distance increment ds and heading increment dtheta is *proportional to the increment*
  (not to its square), so the accumulated uncertainty depends on how far the robot moved,
  not on the logging rate:
  var(ds) = 0.05^2 m * |ds|  (5 cm, 1 sigma, after 1 m),
  var(dtheta) = 0.1^2 rad * |dtheta| + 0.05^2 rad^2/m * |ds|  (0.1 rad after turning 1 rad,
  0.05 rad after driving 1 m straight). A parked robot (zero command) does not move.
- Odometry-log gaps: a command held longer than 0.1 s covers a gap in the log (the logs run
  at 67-100 Hz), during which commands may have been sent that were not recorded; the
  speed and yaw rate then get 0.02 m/s and 0.1 rad/s (1 sigma) of extra uncertainty,
  accumulated as sigma^2 * gap * dt.
- Camera, one frame: the range is estimated from the apparent size of a barcode of known
  dimensions, so its error is proportional to the range, about 5 %; the bearing comes from
  the barcode's image column on a 960-pixel-wide camera with a ~70 deg field of view (about
  1.3 mrad per pixel), and a few pixels of detection error plus the camera's mounting
  alignment give about 0.01 rad.
- Camera, as used: the camera sees the same barcode in several consecutive frames whose
  errors do not average out (same pixels, same calibration), while the filter treats every
  row as independent; so both figures are doubled: sigma_r = 0.10 * range, sigma_b = 0.02 rad.
- Gate: updates whose normalised innovation squared exceeds the 99 % chi-square quantile
  (2 degrees of freedom, 9.21) are rejected.
- Recovery: a filter whose pose is right rejects about 1 % of good rows; 10 rejections in a
  row, of at least 2 different landmarks, happen to it about never, but they are what a
  filter that has lost its pose (its covariance far smaller than its error, so that the gate
  shuts out the very sightings that would correct it) sees on every row. Then 1 m of
  position and 0.5 rad of heading uncertainty (1 sigma) are added to its covariance and the
  row is offered again; the next sightings pull it back. It does not happen on dataset 6
  (longest run of rejections: 4), so it changes nothing there; it is what keeps a filter
  started from a wrong pose, or lost in a run we have not seen, from staying lost.

Scoring
-------
Estimates are kept at every odometry time. They are linearly interpolated at each
ground-truth time inside the replayed interval (heading unwrapped before interpolating), and
the RMSE is taken over those times: position sqrt(mean(dx^2 + dy^2)) in m, heading
sqrt(mean(wrap(dtheta)^2)) in rad. ``accepted_fraction`` is the share of landmark
measurements in the interval that passed the gate.

Usage::

    python examples/mrclam.py                       # the excerpt shipped with mssr
    python examples/mrclam.py DATASET_DIR --robot 1
    python examples/mrclam.py DATASET_DIR --all --json
    python examples/mrclam.py DATASET_DIR --robot 3 --duration 60
    python examples/mrclam.py DATASET_DIR --robot 3 --start-error 0 0 2.5   # a lost start
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mssr.data import data_path
from mssr.errors import ConfigurationError, MssrError
from mssr.fusion import CalibratingDiffDriveEKF, DiffDriveEKF
from mssr.kinematics import integrate_velocity, wrap_angle, wrap_angles

FloatArray = NDArray[np.float64]

ROBOTS = (1, 2, 3, 4, 5)  # subject numbers of the robots; landmarks are 6-20

# iRobot Create wheel separation, m (used only to express twists as wheel increments: the
# replay's result is the same for any value).
WHEELBASE = 0.26


@dataclass(frozen=True)
class NoiseModel:
    """Odometry and camera noise (see the module docstring for the reasoning).

    Attributes:
        dist_var_per_m: variance of a distance increment per metre of it, m^2/m.
        heading_var_per_rad: variance of a heading increment per radian of it, rad^2/rad.
        heading_var_per_m: heading variance added per metre driven, rad^2/m.
        range_std_fraction: range standard deviation as a fraction of the range.
        bearing_std: bearing standard deviation, rad.
        gate_probability: chi-square gate of the landmark update (None: no gate).
        response_delay_s: dead time between a command's timestamp and the robot starting
            to follow it, s.
        response_time_constant_s: time constant of the robot's first-order approach to a
            commanded twist, s (0: it follows instantly).
        calibrate: estimate the odometry's distance scale, yaw-rate scale and heading drift
            per metre online (default, :class:`~mssr.fusion.CalibratingDiffDriveEKF`); False:
            the paper's 3-state :class:`~mssr.fusion.DiffDriveEKF`.
        scale_prior_std: prior standard deviation of the distance scale (mean 1).
        yaw_scale_prior_std: prior standard deviation of the yaw-rate scale (mean 1).
        drift_prior_std: prior standard deviation of the heading drift, rad/m (mean 0).
        scale_walk_var_per_m: random-walk variance of the distance scale per metre, 1/m.
        yaw_scale_walk_var_per_rad: random-walk variance of the yaw-rate scale per radian
            turned, 1/rad.
        drift_walk_var_per_m: random-walk variance of the heading drift per metre,
            rad^2/m^3.
        log_gap_s: a command held longer than this covers a gap in the odometry log, s.
        gap_speed_std, gap_yaw_rate_std: extra speed (m/s) and yaw-rate (rad/s) uncertainty
            over such a gap, 1 sigma.
        recovery_rejections: this many landmark rows rejected in a row, of at least
            ``recovery_landmarks`` different landmarks, mean the filter is lost (0: never).
        recovery_position_std, recovery_heading_std: the uncertainty then added to the
            pose, m and rad (1 sigma), before the row is offered again.
    """

    dist_var_per_m: float = 0.05**2
    heading_var_per_rad: float = 0.10**2
    heading_var_per_m: float = 0.05**2
    range_std_fraction: float = 0.10
    bearing_std: float = 0.02
    gate_probability: float | None = 0.99
    response_delay_s: float = 0.10
    response_time_constant_s: float = 0.15
    calibrate: bool = True
    scale_prior_std: float = 0.10
    yaw_scale_prior_std: float = 0.10
    drift_prior_std: float = 0.10
    scale_walk_var_per_m: float = 0.01**2
    yaw_scale_walk_var_per_rad: float = 0.01**2
    drift_walk_var_per_m: float = 0.01**2
    log_gap_s: float = 0.1
    gap_speed_std: float = 0.02
    gap_yaw_rate_std: float = 0.1
    recovery_rejections: int = 10
    recovery_landmarks: int = 2
    recovery_position_std: float = 1.0
    recovery_heading_std: float = 0.5

    def step(
        self,
        v: float,
        omega: float,
        dt: float,
        L: float,
        extra: tuple[float, float] = (0.0, 0.0),
    ) -> tuple[float, float, FloatArray]:
        """Wheel increments dR, dL (m) and their 2x2 covariance (m^2) for a twist (m/s, rad/s)
        held dt s on a wheelbase L m; ``extra`` adds to the variances of the distance (m^2)
        and of the heading change (rad^2), e.g. over a gap in the log."""
        ds = v * dt
        dth = omega * dt
        var_s, var_th = self.twist_covariance(ds, dth)
        var_s += extra[0]
        var_th += extra[1]
        # (dR, dL) = J (ds, dth) with J = [[1, L/2], [1, -L/2]];  Q = J diag(var_s, var_th) J^T
        half = 0.5 * L
        a = var_th * half * half
        Q = np.array([[var_s + a, var_s - a], [var_s - a, var_s + a]])
        return ds + half * dth, ds - half * dth, Q

    def twist_covariance(self, ds: float, dth: float) -> tuple[float, float]:
        """Variances of a distance increment ds (m^2) and a heading increment dth (rad^2)."""
        return (
            self.dist_var_per_m * abs(ds),
            self.heading_var_per_rad * abs(dth) + self.heading_var_per_m * abs(ds),
        )

    def measurement_covariance(self, rng: float) -> FloatArray:
        """R of a (range m, bearing rad) measurement, m^2 and rad^2."""
        sigma_r = self.range_std_fraction * rng
        return np.diag([sigma_r * sigma_r, self.bearing_std * self.bearing_std])


@dataclass(frozen=True)
class RobotLog:
    """One robot's files, sorted by time.

    Attributes:
        odometry: (N, 3) t s, v m/s, omega rad/s.
        measurements: (M, 4) t s, subject number, range m, bearing rad (landmarks only).
        ground_truth: (K, 4) t s, x m, y m, theta rad.
        landmarks: subject number -> (x, y) m.
        robot_sightings: rows that saw another robot (skipped).
        unknown_barcodes: rows whose barcode is in no table (skipped).
    """

    robot: int
    odometry: FloatArray
    measurements: FloatArray
    ground_truth: FloatArray
    landmarks: dict[int, tuple[float, float]]
    robot_sightings: FloatArray
    unknown_barcodes: FloatArray


@dataclass(frozen=True)
class ReplayResult:
    """Scores of one replay (RMSE in m and rad; times in s)."""

    robot: int
    duration_s: float
    dead_reckoning: tuple[float, float]
    ekf: tuple[float, float]
    landmark_measurements: int
    accepted: int
    robot_sightings: int
    unknown_barcodes: int
    run_time_s: float = 0.0
    recoveries: int = 0

    @property
    def accepted_fraction(self) -> float:
        """Share of landmark measurements that passed the gate (NaN if there were none)."""
        return (
            self.accepted / self.landmark_measurements if self.landmark_measurements else math.nan
        )

    def to_json(self) -> dict[str, Any]:
        """The result as a JSON-ready dictionary (NaN, i.e. nothing to score, becomes null)."""

        def num(value: float) -> float | None:
            return None if math.isnan(value) else value

        return {
            "robot": self.robot,
            "duration_s": self.duration_s,
            "dead_reckoning": {
                "position_rmse_m": num(self.dead_reckoning[0]),
                "heading_rmse_rad": num(self.dead_reckoning[1]),
            },
            "ekf": {"position_rmse_m": num(self.ekf[0]), "heading_rmse_rad": num(self.ekf[1])},
            "accepted_fraction": num(self.accepted_fraction),
            "measurements": {
                "landmark": self.landmark_measurements,
                "accepted": self.accepted,
                "robot_sightings_skipped": self.robot_sightings,
                "unknown_barcodes_skipped": self.unknown_barcodes,
            },
            "recoveries": self.recoveries,
            "run_time_s": self.run_time_s,
        }


# --------------------------------------------------------------------------- loading


def _table(path: Path, columns: int, *, by_time: bool = True) -> FloatArray:
    """A whitespace table with ``#`` comments as (rows, columns) float64, sorted by its first
    column (time) when ``by_time``, keeping the file's order among equal times."""
    if not path.is_file():
        raise ConfigurationError(f"missing dataset file {str(path)!r}")
    with path.open() as f:
        lines = [line for line in f if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        return np.empty((0, columns))
    try:
        data = np.loadtxt(lines, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise ConfigurationError(f"cannot read {str(path)!r}: {exc}") from None
    if data.shape[1] < columns:
        raise ConfigurationError(
            f"{str(path)!r} has {data.shape[1]} columns per row, expected {columns}"
        )
    data = data[:, :columns]
    if not np.all(np.isfinite(data)):
        row = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise ConfigurationError(f"{str(path)!r}: data row {row} is not finite: {data[row]!r}")
    return data[np.argsort(data[:, 0], kind="stable")] if by_time else data


def load_robot(directory: Path, robot: int) -> RobotLog:
    """Read robot ``robot``'s files and the shared tables from an MRCLAM dataset folder.

    Raises:
        ConfigurationError: a missing or malformed file, or a robot number outside 1-5.
    """
    if robot not in ROBOTS:
        raise ConfigurationError(f"robot must be one of {ROBOTS}, got {robot!r}")
    if not directory.is_dir():
        raise ConfigurationError(f"dataset directory {str(directory)!r} does not exist")
    barcodes = _table(directory / "Barcodes.dat", 2, by_time=False)
    subject_of = {int(b): int(s) for s, b in barcodes}
    landmark_rows = _table(directory / "Landmark_Groundtruth.dat", 3, by_time=False)
    landmarks = {int(s): (float(x), float(y)) for s, x, y in landmark_rows}
    odometry = _table(directory / f"Robot{robot}_Odometry.dat", 3)
    ground_truth = _table(directory / f"Robot{robot}_Groundtruth.dat", 4)
    raw = _table(directory / f"Robot{robot}_Measurement.dat", 4)
    if len(odometry) < 2:
        raise ConfigurationError(
            f"robot {robot}: need at least 2 odometry rows, got {len(odometry)}"
        )
    if len(ground_truth) < 1:
        raise ConfigurationError(f"robot {robot}: the ground-truth file has no rows")

    subjects = np.array([subject_of.get(round(float(b)), -1) for b in raw[:, 1]], dtype=np.float64)
    is_robot = np.isin(subjects, ROBOTS)
    is_landmark = np.array([int(s) in landmarks for s in subjects], dtype=bool)
    measurements = raw[is_landmark].copy()
    measurements[:, 1] = subjects[is_landmark]
    return RobotLog(
        robot=robot,
        odometry=odometry,
        measurements=measurements,
        ground_truth=ground_truth,
        landmarks=landmarks,
        robot_sightings=raw[is_robot],
        unknown_barcodes=raw[~is_robot & ~is_landmark],
    )


# --------------------------------------------------------------------------- replay


def command_intervals(
    odometry: FloatArray, duration: float | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Knot times and the command held on each interval.

    Returns:
        (times (n+1,), v (n,), omega (n,)): command k holds on [times[k], times[k+1]).
        Rows sharing a timestamp keep the last; with ``duration`` the replay ends at
        times[0] + duration.
    """
    t = odometry[:, 0]
    keep = np.append(t[1:] > t[:-1], True)  # the last row of each run of equal times
    rows = odometry[keep]
    times = rows[:, 0].copy()
    v, omega = rows[:-1, 1], rows[:-1, 2]
    if duration is not None:
        end = times[0] + duration
        n = int(np.searchsorted(times, end, side="left"))  # knots strictly before the end
        times = np.append(times[:n], end) if end < times[-1] else times
        v, omega = v[: len(times) - 1], omega[: len(times) - 1]
    return times, np.ascontiguousarray(v), np.ascontiguousarray(omega)


def start_pose(ground_truth: FloatArray, t0: float) -> FloatArray:
    """The ground-truth pose at t0 (linear interpolation, heading unwrapped), m and rad."""
    gt_t = ground_truth[:, 0]
    theta = np.unwrap(ground_truth[:, 3])
    return np.array(
        [
            np.interp(t0, gt_t, ground_truth[:, 1]),
            np.interp(t0, gt_t, ground_truth[:, 2]),
            wrap_angle(float(np.interp(t0, gt_t, theta))),
        ]
    )


def rmse_against_truth(
    times: FloatArray, poses: FloatArray, ground_truth: FloatArray
) -> tuple[float, float]:
    """Position RMSE (m) and heading RMSE (rad) of poses (n, 3) at strictly increasing times,
    interpolated at the ground-truth times inside [times[0], times[-1]]."""
    gt = ground_truth[(ground_truth[:, 0] >= times[0]) & (ground_truth[:, 0] <= times[-1])]
    if len(gt) == 0:
        return math.nan, math.nan
    x = np.interp(gt[:, 0], times, poses[:, 0])
    y = np.interp(gt[:, 0], times, poses[:, 1])
    theta = np.interp(gt[:, 0], times, np.unwrap(poses[:, 2]))
    position = math.sqrt(float(np.mean((x - gt[:, 1]) ** 2 + (y - gt[:, 2]) ** 2)))
    heading = math.sqrt(float(np.mean(wrap_angles(theta - gt[:, 3]) ** 2)))
    return position, heading


def _start_time(log: RobotLog) -> float:
    """The first instant with a known pose: the first odometry row, or the start of the
    ground truth if that begins later (s).

    Raises:
        ConfigurationError: the ground truth ends before the odometry begins, or begins
            after the last odometry row.
    """
    t_first, t_last = float(log.odometry[0, 0]), float(log.odometry[-1, 0])
    gt_start, gt_end = float(log.ground_truth[0, 0]), float(log.ground_truth[-1, 0])
    if gt_end < t_first:
        raise ConfigurationError(
            f"robot {log.robot}: the ground truth ends at {gt_end!r} s, before the first "
            f"odometry row at {t_first!r} s"
        )
    if gt_start >= t_last:
        raise ConfigurationError(
            f"robot {log.robot}: the ground truth begins at {gt_start!r} s, after the last "
            f"odometry row at {t_last!r} s"
        )
    return max(t_first, gt_start)


def _cut(
    times: FloatArray, v: FloatArray, omega: FloatArray, start: float, end: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The piecewise-constant twist (knots, v, omega) restricted to [start, end]."""
    i = int(np.searchsorted(times, start, side="right")) - 1  # the interval holding start
    j = int(np.searchsorted(times, end, side="left"))  # knots strictly before end
    knots = np.concatenate(([start], times[i + 1 : j], [end]))
    return knots, np.ascontiguousarray(v[i:j]), np.ascontiguousarray(omega[i:j])


def _count_between(t: FloatArray, start: float, end: float) -> int:
    return int(np.count_nonzero((t >= start) & (t < end)))


def robot_response(
    times: FloatArray,
    v: FloatArray,
    omega: FloatArray,
    delay: float,
    time_constant: float,
    *,
    max_step: float = 0.05,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The twist the robot executes when it follows commands with a lag.

    The robot is parked before the first command. It starts following a command ``delay``
    seconds after its timestamp and approaches it as a first-order system with
    ``time_constant``: d(u)/dt = (command - u) / time_constant. Each returned interval holds
    the exact *mean* of u over it, so integrating the result gives exactly the distance and
    the heading change of the lagged response. Intervals longer than ``max_step`` are split
    so the held mean stays close to the changing response.

    Args:
        times: (n+1,) command knot times, s (strictly increasing).
        v, omega: (n,) commanded twist on each interval, m/s and rad/s.
        delay: dead time, s (>= 0).
        time_constant: first-order time constant, s (>= 0; 0 follows instantly).
        max_step: longest output interval, s.

    Returns:
        (knots, v, omega) over the same span [times[0], times[-1]].
    """
    if not (delay >= 0 and time_constant >= 0):
        raise ConfigurationError(
            f"response delay and time constant must be >= 0, got {delay!r} s, {time_constant!r} s"
        )
    if delay == 0 and time_constant == 0:
        return times, v, omega
    start, end = float(times[0]), float(times[-1])
    shifted = times + delay
    # Zero command from the start until the first (delayed) command takes effect.
    knots_in = np.concatenate(([start], shifted)) if delay > 0 else shifted
    v_in = np.concatenate(([0.0], v)) if delay > 0 else v
    w_in = np.concatenate(([0.0], omega)) if delay > 0 else omega
    n_in = int(np.searchsorted(knots_in, end, side="left"))  # knots strictly before the end
    knots_in = np.append(knots_in[:n_in], end)
    v_in, w_in = v_in[:n_in], w_in[:n_in]
    out_t = [start]
    out_v: list[float] = []
    out_w: list[float] = []
    uv = uw = 0.0
    tau = time_constant
    for k in range(n_in):
        a, b = float(knots_in[k]), float(knots_in[k + 1])
        pieces = max(1, math.ceil((b - a) / max_step))
        h = (b - a) / pieces
        cv, cw = float(v_in[k]), float(w_in[k])
        if tau > 0:
            decay = math.exp(-h / tau)
            mean_gain = tau / h * (1.0 - decay)  # mean of exp(-s/tau) over [0, h]
        for i in range(pieces):
            if tau > 0:
                out_v.append(cv + (uv - cv) * mean_gain)
                out_w.append(cw + (uw - cw) * mean_gain)
                uv = cv + (uv - cv) * decay
                uw = cw + (uw - cw) * decay
            else:
                out_v.append(cv)
                out_w.append(cw)
            out_t.append(b if i == pieces - 1 else a + (i + 1) * h)
    return np.array(out_t), np.array(out_v), np.array(out_w)


@dataclass(frozen=True)
class Trace:
    """What a replay estimated.

    Attributes:
        times: (n+1,) knot times, s: the start and the end of every command interval.
        dead_reckoning: (n+1, 3) dead-reckoning poses at those times (m, m, rad).
        ekf: (n+1, 3) EKF poses at those times (after the updates inside each interval).
        measurements: (M, 4) the landmark measurements offered to the filter, in time order.
        nis: (M,) their normalised innovation squared (before the update).
        accepted: (M,) whether each passed the gate.
        calibration: (n+1, 3) the odometry calibration estimated at each knot: distance
            scale, yaw-rate scale, heading drift (rad/m); (1, 1, 0) without calibration.
    """

    times: FloatArray
    dead_reckoning: FloatArray
    ekf: FloatArray
    measurements: FloatArray
    nis: FloatArray
    accepted: NDArray[np.bool_]
    calibration: FloatArray


def replay(
    log: RobotLog,
    model: NoiseModel | None = None,
    *,
    duration: float | None = None,
    wheelbase: float = WHEELBASE,
    start_error: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[ReplayResult, Trace]:
    """Dead reckoning and the EKF over one robot's log (see the module docstring).

    Args:
        log: the robot's data.
        model: noise model (default :class:`NoiseModel`).
        duration: replay only this many seconds from the start (the first odometry row, or
            the start of the ground truth if that begins later).
        wheelbase: L used to express twists as wheel increments, m (no effect on results).
        start_error: added to the ground-truth start pose of both estimators (m, m, rad),
            while the filter still believes it exactly: what happens when the start pose is
            wrong.

    Raises:
        ConfigurationError: a non-positive duration, a start error that is not three
            finite numbers.
    """
    model = model or NoiseModel()
    if duration is not None and not duration > 0:
        raise ConfigurationError(f"duration must be positive, got {duration!r} s")
    logged, v, omega = command_intervals(log.odometry, None)
    # The robot's response over the whole log (so that it is already moving if the replay
    # starts late), then the replayed window.
    times, v, omega = robot_response(
        logged, v, omega, model.response_delay_s, model.response_time_constant_s
    )
    start = _start_time(log)
    end = float(times[-1]) if duration is None else min(start + duration, float(times[-1]))
    times, v, omega = _cut(times, v, omega, start, end)
    # How long the logged command behind each interval was held (s): a long hold is a gap
    # in the odometry log, over which the command actually sent is not known.
    source = np.searchsorted(logged, times[:-1] - model.response_delay_s + 1e-9, "right") - 1
    held = np.where(source >= 0, np.diff(logged)[np.clip(source, 0, len(logged) - 2)], 0.0)
    held = np.where(held > model.log_gap_s, held, 0.0)
    t0, t_end = float(times[0]), float(times[-1])
    pose0 = start_pose(log.ground_truth, t0)
    try:
        offset = np.asarray(start_error, dtype=float)
    except (TypeError, ValueError):
        offset = np.empty(0)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise ConfigurationError(f"start_error must be three finite numbers, got {start_error!r}")
    pose0 = pose0 + offset
    pose0[2] = wrap_angle(float(pose0[2]))

    dead_reckoning = np.vstack([pose0, integrate_velocity(pose0, v, omega, np.diff(times))])

    in_window = (log.measurements[:, 0] >= t0) & (log.measurements[:, 0] < t_end)
    meas = log.measurements[in_window]
    estimates = np.empty((len(times), 3))
    estimates[0] = pose0
    calibration = np.empty((len(times), 3))
    calibration[0] = (1.0, 1.0, 0.0)
    nis = np.empty(len(meas))
    accepted = np.zeros(len(meas), dtype=bool)

    ekf: CalibratingDiffDriveEKF | DiffDriveEKF
    if model.calibrate:
        ekf = CalibratingDiffDriveEKF(
            wheelbase=wheelbase,
            x0=pose0,
            P0=np.zeros((3, 3)),
            calibration_std=(
                model.scale_prior_std,
                model.yaw_scale_prior_std,
                model.drift_prior_std,
            ),
            random_walk=(
                model.scale_walk_var_per_m,
                model.yaw_scale_walk_var_per_rad,
                model.drift_walk_var_per_m,
            ),
        )
    else:
        ekf = DiffDriveEKF(wheelbase=wheelbase, x0=pose0, P0=np.zeros((3, 3)))
    nominal = np.array([1.0, 1.0, 0.0])

    def predict(k: int, dt: float) -> None:
        extra = (0.0, 0.0)
        if held[k] > 0.0:  # the command was held over a gap in the log
            extra = (
                model.gap_speed_std**2 * held[k] * dt,
                model.gap_yaw_rate_std**2 * held[k] * dt,
            )
        d_right, d_left, Q = model.step(v[k], omega[k], dt, wheelbase, extra)
        ekf.predict(d_right, d_left, Q=Q)

    run_length = 0  # rows in the current run of rejected rows
    run_landmarks: set[int] = set()  # the landmarks in it
    recoveries = 0
    inflation = np.zeros(6 if isinstance(ekf, CalibratingDiffDriveEKF) else 3)
    inflation[:2] = model.recovery_position_std**2
    inflation[2] = model.recovery_heading_std**2

    def update(j: int) -> None:
        nonlocal recoveries, run_length
        _, subject, rng, bearing = meas[j]
        z, R, where = (rng, bearing), model.measurement_covariance(rng), log.landmarks[int(subject)]
        result = ekf.update_landmark(z, R, where, gate_probability=model.gate_probability)
        if not result.accepted and model.recovery_rejections > 0:
            run_length += 1
            run_landmarks.add(int(subject))
            if (run_length >= model.recovery_rejections
                    and len(run_landmarks) >= model.recovery_landmarks):
                if isinstance(ekf, CalibratingDiffDriveEKF):
                    ekf.reset(ekf.x, ekf.P + np.diag(inflation))
                else:
                    ekf.reset(ekf.x, ekf.P + np.diag(inflation))
                recoveries += 1
                run_length = 0  # the next recovery needs a new run of rejections
                run_landmarks.clear()
                result = ekf.update_landmark(z, R, where, gate_probability=model.gate_probability)
        if result.accepted:
            run_length = 0
            run_landmarks.clear()
        nis[j], accepted[j] = result.nis, result.accepted

    def state() -> tuple[FloatArray, FloatArray]:
        if isinstance(ekf, CalibratingDiffDriveEKF):
            return ekf.pose, ekf.calibration
        return ekf.pose, nominal

    j = 0
    t = t0
    for k in range(len(v)):
        t_next = float(times[k + 1])
        while j < len(meas) and meas[j, 0] < t_next:
            t_meas = float(meas[j, 0])
            if t_meas > t:  # predict up to the measurement's time
                predict(k, t_meas - t)
                t = t_meas
            update(j)
            j += 1
        predict(k, t_next - t)
        t = t_next
        estimates[k + 1], calibration[k + 1] = state()

    result = ReplayResult(
        robot=log.robot,
        duration_s=t_end - t0,
        dead_reckoning=rmse_against_truth(times, dead_reckoning, log.ground_truth),
        ekf=rmse_against_truth(times, estimates, log.ground_truth),
        landmark_measurements=len(meas),
        accepted=int(np.count_nonzero(accepted)),
        robot_sightings=_count_between(log.robot_sightings[:, 0], t0, t_end),
        unknown_barcodes=_count_between(log.unknown_barcodes[:, 0], t0, t_end),
        recoveries=recoveries,
    )
    return result, Trace(times, dead_reckoning, estimates, meas, nis, accepted, calibration)


# --------------------------------------------------------------------------- command line


def run_robot(
    directory: Path,
    robot: int,
    duration: float | None,
    model: NoiseModel,
    start_error: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> ReplayResult:
    """Load and replay one robot; the result carries the wall-clock run time."""
    started = time.perf_counter()
    log = load_robot(directory, robot)
    result, *_ = replay(log, model, duration=duration, start_error=start_error)
    return replace(result, run_time_s=time.perf_counter() - started)


def record_replay(path: str, directory: Path, robot: int, duration: float | None,
                  model: NoiseModel, start_error: tuple[float, float, float]) -> None:
    """Replay one robot and record it (MCAP, ROS 2 messages): the EKF, dead reckoning, the
    Vicon ground truth (its own topic) and the commands, in the dataset's UNIX times."""
    from mssr.record.poses import write_poses

    log = load_robot(directory, robot)
    _, trace = replay(log, model, duration=duration, start_error=start_error)
    t0, t1 = float(trace.times[0]), float(trace.times[-1])
    gt = log.ground_truth[(log.ground_truth[:, 0] >= t0) & (log.ground_truth[:, 0] <= t1)]
    od = log.odometry[(log.odometry[:, 0] >= t0) & (log.odometry[:, 0] <= t1)]
    write_poses(path, {"/odometry/filtered": (trace.times, trace.ekf),
                       "/odom": (trace.times, trace.dead_reckoning),
                       "/ground_truth": (gt[:, 0], gt[:, 1:4])},
                commands=(od[:, 0], od[:, 1], od[:, 2]), overwrite=True)
    print(f"recorded to {path}", file=sys.stderr)


def format_table(dataset: str, results: list[ReplayResult]) -> str:
    """A plain-text table of the results."""
    lines = [
        f"MRCLAM replay of {dataset}: start pose from ground truth, RMSE at ground-truth times",
        "",
        "robot  replayed  dead reckoning       EKF                  accepted          run",
        "            (s)  pos (m)  head (rad)  pos (m)  head (rad)  landmark rows     (s)",
    ]
    for r in results:
        accepted = f"{r.accepted}/{r.landmark_measurements}"
        if r.landmark_measurements:
            accepted += f" ({100 * r.accepted_fraction:.1f} %)"
        lines.append(
            f"{r.robot:5d}  {r.duration_s:8.1f}  {r.dead_reckoning[0]:7.3f}  "
            f"{r.dead_reckoning[1]:10.3f}  {r.ekf[0]:7.3f}  {r.ekf[1]:10.3f}  "
            f"{accepted:<17s} {r.run_time_s:4.1f}"
        )
    skipped_robots = sum(r.robot_sightings for r in results)
    skipped_unknown = sum(r.unknown_barcodes for r in results)
    lines += [
        "",
        f"skipped: {skipped_robots} sightings of other robots, {skipped_unknown} unknown barcodes",
        "recoveries (a filter rejecting every sighting re-opened): "
        + ", ".join(f"robot {r.robot} {r.recoveries}" for r in results),
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the replay; returns the exit status (0 ok, 2 bad arguments or data)."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\nThe replay\n")[0]
        + "\nWith no DATASET the 120 s excerpt of dataset 6 shipped in the package is\n"
        "replayed (mssr.data.data_path('mrclam'), robot 3); the full dataset:\n"
        "http://asrl.utias.utoronto.ca/datasets/mrclam/. The docstring of this script\n"
        "describes the replay and the scoring in full.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "dataset", type=Path, nargs="?", default=None,
        help="an MRCLAM_DatasetN folder (default: the excerpt shipped with mssr)",
    )
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--robot", type=int, choices=ROBOTS,
                       help="the robot to replay (default: 3)")
    which.add_argument("--all", action="store_true", help="replay every robot")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="replay only the first S seconds (default: everything)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--record", metavar="FILE.mcap",
                        help="record the replay as ROS 2 messages (MCAP): /odometry/filtered "
                        "(EKF), /odom (dead reckoning), /ground_truth (Vicon), /cmd_vel")
    parser.add_argument(
        "--no-calibration",
        action="store_true",
        help="run the paper's 3-state mssr.fusion.DiffDriveEKF instead of the default "
        "mssr.fusion.CalibratingDiffDriveEKF (which also estimates the odometry's distance "
        "scale, turn scale and heading drift online)",
    )
    parser.add_argument(
        "--start-error",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("DX", "DY", "DTHETA"),
        help="start both estimators this far (m, m, rad) from the ground-truth start pose, "
        "the filter believing it exactly (default 0 0 0)",
    )
    parser.add_argument(
        "--no-recovery",
        action="store_true",
        help="never re-open a filter that rejects every sighting (see 'Recovery' in the "
        "module docstring)",
    )
    args = parser.parse_args(argv)
    if args.dataset is None:
        args.dataset = data_path("mrclam")
    if args.robot is None and not args.all:
        args.robot = 3
    model = NoiseModel(
        calibrate=not args.no_calibration,
        recovery_rejections=0 if args.no_recovery else NoiseModel.recovery_rejections,
    )

    robots = list(ROBOTS) if args.all else [args.robot]
    try:
        if args.record:
            from mssr.cli import check_record_path

            check_record_path(args.record)
            if args.all:
                raise ConfigurationError("--record records one robot: give --robot N")
        start_error = tuple(args.start_error)
        results = [
            run_robot(args.dataset, n, args.duration, model, start_error)
            for n in robots
        ]
        if args.record:
            record_replay(args.record, args.dataset, robots[0], args.duration, model,
                          start_error)
    except MssrError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        if args.all:
            payload: dict[str, Any] = {
                "dataset": args.dataset.name,
                "robots": [r.to_json() for r in results],
            }
        else:
            payload = results[0].to_json()
        print(json.dumps(payload, indent=2))
    else:
        print(format_table(args.dataset.name, results))
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))
