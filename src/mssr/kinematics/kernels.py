"""Numba kernels of :mod:`mssr.kinematics`: the angle wrap and the odometry integrator.

This file is the package's one numba cache unit: every jitted function of mssr.kinematics
lives here, and none calls a jitted function defined in another file. (numba keys the
on-disk cache of a function on its own source file only; a cached kernel that compiled in a
jitted function from another file would keep running the old code after that file changed.
:mod:`mssr.fusion.kernels` is the fusion package's unit, with its own copy of the wrap.)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["integrate", "wrap_angle_nb"]

FloatArray = NDArray[np.float64]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def wrap_angle_nb(a: float) -> float:
    """Jitted :func:`mssr.units.wrap_angle` for use inside kernels: ``a`` (rad) into (-pi, pi].

    Bit-identical to :func:`~mssr.units.wrap_angle`. For -3 pi < a < 3 pi (any sum or
    difference of two wrapped angles) the fmod reduces to adding or subtracting 2 pi, which is
    exact (Sterbenz), so both candidates are formed without a call and selected (no branch on
    the data, which a kernel fed measurement innovations could not predict).
    """
    t = a + _PI
    hi = (t - _TWO_PI) - _PI  # fmod(t, 2 pi) = t - 2 pi for 2 pi <= t < 4 pi
    lo = (t + _TWO_PI) - _PI  # fmod(t, 2 pi) = t <= 0 for -2 pi < t <= 0, then + 2 pi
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


@njit(cache=True)
def integrate(
    x: float,
    y: float,
    th: float,
    a: FloatArray,
    b: FloatArray,
    dt: FloatArray,
    inv_L: float,
    twist: bool,
    out: FloatArray,
) -> None:
    """Dead-reckon eq (5) with the midpoint rule; writes the pose after each step to out (N, 3).

    Per step k: with ``twist`` False, a and b are the wheel increments dR, dL (m) and
    ds = (dR + dL)/2, dth = (dR - dL) inv_L (eq (4), inv_L = 1/L in 1/m); with ``twist``
    True, a and b are v (m/s) and omega (rad/s) and ds = v h, dth = omega h with h = dt[0]
    (dt of length 1) or dt[k] (s). Then x += ds cos(theta + dth/2), y += ds sin(...),
    theta = wrap(theta + dth).
    """
    scalar_dt = dt.shape[0] == 1
    for k in range(a.shape[0]):
        if twist:
            h = dt[0] if scalar_dt else dt[k]
            ds = a[k] * h
            dth = b[k] * h
        else:
            ds = 0.5 * (a[k] + b[k])
            dth = (a[k] - b[k]) * inv_L
        phi = th + 0.5 * dth
        x += ds * math.cos(phi)
        y += ds * math.sin(phi)
        th = wrap_angle_nb(th + dth)
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = th
