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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mssr._validate import check_positive
from mssr.errors import ConfigurationError
from mssr.kinematics.arrays import check_array
from mssr.kinematics.kernels import integrate

__all__ = ["integrate_odometry", "integrate_velocity"]

FloatArray = NDArray[np.float64]

_NO_DT = np.zeros(1)


def _pose(pose0: ArrayLike) -> tuple[float, float, float]:
    p = check_array(pose0, "pose0", ((3,),), finite=True)
    return float(p[0]), float(p[1]), float(p[2])


def _same_length(names: tuple[str, str], a: FloatArray, b: FloatArray) -> None:
    if a.shape != b.shape:
        raise ConfigurationError(
            f"{names[0]} and {names[1]} must have the same length, got {a.shape[0]} and "
            f"{b.shape[0]}"
        )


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
    dr = check_array(d_right, "d_right", ((None,),), finite=True)
    dl = check_array(d_left, "d_left", ((None,),), finite=True)
    _same_length(("d_right", "d_left"), dr, dl)
    L = check_positive(wheelbase, "wheelbase")
    out = np.empty((dr.shape[0], 3), dtype=np.float64)
    integrate(x, y, th, dr, dl, _NO_DT, 1.0 / L, False, out)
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
    va = check_array(v, "v", ((None,),), finite=True)
    wa = check_array(omega, "omega", ((None,),), finite=True)
    _same_length(("v", "omega"), va, wa)
    dta = check_array(dt, "dt", ((), (None,)), finite=True).reshape(-1)
    if dta.shape[0] not in (1, va.shape[0]):
        raise ConfigurationError(
            f"dt must be a scalar or have the length of v ({va.shape[0]}), got shape {np.shape(dt)}"
        )
    if np.any(dta < 0):
        raise ConfigurationError(f"dt must be >= 0 s, got a minimum of {float(dta.min())!r}")
    out = np.empty((va.shape[0], 3), dtype=np.float64)
    integrate(x, y, th, va, wa, dta, 1.0, True, out)
    return out
