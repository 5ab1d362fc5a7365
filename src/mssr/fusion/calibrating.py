"""An EKF that also calibrates the odometry online: state (x, y, theta, s, w, k).

:class:`CalibratingDiffDriveEKF` is :class:`mssr.fusion.DiffDriveEKF` with three more states,
the robot's systematic odometry errors (UMBmark's two: the effective wheel radius and
unequal wheels), learnt from the same absolute measurements that correct the pose:

- s: distance scale, true distance / measured distance (dimensionless);
- w: turn scale, true turn / measured turn (dimensionless);
- k: heading drift per metre measured, rad/m (unequal wheels curve a "straight" path).

Predict with wheel increments dR, dL (m): ds_c = (dR + dL)/2, dth_c = (dR - dL)/L;
ds = s ds_c, dth = w dth_c + k ds_c, phi = theta + dth/2; x += ds cos phi, y += ds sin phi,
theta = wrap(theta + dth); s, w, k unchanged. P = F P F^T + G Q G^T, F = df/dstate,
G = df/d(dR, dL), Q the 2x2 covariance of (dR, dL) (default eq (12): diag(delta dR^2,
delta dL^2)); then the calibration random walks P[3,3] += q_s |ds_c|, P[4,4] += q_w |dth_c|,
P[5,5] += q_k |ds_c|. dR == dL == 0 exactly moves nothing (a parked robot): with the delta
model nothing changes; an explicit Q still adds its W Q W^T, as in DiffDriveEKF.

Updates, gating, bounds and errors are those of :class:`~mssr.fusion.DiffDriveEKF`, one
implementation in their common base :class:`~mssr.fusion.ekf.EKFBase` (H = [Hp | 0]: every
measurement sees the pose only, through the same measurement models; the calibration moves
through its cross-covariance with the pose). ``x`` and ``P`` are the whole 6-state and its
6x6 covariance, ``pose`` and ``pose_cov`` the pose part. The maths runs in the numba kernels
of :mod:`mssr.fusion.kernels` on a preallocated buffer. See docs/calibration.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mssr.errors import ConfigurationError
from mssr.fusion import kernels as _k
from mssr.fusion.ekf import (
    DEFAULT_MAX_ANGLE,
    DEFAULT_MAX_DISTANCE,
    EKFBase,
    StateBlock,
    check_covariance,
)
from mssr.kinematics.arrays import check_array

__all__ = ["CalibratingDiffDriveEKF"]

FloatArray = NDArray[np.float64]


def _nonnegative3(name: str, v: ArrayLike) -> FloatArray:
    a = check_array(v, name, ((3,),), finite=True)
    if not np.all(a >= 0.0):
        raise ConfigurationError(f"{name} must be three finite numbers >= 0, got {a.tolist()!r}")
    return a


class CalibratingDiffDriveEKF(EKFBase):
    """EKF over the pose and the odometry calibration (s, w, k) of a differential drive.

    Args:
        wheelbase: L, m (paper: 0.6).
        delta: the input-noise factor of eq (12): var(dR) = delta dR^2 (paper: 0.01).
        x0: initial pose (x m, y m, theta rad); default the origin facing +x.
        P0: its 3x3 covariance (m^2, m rad, rad^2), symmetric PSD; default zeros.
        calibration0: initial (s, w, k): distance scale and turn scale (dimensionless, > 0),
            heading drift (rad/m); default (1, 1, 0), the nominal odometry.
        calibration_std: prior standard deviations of s, w, k (dimensionless,
            dimensionless, rad/m), >= 0. Zero keeps that term fixed at calibration0.
        random_walk: growth of the calibration variances with motion: (q_s per m driven,
            q_w per rad turned, q_k in rad^2/m^3, i.e. var(k) per m driven), >= 0. Zero: constants.
        max_distance, max_angle: the measurement bounds, m and rad (as DiffDriveEKF's).

    The initial 6x6 covariance is block-diagonal: P0 and diag(calibration_std^2). ``x`` is
    (x m, y m, theta rad, s, w, k rad/m) and ``P`` its 6x6 covariance; ``pose``/``pose_cov``
    and ``calibration``/``calibration_covariance`` are their two parts. The methods are
    :class:`~mssr.fusion.ekf.EKFBase`'s: every one validates its inputs before it changes
    anything (on an error the state and covariance are untouched). Not thread-safe.
    """

    __slots__ = ()

    N = _k.CAL_N

    def __init__(
        self,
        wheelbase: float = 0.6,
        delta: float = 0.01,
        x0: ArrayLike | None = None,
        P0: ArrayLike | None = None,
        calibration0: ArrayLike = (1.0, 1.0, 0.0),
        calibration_std: ArrayLike = (0.1, 0.1, 0.1),
        random_walk: ArrayLike = (1e-4, 1e-4, 1e-4),
        *,
        max_distance: float = DEFAULT_MAX_DISTANCE,
        max_angle: float = DEFAULT_MAX_ANGLE,
    ) -> None:
        offsets = (_k.CAL_I_P, _k.CAL_I_INNOV, _k.CAL_I_INV_L, _k.CAL_I_DELTA)
        super().__init__(_k.CAL_STATE_SIZE, offsets, wheelbase, delta, max_distance, max_angle)
        xa = check_array(np.zeros(3) if x0 is None else x0, "x0", ((3,),), finite=True)
        Pa = check_covariance("P0", np.zeros((3, 3)) if P0 is None else P0, 3, definite=False)
        cal = check_array(calibration0, "calibration0", ((3,),), finite=True)
        if not (cal[0] > 0.0 and cal[1] > 0.0):
            raise ConfigurationError(
                f"calibration0 must be finite with positive scales s and w, got {cal.tolist()!r}"
            )
        std = _nonnegative3("calibration_std", calibration_std)
        self._s[_k.CAL_I_WALK : _k.CAL_I_WALK + 3] = _nonnegative3("random_walk", random_walk)
        P6 = np.zeros((6, 6))
        P6[:3, :3] = Pa
        P6[3:, 3:] = np.diag(std * std)
        self.reset(np.concatenate([xa, cal]), P6)

    calibration = StateBlock("x", 3, 6, "A copy of (s, w, k): scales (1) and drift (rad/m).")
    calibration_covariance = StateBlock("P", 3, 6, "A copy of the 3x3 covariance of (s, w, k).")
