"""Numba kernels of the paper's EKF, equations (7)-(12): one set of step functions.

Everything here is ``@njit(cache=True)`` and works on preallocated float64 C-contiguous
buffers, so a step allocates nothing. The Python-facing :class:`~mssr.fusion.ekf.DiffDriveEKF`
and the batch runners :func:`~mssr.fusion.batch.run_ekf` / ``run_ekf_many`` call the same
step functions below; the maths exists once.

Buffers:

- state ``s``: float64 (STATE_SIZE,): ``s[0:3]`` = x = (x m, y m, theta rad),
  ``s[3:12]`` = P (3x3, row-major; m^2, m rad, rad^2), ``s[12:15]`` = the last update's
  innovation (first m entries), ``s[16]`` = 1/L (1/m), ``s[17]`` = delta (eq (12)).

Update kernels return the innovation's NIS (squared Mahalanobis distance y^T S^-1 y >= 0;
the update was applied iff NIS <= gate2) or a negative status code (nothing was changed):
see the ``ERR_*`` constants.

Caching caveat: numba's on-disk cache is keyed on this file only. The kernels inline
:func:`mssr.kinematics.geometry.wrap_angle_nb`; after editing that function, delete
``src/mssr/fusion/__pycache__/*.nb[ic]`` (or touch this file) so the cache is rebuilt.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from mssr.kinematics.geometry import wrap_angle_nb

__all__ = [
    "ERR_DEGENERATE",
    "ERR_R_NONFINITE",
    "ERR_R_NOT_PD",
    "ERR_R_NOT_SYMMETRIC",
    "ERR_SHAPE",
    "ERR_S_SINGULAR",
    "ERR_U_INVALID",
    "ERR_Z_INVALID",
    "I_DELTA",
    "I_INV_L",
    "STATE_SIZE",
    "bearing_update",
    "heading_update",
    "landmark_update",
    "pose_update",
    "position_update",
    "predict_delta",
    "predict_pose_update",
    "predict_q",
    "run_many",
    "run_sequence",
]

FloatArray = NDArray[np.float64]

STATE_SIZE = 18
I_INV_L = 16  # s[16] = 1 / wheelbase, 1/m (read by the Python-facing predict kernels)
I_DELTA = 17  # s[17] = delta of eq (12)

ERR_Z_INVALID = -1.0  # z not finite (or a negative range)
ERR_R_NONFINITE = -2.0
ERR_R_NOT_SYMMETRIC = -3.0
ERR_R_NOT_PD = -4.0
ERR_DEGENERATE = -5.0  # the robot sits on the landmark: range/bearing undefined
ERR_S_SINGULAR = -6.0  # H P H^T + R not invertible (cannot happen for PD R and PSD P)
ERR_SHAPE = -7.0  # z or R has the wrong length / shape
ERR_U_INVALID = -8.0  # wheel increments (or Q) not finite
ERR_OVERFLOW = -9.0  # the step would make the state or covariance overflow (too large)

# Explicit signatures of the hot kernels Python calls step by step (predict, pose update):
# calling them with anything else raises TypeError at once (the wrapper then converts and
# validates), and their machine code is loaded from the cache at import. The other kernels
# are called with arrays the wrapper already converted, and load lazily.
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
def _store(s: FloatArray, st: State) -> None:
    """Write a state tuple into a state buffer, P mirrored into the full 3x3."""
    s[0] = st[0]
    s[1] = st[1]
    s[2] = st[2]
    s[3] = st[3]
    s[4] = st[4]
    s[5] = st[5]
    s[6] = st[4]
    s[7] = st[6]
    s[8] = st[7]
    s[9] = st[5]
    s[10] = st[7]
    s[11] = st[8]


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
        wrap_angle_nb(th + dth),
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
def _delta_q(dr: float, dl: float, delta: float) -> tuple[float, float, float]:
    """The paper's input noise (12) on increments: Q = diag(delta dR^2, delta dL^2), m^2."""
    return delta * dr * dr, 0.0, delta * dl * dl


@njit(cache=True, inline="always")
def _v_delta(dr: float, dl: float, inv_L: float, delta: float) -> Vec3:
    """:func:`_v_of_q` of :func:`_delta_q` (Q diagonal: its zero q01 terms left out)."""
    qr, _, ql = _delta_q(dr, dl, delta)
    qs = qr + ql
    return 0.25 * qs, 0.5 * inv_L * (qr - ql), inv_L * inv_L * qs


@njit(cache=True, inline="always")
def _finite_state(st: State) -> bool:
    """True when every entry of a state tuple is finite (x - x is 0 only for finite x)."""
    e = (st[0] - st[0]) + (st[1] - st[1]) + (st[2] - st[2])
    e += (st[3] - st[3]) + (st[4] - st[4]) + (st[5] - st[5])
    e += (st[6] - st[6]) + (st[7] - st[7]) + (st[8] - st[8])
    return e == 0.0


@njit("float64(" + _S + ", float64, float64)", cache=True, fastmath=_FM)
def predict_delta(s: FloatArray, dr: float, dl: float) -> float:
    """Predict with the delta model, 1/L and delta taken from s; 0.0, ERR_U_INVALID or
    ERR_OVERFLOW (nothing changed)."""
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    inv_L = s[I_INV_L]
    st = _predict(_load(s), dr, dl, inv_L, _v_delta(dr, dl, inv_L, s[I_DELTA]))
    if not _finite_state(st):
        return ERR_OVERFLOW
    _store(s, st)
    return 0.0


@njit(cache=True, fastmath=_FM)
def predict_q(s: FloatArray, dr: float, dl: float, q00: float, q01: float, q11: float) -> float:
    """Predict with an explicit 2x2 input covariance [[q00, q01], [q01, q11]] (m^2).

    Q was validated by the caller. Returns 0.0, ERR_U_INVALID or ERR_OVERFLOW (nothing
    changed).
    """
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    inv_L = s[I_INV_L]
    st = _predict(_load(s), dr, dl, inv_L, _v_of_q(q00, q01, q11, inv_L))
    if not _finite_state(st):
        return ERR_OVERFLOW
    _store(s, st)
    return 0.0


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
def _mul_bt_sym(a: Mat3, b: Mat3) -> tuple[float, float, float, float, float, float]:
    """Upper triangle (00, 01, 02, 11, 12, 22) of a b^T, for products known to be symmetric."""
    return (
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2],
        a[0] * b[3] + a[1] * b[4] + a[2] * b[5],
        a[0] * b[6] + a[1] * b[7] + a[2] * b[8],
        a[3] * b[3] + a[4] * b[4] + a[5] * b[5],
        a[3] * b[6] + a[4] * b[7] + a[5] * b[8],
        a[6] * b[6] + a[7] * b[7] + a[8] * b[8],
    )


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
    # U = P H^T (3x3: column a is P h_a)
    U = (
        P[0] * H[0] + P[1] * H[1] + P[2] * H[2],
        P[0] * H[3] + P[1] * H[4] + P[2] * H[5],
        P[0] * H[6] + P[1] * H[7] + P[2] * H[8],
        P[3] * H[0] + P[4] * H[1] + P[5] * H[2],
        P[3] * H[3] + P[4] * H[4] + P[5] * H[5],
        P[3] * H[6] + P[4] * H[7] + P[5] * H[8],
        P[6] * H[0] + P[7] * H[1] + P[8] * H[2],
        P[6] * H[3] + P[7] * H[4] + P[8] * H[5],
        P[6] * H[6] + P[7] * H[7] + P[8] * H[8],
    )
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
    s[2] = wrap_angle_nb(s[2] + K[6] * y[0] + K[7] * y[1] + K[8] * y[2])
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
def _pose_core(
    st: State, z0: float, z1: float, z2: float, r: Sym3, gate2: float
) -> tuple[float, bool, State, Vec3]:
    """Pose update, h(x) = x and H = I: :func:`_update` specialised (same maths, fewer flops).

    z = (x m, y m, theta rad); theta innovation wrapped; r = (r00, r01, r02, r11, r12, r22),
    the upper triangle of the symmetric PD R (m^2, m rad, rad^2). Returns (NIS or
    ERR_S_SINGULAR, accepted, the new state (st itself unless accepted), the innovation).
    """
    x, y, th, p00, p01, p02, p11, p12, p22 = st
    r00, r01, r02, r11, r12, r22 = r
    y0 = z0 - x
    y1 = z1 - y
    y2 = wrap_angle_nb(z2 - th)
    inn = (y0, y1, y2)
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
        return ERR_S_SINGULAR, False, st, inn
    d = 1.0 / det
    # u = C y = det S^-1 y: NIS = y^T S^-1 y = (y^T u) / det and K y = P S^-1 y = (P u) / det.
    # Scaling by 1/det last keeps the division off the path to u (shorter step latency).
    u0 = c00 * y0 + c01 * y1 + c02 * y2
    u1 = c01 * y0 + c11 * y1 + c12 * y2
    u2 = c02 * y0 + c12 * y1 + c22 * y2
    nis: float = (y0 * u0 + y1 * u1 + y2 * u2) * d
    if not nis <= gate2:
        return nis, False, st, inn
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
        wrap_angle_nb(th + (p02 * u0 + p12 * u1 + p22 * u2) * d),
        (m00 * a00 - m01 * k01 - m02 * k02) + (q00 * k00 + q01 * k01 + q02 * k02),
        (m01 * a11 - m00 * k10 - m02 * k12) + (q00 * k10 + q01 * k11 + q02 * k12),
        (m02 * a22 - (m00 * k20 + m01 * k21)) + (q00 * k20 + q01 * k21 + q02 * k22),
        (m11 * a11 - m10 * k10 - m12 * k12) + (q10 * k10 + q11 * k11 + q12 * k12),
        (m12 * a22 - (m10 * k20 + m11 * k21)) + (q10 * k20 + q11 * k21 + q12 * k22),
        (m22 * a22 - (m20 * k20 + m21 * k21)) + (q20 * k20 + q21 * k21 + q22 * k22),
    )
    return nis, True, new, inn


@njit(cache=True, inline="always")
def _pose_apply(s: FloatArray, st: State, z: FloatArray, R: Mat3, gate2: float) -> float:
    """:func:`_pose_core` on the state st (held in s), the result written into s."""
    v, accepted, new, inn = _pose_core(
        st, z[0], z[1], z[2], (R[0], R[1], R[2], R[4], R[5], R[8]), gate2
    )
    s[12] = inn[0]
    s[13] = inn[1]
    s[14] = inn[2]
    if accepted:
        _store(s, new)
    return v


@njit("float64(" + _S + ", " + _V + ", " + _M + ", float64)", cache=True, fastmath=_FM)
def pose_update(s: FloatArray, z: FloatArray, R: FloatArray, gate2: float) -> float:
    """Full-pose measurement z = (x m, y m, theta rad), R 3x3 (m^2, rad^2)."""
    if z.shape[0] != 3 or R.shape[0] != 3 or R.shape[1] != 3:
        return ERR_SHAPE
    if not (np.isfinite(z[0]) and np.isfinite(z[1]) and np.isfinite(z[2])):
        return ERR_Z_INVALID
    err, Rt = _sym_r(R, 3)
    if err < 0.0:
        return err
    return _pose_apply(s, _load(s), z, Rt, gate2)


@njit(
    "float64(" + _S + ", float64, float64, " + _V + ", " + _M + ", float64)",
    cache=True,
    fastmath=_FM,
)
def predict_pose_update(
    s: FloatArray, dr: float, dl: float, z: FloatArray, R: FloatArray, gate2: float
) -> float:
    """:func:`predict_delta` then :func:`pose_update` in one call (nothing changes on error)."""
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    if z.shape[0] != 3 or R.shape[0] != 3 or R.shape[1] != 3:
        return ERR_SHAPE
    if not (np.isfinite(z[0]) and np.isfinite(z[1]) and np.isfinite(z[2])):
        return ERR_Z_INVALID
    err, Rt = _sym_r(R, 3)
    if err < 0.0:
        return err
    inv_L = s[I_INV_L]
    st = _predict(_load(s), dr, dl, inv_L, _v_delta(dr, dl, inv_L, s[I_DELTA]))
    _store(s, st)
    return _pose_apply(s, st, z, Rt, gate2)


@njit(cache=True)
def _scalar_r(variance: float) -> tuple[float, Mat3]:
    """Validate a scalar variance; (0.0, padded R) or (ERR_* code, identity)."""
    if not np.isfinite(variance):
        return ERR_R_NONFINITE, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    if not variance > 0.0:
        return ERR_R_NOT_PD, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    return 0.0, (variance, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@njit(cache=True)
def heading_update(s: FloatArray, theta: float, variance: float, gate2: float) -> float:
    """Heading (compass) measurement theta, rad, with its variance, rad^2; H = [0 0 1]."""
    if not np.isfinite(theta):
        return ERR_Z_INVALID
    err, Rt = _scalar_r(variance)
    if err < 0.0:
        return err
    y = (wrap_angle_nb(theta - s[2]), 0.0, 0.0)
    return _update(s, y, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), Rt, gate2)


@njit(cache=True)
def position_update(s: FloatArray, z: FloatArray, R: FloatArray, gate2: float) -> float:
    """Position measurement z = (x, y), m, in the filter's frame (e.g. local ENU), R 2x2, m^2."""
    if z.shape[0] != 2 or R.shape[0] != 2 or R.shape[1] != 2:
        return ERR_SHAPE
    if not (np.isfinite(z[0]) and np.isfinite(z[1])):
        return ERR_Z_INVALID
    err, Rt = _sym_r(R, 2)
    if err < 0.0:
        return err
    y = (z[0] - s[0], z[1] - s[1], 0.0)
    return _update(s, y, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0), Rt, gate2)


@njit(cache=True)
def landmark_update(
    s: FloatArray, z: FloatArray, R: FloatArray, lx: float, ly: float, gate2: float
) -> float:
    """Range-bearing to a known landmark at (lx, ly) m: z = (range m, bearing rad), R 2x2.

    h(x) = (sqrt(dx^2 + dy^2), wrap(atan2(dy, dx) - theta)) with (dx, dy) = landmark - (x, y);
    the bearing innovation is wrapped.
    """
    if z.shape[0] != 2 or R.shape[0] != 2 or R.shape[1] != 2:
        return ERR_SHAPE
    if not (np.isfinite(z[0]) and np.isfinite(z[1]) and z[0] >= 0.0):
        return ERR_Z_INVALID
    if not (np.isfinite(lx) and np.isfinite(ly)):
        return ERR_Z_INVALID
    err, Rt = _sym_r(R, 2)
    if err < 0.0:
        return err
    dx = lx - s[0]
    dy = ly - s[1]
    q = dx * dx + dy * dy
    if not q > 0.0:
        return ERR_DEGENERATE
    rng = math.sqrt(q)
    y = (z[0] - rng, wrap_angle_nb(z[1] - (math.atan2(dy, dx) - s[2])), 0.0)
    H = (-dx / rng, -dy / rng, 0.0, dy / q, -dx / q, -1.0, 0.0, 0.0, 0.0)
    return _update(s, y, H, Rt, gate2)


@njit(cache=True)
def bearing_update(
    s: FloatArray, bearing: float, variance: float, lx: float, ly: float, gate2: float
) -> float:
    """Bearing only to a known landmark: h(x) = wrap(atan2(ly - y, lx - x) - theta), rad."""
    if not (np.isfinite(bearing) and np.isfinite(lx) and np.isfinite(ly)):
        return ERR_Z_INVALID
    err, Rt = _scalar_r(variance)
    if err < 0.0:
        return err
    dx = lx - s[0]
    dy = ly - s[1]
    q = dx * dx + dy * dy
    if not q > 0.0:
        return ERR_DEGENERATE
    y = (wrap_angle_nb(bearing - (math.atan2(dy, dx) - s[2])), 0.0, 0.0)
    H = (dy / q, -dx / q, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return _update(s, y, H, Rt, gate2)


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
            v, _, st, inn = _pose_core(
                st, z0, z1, z2, (r0, 0.0, 0.0, r1, 0.0, r2), gate2
            )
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


@njit(cache=True, inline="always")
def _put_p(po: FloatArray, i: int, st: State) -> None:
    """Write the state's P as a full row-major 3x3 at po[i:i + 9]."""
    po[i] = st[3]
    po[i + 1] = st[4]
    po[i + 2] = st[5]
    po[i + 3] = st[4]
    po[i + 4] = st[6]
    po[i + 5] = st[7]
    po[i + 6] = st[5]
    po[i + 7] = st[7]
    po[i + 8] = st[8]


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
            z0 = zf[i, 0]
            z1 = zf[i, 1]
            z2 = zf[i, 2]
            r0 = rf[i, 0]
            r1 = rf[i, 1]
            r2 = rf[i, 2]
            finite = ((z0 - z0) + (z1 - z1) + (z2 - z2)) == 0.0
            has_nan = (z0 != z0) | (z1 != z1) | (z2 != z2)
            r_ok = (((r0 - r0) + (r1 - r1) + (r2 - r2)) == 0.0) & (min(min(r0, r1), r2) > 0.0)
            n_bad += int(finite & (r_ok ^ True)) + int((finite | has_nan) ^ True)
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
    n_f = max(z.shape[0], r.shape[0])
    for f in range(n_f):
        zf = z[f % z.shape[0]]
        rf = r[f % r.shape[0]]
        for k in range(zf.shape[0]):
            z0 = zf[k, 0]
            z1 = zf[k, 1]
            z2 = zf[k, 2]
            if np.isnan(z0) or np.isnan(z1) or np.isnan(z2):
                continue
            if not (np.isfinite(z0) and np.isfinite(z1) and np.isfinite(z2)):
                return 3, f % z.shape[0], k
            for j in range(3):
                v = rf[k, j]
                if not (v > 0.0 and np.isfinite(v)):
                    return 4, f % r.shape[0], k
    return 0, 0, 0

