"""Numba kernels of the odometry-calibrating EKF (6 states: pose + s, w, k).

Everything here is ``@njit(cache=True)`` and works in place on one preallocated float64
C-contiguous buffer, so a step allocates nothing. The Python-facing wrapper is
:class:`mssr.fusion.calibrating.CalibratingDiffDriveEKF`.

Buffer ``s`` (float64, STATE_SIZE):

- ``s[0:6]``: the state (x m, y m, theta rad, s, w, k rad/m);
- ``s[6:42]``: its 6x6 covariance, row-major;
- ``s[42:45]``: the last update's innovation (first m entries);
- ``s[45]`` = 1/L (1/m), ``s[46]`` = delta (eq (12)), ``s[47:50]`` = the random walks
  (q_s per m, q_w per rad, q_k rad^2/m^3 per m);
- ``s[50:]``: work space of the kernels (no meaning between calls).

Model (see docs/calibration.md): with ds_c = (dR + dL)/2 and dth_c = (dR - dL)/L,
ds = s ds_c, dth = w dth_c + k ds_c, phi = theta + dth/2; x += ds cos phi, y += ds sin phi,
theta = wrap(theta + dth). F = df/dstate is the identity except in rows 0-2; the input noise
enters through J = df/d(ds_c, dth_c) and V = T Q T^T, T = d(ds_c, dth_c)/d(dR, dL), so that
G Q G^T = J V J^T.

Every measurement of this filter observes the pose only: H = [Hp | 0] with Hp (m x 3, padded
to 3x3 as in :mod:`mssr.fusion.kernels`), which the update exploits.

Update kernels return the NIS (>= 0; the update was applied iff NIS <= gate2) or one of the
negative ``ERR_*`` codes of :mod:`mssr.fusion.kernels` (then nothing was changed).

Caching caveat: numba's on-disk cache is keyed on this file only. The kernels compile in
helpers, constants and error codes of :mod:`mssr.fusion.kernels` (``_sincos``, ``_inv3`` and
the ``_det3`` it calls, ``_sym_r``, ``_scalar_r``, ``ERR_*``) and
:func:`mssr.kinematics.geometry.wrap_angle_nb`; after any edit to kernels.py or geometry.py,
delete ``src/mssr/fusion/__pycache__/calibrating_kernels*.nb[ic]`` (or touch this file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from mssr.fusion.kernels import (
    ERR_DEGENERATE,
    ERR_OVERFLOW,
    ERR_S_SINGULAR,
    ERR_SHAPE,
    ERR_U_INVALID,
    ERR_Z_INVALID,
    Mat3,
    _inv3,
    _scalar_r,
    _sincos,
    _sym_r,
)
from mssr.kinematics.geometry import wrap_angle_nb

__all__ = [
    "I_DELTA",
    "I_INNOV",
    "I_INV_L",
    "I_P",
    "I_WALK",
    "STATE_SIZE",
    "N",
    "bearing_update",
    "heading_update",
    "landmark_update",
    "pose_update",
    "position_update",
    "predict_delta",
    "predict_q",
]

FloatArray = NDArray[np.float64]

N = 6  # state dimension
I_P = 6  # s[6:42]: P, row-major
I_INNOV = 42  # s[42:45]: innovation
I_INV_L = 45
I_DELTA = 46
I_WALK = 47  # s[47], s[48], s[49]: q_s, q_w, q_k
_W_F = 50  # F rows 0-2 (3x6)
_W_M = 68  # M = F P rows 0-2 (3x6)
_W_U = 86  # U = P H^T (6x3)
_W_K = 104  # K (6x3)
_W_KH = 122  # K Hp (6x3): the non-zero columns of K H
_W_N = 140  # (I - K H) P (6x6)
STATE_SIZE = 176

_IDENTITY3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

# The hot predict kernel has an explicit signature (loaded from the cache at import; anything
# but a float64 C-contiguous buffer and two floats raises TypeError, so the wrapper converts).
_S = "float64[::1]"


# --------------------------------------------------------------------------- predict


@njit(cache=True)
def _predict(s: FloatArray, dr: float, dl: float, q00: float, q01: float, q11: float) -> float:
    """x = f(x, u), P = F P F^T + J V J^T + random walks; Q = [[q00, q01], [q01, q11]] m^2.

    With dR == dL == 0 the pose and the calibration stay, F is the identity and P grows by
    J V J^T only (as DiffDriveEKF's predict with an explicit Q).
    """
    # Keep the pose and P (work space of the update) to roll back a step that overflows.
    for i in range(3):
        s[_W_K + i] = s[i]
    for i in range(N * N):
        s[_W_N + i] = s[I_P + i]
    inv_L = s[I_INV_L]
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
    f = _W_F
    s[f + 0] = 1.0
    s[f + 1] = 0.0
    s[f + 2] = a0
    s[f + 3] = ds_c * c
    s[f + 4] = 0.5 * a0 * dth_c
    s[f + 5] = 0.5 * a0 * ds_c
    s[f + 6] = 0.0
    s[f + 7] = 1.0
    s[f + 8] = a1
    s[f + 9] = ds_c * sn
    s[f + 10] = 0.5 * a1 * dth_c
    s[f + 11] = 0.5 * a1 * ds_c
    s[f + 12] = 0.0
    s[f + 13] = 0.0
    s[f + 14] = 1.0
    s[f + 15] = 0.0
    s[f + 16] = dth_c
    s[f + 17] = ds_c
    # M = F[0:3, :] P (3x6)
    for i in range(3):
        for col in range(N):
            acc = 0.0
            for j in range(N):
                acc += s[f + 6 * i + j] * s[I_P + 6 * j + col]
            s[_W_M + 6 * i + col] = acc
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
        for j in range(3, N):
            v = s[_W_M + 6 * i + j]
            s[I_P + 6 * i + j] = v
            s[I_P + 6 * j + i] = v
    # the pose block: M F^T + J V J^T (upper triangle, mirrored)
    for i in range(3):
        for j in range(i, 3):
            acc = 0.0
            for col in range(N):
                acc += s[_W_M + 6 * i + col] * s[f + 6 * j + col]
            s[I_P + 6 * i + j] = acc
    s[I_P + 0] += g00 * j00 + g01 * j01
    s[I_P + 1] += g00 * j10 + g01 * j11
    s[I_P + 2] += g00 * j20 + g01 * j21
    s[I_P + 7] += g10 * j10 + g11 * j11
    s[I_P + 8] += g10 * j20 + g11 * j21
    s[I_P + 14] += g20 * j20 + g21 * j21
    s[I_P + 6] = s[I_P + 1]
    s[I_P + 12] = s[I_P + 2]
    s[I_P + 13] = s[I_P + 8]
    # random walks of the calibration
    s[I_P + 21] += s[I_WALK] * abs(ds_c)
    s[I_P + 28] += s[I_WALK + 1] * abs(dth_c)
    s[I_P + 35] += s[I_WALK + 2] * abs(ds_c)
    # the state
    s[0] += ds * c
    s[1] += ds * sn
    s[2] = wrap_angle_nb(s[2] + dth)
    e = (s[0] - s[0]) + (s[1] - s[1]) + (s[2] - s[2])
    for i in range(N * N):
        e += s[I_P + i] - s[I_P + i]
    if e == 0.0:  # x - x is 0 only for finite x
        return 0.0
    for i in range(3):
        s[i] = s[_W_K + i]
    for i in range(N * N):
        s[I_P + i] = s[_W_N + i]
    return ERR_OVERFLOW


@njit("float64(" + _S + ", float64, float64)", cache=True)
def predict_delta(s: FloatArray, dr: float, dl: float) -> float:
    """Predict with the delta model Q = diag(delta dR^2, delta dL^2) (eq (12)), m^2.

    dr, dl: wheel increments, m. Returns 0.0, ERR_U_INVALID or ERR_OVERFLOW (nothing
    changed).
    """
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    if dr == 0.0 and dl == 0.0:
        return 0.0  # a parked robot: no motion, and the delta model gives Q = 0
    d = s[I_DELTA]
    return _predict(s, dr, dl, d * dr * dr, 0.0, d * dl * dl)


@njit(cache=True)
def predict_q(s: FloatArray, dr: float, dl: float, q00: float, q01: float, q11: float) -> float:
    """Predict with an explicit input covariance [[q00, q01], [q01, q11]] of (dR, dL), m^2.

    Q was validated by the caller (symmetric PSD). Returns 0.0, ERR_U_INVALID or
    ERR_OVERFLOW (nothing changed).
    """
    if not (np.isfinite(dr) and np.isfinite(dl)):
        return ERR_U_INVALID
    if not (np.isfinite(q00) and np.isfinite(q01) and np.isfinite(q11)):
        return ERR_U_INVALID
    return _predict(s, dr, dl, q00, q01, q11)


# --------------------------------------------------------------------------- update


@njit(cache=True)
def _update(
    s: FloatArray, y0: float, y1: float, y2: float, H: Mat3, R: Mat3, gate2: float
) -> float:
    """Measurement update with H = [Hp | 0] (Hp the padded 3x3 row-major pose Jacobian).

    y = z - h(x) (angles wrapped), R the padded symmetric PD covariance. Writes y to
    s[42:45]; returns the NIS, applying x += K y (theta wrapped) and the Joseph form
    P = (I - K H) P (I - K H)^T + K R K^T only when NIS <= gate2. ERR_S_SINGULAR: nothing done.
    """
    s[I_INNOV] = y0
    s[I_INNOV + 1] = y1
    s[I_INNOV + 2] = y2
    # U = P H^T (6x3): U[i, a] = sum_{j<3} P[i, j] Hp[a, j]
    for i in range(N):
        p0 = s[I_P + 6 * i]
        p1 = s[I_P + 6 * i + 1]
        p2 = s[I_P + 6 * i + 2]
        for a in range(3):
            s[_W_U + 3 * i + a] = p0 * H[3 * a] + p1 * H[3 * a + 1] + p2 * H[3 * a + 2]
    # S = Hp U[0:3] + R (3x3), symmetrised
    s00 = H[0] * s[_W_U] + H[1] * s[_W_U + 3] + H[2] * s[_W_U + 6] + R[0]
    s11 = H[3] * s[_W_U + 1] + H[4] * s[_W_U + 4] + H[5] * s[_W_U + 7] + R[4]
    s22 = H[6] * s[_W_U + 2] + H[7] * s[_W_U + 5] + H[8] * s[_W_U + 8] + R[8]
    a01 = H[0] * s[_W_U + 1] + H[1] * s[_W_U + 4] + H[2] * s[_W_U + 7]
    a10 = H[3] * s[_W_U] + H[4] * s[_W_U + 3] + H[5] * s[_W_U + 6]
    a02 = H[0] * s[_W_U + 2] + H[1] * s[_W_U + 5] + H[2] * s[_W_U + 8]
    a20 = H[6] * s[_W_U] + H[7] * s[_W_U + 3] + H[8] * s[_W_U + 6]
    a12 = H[3] * s[_W_U + 2] + H[4] * s[_W_U + 5] + H[5] * s[_W_U + 8]
    a21 = H[6] * s[_W_U + 1] + H[7] * s[_W_U + 4] + H[8] * s[_W_U + 7]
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
    for i in range(N):
        u0 = s[_W_U + 3 * i]
        u1 = s[_W_U + 3 * i + 1]
        u2 = s[_W_U + 3 * i + 2]
        k0 = u0 * Si[0] + u1 * Si[3] + u2 * Si[6]
        k1 = u0 * Si[1] + u1 * Si[4] + u2 * Si[7]
        k2 = u0 * Si[2] + u1 * Si[5] + u2 * Si[8]
        s[_W_K + 3 * i] = k0
        s[_W_K + 3 * i + 1] = k1
        s[_W_K + 3 * i + 2] = k2
        s[i] += u0 * t0 + u1 * t1 + u2 * t2
        for j in range(3):
            s[_W_KH + 3 * i + j] = k0 * H[j] + k1 * H[3 + j] + k2 * H[6 + j]
    s[2] = wrap_angle_nb(s[2])
    # Nm = (I - K H) P = P - (K Hp) P[0:3, :]
    for i in range(N):
        c0 = s[_W_KH + 3 * i]
        c1 = s[_W_KH + 3 * i + 1]
        c2 = s[_W_KH + 3 * i + 2]
        for col in range(N):
            s[_W_N + 6 * i + col] = s[I_P + 6 * i + col] - (
                c0 * s[I_P + col] + c1 * s[I_P + 6 + col] + c2 * s[I_P + 12 + col]
            )
    # P = Nm (I - K H)^T + K R K^T, upper triangle then mirrored
    r00 = R[0]
    r01 = R[1]
    r02 = R[2]
    r11 = R[4]
    r12 = R[5]
    r22 = R[8]
    for i in range(N):
        n0 = s[_W_N + 6 * i]
        n1 = s[_W_N + 6 * i + 1]
        n2 = s[_W_N + 6 * i + 2]
        k0 = s[_W_K + 3 * i]
        k1 = s[_W_K + 3 * i + 1]
        k2 = s[_W_K + 3 * i + 2]
        # (K R)[i]
        e0 = k0 * r00 + k1 * r01 + k2 * r02
        e1 = k0 * r01 + k1 * r11 + k2 * r12
        e2 = k0 * r02 + k1 * r12 + k2 * r22
        for j in range(i, N):
            v = s[_W_N + 6 * i + j] - (
                n0 * s[_W_KH + 3 * j] + n1 * s[_W_KH + 3 * j + 1] + n2 * s[_W_KH + 3 * j + 2]
            )
            v += e0 * s[_W_K + 3 * j] + e1 * s[_W_K + 3 * j + 1] + e2 * s[_W_K + 3 * j + 2]
            s[I_P + 6 * i + j] = v
            s[I_P + 6 * j + i] = v
    return nis


@njit(cache=True)
def pose_update(s: FloatArray, z: FloatArray, R: FloatArray, gate2: float) -> float:
    """Full-pose measurement z = (x m, y m, theta rad), R 3x3 (m^2, rad^2); H = [I3 | 0]."""
    if z.shape[0] != 3 or R.shape[0] != 3 or R.shape[1] != 3:
        return ERR_SHAPE
    if not (np.isfinite(z[0]) and np.isfinite(z[1]) and np.isfinite(z[2])):
        return ERR_Z_INVALID
    err, Rt = _sym_r(R, 3)
    if err < 0.0:
        return err
    return _update(s, z[0] - s[0], z[1] - s[1], wrap_angle_nb(z[2] - s[2]), _IDENTITY3, Rt, gate2)


@njit(cache=True)
def heading_update(s: FloatArray, theta: float, variance: float, gate2: float) -> float:
    """Heading measurement theta, rad, with its variance, rad^2; H = [0 0 1 | 0]."""
    if not np.isfinite(theta):
        return ERR_Z_INVALID
    err, Rt = _scalar_r(variance)
    if err < 0.0:
        return err
    H = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return _update(s, wrap_angle_nb(theta - s[2]), 0.0, 0.0, H, Rt, gate2)


@njit(cache=True)
def position_update(s: FloatArray, z: FloatArray, R: FloatArray, gate2: float) -> float:
    """Position measurement z = (x, y), m, R 2x2, m^2; H = [[1 0 0 | 0], [0 1 0 | 0]]."""
    if z.shape[0] != 2 or R.shape[0] != 2 or R.shape[1] != 2:
        return ERR_SHAPE
    if not (np.isfinite(z[0]) and np.isfinite(z[1])):
        return ERR_Z_INVALID
    err, Rt = _sym_r(R, 2)
    if err < 0.0:
        return err
    H = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    return _update(s, z[0] - s[0], z[1] - s[1], 0.0, H, Rt, gate2)


@njit(cache=True)
def landmark_update(
    s: FloatArray, z: FloatArray, R: FloatArray, lx: float, ly: float, gate2: float
) -> float:
    """Range (m) and bearing (rad, robot frame) to a known landmark at (lx, ly) m, R 2x2.

    h = (sqrt(dx^2 + dy^2), wrap(atan2(dy, dx) - theta)), (dx, dy) = landmark - (x, y);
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
    y1 = wrap_angle_nb(z[1] - (math.atan2(dy, dx) - s[2]))
    H = (-dx / rng, -dy / rng, 0.0, dy / q, -dx / q, -1.0, 0.0, 0.0, 0.0)
    return _update(s, z[0] - rng, y1, 0.0, H, Rt, gate2)


@njit(cache=True)
def bearing_update(
    s: FloatArray, bearing: float, variance: float, lx: float, ly: float, gate2: float
) -> float:
    """Bearing only (rad, robot frame) to a known landmark at (lx, ly) m; variance rad^2."""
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
    y0 = wrap_angle_nb(bearing - (math.atan2(dy, dx) - s[2]))
    H = (dy / q, -dx / q, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return _update(s, y0, 0.0, 0.0, H, Rt, gate2)
