"""Sensor fusion: the paper's EKF (numba kernels and typed wrappers), noise models, runners.

- :class:`DiffDriveEKF` (step by step, from Python) and :class:`UpdateResult`.
- :class:`CalibratingDiffDriveEKF`: the same EKF that also estimates the odometry calibration
  (distance scale, turn scale, heading drift per metre) online. Both share one front end,
  :class:`~mssr.fusion.ekf.EKFBase` (``x``/``P`` the whole state, ``pose``/``pose_cov`` its
  pose part), and one set of numba kernels, :mod:`mssr.fusion.kernels`.
- :func:`run_ekf` (a whole sequence in one jitted call) and :func:`run_ekf_many`
  (M independent filters in parallel).
- Noise: :func:`delta_input_covariance` (eq 12), :func:`adaptive_r33` /
  :class:`AdaptiveR33` (eq 13), :func:`chi2_quantile` / :func:`chi2_cdf` for gates.
"""

from __future__ import annotations

from mssr.fusion.batch import run_ekf, run_ekf_many
from mssr.fusion.calibrating import CalibratingDiffDriveEKF
from mssr.fusion.ekf import DiffDriveEKF, UpdateResult
from mssr.fusion.noise import (
    AdaptiveR33,
    adaptive_r33,
    chi2_cdf,
    chi2_quantile,
    delta_input_covariance,
    gate_threshold,
)
from mssr.fusion.pipeline import Fusion, FusionStep

__all__ = [
    "AdaptiveR33",
    "CalibratingDiffDriveEKF",
    "DiffDriveEKF",
    "Fusion",
    "FusionStep",
    "UpdateResult",
    "adaptive_r33",
    "chi2_cdf",
    "chi2_quantile",
    "delta_input_covariance",
    "gate_threshold",
    "run_ekf",
    "run_ekf_many",
]
