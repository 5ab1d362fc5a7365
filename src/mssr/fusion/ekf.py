"""The paper's EKF over x = [x, y, theta] (Section III, equations (7)-(12)), step by step.

:class:`DiffDriveEKF` is a thin typed wrapper: it validates shapes cheaply, then calls the
jitted step functions of :mod:`mssr.fusion.kernels` on preallocated buffers (the same
functions the batch runners use). Kernels validate values (finite z within the measurement
bounds, symmetric positive definite R) before they touch the state, so a rejected or invalid
call leaves x and P as they were.

:class:`EKFBase` holds everything the two filters of the package share (this one and
:class:`~mssr.fusion.calibrating.CalibratingDiffDriveEKF`): the state's properties, ``reset``,
the predict, every measurement update and their argument checks. ``x`` and ``P`` are the
full state and covariance of either filter, ``pose`` and ``pose_cov`` their pose part.

Model (units: m, rad):

- predict with wheel increments dR, dL (m): ds = (dR + dL)/2, dth = (dR - dL)/L,
  phi = theta + dth/2; x += ds cos(phi); y += ds sin(phi); theta = wrap(theta + dth);
  P = A P A^T + W Q W^T with A = df/dx, W = df/d(dR, dL) and, by default,
  Q = diag(delta dR^2, delta dL^2) (eq (12) on increments).
- updates: innovation y = z - h(x) with angles wrapped, S = H P H^T + R, K = P H^T S^-1,
  x += K y (theta wrapped), Joseph form P = (I - K H) P (I - K H)^T + K R K^T.
- gating: NIS = y^T S^-1 y; with a gate the update is rejected (state untouched) when the
  NIS exceeds chi2_quantile(gate_probability, m) or gate_distance^2.
- measurement bounds: a measurement whose distances (a position's |x|, |y|, a landmark's
  coordinates, a range) exceed ``max_distance`` (default 1e8 m, beyond any Earth-fixed
  coordinate: ECEF <= 6.4e6 m, UTM northings <= 1e7 m) or whose angle exceeds ``max_angle``
  in magnitude (default 1e6 rad) is refused as absurd (a ConfigurationError), as NaN and
  inf are. Both are constructor arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal, overload

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mssr._validate import check_finite, check_nonnegative, check_positive
from mssr.errors import ConfigurationError
from mssr.fusion import kernels as _k
from mssr.fusion.noise import gate_threshold
from mssr.kinematics.arrays import check_array
from mssr.units import wrap_angle

__all__ = [
    "DEFAULT_MAX_ANGLE",
    "DEFAULT_MAX_DISTANCE",
    "DiffDriveEKF",
    "EKFBase",
    "StateBlock",
    "UpdateResult",
    "check_covariance",
    "input_covariance",
]

FloatArray = NDArray[np.float64]

DEFAULT_MAX_DISTANCE = 1e8
"""Default bound of a measurement's distances, m (|x|, |y|, landmark coordinates, ranges)."""
DEFAULT_MAX_ANGLE = 1e6
"""Default bound of a measurement's |angle|, rad (headings, bearings, a pose's theta)."""

_F64 = np.float64
_INF = math.inf
# With the JIT on, kernels are called first with the caller's objects: their explicit
# signatures accept float64 C-contiguous arrays and numbers only and raise TypeError for
# anything else, which sends the call down the checking path. Without the JIT (coverage
# runs) every call is checked first.
_FAST = not numba.config.DISABLE_JIT  # type: ignore[attr-defined]
_predict_delta = _k.predict_delta
_pose_update = _k.pose_update
_predict_pose_update = _k.predict_pose_update
_update = _k.update
_HEADING, _POSITION, _LANDMARK, _BEARING = _k.HEADING, _k.POSITION, _k.LANDMARK, _k.BEARING
# what a measurement without z, R or landmark passes (the kernel does not read them)
_NO_ARRAY = np.zeros(0)
_NO_MATRIX = np.zeros((0, 0))

_ERRORS = {
    _k.ERR_Z_INVALID: "the measurement {z}{at} is not finite (or a range is negative)",
    _k.ERR_R_NONFINITE: "the measurement covariance R={R} is not finite",
    _k.ERR_R_NOT_SYMMETRIC: "the measurement covariance R={R} is not symmetric",
    _k.ERR_R_NOT_PD: "the measurement covariance R={R} is not positive definite",
    _k.ERR_DEGENERATE: "the robot is at the landmark {landmark}: range and bearing are undefined",
    _k.ERR_S_SINGULAR: "the innovation covariance H P H^T + R is singular (R={R})",
    _k.ERR_SHAPE: "z={z} or R={R}{at} has the wrong shape",
    _k.ERR_Z_BOUNDS: (
        "the measurement {z}{at} is beyond the filter's bounds "
        "(max_distance={dmax!r} m, max_angle={amax!r} rad; the constructor's max_distance "
        "and max_angle set them)"
    ),
}


def _new_result(accepted: bool, nis: float, innovation: FloatArray) -> UpdateResult:
    """Build an UpdateResult without the frozen dataclass __init__ (a hot path)."""
    r = _object_new(UpdateResult)
    if not _FAST:  # pure-Python kernels return numpy scalars
        accepted = bool(accepted)
        nis = float(nis)
    _set_accepted(r, accepted)
    _set_nis(r, nis)
    _set_innovation(r, innovation)
    return r


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """What a measurement update did.

    Attributes:
        accepted: True when the update was applied (it passed the gate, if any).
        nis: normalised innovation squared y^T S^-1 y (the squared Mahalanobis distance).
        innovation: y = z - h(x_prior), angles wrapped into (-pi, pi] (units of z).
    """

    accepted: bool
    nis: float
    innovation: FloatArray


_object_new = object.__new__
# Slot descriptors write the fields directly (what the frozen __init__ does, minus overhead).
_set_accepted = UpdateResult.__dict__["accepted"].__set__
_set_nis = UpdateResult.__dict__["nis"].__set__
_set_innovation = UpdateResult.__dict__["innovation"].__set__


def _vector(name: str, v: ArrayLike, n: int) -> FloatArray:
    return check_array(v, name, ((n,),))


def _shown(v: object) -> object:
    """An argument as an error message shows it: arrays as lists, the rest as they are."""
    if v is _NO_ARRAY:
        return None
    try:
        return np.asarray(v, dtype=np.float64).tolist()
    except (TypeError, ValueError, OverflowError):
        return v


def _checked(
    m: int, z: ArrayLike, R: ArrayLike, landmark: ArrayLike, z_name: str
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """z (m,), R (m, m) and the landmark (2,) of an update, checked and converted (the
    placeholders of a measurement without them pass as they are)."""
    if z is not _NO_ARRAY:
        z = _vector(z_name, z, m)
        R = _matrix("R", R, m)
    if landmark is not _NO_ARRAY:
        landmark = _vector("landmark_xy", landmark, 2)
    return z, R, landmark  # type: ignore[return-value]


def _gate2(m: int, probability: float | None, distance: float | None) -> float:
    if probability is None and distance is None:
        return _INF
    return gate_threshold(m, probability, distance)


def _matrix(name: str, v: ArrayLike, n: int) -> FloatArray:
    return check_array(v, name, ((n, n),))


def check_covariance(name: str, P: ArrayLike, n: int, *, definite: bool) -> FloatArray:
    """Validate an n x n covariance: finite, symmetric (rtol 1e-9), PSD (PD if ``definite``).

    Returns the symmetric part as a new C-contiguous float64 array.
    """
    a = _matrix(name, P, n)
    if not np.all(np.isfinite(a)):
        raise ConfigurationError(f"{name} must be finite, got {a.tolist()!r}")
    scale = float(np.max(np.abs(a))) if a.size else 0.0
    if np.max(np.abs(a - a.T)) > 1e-9 * scale:
        raise ConfigurationError(f"{name} must be symmetric, got {a.tolist()!r}")
    sym = np.ascontiguousarray(0.5 * a + 0.5 * a.T)  # no overflow near the float64 limit
    with np.errstate(all="ignore"):
        eig = np.linalg.eigvalsh(sym)
    if not np.all(np.isfinite(eig)):
        raise ConfigurationError(f"{name} is too large to use, got {a.tolist()!r}")
    tol = 1e-12 * max(scale, 1e-300)
    if (definite and eig.min() <= 0.0) or eig.min() < -tol:
        kind = "positive definite" if definite else "positive semi-definite"
        raise ConfigurationError(
            f"{name} must be {kind}, got {a.tolist()!r} (eigenvalues {eig.tolist()!r})"
        )
    return sym


def input_covariance(Q: ArrayLike) -> tuple[float, float, float]:
    """The 2x2 input covariance ``Q`` of a predict, checked as :func:`check_covariance` does
    (finite, symmetric, positive semi-definite, m^2); returns (q00, q01, q11) of its
    symmetric part.

    A float64 numpy array that clearly passes is checked in closed form (a few microseconds,
    against tens for the general check, which matters at one predict per odometry sample);
    anything else (other types, failures, matrices near the positive semi-definite boundary)
    takes :func:`check_covariance` for the same result or the same error.
    """
    if type(Q) is np.ndarray and Q.shape == (2, 2) and Q.dtype == _F64:
        (a, b), (c, d) = Q.tolist()
        finite = math.isfinite(a + b + c + d)  # False for NaN or inf anywhere
        scale = max(abs(a), abs(b), abs(c), abs(d))
        # not so small or large that squares underflow or overflow, and symmetric
        if finite and 1e-290 < scale < 1e290 and abs(b - c) <= 1e-9 * scale:
            m = 0.5 * b + 0.5 * c
            an, mn, dn = a / scale, m / scale, d / scale
            half = 0.5 * (an - dn)
            low = 0.5 * (an + dn) - math.sqrt(half * half + mn * mn)  # smaller eigenvalue
            # Accept only clearly inside the tolerance (-1e-12): the closed form loses digits
            # to cancellation (~1e-16), so a Q near the boundary is left to the general check.
            if low >= -0.99e-12:
                return 0.5 * a + 0.5 * a, m, 0.5 * d + 0.5 * d  # check_covariance's values
        elif finite and scale == 0.0:
            return 0.5 * a + 0.5 * a, 0.5 * b + 0.5 * c, 0.5 * d + 0.5 * d
    q = check_covariance("Q", Q, 2, definite=False)
    return float(q[0, 0]), float(q[0, 1]), float(q[1, 1])


class StateBlock:
    """A read-only attribute of a filter: a copy of the state's entries [lo, hi) (``of="x"``)
    or of that block of the covariance (``of="P"``); hi None: to the end. theta, when
    included, is in (-pi, pi]."""

    def __init__(self, of: Literal["x", "P"], lo: int, hi: int | None, doc: str) -> None:
        self._cov = of == "P"
        self._lo = lo
        self._hi = hi
        self.__doc__ = doc

    @overload
    def __get__(self, obj: None, owner: type) -> StateBlock: ...
    @overload
    def __get__(self, obj: EKFBase, owner: type) -> FloatArray: ...
    def __get__(self, obj: EKFBase | None, owner: type) -> StateBlock | FloatArray:
        if obj is None:
            return self
        lo, hi = self._lo, self._hi
        if self._cov:
            return obj._P_view[lo:hi, lo:hi].copy()
        return obj._x_view[lo:hi].copy()


class EKFBase:
    """The EKF front end both filters share: state access, reset, predict and the updates.

    A subclass fixes the state size :attr:`N` and the kernel buffer layout
    (:mod:`mssr.fusion.kernels`); everything else, including every argument check, is here
    once. ``x``/``P`` are the whole state and covariance, ``pose``/``pose_cov`` their pose
    part (the first three states: x m, y m, theta rad).

    Every method validates its inputs before it changes anything: on an error (a
    :class:`~mssr.errors.ConfigurationError`, also a ValueError) x and P are exactly as
    they were. Not thread-safe: one filter belongs to one thread.

    Fast path: pass z and R as float64 C-contiguous numpy arrays (other array-likes work but
    are converted on each call); :meth:`predict_update_pose` does both steps in one kernel
    call. Numbers may be any real numbers, numpy scalars included; text, None, complex and
    integers too large for a float are refused. (One exception, for speed: the predicts'
    increments are first handed to numba as they are, which converts a bool like a number;
    everywhere else bools are refused.)
    """

    __slots__ = ("_L", "_P_view", "_delta", "_innov", "_s", "_x_view")

    N: ClassVar[int]
    """The state dimension."""

    def __init__(
        self,
        size: int,
        offsets: tuple[int, int, int, int],
        wheelbase: float,
        delta: float,
        max_distance: float,
        max_angle: float,
    ) -> None:
        """Allocate the kernel buffer: ``size`` floats; ``offsets`` = where P, the
        innovation, 1/L and delta live in it (see :mod:`mssr.fusion.kernels`)."""
        i_p, i_innov, i_inv_l, i_delta = offsets
        L = check_positive(wheelbase, "wheelbase")
        d = check_nonnegative(delta, "delta")
        n = self.N
        self._L = L
        self._delta = d
        self._s = np.zeros(size, dtype=_F64)
        self._s[i_inv_l] = 1.0 / L
        self._s[i_delta] = d
        self._s[size - 2] = check_positive(max_distance, "max_distance")
        self._s[size - 1] = check_positive(max_angle, "max_angle")
        self._x_view = self._s[0:n]
        self._P_view = self._s[i_p : i_p + n * n].reshape(n, n)
        self._innov = tuple(self._s[i_innov : i_innov + m] for m in (1, 2, 3))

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
    def max_distance(self) -> float:
        """The bound of a measurement's distances, m (see the module docstring)."""
        return float(self._s[-2])

    @property
    def max_angle(self) -> float:
        """The bound of a measurement's |angle|, rad."""
        return float(self._s[-1])

    x = StateBlock("x", 0, None, "A copy of the state (N,), the pose (x m, y m, theta rad) first.")
    P = StateBlock("P", 0, None, "A copy of the N x N covariance (pose block: m^2, m rad, rad^2).")
    pose = StateBlock("x", 0, 3, "A copy of the pose (x m, y m, theta rad): ``x[:3]``.")
    pose_cov = StateBlock("P", 0, 3, "A copy of the pose's 3x3 covariance: ``P[:3, :3]``.")

    def reset(self, x: ArrayLike, P: ArrayLike) -> None:
        """Set the state (N,) and its N x N covariance (validated first; on error nothing
        changes). theta is wrapped into (-pi, pi].

        Raises:
            ConfigurationError: x not N finite numbers; P not a finite symmetric positive
                semi-definite N x N matrix.
        """
        n = self.N
        xa = check_array(x, "x", ((n,),), finite=True)
        Pa = check_covariance("P", P, n, definite=False)
        self._x_view[:] = xa
        self._x_view[2] = wrap_angle(float(xa[2]))
        self._P_view[:, :] = Pa

    # ------------------------------------------------------------------ predict

    def predict(self, d_right: float, d_left: float, *, Q: ArrayLike | None = None) -> None:
        """Time update (eqs 7-8) with the wheel increments of one step, m.

        Args:
            d_right, d_left: distance each wheel covered since the last predict, m.
            Q: optional 2x2 covariance of (d_right, d_left), m^2, replacing the delta model
                of eq (12) for this step (symmetric positive semi-definite).

        Raises:
            ConfigurationError: increments that are not finite real numbers, an invalid Q,
                or a step that would overflow (state untouched).
        """
        if Q is None:
            if _FAST:
                try:
                    code = _predict_delta(self._s, d_right, d_left)
                except TypeError:  # not a number numba knows (text, None, 10**400, ...)
                    code = _predict_delta(self._s, *self._increments(d_right, d_left))
            else:
                code = _predict_delta(self._s, *self._increments(d_right, d_left))
        else:
            dr, dl = self._increments(d_right, d_left)
            q00, q01, q11 = input_covariance(Q)
            code = _k.predict_q(self._s, dr, dl, q00, q01, q11)
        if code < 0.0:
            self._predict_error(code, d_right, d_left, Q)

    @staticmethod
    def _increments(d_right: object, d_left: object) -> tuple[float, float]:
        return check_finite(d_right, "d_right"), check_finite(d_left, "d_left")

    @staticmethod
    def _predict_error(code: float, d_right: object, d_left: object, Q: object) -> None:
        step = f"({d_right!r}, {d_left!r}) m"
        if code == _k.ERR_OVERFLOW:
            raise ConfigurationError(
                f"the step {step}"
                + ("" if Q is None else f" with Q={Q!r}")
                + " would make the state or its covariance overflow; state left unchanged"
            )
        raise ConfigurationError(f"increments must be finite, got {step}; state left unchanged")

    # ------------------------------------------------------------------ updates

    def _raise(self, code: float, **ctx: object) -> None:
        landmark = ctx.setdefault("landmark", None)
        at = "" if landmark is None else f" (landmark {landmark})"
        message = _ERRORS[code].format(at=at, dmax=self.max_distance, amax=self.max_angle, **ctx)
        raise ConfigurationError(message + "; state left unchanged")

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
            ConfigurationError: z not finite or beyond the bounds, R not finite symmetric
                positive definite, or a bad gate (x and P untouched).
        """
        if gate_probability is None and gate_distance is None:  # inline: a hot path
            gate2 = _INF
        else:
            gate2 = gate_threshold(3, gate_probability, gate_distance)
        if _FAST:
            try:
                code = _pose_update(self._s, z, R, gate2)  # type: ignore[arg-type]
            except TypeError:
                code = _pose_update(self._s, _vector("z", z, 3), _matrix("R", R, 3), gate2)
        else:
            code = _pose_update(self._s, _vector("z", z, 3), _matrix("R", R, 3), gate2)
        if code < 0.0:
            self._raise(code, z=_shown(z), R=_shown(R))
        return _new_result(code <= gate2, code, self._innov[2].copy())

    def predict_update_pose(
        self,
        d_right: float,
        d_left: float,
        z: ArrayLike,
        R: ArrayLike,
        *,
        gate_probability: float | None = None,
        gate_distance: float | None = None,
    ) -> UpdateResult:
        """:meth:`predict` (delta model) then :meth:`update_pose`, in one kernel call.

        Args:
            d_right, d_left: wheel increments of this step, m.
            z: measured pose [x, y, theta], m and rad.
            R: its (3, 3) covariance, m^2, m*rad, rad^2.
            gate_probability, gate_distance: as for :meth:`update_pose`.

        Everything is validated first, and an update that fails undoes the predict: on
        error neither step happens. (An update the gate rejects is no error: the predict
        stays, and the result says ``accepted=False``.)
        """
        if gate_probability is None and gate_distance is None:  # inline: a hot path
            gate2 = _INF
        else:
            gate2 = gate_threshold(3, gate_probability, gate_distance)
        if _FAST:
            try:
                code = _predict_pose_update(
                    self._s,
                    d_right,
                    d_left,
                    z,  # type: ignore[arg-type]
                    R,  # type: ignore[arg-type]
                    gate2,
                )
            except TypeError:
                code = self._predict_pose_slow(d_right, d_left, z, R, gate2)
        else:
            code = self._predict_pose_slow(d_right, d_left, z, R, gate2)
        if code < 0.0:
            if code in (_k.ERR_U_INVALID, _k.ERR_OVERFLOW):
                self._predict_error(code, d_right, d_left, None)
            self._raise(code, z=_shown(z), R=_shown(R))
        return _new_result(code <= gate2, code, self._innov[2].copy())

    def _predict_pose_slow(
        self, d_right: float, d_left: float, z: ArrayLike, R: ArrayLike, gate2: float
    ) -> float:
        dr, dl = self._increments(d_right, d_left)
        code: float = _predict_pose_update(
            self._s, dr, dl, _vector("z", z, 3), _matrix("R", R, 3), gate2
        )
        return code

    def update_heading(
        self,
        theta: float,
        variance: float,
        *,
        gate_probability: float | None = None,
        gate_distance: float | None = None,
    ) -> UpdateResult:
        """Heading measurement (a compass alone), rad, with its variance, rad^2;
        H = [0 0 1 | 0]. The innovation wrap(theta - x[2]) is wrapped into (-pi, pi]."""
        th = check_finite(theta, "theta")
        var = check_finite(variance, "variance")
        gate2 = _gate2(1, gate_probability, gate_distance)
        return self._measure(1, _HEADING, th, var, _NO_ARRAY, _NO_MATRIX, _NO_ARRAY, gate2, "")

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
        gate2 = _gate2(2, gate_probability, gate_distance)
        return self._measure(2, _POSITION, 0.0, 0.0, z_xy, R, _NO_ARRAY, gate2, "z_xy")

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
            ConfigurationError: invalid z/R/landmark, a negative range, values beyond the
                bounds, or the robot standing on the landmark (x and P untouched).
        """
        gate2 = _gate2(2, gate_probability, gate_distance)
        return self._measure(
            2, _LANDMARK, 0.0, 0.0, z_range_bearing, R, landmark_xy, gate2, "z_range_bearing"
        )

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
        b = check_finite(bearing, "bearing")
        var = check_finite(variance, "variance")
        gate2 = _gate2(1, gate_probability, gate_distance)
        return self._measure(1, _BEARING, b, var, _NO_ARRAY, _NO_MATRIX, landmark_xy, gate2, "")

    def _measure(
        self,
        m: int,
        model: int,
        a: float,
        b: float,
        z: ArrayLike,
        R: ArrayLike,
        landmark: ArrayLike,
        gate2: float,
        z_name: str,
    ) -> UpdateResult:
        """Run :func:`mssr.fusion.kernels.update` (an m-dimensional measurement): first with
        the caller's objects, then, if they are not float64 C-contiguous arrays, checked and
        converted; raise on an error code. (Only arrays are tried as they are: for a list or
        a tuple numba's failed dispatch, which explains itself, costs far more than the
        conversion.)"""
        if _FAST and type(z) is np.ndarray and type(R) is np.ndarray and (
                type(landmark) is np.ndarray):
            try:
                code = _update(self._s, model, a, b, z, R, landmark, gate2)
            except TypeError:
                code = _update(self._s, model, a, b, *_checked(m, z, R, landmark, z_name), gate2)
        else:
            code = _update(self._s, model, a, b, *_checked(m, z, R, landmark, z_name), gate2)
        if code < 0.0:
            if z is _NO_ARRAY:
                self._raise(code, z=a, R=b, landmark=_shown(landmark))
            self._raise(code, z=_shown(z), R=_shown(R), landmark=_shown(landmark))
        return _new_result(code <= gate2, code, self._innov[m - 1].copy())

    def __repr__(self) -> str:
        x = self._x_view
        more = "" if self.N == 3 else f", calibration=[{x[3]:.6g}, {x[4]:.6g}, {x[5]:.6g}]"
        return (
            f"{type(self).__name__}(wheelbase={self._L!r}, delta={self._delta!r}, "
            f"pose=[{x[0]:.6g}, {x[1]:.6g}, {x[2]:.6g}]{more})"
        )


class DiffDriveEKF(EKFBase):
    """The paper's extended Kalman filter for a differential-drive robot, x = (x, y, theta).

    Args:
        wheelbase: L, m (paper: 0.6).
        delta: the input-noise factor of eq (12): var(dR) = delta dR^2 (paper: 0.01).
        x0: initial state (x m, y m, theta rad); default the origin facing +x.
        P0: initial 3x3 covariance (m^2, m rad, rad^2), symmetric positive semi-definite;
            default zeros (the start pose is known exactly, as in the paper).
        max_distance: bound of a measurement's distances, m (default 1e8).
        max_angle: bound of a measurement's |angle|, rad (default 1e6).

    The methods are :class:`EKFBase`'s; here ``x`` is the pose and ``P`` its covariance
    (the same arrays as ``pose`` and ``pose_cov``).
    """

    __slots__ = ()

    N = 3

    def __init__(
        self,
        wheelbase: float = 0.6,
        delta: float = 0.01,
        x0: ArrayLike | None = None,
        P0: ArrayLike | None = None,
        *,
        max_distance: float = DEFAULT_MAX_DISTANCE,
        max_angle: float = DEFAULT_MAX_ANGLE,
    ) -> None:
        super().__init__(
            _k.STATE_SIZE, (3, 12, _k.I_INV_L, _k.I_DELTA), wheelbase, delta, max_distance,
            max_angle,
        )  # fmt: skip
        self.reset(
            np.zeros(3) if x0 is None else x0,
            np.zeros((3, 3)) if P0 is None else P0,
        )
