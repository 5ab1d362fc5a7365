"""Noise models: the paper's input noise (12), adaptive compass noise (13), chi-square gates.

- :func:`delta_input_covariance`: Q = diag(delta dR^2, delta dL^2), eq (12) on increments.
- :func:`adaptive_r33` / :class:`AdaptiveR33`: r33[k] = max(floor, mean over the last
  ``window`` samples up to and including k of wrap(theta_C - theta_E)^2), eq (13); fewer
  samples at the start.
- :func:`chi2_cdf` / :func:`chi2_quantile`: chi-square distribution without SciPy, for
  gating (a gate probability p for an m-dimensional measurement rejects NIS > quantile(p, m)).
"""

from __future__ import annotations

import math
from collections import deque
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from mssr.errors import ConfigurationError
from mssr.fusion.kernels import _delta_q
from mssr.kinematics.geometry import wrap_angle, wrap_angle_nb

__all__ = [
    "AdaptiveR33",
    "adaptive_r33",
    "chi2_cdf",
    "chi2_quantile",
    "delta_input_covariance",
    "gate_threshold",
]

FloatArray = NDArray[np.float64]


def delta_input_covariance(d_right: float, d_left: float, delta: float = 0.01) -> FloatArray:
    """The paper's input covariance (12) on wheel increments, 2x2, m^2.

    Q = diag(delta * d_right^2, delta * d_left^2): each wheel's standard deviation is
    proportional to the distance it covered in the step.
    """
    if not (math.isfinite(d_right) and math.isfinite(d_left)):
        raise ConfigurationError(f"increments must be finite, got ({d_right!r}, {d_left!r})")
    if not (delta >= 0 and math.isfinite(delta)):
        raise ConfigurationError(f"delta must be >= 0 and finite, got {delta!r}")
    q00, q01, q11 = _delta_q(float(d_right), float(d_left), float(delta))
    return np.array([[q00, q01], [q01, q11]], dtype=np.float64)


# --------------------------------------------------------------------------- eq (13)


def _check_window(window: int, floor: float) -> tuple[int, float]:
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 1:
        raise ConfigurationError(f"window must be a positive integer, got {window!r}")
    if not (floor >= 0 and math.isfinite(floor)):
        raise ConfigurationError(f"floor must be >= 0 and finite (rad^2), got {floor!r}")
    return int(window), float(floor)


@njit(cache=True)
def _adaptive_r33_kernel(
    th_c: FloatArray, th_e: FloatArray, window: int, floor: float, out: FloatArray
) -> None:
    """Sliding mean of wrapped squared differences; the running sum is re-summed every window
    steps so rounding does not accumulate over long sequences."""
    n = th_c.shape[0]
    total = 0.0
    for k in range(n):
        d = wrap_angle_nb(th_c[k] - th_e[k])
        total += d * d
        if k >= window:
            d_old = wrap_angle_nb(th_c[k - window] - th_e[k - window])
            total -= d_old * d_old
        count = k + 1 if k + 1 < window else window
        if (k + 1) % window == 0:  # exact re-sum of the current window
            total = 0.0
            for i in range(k + 1 - count, k + 1):
                e = wrap_angle_nb(th_c[i] - th_e[i])
                total += e * e
        mean = total / count
        if mean < 0.0:  # rounding of the running sum
            mean = 0.0
        out[k] = mean if mean > floor else floor


def adaptive_r33(
    theta_compass: ArrayLike, theta_encoder: ArrayLike, window: int, floor: float = 0.0
) -> FloatArray:
    """The paper's adaptive compass variance, eq (13), over whole sequences.

    Args:
        theta_compass: (N,) headings from the compass, rad.
        theta_encoder: (N,) headings from odometry (the encoders), rad.
        window: the number of most recent samples averaged (N in eq (13)).
        floor: lower bound of the result, rad^2 (keeps r33 > 0 when both agree exactly).

    Returns:
        (N,) r33, rad^2: r33[k] = max(floor, mean(wrap(thC[i] - thE[i])^2 for i in
        max(0, k - window + 1) .. k)).

    Raises:
        ConfigurationError: shapes differ, values are not finite, window < 1 or floor < 0.
    """
    window, floor = _check_window(window, floor)
    c = np.ascontiguousarray(theta_compass, dtype=np.float64)
    e = np.ascontiguousarray(theta_encoder, dtype=np.float64)
    if c.ndim != 1 or c.shape != e.shape:
        raise ConfigurationError(
            "theta_compass and theta_encoder must be 1-D of equal length, "
            f"got shapes {c.shape} and {e.shape}"
        )
    for name, a in (("theta_compass", c), ("theta_encoder", e)):
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ConfigurationError(f"{name}[{bad}] is not finite: {a[bad]!r}")
    out = np.empty(c.shape[0], dtype=np.float64)
    _adaptive_r33_kernel(c, e, window, floor, out)
    return out


class AdaptiveR33:
    """Streaming form of :func:`adaptive_r33` for live use (same values, sample by sample).

    Args:
        window: number of most recent samples averaged.
        floor: lower bound of the result, rad^2.
    """

    def __init__(self, window: int, floor: float = 0.0) -> None:
        self.window, self.floor = _check_window(window, floor)
        self._sq: deque[float] = deque(maxlen=self.window)
        self._total = 0.0
        self._since_resum = 0

    @property
    def count(self) -> int:
        """Samples currently in the window."""
        return len(self._sq)

    @property
    def value(self) -> float:
        """The current r33, rad^2 (NaN before the first sample)."""
        if not self._sq:
            return math.nan
        return max(self.floor, max(0.0, self._total) / len(self._sq))

    def update(self, theta_compass: float, theta_encoder: float) -> float:
        """Add one pair of headings (rad); returns the new r33, rad^2."""
        if not (math.isfinite(theta_compass) and math.isfinite(theta_encoder)):
            raise ConfigurationError(
                f"headings must be finite, got ({theta_compass!r}, {theta_encoder!r})"
            )
        d = wrap_angle(float(theta_compass) - float(theta_encoder))
        sq = d * d
        if len(self._sq) == self.window:
            self._total -= self._sq[0]
        self._sq.append(sq)
        self._total += sq
        self._since_resum += 1
        if self._since_resum >= self.window:
            self._total = math.fsum(self._sq)
            self._since_resum = 0
        return self.value

    def reset(self) -> None:
        """Forget every sample."""
        self._sq.clear()
        self._total = 0.0
        self._since_resum = 0


# --------------------------------------------------------------------------- chi-square


def _check_dof(dof: int) -> int:
    if isinstance(dof, bool) or not isinstance(dof, int | np.integer) or not 1 <= dof <= 1000:
        raise ConfigurationError(f"dof must be an integer 1..1000, got {dof!r}")
    return int(dof)


def _chi2_tails(x: float, dof: int) -> tuple[float, float]:
    """(P, Q) = lower and upper regularised incomplete gamma at (a, t) = (dof/2, x/2).

    Below t = a + 1 the lower tail comes from its power series (no cancellation for tiny P);
    above, the upper tail from the closed forms for a = 1/2 (erfc) and a = 1 (exp) and the
    recurrence Q(a + 1, t) = Q(a, t) + t^a e^-t / Gamma(a + 1), a sum of positive terms.
    """
    if x <= 0.0:
        return 0.0, 1.0
    if math.isinf(x):
        return 1.0, 0.0
    a = 0.5 * dof
    t = 0.5 * x
    log_t = math.log(t)
    if t < a + 1.0:
        # P(a, t) = t^a e^-t / Gamma(a + 1) * sum_n t^n / ((a + 1) ... (a + n))
        term = 1.0
        total = 1.0
        n = 0
        while term > 1e-17 * total and n < 10_000:
            n += 1
            term *= t / (a + n)
            total += term
        p = math.exp(a * log_t - t - math.lgamma(a + 1.0)) * total
        p = min(1.0, p)
        return p, 1.0 - p
    if dof % 2:
        b = 0.5
        q = math.erfc(math.sqrt(t))
    else:
        b = 1.0
        q = math.exp(-t)
    while b < a:
        q += math.exp(b * log_t - t - math.lgamma(b + 1.0))
        b += 1.0
    q = min(1.0, q)
    return 1.0 - q, q


def chi2_cdf(x: float, dof: int) -> float:
    """Chi-square cumulative distribution P(X <= x) for ``dof`` degrees of freedom."""
    dof = _check_dof(dof)
    if math.isnan(x):
        raise ConfigurationError("x must not be NaN")
    return _chi2_tails(float(x), dof)[0]


@lru_cache(maxsize=256)
def _chi2_quantile_cached(p: float, dof: int) -> float:
    upper = p > 0.5  # solve on the smaller tail for accuracy
    target = 1.0 - p if upper else p

    def tail(x: float) -> float:
        lo_tail, hi_tail = _chi2_tails(x, dof)
        return hi_tail if upper else lo_tail

    lo, hi = 0.0, max(1.0, float(dof))
    # Bracket: the lower tail grows with x, the upper tail shrinks.
    while (tail(hi) > target) if upper else (tail(hi) < target):
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        below = (tail(mid) > target) if upper else (tail(mid) < target)
        if below:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def chi2_quantile(p: float, dof: int) -> float:
    """Chi-square quantile: the x with P(X <= x) = p, for ``dof`` degrees of freedom.

    Computed by bisection on the closed-form CDF (no SciPy); cached.

    Raises:
        ConfigurationError: p not in (0, 1) or dof not an integer 1..1000.
    """
    dof = _check_dof(dof)
    if not 0.0 < p < 1.0:
        raise ConfigurationError(f"gate probability must be in (0, 1), got {p!r}")
    return _chi2_quantile_cached(float(p), dof)


def gate_threshold(dof: int, probability: float | None, distance: float | None) -> float:
    """The NIS threshold of a gate: chi2_quantile(probability, dof), distance^2, or inf.

    Raises:
        ConfigurationError: both forms given, or a value out of range.
    """
    if probability is None:
        if distance is None:
            return math.inf
        if not (distance > 0 and not math.isnan(distance)):
            raise ConfigurationError(f"gate_distance must be positive, got {distance!r}")
        return float(distance) * float(distance)
    if distance is not None:
        raise ConfigurationError(
            f"give gate_probability or gate_distance, not both ({probability!r}, {distance!r})"
        )
    return chi2_quantile(probability, dof)
