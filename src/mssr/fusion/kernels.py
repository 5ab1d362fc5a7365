"""Numba kernels of the EKFs (equations (7)-(13)): the fusion package's one numba cache unit.

Everything here is ``@njit(cache=True)`` and works on preallocated float64 C-contiguous
buffers, so a step allocates nothing. The Python-facing filters
(:class:`~mssr.fusion.ekf.DiffDriveEKF`, :class:`~mssr.fusion.calibrating.CalibratingDiffDriveEKF`)
and the batch runners (:func:`~mssr.fusion.batch.run_ekf`, ``run_ekf_many``) call the step
functions below; the maths exists once, and each measurement model (h and H) once for both
filters.

**One cache unit.** numba keys the on-disk cache of a function on its own source file only:
a cached kernel that compiled in a jitted function from another file would keep the old code
after that file changed. So every jitted function the fusion kernels use lives in this file
(including a copy of the angle wrap, :func:`_wrap`, the twin of
:func:`mssr.kinematics.kernels.wrap_angle_nb`), and nothing here calls a jitted function of
another file. Editing this file rebuilds its cache; nothing else needs deleting.

Buffers (one per filter; the kernels tell the two apart by their length):

- 3-state (:data:`STATE_SIZE`): ``s[0:3]`` = x = (x m, y m, theta rad), ``s[3:12]`` = P
  (3x3, row-major; m^2, m rad, rad^2), ``s[12:15]`` = the last update's innovation (first m
  entries), ``s[16]`` = 1/L (1/m), ``s[17]`` = delta (eq (12)).
- 6-state (:data:`CAL_STATE_SIZE`): ``s[0:6]`` = (x m, y m, theta rad, s, w, k rad/m),
  ``s[6:42]`` = P (6x6, row-major), ``s[42:45]`` = the innovation, ``s[45]`` = 1/L,
  ``s[46]`` = delta, ``s[47:50]`` = the calibration's random walks (q_s per m, q_w per rad,
  q_k rad^2/m^3 per m), then work space (no meaning between calls).
- both: the last two entries are the measurement bounds, ``s[-2]`` = the largest distance
  (m: |x|, |y| of a position, a landmark's coordinates, a range) and ``s[-1]`` = the largest
  |angle| (rad) a measurement may hold; beyond them a measurement is rejected (ERR_Z_BOUNDS).

Update kernels return the innovation's NIS (squared Mahalanobis distance y^T S^-1 y >= 0;
the update was applied iff NIS <= gate2) or a negative status code (then nothing was
changed): see the ``ERR_*`` constants.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

__all__ = [
    "BEARING",
    "CAL_I_DELTA",
    "CAL_I_INNOV",
    "CAL_I_INV_L",
    "CAL_I_P",
    "CAL_I_WALK",
    "CAL_N",
    "CAL_STATE_SIZE",
    "ERR_DEGENERATE",
    "ERR_OVERFLOW",
    "ERR_R_NONFINITE",
    "ERR_R_NOT_PD",
    "ERR_R_NOT_SYMMETRIC",
    "ERR_SHAPE",
    "ERR_S_SINGULAR",
    "ERR_U_INVALID",
    "ERR_Z_BOUNDS",
    "ERR_Z_INVALID",
    "HEADING",
    "I_DELTA",
    "I_INV_L",
    "LANDMARK",
    "POSITION",
    "STATE_SIZE",
    "adaptive_r33_window",
    "delta_q",
    "first_invalid",
    "pose_update",
    "predict_delta",
    "predict_pose_update",
    "predict_q",
    "run_many",
    "run_sequence",
    "update",
]

FloatArray = NDArray[np.float64]

# The 3-state buffer
STATE_SIZE = 20
I_INV_L = 16  # s[16] = 1 / wheelbase, 1/m (read by the Python-facing predict kernels)
I_DELTA = 17  # s[17] = delta of eq (12)

# The 6-state buffer (pose + odometry calibration s, w, k)
CAL_N = 6  # state dimension
CAL_I_P = 6  # s[6:42]: P, row-major
CAL_I_INNOV = 42  # s[42:45]: innovation
CAL_I_INV_L = 45
CAL_I_DELTA = 46
CAL_I_WALK = 47  # s[47], s[48], s[49]: q_s, q_w, q_k
_CW_F = 50  # F rows 0-2 (3x6)
_CW_M = 68  # M = F P rows 0-2 (3x6)
_CW_U = 86  # U = P H^T (6x3)
_CW_K = 104  # K (6x3)
_CW_KH = 122  # K Hp (6x3): the non-zero columns of K H
_CW_N = 140  # (I - K H) P (6x6)
_CW_B = 176  # the pose and P saved before a predict (3 + 36), to roll back a failed step
CAL_STATE_SIZE = 217  # ... + the two measurement bounds

ERR_Z_INVALID = -1.0  # z not finite (or a negative range)
ERR_R_NONFINITE = -2.0
ERR_R_NOT_SYMMETRIC = -3.0
ERR_R_NOT_PD = -4.0
ERR_DEGENERATE = -5.0  # the robot sits on the landmark: range/bearing undefined
ERR_S_SINGULAR = -6.0  # H P H^T + R not invertible (e.g. its determinant overflows)
ERR_SHAPE = -7.0  # z or R has the wrong length / shape
ERR_U_INVALID = -8.0  # wheel increments (or Q) not finite
ERR_OVERFLOW = -9.0  # the step would make the state or covariance overflow (too large)
ERR_Z_BOUNDS = -10.0  # finite, but beyond the filter's measurement bounds (s[-2], s[-1])

# The measurement models of :func:`update` (pose updates have their own kernels)
HEADING = 0
POSITION = 1
LANDMARK = 2
BEARING = 3

# Explicit signatures of the kernels Python calls step by step (predict, the updates): calling
# them with anything else raises TypeError at once (the wrapper then converts and validates),
# and their machine code is loaded from the cache at import. One signature each: every extra
# one costs a numba dispatch ~30 ns per call. (So the predicts take what numba converts to
# float64, bools included; the wrapper's checking path refuses bools.)
_S = "float64[::1]"
_V = "Array(float64, 1, 'C', readonly=True)"
_M = "Array(float64, 2, 'C', readonly=True)"

# The kernels that run the predict and pose-update maths (the Python-facing ones and the batch
# runners, so that both give bit-identical results) let LLVM contract a * b + c into fused
# multiply-adds: one rounding instead of two (results move by ~1 ulp, never less accurate),
# ~100 fewer instructions per step. Only "contract": no assumption about NaN or infinity
# (NaN rows and the input checks keep working) and no reassociation.
_FM = {"contract"}

# Relative tolerance on R's asymmetry; the symmetric part (R + R^T) / 2 is used.
_SYM_RTOL = 1e-9

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_EYE3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
_ZERO3 = (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- the angle wrap


@njit(cache=True)
def _wrap(a: float) -> float:
    """``a`` (rad) into (-pi, pi], bit-identical to :func:`mssr.units.wrap_angle`.

    The twin of :func:`mssr.kinematics.kernels.wrap_angle_nb` (this cache unit's own copy;
    see the module docstring). For -3 pi < a < 3 pi the fmod reduces to adding or
    subtracting 2 pi, which is exact (Sterbenz): both candidates are formed and selected
    without a branch on the data.
    """
    t = a + _PI
    hi = (t - _TWO_PI) - _PI
    lo = (t + _TWO_PI) - _PI
    w = hi if a > _PI else lo
    w = _PI if w <= -_PI else w
    w = a if -_PI < a <= _PI else w
    if -_TWO_PI < t < 2.0 * _TWO_PI:
        return w
    if not np.isfinite(a):
        return np.nan
    w = float(np.fmod(t, _TWO_PI))  # the general case, as mssr.units.wrap_angle
    w = (w + _TWO_PI if w <= 0.0 else w) - _PI
    return _PI if w <= -_PI else w


# --------------------------------------------------------------------------- sin and cos

# sin and cos of the heading in one inline function. libm's sincos is a call (every live
# value spills around it) of ~110 instructions and costs as much as the rest of a predict.
# Here: reduction by pi/2 (Cody-Waite; pi/2 as a 33-bit head and a tail, so n * head is
# exact; n rounded to nearest by adding and subtracting 1.5 * 2^52) and the classic minimax
# polynomials on [-pi/4, pi/4] (the coefficients of fdlibm's __kernel_sin/__kernel_cos),
# evaluated by Estrin's scheme (short dependency chains). Within 2 ulp of libm for
# |a| < 64; absolute error below 3e-16 everywhere (near a zero of sin or cos, < 1e-25).
_PIO2_HI = 1.57079632673412561417e00
_PIO2_LO = 6.07710050650619224932e-11
_TWO_OVER_PI = 6.36619772367581382433e-01
_ROUND = 6755399441055744.0  # 1.5 * 2^52: (v + _ROUND) - _ROUND = v rounded to an integer
_SC_MAX = 64.0  # |a| beyond this (never a wrapped heading plus half a step's turn): libm
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit(cache=True, inline="always")
def _sincos(a: float) -> tuple[float, float]:
    """(sin a, cos a), a in rad."""
    if not abs(a) < _SC_MAX:
        return math.sin(a), math.cos(a)
    n = (a * _TWO_OVER_PI + _ROUND) - _ROUND
    r = (a - n * _PIO2_HI) - n * _PIO2_LO  # a = n pi/2 + r, |r| <= pi/4
    z = r * r
    z2 = z * z
    z4 = z2 * z2
    ps = (_S1 + _S2 * z) + z2 * (_S3 + _S4 * z) + z4 * (_S5 + _S6 * z)
    pc = (_C1 + _C2 * z) + z2 * (_C3 + _C4 * z) + z4 * (_C5 + _C6 * z)
    s = r + (r * z) * ps
    c = (1.0 - 0.5 * z) + z2 * pc
    q = int(n) & 3  # the quadrant
    sa = c if q & 1 else s
    ca = s if q & 1 else c
    return (-sa if q & 2 else sa), (-ca if (q + 1) & 2 else ca)


# --------------------------------------------------------------------------- predict (7), (8)
#
# The step kernels work on the filter state as a tuple of values (numba keeps it in
# registers): ``State`` = (x, y, theta, p00, p01, p02, p11, p12, p22), the pose and the upper
# triangle of the symmetric P. The Python-facing kernels load it from ``s`` and store it
# back; the batch runners keep it in registers for a whole sequence.

State = tuple[float, float, float, float, float, float, float, float, float]


@njit(cache=True, inline="always")
def _load(s: FloatArray) -> State:
    """The state tuple from a state buffer (P's upper triangle)."""
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[7], s[8], s[11])


@njit(cache=True, inline="always")
def _put3(s: FloatArray, i: int, a: float, b: float, c: float) -> None:
    """s[i:i + 3] = (a, b, c)."""
    s[i] = a
    s[i + 1] = b
    s[i + 2] = c


@njit(cache=True, inline="always")
def _put_p(po: FloatArray, i: int, st: State) -> None:
    """Write the state's P as a full row-major 3x3 at po[i:i + 9]."""
    _put3(po, i, st[3], st[4], st[5])
    _put3(po, i + 3, st[4], st[6], st[7])
    _put3(po, i + 6, st[5], st[7], st[8])


@njit(cache=True, inline="always")
def _store(s: FloatArray, st: State) -> None:
    """Write a state tuple into a state buffer, P mirrored into the full 3x3."""
    _put3(s, 0, st[0], st[1], st[2])
    _put_p(s, 3, st)


@njit(cache=True, inline="always")
def _predict(st: State, dr: float, dl: float, inv_L: float, v: Vec3) -> State:
    """x = f(x, u) (eq 7) and P = A P A^T + W Q W^T (eq 8, corrected); returns the new state.

    u = (dr, dl) wheel increments, m. The input noise comes as v = (vss, vst, vtt), the
    covariance V = T Q T^T of (ds, dth) = T u (see :func:`_v_of_q`), so that W = J T with
    J = df/d(ds, dth) and W Q W^T = J V J^T (fewer flops than forming W).
    """
    x, y, th, p00, p01, p02, p11, p12, p22 = st
    vss, vst, vtt = v
    ds = 0.5 * (dr + dl)
    dth = (dr - dl) * inv_L
    phi = th + 0.5 * dth
    sn, c = _sincos(phi)
    # A = df/dx = I + a e3^T with a = (a0, a1, 0):
    # A P A^T = P + a p3^T + p3 a^T + p22 a a^T = P + a b^T + b a^T (+ a p22 in column 3),
    # b = p3 + a p22 / 2 (p3 = P's third column)
    a0 = -ds * sn
    a1 = ds * c
    hp = 0.5 * p22
    b0 = p02 + a0 * hp
    b1 = p12 + a1 * hp
    # J = [[c, h0], [sn, h1], [0, 1]] with h = a / 2; J V J^T by columns:
    # (i, 2) = e_i = c_i vst + h_i vtt, (i, j < 2) = c_i g_j + h_i e_j, g_j = c_j vss + h_j vst
    h0 = 0.5 * a0
    h1 = 0.5 * a1
    e0 = c * vst + h0 * vtt
    e1 = sn * vst + h1 * vtt
    g0 = c * vss + h0 * vst
    g1 = sn * vss + h1 * vst
    return (
        x + ds * c,
        y + ds * sn,
        _wrap(th + dth),
        p00 + 2.0 * a0 * b0 + (c * g0 + h0 * e0),
        p01 + (a0 * b1 + a1 * b0) + (c * g1 + h0 * e1),
        p02 + a0 * p22 + e0,
        p11 + 2.0 * a1 * b1 + (sn * g1 + h1 * e1),
        p12 + a1 * p22 + e1,
        p22 + vtt,
    )


@njit(cache=True, inline="always")
def _v_of_q(q00: float, q01: float, q11: float, inv_L: float) -> Vec3:
    """V = T Q T^T, T = [[1/2, 1/2], [1/L, -1/L]]: the covariance of (ds m, dth rad) from
    Q = [[q00, q01], [q01, q11]] of (dr, dl), m^2. Returns (vss m^2, vst m rad, vtt rad^2)."""
    return (
        0.25 * (q00 + 2.0 * q01 + q11),
        0.5 * inv_L * (q00 - q11),
        inv_L * inv_L * (q00 - 2.0 * q01 + q11),
    )


@njit(cache=True, inline="always")
def delta_q(dr: float, dl: float, delta: float) -> tuple[float, float, float]:
    """The paper's input noise (12) on increments: Q = diag(delta dR^2, delta dL^2), m^2."""
    return delta * dr * dr, 0.0, delta * dl * dl


@njit(cache=True, inline="always")
def _v_delta(dr: float, dl: float, inv_L: float, delta: float) -> Vec3:
    """:func:`_v_of_q` of :func:`delta_q` (Q diagonal: its zero q01 terms left out)."""
    qr, _, ql = delta_q(dr, dl, delta)
    qs = qr + ql
    return 0.25 * qs, 0.5 * inv_L * (qr - ql), inv_L * inv_L * qs


@njit(cache=True, inline="always")
def _finite_state(st: State) -> bool:
    """True when every entry of a state tuple is finite (x - x is 0 only for finite x)."""
    e = (st[0] - st[0]) + (st[1] - st[1]) + (st[2] - st[2])
    e += (st[3] - st[3]) + (st[4] - st[4]) + (st[5] - st[5])
    e += (st[6] - st[6]) + (st[7] - st[7]) + (st[8] - st[8])
    return e == 0.0


# --------------------------------------------------------------------------- update (9)-(11)
#
# Small matrices are tuples (row-major 3x3 = 9 floats): numba keeps them in registers, so an
# update allocates nothing. A measurement of dimension m < 3 is padded to 3: its unused
# innovation entries and H rows are 0 and its unused R block is the identity. Then S is
# block-diagonal [S_m, I], S^-1 = [S_m^-1, I], the padded columns of K are exactly 0, and
# the result equals the m-dimensional update.

Mat3 = tuple[float, float, float, float, float, float, float, float, float]
Vec3 = tuple[float, float, float]
Sym3 = tuple[float, float, float, float, float, float]  # upper triangle 00 01 02 11 12 22


@njit(cache=True, inline="always")
def _det3(a: Mat3) -> float:
    """Determinant of a row-major 3x3."""
    det: float = (
        a[0] * (a[4] * a[8] - a[5] * a[7])
        - a[1] * (a[3] * a[8] - a[5] * a[6])
        + a[2] * (a[3] * a[7] - a[4] * a[6])
    )
    return det


@njit(cache=True, inline="always")
def _inv3(a: Mat3) -> tuple[bool, Mat3]:
    """Inverse of a row-major 3x3 by cofactors; (False, a) when singular or not finite."""
    det = _det3(a)
    if not (det != 0.0 and np.isfinite(det)):
        return False, a
    d = 1.0 / det
    return True, (
        (a[4] * a[8] - a[5] * a[7]) * d,
        (a[2] * a[7] - a[1] * a[8]) * d,
        (a[1] * a[5] - a[2] * a[4]) * d,
        (a[5] * a[6] - a[3] * a[8]) * d,
        (a[0] * a[8] - a[2] * a[6]) * d,
        (a[2] * a[3] - a[0] * a[5]) * d,
        (a[3] * a[7] - a[4] * a[6]) * d,
        (a[1] * a[6] - a[0] * a[7]) * d,
        (a[0] * a[4] - a[1] * a[3]) * d,
    )


@njit(cache=True, inline="always")
def _mul(a: Mat3, b: Mat3) -> Mat3:
    """a b for row-major 3x3."""
    return (
        a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
        a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
        a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
        a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
        a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
        a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
        a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
        a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
        a[6] * b[2] + a[7] * b[5] + a[8] * b[8],
    )


@njit(cache=True, inline="always")
def _t(a: Mat3) -> Mat3:
    """a^T for row-major 3x3 (a reordering: no arithmetic)."""
    return (a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8])


@njit(cache=True, inline="always")
def _mul_bt_sym(a: Mat3, b: Mat3) -> tuple[float, float, float, float, float, float]:
    """Upper triangle (00, 01, 02, 11, 12, 22) of a b^T, for products known to be symmetric.

    :func:`_mul` of a and b^T; inlined, the lower triangle it also forms is never computed.
    """
    m = _mul(a, _t(b))
    return (m[0], m[1], m[2], m[4], m[5], m[8])


@njit(cache=True)
def _update(s: FloatArray, y: Vec3, H: Mat3, R: Mat3, gate2: float) -> float:
    """The linearised measurement update (eqs 9-11) with a Joseph-form covariance.

    y = z - h(x) (angles wrapped), H the (padded) Jacobian, R the (padded) symmetric PD
    measurement covariance. Writes y to s[12:15] and returns the NIS y^T S^-1 y; applies
    x += K y (theta wrapped) and P = (I - K H) P (I - K H)^T + K R K^T only when
    NIS <= gate2. Returns ERR_S_SINGULAR (state untouched) if S cannot be inverted.
    """
    s[12] = y[0]
    s[13] = y[1]
    s[14] = y[2]
    P = (s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11])
    U = _mul(P, _t(H))  # P H^T (3x3: column a is P h_a)
    # S = H P H^T + R (eq 9 with V = I)
    HU = _mul(H, U)
    s01 = 0.5 * (HU[1] + HU[3]) + R[1]
    s02 = 0.5 * (HU[2] + HU[6]) + R[2]
    s12 = 0.5 * (HU[5] + HU[7]) + R[5]
    S = (HU[0] + R[0], s01, s02, s01, HU[4] + R[4], s12, s02, s12, HU[8] + R[8])
    ok, Si = _inv3(S)
    if not ok:
        return ERR_S_SINGULAR
    t0 = Si[0] * y[0] + Si[1] * y[1] + Si[2] * y[2]
    t1 = Si[3] * y[0] + Si[4] * y[1] + Si[5] * y[2]
    t2 = Si[6] * y[0] + Si[7] * y[1] + Si[8] * y[2]
    nis = y[0] * t0 + y[1] * t1 + y[2] * t2
    if not nis <= gate2:
        return nis
    K = _mul(U, Si)  # eq (9)
    # x += K y (eq 10), theta wrapped
    s[0] += K[0] * y[0] + K[1] * y[1] + K[2] * y[2]
    s[1] += K[3] * y[0] + K[4] * y[1] + K[5] * y[2]
    s[2] = _wrap(s[2] + K[6] * y[0] + K[7] * y[1] + K[8] * y[2])
    # Joseph form of eq (11): A = I - K H; P = (A P) A^T + (K R) K^T
    KH = _mul(K, H)
    A = (
        1.0 - KH[0], -KH[1], -KH[2],
        -KH[3], 1.0 - KH[4], -KH[5],
        -KH[6], -KH[7], 1.0 - KH[8],
    )  # fmt: skip
    j1 = _mul_bt_sym(_mul(A, P), A)
    j2 = _mul_bt_sym(_mul(K, R), K)
    _store_p(s, j1, j2)
    return nis


@njit(cache=True, inline="always")
def _store_p(
    s: FloatArray,
    j1: tuple[float, float, float, float, float, float],
    j2: tuple[float, float, float, float, float, float],
) -> None:
    """P = j1 + j2 (upper triangles 00, 01, 02, 11, 12, 22), mirrored into s[3:12]."""
    p00 = j1[0] + j2[0]
    p01 = j1[1] + j2[1]
    p02 = j1[2] + j2[2]
    p11 = j1[3] + j2[3]
    p12 = j1[4] + j2[4]
    p22 = j1[5] + j2[5]
    s[3] = p00
    s[4] = p01
    s[5] = p02
    s[6] = p01
    s[7] = p11
    s[8] = p12
    s[9] = p02
    s[10] = p12
    s[11] = p22


@njit(cache=True)
def _sym_r(R: FloatArray, m: int) -> tuple[float, Mat3]:
    """Validate an m x m array R (finite, symmetric to rtol 1e-9, positive definite) and
    return (0.0, its symmetric part padded to 3x3) or (ERR_* code, identity)."""
    eye = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    scale = 0.0
    for i in range(m):
        for j in range(m):
            v = R[i, j]
            if not np.isfinite(v):
                return ERR_R_NONFINITE, eye
            scale = max(scale, abs(v))
    for i in range(m):
        for j in range(i + 1, m):
            if abs(R[i, j] - R[j, i]) > _SYM_RTOL * scale:
                return ERR_R_NOT_SYMMETRIC, eye
    r00 = R[0, 0]
    if m == 1:
        out = (r00, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    elif m == 2:
        r01 = 0.5 * (R[0, 1] + R[1, 0])
        out = (r00, r01, 0.0, r01, R[1, 1], 0.0, 0.0, 0.0, 1.0)
    else:
        r01 = 0.5 * (R[0, 1] + R[1, 0])
        r02 = 0.5 * (R[0, 2] + R[2, 0])
        r12 = 0.5 * (R[1, 2] + R[2, 1])
        out = (r00, r01, r02, r01, R[1, 1], r12, r02, r12, R[2, 2])
    # Sylvester's criterion (the padding adds unit pivots)
    if not (out[0] > 0.0 and out[0] * out[4] - out[1] * out[3] > 0.0 and _det3(out) > 0.0):
        return ERR_R_NOT_PD, eye
    return 0.0, out


@njit(cache=True, inline="always")
def _pose_core(st: State, inn: Vec3, r: Sym3, gate2: float) -> tuple[float, bool, State]:
    """Pose update (H = I, see :func:`_pose_h`): :func:`_update` specialised (same maths,
    fewer flops).

    inn = z - h(x), theta wrapped; r = (r00, r01, r02, r11, r12, r22), the upper triangle
    of the symmetric PD R (m^2, m rad, rad^2). Returns (NIS or ERR_S_SINGULAR, accepted,
    the new state: st itself unless accepted).
    """
    x, y, th, p00, p01, p02, p11, p12, p22 = st
    r00, r01, r02, r11, r12, r22 = r
    y0, y1, y2 = inn
    # S = P + R (eq 9 with H = V = I) and its inverse by cofactors
    s00 = p00 + r00
    s01 = p01 + r01
    s02 = p02 + r02
    s11 = p11 + r11
    s12 = p12 + r12
    s22 = p22 + r22
    c00 = s11 * s22 - s12 * s12  # C = adj(S) (symmetric), S^-1 = C / det
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    det = s00 * c00 + s01 * c01 + s02 * c02
    if not (det != 0.0 and np.isfinite(det)):
        return ERR_S_SINGULAR, False, st
    d = 1.0 / det
    # u = C y = det S^-1 y: NIS = y^T S^-1 y = (y^T u) / det and K y = P S^-1 y = (P u) / det.
    # Scaling by 1/det last keeps the division off the path to u (shorter step latency).
    u0 = c00 * y0 + c01 * y1 + c02 * y2
    u1 = c01 * y0 + c11 * y1 + c12 * y2
    u2 = c02 * y0 + c12 * y1 + c22 * y2
    nis: float = (y0 * u0 + y1 * u1 + y2 * u2) * d
    if not nis <= gate2:
        return nis, False, st
    # K = P S^-1 (eq 9) = (P C) / det, P C formed while the division runs
    k00 = (p00 * c00 + p01 * c01 + p02 * c02) * d
    k01 = (p00 * c01 + p01 * c11 + p02 * c12) * d
    k02 = (p00 * c02 + p01 * c12 + p02 * c22) * d
    k10 = (p01 * c00 + p11 * c01 + p12 * c02) * d
    k11 = (p01 * c01 + p11 * c11 + p12 * c12) * d
    k12 = (p01 * c02 + p11 * c12 + p12 * c22) * d
    k20 = (p02 * c00 + p12 * c01 + p22 * c02) * d
    k21 = (p02 * c01 + p12 * c11 + p22 * c12) * d
    k22 = (p02 * c02 + p12 * c12 + p22 * c22) * d
    # Joseph form of (11): P = (A P) A^T + (K R) K^T with A = I - K, the products in the
    # order of :func:`_mul` / :func:`_mul_bt_sym` (A's off-diagonal -k as subtractions).
    a00 = 1.0 - k00
    a11 = 1.0 - k11
    a22 = 1.0 - k22
    m00 = a00 * p00 - k01 * p01 - k02 * p02
    m01 = a00 * p01 - k01 * p11 - k02 * p12
    m02 = a00 * p02 - k01 * p12 - k02 * p22
    m10 = a11 * p01 - k10 * p00 - k12 * p02
    m11 = a11 * p11 - k10 * p01 - k12 * p12
    m12 = a11 * p12 - k10 * p02 - k12 * p22
    m20 = a22 * p02 - (k20 * p00 + k21 * p01)
    m21 = a22 * p12 - (k20 * p01 + k21 * p11)
    m22 = a22 * p22 - (k20 * p02 + k21 * p12)
    # K R (R's off-diagonal terms only when it has any: the batch runner's R is diagonal)
    q00 = k00 * r00
    q01 = k01 * r11
    q02 = k02 * r22
    q10 = k10 * r00
    q11 = k11 * r11
    q12 = k12 * r22
    q20 = k20 * r00
    q21 = k21 * r11
    q22 = k22 * r22
    if r01 != 0.0 or r02 != 0.0 or r12 != 0.0:
        q00 += k01 * r01 + k02 * r02
        q01 += k00 * r01 + k02 * r12
        q02 += k00 * r02 + k01 * r12
        q10 += k11 * r01 + k12 * r02
        q11 += k10 * r01 + k12 * r12
        q12 += k10 * r02 + k11 * r12
        q20 += k21 * r01 + k22 * r02
        q21 += k20 * r01 + k22 * r12
        q22 += k20 * r02 + k21 * r12
    new = (
        # x += K y (eq 10) = (P u) / det; theta wrapped
        x + (p00 * u0 + p01 * u1 + p02 * u2) * d,
        y + (p01 * u0 + p11 * u1 + p12 * u2) * d,
        _wrap(th + (p02 * u0 + p12 * u1 + p22 * u2) * d),
        (m00 * a00 - m01 * k01 - m02 * k02) + (q00 * k00 + q01 * k01 + q02 * k02),
        (m01 * a11 - m00 * k10 - m02 * k12) + (q00 * k10 + q01 * k11 + q02 * k12),
        (m02 * a22 - (m00 * k20 + m01 * k21)) + (q00 * k20 + q01 * k21 + q02 * k22),
        (m11 * a11 - m10 * k10 - m12 * k12) + (q10 * k10 + q11 * k11 + q12 * k12),
        (m12 * a22 - (m10 * k20 + m11 * k21)) + (q10 * k20 + q11 * k21 + q12 * k22),
        (m22 * a22 - (m20 * k20 + m21 * k21)) + (q20 * k20 + q21 * k21 + q22 * k22),
    )
    return nis, True, new


# --------------------------------------------------------------------------- the 6-state filter
#
# The odometry-calibrating EKF (docs/calibration.md): with ds_c = (dR + dL)/2 and
# dth_c = (dR - dL)/L, ds = s ds_c, dth = w dth_c + k ds_c, phi = theta + dth/2;
# x += ds cos phi, y += ds sin phi, theta = wrap(theta + dth). F = df/dstate is the identity
# except in rows 0-2; the input noise enters through J = df/d(ds_c, dth_c) and V = T Q T^T,
# T = d(ds_c, dth_c)/d(dR, dL), so that G Q G^T = J V J^T. Every measurement observes the
# pose only: H = [Hp | 0] with Hp the padded 3x3 of the models below, which the update
# exploits. The kernels work in place on the buffer (work space in it).


@njit(cache=True, inline="always")
def _put_row6(
    s: FloatArray, i: int, v0: float, v1: float, v2: float, v3: float, v4: float, v5: float
) -> None:
    """s[i:i + 6] = (v0, ..., v5): one row of a 3x6 work matrix."""
    _put3(s, i, v0, v1, v2)
    _put3(s, i + 3, v3, v4, v5)


@njit(cache=True)
def _cal_predict(s: FloatArray, dr: float, dl: float, q00: float, q01: float, q11: float) -> float:
    """x = f(x, u), P = F P F^T + J V J^T + random walks; Q = [[q00, q01], [q01, q11]] m^2.

    With dR == dL == 0 the pose and the calibration stay, F is the identity and P grows by
    J V J^T only (as DiffDriveEKF's predict with an explicit Q). The caller saved the state
    with :func:`_cal_save`: a step that would overflow is rolled back from it (ERR_OVERFLOW).
    """
    inv_L = s[CAL_I_INV_L]
    ds_c = 0.5 * (dr + dl)
    dth_c = (dr - dl) * inv_L
    sc = s[3]
    w = s[4]
    kd = s[5]
    ds = sc * ds_c
    dth = w * dth_c + kd * ds_c
    phi = s[2] + 0.5 * dth
    sn, c = _sincos(phi)
    a0 = -ds * sn  # d x / d theta
    a1 = ds * c  # d y / d theta
    # F rows 0-2 (rows 3-5 are the identity)
    f = _CW_F
    _put_row6(s, f, 1.0, 0.0, a0, ds_c * c, 0.5 * a0 * dth_c, 0.5 * a0 * ds_c)
    _put_row6(s, f + 6, 0.0, 1.0, a1, ds_c * sn, 0.5 * a1 * dth_c, 0.5 * a1 * ds_c)
    _put_row6(s, f + 12, 0.0, 0.0, 1.0, 0.0, dth_c, ds_c)
    # M = F[0:3, :] P (3x6)
    for i in range(3):
        for col in range(CAL_N):
            acc = 0.0
            for j in range(CAL_N):
                acc += s[f + 6 * i + j] * s[CAL_I_P + 6 * j + col]
            s[_CW_M + 6 * i + col] = acc
    # J = df/d(ds_c, dth_c) (3x2) and V = T Q T^T (covariance of (ds_c, dth_c))
    j00 = sc * c + 0.5 * a0 * kd
    j01 = 0.5 * a0 * w
    j10 = sc * sn + 0.5 * a1 * kd
    j11 = 0.5 * a1 * w
    j20 = kd
    j21 = w
    vss = 0.25 * (q00 + 2.0 * q01 + q11)
    vst = 0.5 * inv_L * (q00 - q11)
    vtt = inv_L * inv_L * (q00 - 2.0 * q01 + q11)
    # JV rows (J V)[i] = (J[i,0] vss + J[i,1] vst, J[i,0] vst + J[i,1] vtt)
    g00 = j00 * vss + j01 * vst
    g01 = j00 * vst + j01 * vtt
    g10 = j10 * vss + j11 * vst
    g11 = j10 * vst + j11 * vtt
    g20 = j20 * vss + j21 * vst
    g21 = j20 * vst + j21 * vtt
    # the pose-calibration blocks: (F P F^T)[i, j >= 3] = M[i, j]
    for i in range(3):
        for j in range(3, CAL_N):
            v = s[_CW_M + 6 * i + j]
            s[CAL_I_P + 6 * i + j] = v
            s[CAL_I_P + 6 * j + i] = v
    # the pose block: M F^T + J V J^T (upper triangle, mirrored)
    for i in range(3):
        for j in range(i, 3):
            acc = 0.0
            for col in range(CAL_N):
                acc += s[_CW_M + 6 * i + col] * s[f + 6 * j + col]
            s[CAL_I_P + 6 * i + j] = acc
    s[CAL_I_P + 0] += g00 * j00 + g01 * j01
    s[CAL_I_P + 1] += g00 * j10 + g01 * j11
    s[CAL_I_P + 2] += g00 * j20 + g01 * j21
    s[CAL_I_P + 7] += g10 * j10 + g11 * j11
    s[CAL_I_P + 8] += g10 * j20 + g11 * j21
    s[CAL_I_P + 14] += g20 * j20 + g21 * j21
    s[CAL_I_P + 6] = s[CAL_I_P + 1]
    s[CAL_I_P + 12] = s[CAL_I_P + 2]
    s[CAL_I_P + 13] = s[CAL_I_P + 8]
    # random walks of the calibration
    s[CAL_I_P + 21] += s[CAL_I_WALK] * abs(ds_c)
    s[CAL_I_P + 28] += s[CAL_I_WALK + 1] * abs(dth_c)
    s[CAL_I_P + 35] += s[CAL_I_WALK + 2] * abs(ds_c)
    # the state
    s[0] += ds * c
    s[1] += ds * sn
    s[2] = _wrap(s[2] + dth)
    e = (s[0] - s[0]) + (s[1] - s[1]) + (s[2] - s[2])
    for i in range(CAL_N * CAL_N):
        e += s[CAL_I_P + i] - s[CAL_I_P + i]
    if e == 0.0:  # x - x is 0 only for finite x
        return 0.0
    _cal_restore(s)
    return ERR_OVERFLOW


@njit(cache=True)
def _cal_update(s: FloatArray, y: Vec3, H: Mat3, R: Mat3, gate2: float) -> float:
    """Measurement update with H = [Hp | 0] (Hp the padded 3x3 row-major pose Jacobian).

    y = z - h(x) (angles wrapped), R the padded symmetric PD covariance. Writes y to
    s[42:45]; returns the NIS, applying x += K y (theta wrapped) and the Joseph form
    P = (I - K H) P (I - K H)^T + K R K^T only when NIS <= gate2. ERR_S_SINGULAR: nothing done.
    """
    y0, y1, y2 = y
    s[CAL_I_INNOV] = y0
    s[CAL_I_INNOV + 1] = y1
    s[CAL_I_INNOV + 2] = y2
    # U = P H^T (6x3): U[i, a] = sum_{j<3} P[i, j] Hp[a, j]
    for i in range(CAL_N):
        p0 = s[CAL_I_P + 6 * i]
        p1 = s[CAL_I_P + 6 * i + 1]
        p2 = s[CAL_I_P + 6 * i + 2]
        for a in range(3):
            s[_CW_U + 3 * i + a] = p0 * H[3 * a] + p1 * H[3 * a + 1] + p2 * H[3 * a + 2]
    # S = Hp U[0:3] + R (3x3), symmetrised
    s00 = H[0] * s[_CW_U] + H[1] * s[_CW_U + 3] + H[2] * s[_CW_U + 6] + R[0]
    s11 = H[3] * s[_CW_U + 1] + H[4] * s[_CW_U + 4] + H[5] * s[_CW_U + 7] + R[4]
    s22 = H[6] * s[_CW_U + 2] + H[7] * s[_CW_U + 5] + H[8] * s[_CW_U + 8] + R[8]
    a01 = H[0] * s[_CW_U + 1] + H[1] * s[_CW_U + 4] + H[2] * s[_CW_U + 7]
    a10 = H[3] * s[_CW_U] + H[4] * s[_CW_U + 3] + H[5] * s[_CW_U + 6]
    a02 = H[0] * s[_CW_U + 2] + H[1] * s[_CW_U + 5] + H[2] * s[_CW_U + 8]
    a20 = H[6] * s[_CW_U] + H[7] * s[_CW_U + 3] + H[8] * s[_CW_U + 6]
    a12 = H[3] * s[_CW_U + 2] + H[4] * s[_CW_U + 5] + H[5] * s[_CW_U + 8]
    a21 = H[6] * s[_CW_U + 1] + H[7] * s[_CW_U + 4] + H[8] * s[_CW_U + 7]
    s01 = 0.5 * (a01 + a10) + R[1]
    s02 = 0.5 * (a02 + a20) + R[2]
    s12 = 0.5 * (a12 + a21) + R[5]
    ok, Si = _inv3((s00, s01, s02, s01, s11, s12, s02, s12, s22))
    if not ok:
        return ERR_S_SINGULAR
    t0 = Si[0] * y0 + Si[1] * y1 + Si[2] * y2
    t1 = Si[3] * y0 + Si[4] * y1 + Si[5] * y2
    t2 = Si[6] * y0 + Si[7] * y1 + Si[8] * y2
    nis: float = y0 * t0 + y1 * t1 + y2 * t2
    if not nis <= gate2:
        return nis
    # K = U S^-1 (6x3), x += K y = U (S^-1 y), K Hp (6x3)
    for i in range(CAL_N):
        u0 = s[_CW_U + 3 * i]
        u1 = s[_CW_U + 3 * i + 1]
        u2 = s[_CW_U + 3 * i + 2]
        k0 = u0 * Si[0] + u1 * Si[3] + u2 * Si[6]
        k1 = u0 * Si[1] + u1 * Si[4] + u2 * Si[7]
        k2 = u0 * Si[2] + u1 * Si[5] + u2 * Si[8]
        s[_CW_K + 3 * i] = k0
        s[_CW_K + 3 * i + 1] = k1
        s[_CW_K + 3 * i + 2] = k2
        s[i] += u0 * t0 + u1 * t1 + u2 * t2
        for j in range(3):
            s[_CW_KH + 3 * i + j] = k0 * H[j] + k1 * H[3 + j] + k2 * H[6 + j]
    s[2] = _wrap(s[2])
    # Nm = (I - K H) P = P - (K Hp) P[0:3, :]
    for i in range(CAL_N):
        c0 = s[_CW_KH + 3 * i]
        c1 = s[_CW_KH + 3 * i + 1]
        c2 = s[_CW_KH + 3 * i + 2]
        for col in range(CAL_N):
            s[_CW_N + 6 * i + col] = s[CAL_I_P + 6 * i + col] - (
                c0 * s[CAL_I_P + col] + c1 * s[CAL_I_P + 6 + col] + c2 * s[CAL_I_P + 12 + col]
            )
    # P = Nm (I - K H)^T + K R K^T, upper triangle then mirrored
    r00 = R[0]
    r01 = R[1]
    r02 = R[2]
    r11 = R[4]
    r12 = R[5]
    r22 = R[8]
    for i in range(CAL_N):
        n0 = s[_CW_N + 6 * i]
        n1 = s[_CW_N + 6 * i + 1]
        n2 = s[_CW_N + 6 * i + 2]
        k0 = s[_CW_K + 3 * i]
        k1 = s[_CW_K + 3 * i + 1]
        k2 = s[_CW_K + 3 * i + 2]
        # (K R)[i]
        e0 = k0 * r00 + k1 * r01 + k2 * r02
        e1 = k0 * r01 + k1 * r11 + k2 * r12
        e2 = k0 * r02 + k1 * r12 + k2 * r22
        for j in range(i, CAL_N):
            v = s[_CW_N + 6 * i + j] - (
                n0 * s[_CW_KH + 3 * j] + n1 * s[_CW_KH + 3 * j + 1] + n2 * s[_CW_KH + 3 * j + 2]
            )
            v += e0 * s[_CW_K + 3 * j] + e1 * s[_CW_K + 3 * j + 1] + e2 * s[_CW_K + 3 * j + 2]
            s[CAL_I_P + 6 * i + j] = v
            s[CAL_I_P + 6 * j + i] = v
    return nis


# --------------------------------------------------------------------------- predict entry points


@njit(cache=True, inline="always")
def _is_cal(s: FloatArray) -> bool:
    """True for a 6-state (calibrating) buffer, False for a 3-state one."""
    cal: bool = s.shape[0] == CAL_STATE_SIZE
    return cal


@njit(cache=True, inline="always")
def _cal_save(s: FloatArray) -> None:
    """Save the 6-state buffer's pose and P, to roll a failed step back (:func:`_cal_restore`)."""
    for i in range(3):
        s[_CW_B + i] = s[i]
    for i in range(CAL_N * CAL_N):
        s[_CW_B + 3 + i] = s[CAL_I_P + i]


@njit(cache=True, inline="always")
def _cal_restore(s: FloatArray) -> None:
    """Restore what :func:`_cal_save` saved."""
    for i in range(3):
        s[i] = s[_CW_B + i]
    for i in range(CAL_N * CAL_N):
        s[CAL_I_P + i] = s[_CW_B + 3 + i]


@njit(cache=True, inline="always")
def _predict_any(s: FloatArray, dr: float, dl: float, q: tuple[float, float, float]) -> float:
    """Predict either filter with Q = [[q0, q1], [q1, q2]] (m^2) of (dR, dL) m; 0.0 or
    ERR_OVERFLOW (nothing changed)."""
    if _is_cal(s):
        _cal_save(s)
        return _cal_predict(s, dr, dl, q[0], q[1], q[2])
    inv_L = s[I_INV_L]
    st = _predict(_load(s), dr, dl, inv_L, _v_of_q(q[0], q[1], q[2], inv_L))
    if not _finite_state(st):
        return ERR_OVERFLOW
    _store(s, st)
    return 0.0


@njit("float64(" + _S + ", float64, float64)", cache=True, fastmath=_FM)
def predict_delta(s: FloatArray, dr: float, dl: float) -> float:
    """Predict (either filter) with the delta model Q = diag(delta dR^2, delta dL^2), eq (12).

    dr, dl: wheel increments, m. Returns 0.0, ERR_U_INVALID or ERR_OVERFLOW (nothing
    changed). For the 6-state filter dR == dL == 0 changes nothing (a parked robot).
    """
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    if _is_cal(s):
        if dr == 0.0 and dl == 0.0:
            return 0.0
        return _predict_any(s, dr, dl, delta_q(dr, dl, s[CAL_I_DELTA]))
    inv_L = s[I_INV_L]
    st = _predict(_load(s), dr, dl, inv_L, _v_delta(dr, dl, inv_L, s[I_DELTA]))
    if not _finite_state(st):
        return ERR_OVERFLOW
    _store(s, st)
    return 0.0


@njit(cache=True, fastmath=_FM)
def predict_q(s: FloatArray, dr: float, dl: float, q00: float, q01: float, q11: float) -> float:
    """Predict (either filter) with an explicit 2x2 input covariance [[q00, q01], [q01, q11]]
    of (dR, dL), m^2, validated by the caller (symmetric PSD).

    Returns 0.0, ERR_U_INVALID or ERR_OVERFLOW (nothing changed).
    """
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    if not (np.isfinite(q00) and np.isfinite(q01) and np.isfinite(q11)):
        return ERR_U_INVALID
    return _predict_any(s, dr, dl, (q00, q01, q11))


# --------------------------------------------------------------------------- measurement models
#
# One copy of each measurement model for both filters: it checks z (and R), and gives the
# innovation y = z - h(x) (angles wrapped), the Jacobian H = dh/d(pose) (padded to 3x3, see
# above; the 6-state filter's H is [H | 0]) and the padded R. Only the pose (s[0:3], the
# same in both buffers) enters h. Every model returns (status, y, H, R); status < 0: ERR_*.


@njit(cache=True)
def _scalar_r(variance: float) -> tuple[float, Mat3]:
    """Validate a scalar variance; (0.0, padded R) or (ERR_* code, identity)."""
    if not np.isfinite(variance):
        return ERR_R_NONFINITE, _EYE3
    if not variance > 0.0:
        return ERR_R_NOT_PD, _EYE3
    return 0.0, (variance, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@njit(cache=True, inline="always")
def _bounds(s: FloatArray) -> tuple[float, float]:
    """The measurement bounds of a buffer: (largest distance m, largest |angle| rad)."""
    n = s.shape[0]
    return s[n - 2], s[n - 1]


@njit(cache=True)
def _z_error(a: float, b: float, c: float) -> float:
    """ERR_Z_INVALID if any of a, b, c is not finite, else ERR_Z_BOUNDS (called once a bound
    check failed)."""
    if np.isfinite(a) and np.isfinite(b) and np.isfinite(c):
        return ERR_Z_BOUNDS
    return ERR_Z_INVALID


@njit(cache=True, inline="always")
def _pose_h(x: float, y: float, th: float, z0: float, z1: float, z2: float) -> Vec3:
    """Pose model h(x) = (x, y, theta), H = I: the innovation z - h(x), theta wrapped."""
    return z0 - x, z1 - y, _wrap(z2 - th)


@njit(cache=True, inline="always")
def _pose_check(s: FloatArray, z: FloatArray, R: FloatArray) -> tuple[float, Mat3]:
    """Check a pose measurement z (3,) (x m, y m, theta rad) within the bounds and its R;
    (0.0, the padded symmetric R) or (ERR_*, identity)."""
    if z.shape[0] != 3 or R.shape[0] != 3 or R.shape[1] != 3:
        return ERR_SHAPE, _EYE3
    dmax, amax = _bounds(s)
    if not (abs(z[0]) <= dmax and abs(z[1]) <= dmax and abs(z[2]) <= amax):
        return _z_error(z[0], z[1], z[2]), _EYE3
    return _sym_r(R, 3)


@njit(cache=True, inline="always")
def _heading(s: FloatArray, theta: float, variance: float) -> tuple[float, Vec3, Mat3, Mat3]:
    """Heading model (a compass): h(x) = theta, H = [0 0 1]; theta rad, variance rad^2."""
    H = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if not abs(theta) <= _bounds(s)[1]:
        return _z_error(theta, 0.0, 0.0), _ZERO3, H, _EYE3
    err, R = _scalar_r(variance)
    return err, (_wrap(theta - s[2]), 0.0, 0.0), H, R


@njit(cache=True, inline="always")
def _position(s: FloatArray, z: FloatArray, R: FloatArray) -> tuple[float, Vec3, Mat3, Mat3]:
    """Position model: h(x) = (x, y) m, H = [[1 0 0], [0 1 0]]; R 2x2, m^2."""
    H = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    if z.shape[0] != 2 or R.shape[0] != 2 or R.shape[1] != 2:
        return ERR_SHAPE, _ZERO3, H, _EYE3
    dmax = _bounds(s)[0]
    if not (abs(z[0]) <= dmax and abs(z[1]) <= dmax):
        return _z_error(z[0], z[1], 0.0), _ZERO3, H, _EYE3
    err, Rt = _sym_r(R, 2)
    return err, (z[0] - s[0], z[1] - s[1], 0.0), H, Rt


@njit(cache=True, inline="always")
def _to_landmark(s: FloatArray, lx: float, ly: float) -> tuple[float, float, float, float]:
    """The landmark at (lx, ly) m seen from the pose in s: (dx, dy) = landmark - (x, y) m,
    q = dx^2 + dy^2 m^2 (0: the robot is on it) and its bearing atan2(dy, dx) - theta, rad."""
    dx = lx - s[0]
    dy = ly - s[1]
    return dx, dy, dx * dx + dy * dy, math.atan2(dy, dx) - s[2]


@njit(cache=True, inline="always")
def _landmark(
    s: FloatArray, z: FloatArray, R: FloatArray, lx: float, ly: float
) -> tuple[float, Vec3, Mat3, Mat3]:
    """Range-bearing model of a known landmark at (lx, ly) m: with (dx, dy) = landmark -
    (x, y), h(x) = (sqrt(dx^2 + dy^2) m, wrap(atan2(dy, dx) - theta) rad); R 2x2."""
    if z.shape[0] != 2 or R.shape[0] != 2 or R.shape[1] != 2:
        return ERR_SHAPE, _ZERO3, _EYE3, _EYE3
    dmax, amax = _bounds(s)
    if not (abs(lx) <= dmax and abs(ly) <= dmax):
        return _z_error(lx, ly, 0.0), _ZERO3, _EYE3, _EYE3
    if not (z[0] >= 0.0 and np.isfinite(z[1])):
        return ERR_Z_INVALID, _ZERO3, _EYE3, _EYE3
    if not (z[0] <= dmax and abs(z[1]) <= amax):
        return _z_error(z[0], z[1], 0.0), _ZERO3, _EYE3, _EYE3
    err, Rt = _sym_r(R, 2)
    dx, dy, q, phi = _to_landmark(s, lx, ly)
    if err < 0.0 or not q > 0.0:
        return (err if err < 0.0 else ERR_DEGENERATE), _ZERO3, _EYE3, Rt
    rng = math.sqrt(q)
    y = (z[0] - rng, _wrap(z[1] - phi), 0.0)
    H = (-dx / rng, -dy / rng, 0.0, dy / q, -dx / q, -1.0, 0.0, 0.0, 0.0)
    return 0.0, y, H, Rt


@njit(cache=True, inline="always")
def _bearing(
    s: FloatArray, bearing: float, variance: float, lx: float, ly: float
) -> tuple[float, Vec3, Mat3, Mat3]:
    """Bearing-only model of a known landmark: h(x) = wrap(atan2(ly - y, lx - x) - theta),
    rad; variance rad^2."""
    dmax, amax = _bounds(s)
    if not (abs(bearing) <= amax and abs(lx) <= dmax and abs(ly) <= dmax):
        return _z_error(bearing, lx, ly), _ZERO3, _EYE3, _EYE3
    err, Rt = _scalar_r(variance)
    dx, dy, q, phi = _to_landmark(s, lx, ly)
    if err < 0.0 or not q > 0.0:
        return (err if err < 0.0 else ERR_DEGENERATE), _ZERO3, _EYE3, Rt
    y = (_wrap(bearing - phi), 0.0, 0.0)
    H = (dy / q, -dx / q, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return 0.0, y, H, Rt


# --------------------------------------------------------------------------- update entry points


@njit(cache=True, inline="always")
def _apply(s: FloatArray, model: tuple[float, Vec3, Mat3, Mat3], gate2: float) -> float:
    """The update of either filter with a measurement model's (status, y, H, R): the status
    if it is an error, else :func:`_update` (3 states) or :func:`_cal_update` (6)."""
    err, y, H, R = model
    if err < 0.0:
        return err
    if _is_cal(s):
        return _cal_update(s, y, H, R, gate2)
    return _update(s, y, H, R, gate2)


@njit(cache=True, inline="always")
def _pose_apply(s: FloatArray, st: State, inn: Vec3, R: Mat3, gate2: float) -> float:
    """:func:`_pose_core` on the 3-state st, the innovation and (if accepted) the result
    written into s; ERR_S_SINGULAR leaves the state in s as it was."""
    v, _, new = _pose_core(st, inn, (R[0], R[1], R[2], R[4], R[5], R[8]), gate2)
    s[12] = inn[0]
    s[13] = inn[1]
    s[14] = inn[2]
    if v >= 0.0 or v != v:  # not an error code (NaN: a NIS that is not a number)
        _store(s, new)
    return v


@njit("float64(" + _S + ", " + _V + ", " + _M + ", float64)", cache=True, fastmath=_FM)
def pose_update(s: FloatArray, z: FloatArray, R: FloatArray, gate2: float) -> float:
    """Full-pose measurement z = (x m, y m, theta rad), R 3x3 (m^2, rad^2); either filter."""
    err, Rt = _pose_check(s, z, R)
    if err < 0.0:
        return err
    if _is_cal(s):
        return _cal_update(s, _pose_h(s[0], s[1], s[2], z[0], z[1], z[2]), _EYE3, Rt, gate2)
    st = _load(s)
    return _pose_apply(s, st, _pose_h(st[0], st[1], st[2], z[0], z[1], z[2]), Rt, gate2)


@njit(
    "float64(" + _S + ", float64, float64, " + _V + ", " + _M + ", float64)",
    cache=True,
    fastmath=_FM,
)
def predict_pose_update(
    s: FloatArray, dr: float, dl: float, z: FloatArray, R: FloatArray, gate2: float
) -> float:
    """:func:`predict_delta` then :func:`pose_update` in one call, either filter.

    Everything is checked first, and a failed update undoes the predict: on any error code
    nothing was changed. (A gate's rejection is no error: the predict stays.)
    """
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    err, Rt = _pose_check(s, z, R)
    if err < 0.0:
        return err
    if _is_cal(s):
        _cal_save(s)
        if not (dr == 0.0 and dl == 0.0):
            q00, q01, q11 = delta_q(dr, dl, s[CAL_I_DELTA])
            err = _cal_predict(s, dr, dl, q00, q01, q11)
            if err < 0.0:
                return err
        inn = _pose_h(s[0], s[1], s[2], z[0], z[1], z[2])
        err = _cal_update(s, inn, _EYE3, Rt, gate2)
        if err < 0.0:
            _cal_restore(s)
        return err
    inv_L = s[I_INV_L]
    st = _predict(_load(s), dr, dl, inv_L, _v_delta(dr, dl, inv_L, s[I_DELTA]))
    if not _finite_state(st):
        return ERR_OVERFLOW
    return _pose_apply(s, st, _pose_h(st[0], st[1], st[2], z[0], z[1], z[2]), Rt, gate2)


@njit(
    "float64(" + _S + ", int64, float64, float64, " + _V + ", " + _M + ", " + _V + ", float64)",
    cache=True,
)
def update(
    s: FloatArray,
    model: int,
    a: float,
    b: float,
    z: FloatArray,
    R: FloatArray,
    landmark: FloatArray,
    gate2: float,
) -> float:
    """One measurement update of either filter, with the model ``model``:

    - HEADING: a compass heading a = theta (rad) with its variance b (rad^2);
    - POSITION: z = (x, y), m, in the filter's frame (e.g. local ENU), R 2x2, m^2;
    - LANDMARK: z = (range m, bearing rad) of a known landmark at ``landmark`` = (x, y) m,
      R 2x2;
    - BEARING: the bearing a (rad, robot frame) of a known landmark at ``landmark``, with
      its variance b (rad^2).

    Arguments a model does not use are ignored. Returns the NIS or an ERR_* code.
    """
    if model == HEADING:
        return _apply(s, _heading(s, a, b), gate2)
    if model == POSITION:
        return _apply(s, _position(s, z, R), gate2)
    if landmark.shape[0] != 2:
        return ERR_SHAPE
    if model == LANDMARK:
        return _apply(s, _landmark(s, z, R, landmark[0], landmark[1]), gate2)
    return _apply(s, _bearing(s, a, b, landmark[0], landmark[1]), gate2)


# --------------------------------------------------------------------------- batch sequences


# nogil: the GIL is released while a sequence runs (other Python threads keep running
# during a long batch). The arrays must not be changed by another thread meanwhile.
@njit(cache=True, nogil=True, fastmath=_FM)
def run_sequence(
    s: FloatArray,
    d_right: FloatArray,
    d_left: FloatArray,
    z: FloatArray,
    r: FloatArray,
    inv_L: float,
    delta: float,
    gate2: float,
    xs: FloatArray,
    Ps: FloatArray,
    nis: FloatArray,
) -> int:
    """Predict + pose update for every step of a sequence, in one call.

    z (N, 3): a row holding any NaN is a step without measurement (predict only);
    r (N, 3): the diagonal of R per step. xs (N, 3) and Ps (N, 3, 3) receive the state after
    each step, nis (N,) the NIS of the step's update (NaN when there was none; an update with
    NIS > gate2 was rejected). If Ps has a single row only the final covariance is kept; if
    nis is empty, NIS values are not stored. s holds the final state (and the last update's
    innovation) afterwards.

    The inputs are checked on the way (the loop reads them anyway; a separate pass over them
    costs more than the check): returns -1, or the first step k whose d_right, d_left, or
    (on a row with a measurement) z or r is invalid (see :func:`first_invalid`); then the
    sequence stopped there, before step k changed anything but the outputs before row k.
    """
    n = d_right.shape[0]
    all_p = Ps.shape[0] == n
    keep_nis = nis.shape[0] == n
    xo = xs.reshape(xs.size)
    po = Ps.reshape(Ps.size)
    st = _load(s)  # the state stays in registers through the loop
    inn = (s[12], s[13], s[14])
    bad = -1
    for k in range(n):
        dr = d_right[k]
        dl = d_left[k]
        z0 = z[k, 0]
        z1 = z[k, 1]
        z2 = z[k, 2]
        # x - x is 0 exactly for finite x, else NaN: e == 0 iff z is finite; a z with a NaN
        # is a step without measurement, one with an infinity (and no NaN) is bad input
        u = (dr - dr) + (dl - dl)
        e = (z0 - z0) + (z1 - z1) + (z2 - z2)
        measured = e == 0.0
        if measured:
            r0 = r[k, 0]
            r1 = r[k, 1]
            r2 = r[k, 2]
            ok = (u == 0.0) & (r0 > 0.0) & (r1 > 0.0) & (r2 > 0.0)
            ok &= (r0 < np.inf) & (r1 < np.inf) & (r2 < np.inf)
        else:
            ok = (u == 0.0) & (np.isnan(z0) | np.isnan(z1) | np.isnan(z2))
        if not ok:
            bad = k
            break
        st = _predict(st, dr, dl, inv_L, _v_delta(dr, dl, inv_L, delta))
        if not measured:
            v = np.nan
        else:
            inn = _pose_h(st[0], st[1], st[2], z0, z1, z2)
            v, _, st = _pose_core(st, inn, (r0, 0.0, 0.0, r1, 0.0, r2), gate2)
        if keep_nis:
            nis[k] = v
        xo[3 * k] = st[0]
        xo[3 * k + 1] = st[1]
        xo[3 * k + 2] = st[2]
        if all_p:
            _put_p(po, 9 * k, st)
    if n > 0 and not all_p:
        _put_p(po, 0, st)
    _store(s, st)
    s[12] = inn[0]
    s[13] = inn[1]
    s[14] = inn[2]
    return bad


@njit(cache=True, parallel=True, fastmath=_FM)
def run_many(
    s0: FloatArray,
    d_right: FloatArray,
    d_left: FloatArray,
    z: FloatArray,
    r: FloatArray,
    inv_L: FloatArray,
    delta: FloatArray,
    gate2: float,
    xs: FloatArray,
    Ps: FloatArray,
    nis: FloatArray,
) -> None:
    """:func:`run_sequence` for M independent filters in parallel (numba prange).

    Every input's leading axis is M (one per filter) or 1 (shared by all filters):
    s0 (M|1, STATE_SIZE), d_right/d_left (M|1, N), z/r (M|1, N, 3), inv_L/delta (M|1,).
    Outputs: xs (M, N, 3), Ps (M, N|1, 3, 3), nis (M, N).
    """
    m_filters = xs.shape[0]
    for i in prange(m_filters):
        s = s0[i % s0.shape[0]].copy()
        run_sequence(
            s,
            d_right[i % d_right.shape[0]],
            d_left[i % d_left.shape[0]],
            z[i % z.shape[0]],
            r[i % r.shape[0]],
            inv_L[i % inv_L.shape[0]],
            delta[i % delta.shape[0]],
            gate2,
            xs[i],
            Ps[i],
            nis[i],
        )


@njit(cache=True, inline="always")
def _row_kind(z: FloatArray, r: FloatArray, k: int) -> int:
    """The one validity rule for row k of a sequence's z and r (N, 3), branch-free:
    0 valid (a row whose z holds a NaN has no measurement, so r is not looked at), 3 z holds
    an infinite value, 4 r is not three positive finite variances (the kinds of
    :func:`first_invalid`)."""
    z0 = z[k, 0]
    z1 = z[k, 1]
    z2 = z[k, 2]
    r0 = r[k, 0]
    r1 = r[k, 1]
    r2 = r[k, 2]
    finite = ((z0 - z0) + (z1 - z1) + (z2 - z2)) == 0.0  # x - x: 0 if finite, NaN if not
    has_nan = (z0 != z0) | (z1 != z1) | (z2 != z2)
    r_ok = (((r0 - r0) + (r1 - r1) + (r2 - r2)) == 0.0) & (min(min(r0, r1), r2) > 0.0)
    return 3 * int((finite | has_nan) ^ True) + 4 * int(finite & (r_ok ^ True))


@njit(cache=True)
def _all_valid(d_right: FloatArray, d_left: FloatArray, z: FloatArray, r: FloatArray) -> bool:
    """True iff :func:`first_invalid` finds nothing: the same conditions, branch-free.

    No early exit and no data-dependent branch (x - x is 0 for finite x, NaN otherwise;
    four accumulators so the additions do not wait on each other): ~4x faster than the
    scan that names the offending value, which only runs when this says False.
    """
    a0 = a1 = a2 = a3 = 0.0
    for w in (d_right, d_left):
        for f in range(w.shape[0]):
            n = w.shape[1]
            k = 0
            while k + 4 <= n:
                a0 += w[f, k] - w[f, k]
                a1 += w[f, k + 1] - w[f, k + 1]
                a2 += w[f, k + 2] - w[f, k + 2]
                a3 += w[f, k + 3] - w[f, k + 3]
                k += 4
            while k < n:
                a0 += w[f, k] - w[f, k]
                k += 1
    if (a0 + a1) + (a2 + a3) != 0.0:  # NaN != 0.0 too
        return False
    n_bad = 0
    for f in range(max(z.shape[0], r.shape[0])):
        zf = z[f % z.shape[0]]
        rf = r[f % r.shape[0]]
        for i in range(zf.shape[0]):
            n_bad += _row_kind(zf, rf, i)
    return n_bad == 0


@njit(cache=True)
def first_invalid(
    d_right: FloatArray, d_left: FloatArray, z: FloatArray, r: FloatArray
) -> tuple[int, int, int]:
    """Scan a (possibly stacked) sequence for the first invalid input in one pass.

    Shapes: d_right, d_left (F, N); z, r (F, N, 3) with F filters (F may differ per input:
    1 or M). Returns (kind, filter, step): kind 0 = all valid, 1 = d_right not finite,
    2 = d_left not finite, 3 = z has an infinite value on a row with a measurement,
    4 = r not a positive finite variance on a row with a measurement.
    """
    if _all_valid(d_right, d_left, z, r):
        return 0, 0, 0
    for f in range(d_right.shape[0]):
        for k in range(d_right.shape[1]):
            if not np.isfinite(d_right[f, k]):
                return 1, f, k
    for f in range(d_left.shape[0]):
        for k in range(d_left.shape[1]):
            if not np.isfinite(d_left[f, k]):
                return 2, f, k
    for f in range(max(z.shape[0], r.shape[0])):
        zf = z[f % z.shape[0]]
        rf = r[f % r.shape[0]]
        for k in range(zf.shape[0]):
            kind = _row_kind(zf, rf, k)
            if kind != 0:
                return kind, f % (z.shape[0] if kind == 3 else r.shape[0]), k
    return 0, 0, 0


# --------------------------------------------------------------------------- eq (13)


@njit(cache=True)
def adaptive_r33_window(
    th_c: FloatArray, th_e: FloatArray, window: int, floor: float, out: FloatArray
) -> None:
    """Eq (13) over sequences: out[k] = max(floor, the mean of wrap(th_c - th_e)^2 (rad^2) over
    the last ``window`` samples up to k). A sliding mean; the running sum is re-summed every window
    steps so rounding does not accumulate over long sequences."""
    n = th_c.shape[0]
    total = 0.0
    for k in range(n):
        d = _wrap(th_c[k] - th_e[k])
        total += d * d
        if k >= window:
            d_old = _wrap(th_c[k - window] - th_e[k - window])
            total -= d_old * d_old
        count = k + 1 if k + 1 < window else window
        if (k + 1) % window == 0:  # exact re-sum of the current window
            total = 0.0
            for i in range(k + 1 - count, k + 1):
                e = _wrap(th_c[i] - th_e[i])
                total += e * e
        mean = total / count
        if mean < 0.0:  # rounding of the running sum
            mean = 0.0
        out[k] = mean if mean > floor else floor
