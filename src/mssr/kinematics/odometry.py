"""Dead reckoning: the paper's odometry integrator, equations (3)-(5).

Per step, with wheel increments dR, dL (m) and wheelbase L (m)::

    ds   = (dR + dL) / 2                      (4)
    dth  = (dR - dL) / L                      (4)
    x   += ds cos(theta + dth / 2)            (5)
    y   += ds sin(theta + dth / 2)            (5)
    theta = wrap(theta + dth)                 (5), wrapped into (-pi, pi]

The midpoint rule moves the robot along the chord of the arc it drove: for a step of
constant curvature the chord's *direction* theta + dth/2 is exact and its length is ds
instead of the true chord 2 (ds/dth) sin(dth/2), a relative error of about dth^2/24.

Whole sequences run inside one jitted call; the wrappers validate shapes and dtypes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from mssr.errors import ConfigurationError
from mssr.kinematics.geometry import wrap_angle_nb

__all__ = ["integrate_odometry", "integrate_velocity"]

FloatArray = NDArray[np.float64]


@njit(cache=True)
def _integrate_increments(
    x: float,
    y: float,
    th: float,
    d_right: FloatArray,
    d_left: FloatArray,
    L: float,
    out: FloatArray,
) -> None:
    """Integrate eqs (4)-(5) over increments (m); writes the pose after each step to out (N, 3)."""
    inv_L = 1.0 / L
    for k in range(d_right.shape[0]):
        dr = d_right[k]
        dl = d_left[k]
        ds = 0.5 * (dr + dl)
        dth = (dr - dl) * inv_L
        phi = th + 0.5 * dth
        x += ds * math.cos(phi)
        y += ds * math.sin(phi)
        th = wrap_angle_nb(th + dth)
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = th


@njit(cache=True)
def _integrate_twist(
    x: float, y: float, th: float, v: FloatArray, omega: FloatArray, dt: FloatArray, out: FloatArray
) -> None:
    """Integrate eq (5) with ds = v dt (m), dth = omega dt (rad); dt has length 1 or N."""
    scalar_dt = dt.shape[0] == 1
    for k in range(v.shape[0]):
        h = dt[0] if scalar_dt else dt[k]
        ds = v[k] * h
        dth = omega[k] * h
        phi = th + 0.5 * dth
        x += ds * math.cos(phi)
        y += ds * math.sin(phi)
        th = wrap_angle_nb(th + dth)
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = th


def _pose(pose0: ArrayLike) -> tuple[float, float, float]:
    p = np.asarray(pose0, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ConfigurationError(f"pose0 must be three finite numbers (x, y, theta), got {pose0!r}")
    return float(p[0]), float(p[1]), float(p[2])


def _vector(name: str, a: ArrayLike) -> FloatArray:
    try:
        arr = np.ascontiguousarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} must be a 1-D array of numbers, got {a!r}") from None
    if arr.ndim != 1:
        raise ConfigurationError(f"{name} must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ConfigurationError(f"{name}[{bad}] is not finite: {arr[bad]!r}")
    return arr


def integrate_odometry(
    pose0: ArrayLike, d_right: ArrayLike, d_left: ArrayLike, *, wheelbase: float = 0.6
) -> FloatArray:
    """Dead-reckon from wheel increments, eqs (3)-(5) with the midpoint rule.

    Args:
        pose0: start pose (x m, y m, theta rad).
        d_right, d_left: (N,) ground distance each wheel covered per step, m (eq (3):
            dt * R * omega_wheel).
        wheelbase: L, m.

    Returns:
        (N, 3) float64 array: the pose (x, y, theta) after each step, theta in (-pi, pi].
        Row k is the pose after increments k; pose0 itself is not included.

    Raises:
        ConfigurationError: bad shapes, non-finite values, or a non-positive wheelbase.
    """
    x, y, th = _pose(pose0)
    dr = _vector("d_right", d_right)
    dl = _vector("d_left", d_left)
    if dr.shape != dl.shape:
        raise ConfigurationError(
            f"d_right and d_left must have the same length, got {dr.shape[0]} and {dl.shape[0]}"
        )
    if not (wheelbase > 0 and math.isfinite(wheelbase)):
        raise ConfigurationError(f"wheelbase must be positive and finite, got {wheelbase!r}")
    out = np.empty((dr.shape[0], 3), dtype=np.float64)
    _integrate_increments(x, y, th, dr, dl, float(wheelbase), out)
    return out


def integrate_velocity(
    pose0: ArrayLike, v: ArrayLike, omega: ArrayLike, dt: float | ArrayLike
) -> FloatArray:
    """Dead-reckon from logged velocities with the same midpoint rule as eq (5).

    Args:
        pose0: start pose (x m, y m, theta rad).
        v: (N,) forward speed over each step, m/s.
        omega: (N,) yaw rate over each step, rad/s (counter-clockwise positive).
        dt: step length, s: a scalar, or (N,) per-step lengths (>= 0).

    Returns:
        (N, 3) float64 array of the pose after each step, theta in (-pi, pi].

    Raises:
        ConfigurationError: bad shapes, non-finite values or a negative dt.
    """
    x, y, th = _pose(pose0)
    va = _vector("v", v)
    wa = _vector("omega", omega)
    if va.shape != wa.shape:
        raise ConfigurationError(
            f"v and omega must have the same length, got {va.shape[0]} and {wa.shape[0]}"
        )
    dta = _vector("dt", np.atleast_1d(np.asarray(dt, dtype=np.float64)))
    if dta.shape[0] not in (1, va.shape[0]) or np.ndim(dt) > 1:
        raise ConfigurationError(
            f"dt must be a scalar or have the length of v ({va.shape[0]}), got shape {np.shape(dt)}"
        )
    if np.any(dta < 0):
        raise ConfigurationError(f"dt must be >= 0 s, got a minimum of {float(dta.min())!r}")
    out = np.empty((va.shape[0], 3), dtype=np.float64)
    _integrate_twist(x, y, th, va, wa, dta, out)
    return out
