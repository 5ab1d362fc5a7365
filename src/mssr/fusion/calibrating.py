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

Updates, gating and errors are those of :class:`~mssr.fusion.DiffDriveEKF` (H = [Hp | 0]:
every measurement sees the pose only; the calibration moves through its cross-covariance
with the pose). The maths runs in the numba kernels of
:mod:`mssr.fusion.calibrating_kernels` on a preallocated buffer. See docs/calibration.md.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mssr.errors import ConfigurationError
from mssr.fusion import calibrating_kernels as _ck
from mssr.fusion.ekf import (
    _ERRORS,
    _FAST,
    UpdateResult,
    _as_float,
    _as_matrix,
    _as_vector,
    _new_result,
    _to_float,
    check_covariance,
    input_covariance,
)
from mssr.fusion.kernels import ERR_OVERFLOW
from mssr.fusion.noise import gate_threshold
from mssr.kinematics.geometry import wrap_angle

__all__ = ["CalibratingDiffDriveEKF"]

FloatArray = NDArray[np.float64]

_F64 = np.float64
_INF = math.inf
_N = _ck.N


def _nonnegative3(name: str, v: ArrayLike) -> FloatArray:
    a = _as_vector(name, v, 3)
    if not (np.all(np.isfinite(a)) and np.all(a >= 0.0)):
        raise ConfigurationError(f"{name} must be three finite numbers >= 0, got {a.tolist()!r}")
    return a


class CalibratingDiffDriveEKF:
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

    The initial 6x6 covariance is block-diagonal: P0 and diag(calibration_std^2). Every
    method validates its inputs before it changes anything: on ConfigurationError (a
    ValueError) the state and covariance are untouched. Not thread-safe: one filter belongs
    to one thread.
    """

    __slots__ = ("_L", "_P_view", "_delta", "_innov", "_s", "_x_view")

    def __init__(
        self,
        wheelbase: float = 0.6,
        delta: float = 0.01,
        x0: ArrayLike | None = None,
        P0: ArrayLike | None = None,
        calibration0: ArrayLike = (1.0, 1.0, 0.0),
        calibration_std: ArrayLike = (0.1, 0.1, 0.1),
        random_walk: ArrayLike = (1e-4, 1e-4, 1e-4),
    ) -> None:
        L = _as_float("wheelbase", wheelbase)
        if L <= 0.0:
            raise ConfigurationError(f"wheelbase must be positive, got {wheelbase!r}")
        d = _as_float("delta", delta)
        if d < 0.0:
            raise ConfigurationError(f"delta must be >= 0, got {delta!r}")
        xa = _as_vector("x0", np.zeros(3) if x0 is None else x0, 3)
        if not np.all(np.isfinite(xa)):
            raise ConfigurationError(f"x0 must be finite, got {xa.tolist()!r}")
        Pa = check_covariance("P0", np.zeros((3, 3)) if P0 is None else P0, 3, definite=False)
        cal = _as_vector("calibration0", calibration0, 3)
        if not (np.all(np.isfinite(cal)) and cal[0] > 0.0 and cal[1] > 0.0):
            raise ConfigurationError(
                f"calibration0 must be finite with positive scales s and w, got {cal.tolist()!r}"
            )
        std = _nonnegative3("calibration_std", calibration_std)
        walk = _nonnegative3("random_walk", random_walk)
        self._L = L
        self._delta = d
        self._s = np.zeros(_ck.STATE_SIZE, dtype=_F64)
        self._s[_ck.I_INV_L] = 1.0 / L
        self._s[_ck.I_DELTA] = d
        self._s[_ck.I_WALK : _ck.I_WALK + 3] = walk
        self._x_view = self._s[0:_N]
        self._P_view = self._s[_ck.I_P : _ck.I_P + _N * _N].reshape(_N, _N)
        i = _ck.I_INNOV
        self._innov = (self._s[i : i + 1], self._s[i : i + 2], self._s[i : i + 3])
        x6 = np.concatenate([xa, cal])
        P6 = np.zeros((_N, _N))
        P6[:3, :3] = Pa
        P6[3:, 3:] = np.diag(std * std)
        self.reset(x6, P6)

    # ------------------------------------------------------------------ state

    @property
    def wheelbase(self) -> float:
        """L, m."""
        return self._L

    @property
    def delta(self) -> float:
        """The input-noise factor of eq (12)."""
        return self._delta

    @property
    def x(self) -> FloatArray:
        """A copy of the pose (x m, y m, theta rad), theta in (-pi, pi]."""
        return self._x_view[0:3].copy()

    @property
    def P(self) -> FloatArray:
        """A copy of the pose's 3x3 covariance (m^2, m rad, rad^2)."""
        return self._P_view[0:3, 0:3].copy()

    @property
    def calibration(self) -> FloatArray:
        """A copy of (s, w, k): distance scale, turn scale (dimensionless), drift (rad/m)."""
        return self._x_view[3:6].copy()

    @property
    def calibration_covariance(self) -> FloatArray:
        """A copy of the 3x3 covariance of (s, w, k) (units: products of theirs)."""
        return self._P_view[3:6, 3:6].copy()

    @property
    def state(self) -> FloatArray:
        """A copy of the full state (x m, y m, theta rad, s, w, k rad/m)."""
        return self._x_view.copy()

    @property
    def covariance(self) -> FloatArray:
        """A copy of the full 6x6 covariance."""
        return self._P_view.copy()

    def reset(self, x: ArrayLike, P: ArrayLike) -> None:
        """Set the full state (x, y, theta, s, w, k) and its 6x6 covariance.

        Raises:
            ConfigurationError: x not six finite numbers; P not a finite symmetric positive
                semi-definite 6x6 matrix (nothing changes).
        """
        xa = _as_vector("x", x, _N)
        if not np.all(np.isfinite(xa)):
            raise ConfigurationError(f"x must be finite, got {xa.tolist()!r}")
        Pa = check_covariance("P", P, _N, definite=False)
        self._x_view[:] = xa
        self._x_view[2] = wrap_angle(float(xa[2]))
        self._P_view[:, :] = Pa

    # ------------------------------------------------------------------ predict

    def predict(self, d_right: float, d_left: float, *, Q: ArrayLike | None = None) -> None:
        """Time update with the wheel increments of one step, m.

        Args:
            d_right, d_left: distance each wheel's odometry measured since the last predict, m.
            Q: optional 2x2 covariance of (d_right, d_left), m^2, replacing the delta model
                of eq (12) for this step (symmetric positive semi-definite).

        Raises:
            ConfigurationError: non-finite increments or an invalid Q (state untouched).
        """
        if Q is None:
            if _FAST:
                try:
                    code = _ck.predict_delta(self._s, d_right, d_left)
                except TypeError:
                    code = _ck.predict_delta(
                        self._s, _to_float("d_right", d_right), _to_float("d_left", d_left)
                    )
            else:
                code = _ck.predict_delta(
                    self._s, _to_float("d_right", d_right), _to_float("d_left", d_left)
                )
        else:
            dr = _to_float("d_right", d_right)
            dl = _to_float("d_left", d_left)
            q00, q01, q11 = input_covariance(Q)
            code = _ck.predict_q(self._s, dr, dl, q00, q01, q11)
        if code < 0.0:
            if code == ERR_OVERFLOW:
                raise ConfigurationError(
                    f"the step ({d_right!r}, {d_left!r}) m"
                    + ("" if Q is None else f" with Q={Q!r}")
                    + " would make the state or its covariance overflow; state left unchanged"
                )
            raise ConfigurationError(
                f"increments must be finite, got ({d_right!r}, {d_left!r}); state left unchanged"
            )

    # ------------------------------------------------------------------ updates

    def _result(self, code: float, m: int, gate2: float, **ctx: object) -> UpdateResult:
        if code < 0.0:
            raise ConfigurationError(_ERRORS[code].format(**ctx) + "; state left unchanged")
        return _new_result(code <= gate2, code, self._innov[m - 1].copy())

    def update_pose(
        self,
        z: ArrayLike,
        R: ArrayLike,
        *,
        gate_probability: float | None = None,
        gate_distance: float | None = None,
    ) -> UpdateResult:
        """Full-pose measurement z = (x m, y m, theta rad), H = [I3 | 0], R 3x3 (m^2, rad^2).

        Raises:
            ConfigurationError: z not finite, R not finite symmetric positive definite, or a
                bad gate (state and covariance untouched).
        """
        za = _as_vector("z", z, 3)
        Ra = _as_matrix("R", R, 3)
        gate2 = gate_threshold(3, gate_probability, gate_distance)
        code = _ck.pose_update(self._s, za, Ra, gate2)
        return self._result(code, 3, gate2, z=za.tolist(), R=Ra.tolist())

    def update_heading(
        self,
        theta: float,
        variance: float,
        *,
        gate_probability: float | None = None,
        gate_distance: float | None = None,
    ) -> UpdateResult:
        """Heading measurement (e.g. a compass), rad, with its variance, rad^2; H = [0 0 1 | 0].

        The innovation wrap(theta - x[2]) is wrapped into (-pi, pi].
        """
        th = _to_float("theta", theta)
        var = _to_float("variance", variance)
        gate2 = gate_threshold(1, gate_probability, gate_distance)
        code = _ck.heading_update(self._s, th, var, gate2)
        return self._result(code, 1, gate2, z=theta, R=variance)

    def update_position(
        self,
        z_xy: ArrayLike,
        R: ArrayLike,
        *,
        gate_probability: float | None = None,
        gate_distance: float | None = None,
    ) -> UpdateResult:
        """Position measurement z = (x, y), m, in the filter's frame (e.g. GPS in a local ENU
        frame), R 2x2, m^2; H = [[1 0 0 | 0], [0 1 0 | 0]]."""
        za = _as_vector("z_xy", z_xy, 2)
        Ra = _as_matrix("R", R, 2)
        gate2 = gate_threshold(2, gate_probability, gate_distance)
        code = _ck.position_update(self._s, za, Ra, gate2)
        return self._result(code, 2, gate2, z=za.tolist(), R=Ra.tolist())

    def update_landmark(
        self,
        z_range_bearing: ArrayLike,
        R: ArrayLike,
        landmark_xy: ArrayLike,
        *,
        gate_probability: float | None = None,
        gate_distance: float | None = None,
    ) -> UpdateResult:
        """Range (m) and bearing (rad, robot frame, CCW from the heading) to a known landmark at
        ``landmark_xy`` (m); R 2x2 (m^2, m rad, rad^2). The bearing innovation is wrapped.

        Raises:
            ConfigurationError: invalid z/R/landmark, a negative range, or the robot standing on
                the landmark (state and covariance untouched).
        """
        za = _as_vector("z_range_bearing", z_range_bearing, 2)
        Ra = _as_matrix("R", R, 2)
        lm = _as_vector("landmark_xy", landmark_xy, 2)
        gate2 = gate_threshold(2, gate_probability, gate_distance)
        code = _ck.landmark_update(self._s, za, Ra, float(lm[0]), float(lm[1]), gate2)
        return self._result(code, 2, gate2, z=za.tolist(), R=Ra.tolist(), landmark=lm.tolist())

    def update_bearing(
        self,
        bearing: float,
        variance: float,
        landmark_xy: ArrayLike,
        *,
        gate_probability: float | None = None,
        gate_distance: float | None = None,
    ) -> UpdateResult:
        """Bearing only (rad, robot frame) to a known landmark at ``landmark_xy`` (m), with its
        variance (rad^2): h = wrap(atan2(ly - y, lx - x) - theta), innovation wrapped."""
        lm = _as_vector("landmark_xy", landmark_xy, 2)
        b = _to_float("bearing", bearing)
        var = _to_float("variance", variance)
        gate2 = gate_threshold(1, gate_probability, gate_distance)
        code = _ck.bearing_update(self._s, b, var, float(lm[0]), float(lm[1]), gate2)
        return self._result(code, 1, gate2, z=bearing, R=variance, landmark=lm.tolist())

    def __repr__(self) -> str:
        x = self._x_view
        return (
            f"CalibratingDiffDriveEKF(wheelbase={self._L!r}, delta={self._delta!r}, "
            f"x=[{x[0]:.6g}, {x[1]:.6g}, {x[2]:.6g}], "
            f"calibration=[{x[3]:.6g}, {x[4]:.6g}, {x[5]:.6g}])"
        )
