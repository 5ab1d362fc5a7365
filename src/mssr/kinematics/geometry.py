"""Angles and differential-drive wheel geometry (the paper's equation (2), corrected).

Angles are in radians and wrapped into the half-open interval (-pi, pi]: -pi itself maps to
+pi, so every heading has exactly one representation.

:class:`DiffDriveGeometry` turns encoder tick counts into wheel increments in metres
(handling the wrap-around of 16- and 32-bit hardware counters) and converts between the
robot's twist (v, omega) and the wheels' ground speeds (v_R, v_L)::

    v     = (v_R + v_L) / 2          v_R = v + omega L / 2
    omega = (v_R - v_L) / L          v_L = v - omega L / 2

(the paper prints the second row of (2) as [1/L, 1/L]; it is [1/L, -1/L]).

:func:`wrap_angle` is :func:`mssr.units.wrap_angle` and :func:`wrap_angle_nb` its jitted twin
from :mod:`mssr.kinematics.kernels`, both re-exported here; :func:`wrap_angles` is the
vectorised form (numpy).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mssr._validate import check_finite, check_int, check_positive
from mssr.errors import ConfigurationError
from mssr.kinematics.kernels import wrap_angle_nb
from mssr.units import wrap_angle

__all__ = [
    "DiffDriveGeometry",
    "wrap_angle",
    "wrap_angle_nb",
    "wrap_angles",
]

_PI = math.pi
_TWO_PI = 2.0 * math.pi

FloatArray = NDArray[np.float64]

Speed = TypeVar("Speed", float, FloatArray)
"""A scalar or an array of speeds (or increments); the conversions work elementwise."""


def wrap_angles(a: ArrayLike) -> FloatArray:
    """Wrap an array of angles (rad) into (-pi, pi]; returns a new float64 array.

    Non-finite elements become NaN.
    """
    arr = np.asarray(a, dtype=np.float64)
    with np.errstate(invalid="ignore"):  # inf -> NaN, as documented
        w = np.mod(arr + _PI, _TWO_PI)
    # np.mod is in [0, 2 pi); 0 must map to +pi, not -pi.
    w = np.where(w <= 0.0, w + _TWO_PI, w) - _PI
    w = np.where(w <= -_PI, _PI, w)
    # Keep angles already in range bit-identical to the input (as wrap_angle does).
    inside = (arr > -_PI) & (arr <= _PI)
    out: FloatArray = np.where(inside, arr, w)
    return out


@dataclass(frozen=True)
class DiffDriveGeometry:
    """Wheel geometry of a differential-drive robot; defaults are the paper's MSSR robot.

    Args:
        wheel_radius: drive wheel radius, m (paper: 10 cm diameter, so 0.05).
        wheelbase: distance between the two wheels' contact points, m (paper: 0.6).
        ticks_per_rev: encoder counts per revolution of the encoder shaft (paper: 500).
            Count what the counter actually increments by per revolution (for a quadrature
            decoder counting every edge, 4x the line count).
        gear_ratio: encoder-shaft revolutions per wheel revolution (1.0 when the encoder
            sits on the wheel axle; the motor gearbox ratio when it sits on the motor).

    Raises:
        ConfigurationError: a value is not positive and finite (ticks_per_rev: not a positive
            integer).
    """

    wheel_radius: float = 0.05
    wheelbase: float = 0.6
    ticks_per_rev: int = 500
    gear_ratio: float = 1.0

    def __post_init__(self) -> None:
        for name in ("wheel_radius", "wheelbase", "gear_ratio"):
            object.__setattr__(self, name, check_positive(getattr(self, name), name))
        tpr = check_int(self.ticks_per_rev, "ticks_per_rev", min=1)
        object.__setattr__(self, "ticks_per_rev", tpr)

    @property
    def metres_per_tick(self) -> float:
        """Ground distance one encoder tick stands for, m: 2 pi r / (ticks_per_rev * gear_ratio)."""
        return _TWO_PI * self.wheel_radius / (self.ticks_per_rev * self.gear_ratio)

    @property
    def ticks_per_metre(self) -> float:
        """Encoder ticks per metre of wheel travel."""
        return 1.0 / self.metres_per_tick

    @staticmethod
    def tick_delta(prev: int, curr: int, bits: int = 32) -> int:
        """Signed change of a ``bits``-wide hardware counter from ``prev`` to ``curr``, ticks.

        The counter wraps modulo 2**bits; the difference is taken as the signed value in
        [-2**(bits-1), 2**(bits-1)), so a wrap from 65535 to 0 of a 16-bit counter reads as
        +1, not -65535. Readings may be given as unsigned (0 .. 2**bits - 1) or as two's
        complement signed values (-2**(bits-1) .. 2**(bits-1) - 1).

        Raises:
            ConfigurationError: ``bits`` is not in 2..64, or a reading does not fit the counter.
        """
        _check_bits(bits)
        lo, hi = -(1 << (bits - 1)), 1 << bits
        for name, v in (("prev", prev), ("curr", curr)):
            if not lo <= check_int(v, name) < hi:
                raise ConfigurationError(
                    f"{name}={v!r} does not fit a {bits}-bit counter ({lo} .. {hi - 1})"
                )
        mod = 1 << bits
        d = (int(curr) - int(prev)) % mod
        if d >= mod >> 1:
            d -= mod
        return d

    def increments(
        self,
        prev_left: int,
        prev_right: int,
        curr_left: int,
        curr_right: int,
        bits: int = 32,
    ) -> tuple[float, float]:
        """Wheel increments between two counter readings, as ``(d_right, d_left)`` in m.

        Note the argument order (left before right, as the MSSR board's registers) and the
        result order (right before left, as the EKF's inputs).
        """
        m = self.metres_per_tick
        d_left = self.tick_delta(prev_left, curr_left, bits) * m
        d_right = self.tick_delta(prev_right, curr_right, bits) * m
        return d_right, d_left

    def increments_from_counts(
        self, left_counts: ArrayLike, right_counts: ArrayLike, bits: int = 32
    ) -> tuple[FloatArray, FloatArray]:
        """Wheel increments from sequences of raw counter readings, ``(d_right, d_left)`` in m.

        ``left_counts`` and ``right_counts`` are the (N,) integer readings at each sample; the
        results are the (N-1,) increments between consecutive samples, wrap-aware.

        Raises:
            ConfigurationError: shapes differ, fewer than one reading, non-integer readings,
                or a reading that does not fit the counter.
        """
        _check_bits(bits)
        left = np.asarray(left_counts)
        right = np.asarray(right_counts)
        if left.ndim != 1 or left.shape != right.shape or left.size == 0:
            raise ConfigurationError(
                "left_counts and right_counts must be non-empty 1-D sequences of equal length, "
                f"got shapes {left.shape} and {right.shape}"
            )
        m = self.metres_per_tick
        out = []
        lo, hi = -(1 << (bits - 1)), 1 << bits
        for name, c in (("right_counts", right), ("left_counts", left)):
            if c.dtype.kind not in "iu":
                raise ConfigurationError(f"{name} must hold integers, got dtype {c.dtype}")
            if c.size and (int(c.min()) < lo or int(c.max()) >= hi):
                raise ConfigurationError(
                    f"{name} holds readings outside a {bits}-bit counter ({lo} .. {hi - 1}): "
                    f"min {int(c.min())}, max {int(c.max())}"
                )
            if bits <= 32:
                d = np.mod(np.diff(c.astype(np.int64)), np.int64(1 << bits))
                d = np.where(d >= 1 << (bits - 1), d - (1 << bits), d)
            else:  # wider counters: exact Python integers (int64 differences could overflow)
                vals = [int(v) for v in c]
                d = np.array(
                    [self.tick_delta(a, b, bits) for a, b in itertools.pairwise(vals)],
                    dtype=np.float64,
                )
            out.append(np.asarray(d, dtype=np.float64) * m)
        return out[0], out[1]

    def wheel_speeds(self, v: Speed, omega: Speed) -> tuple[Speed, Speed]:
        """Wheel ground speeds ``(v_right, v_left)``, m/s, for a twist ``v`` m/s, ``omega`` rad/s.

        Accepts scalars or arrays (elementwise). A pure conversion: NaN and inf pass through
        (drivers that command motors, e.g. ``DifferentialDrive``, reject them).
        """
        half = 0.5 * self.wheelbase
        return v + omega * half, v - omega * half

    def twist(self, v_right: Speed, v_left: Speed) -> tuple[Speed, Speed]:
        """Twist ``(v, omega)`` (m/s, rad/s) from wheel ground speeds, eq. (2) corrected.

        Also maps increments (m) to ``(ds, dtheta)`` (m, rad), eq. (4). Scalars or arrays;
        NaN and inf pass through.
        """
        return 0.5 * (v_right + v_left), (v_right - v_left) / self.wheelbase

    def wheel_angular_speeds(self, v: float, omega: float) -> tuple[float, float]:
        """Wheel angular speeds ``(omega_right, omega_left)``, rad/s, for a twist (m/s, rad/s)."""
        v_r, v_l = self.wheel_speeds(v, omega)
        return v_r / self.wheel_radius, v_l / self.wheel_radius

    def counts_from_wheel_angle(self, phi: float, bits: int = 32) -> int:
        """Counter reading of an encoder after its wheel turned ``phi`` rad from count 0.

        Quantises down (an encoder reports whole ticks) and wraps to an unsigned
        ``bits``-wide counter, as the hardware does.
        """
        _check_bits(bits)
        ticks = math.floor(
            check_finite(phi, "phi") / _TWO_PI * self.ticks_per_rev * self.gear_ratio
        )
        return ticks % (1 << bits)


def _check_bits(bits: int) -> None:
    check_int(bits, "bits", min=2, max=64)
