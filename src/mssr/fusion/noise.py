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
from numpy.typing import ArrayLike, NDArray

from mssr._validate import check_finite, check_int, check_nonnegative, check_positive
from mssr.errors import ConfigurationError
from mssr.fusion.kernels import adaptive_r33_window, delta_q
from mssr.kinematics.arrays import check_array
from mssr.units import wrap_angle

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
    dr = check_finite(d_right, "d_right")
    dl = check_finite(d_left, "d_left")
    q00, q01, q11 = delta_q(dr, dl, check_nonnegative(delta, "delta"))
    return np.array([[q00, q01], [q01, q11]], dtype=np.float64)


# --------------------------------------------------------------------------- eq (13)


def _check_window(window: int, floor: float) -> tuple[int, float]:
    return check_int(window, "window", min=1), check_nonnegative(floor, "floor")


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
    c = check_array(theta_compass, "theta_compass", ((None,),), finite=True)
    e = check_array(theta_encoder, "theta_encoder", ((None,),), finite=True)
    if c.shape != e.shape:
        raise ConfigurationError(
            "theta_compass and theta_encoder must be 1-D of equal length, "
            f"got shapes {c.shape} and {e.shape}"
        )
    out = np.empty(c.shape[0], dtype=np.float64)
    adaptive_r33_window(c, e, window, floor, out)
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
        d = wrap_angle(
            check_finite(theta_compass, "theta_compass")
            - check_finite(theta_encoder, "theta_encoder")
        )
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
    return check_int(dof, "dof", min=1, max=1000)


def _real(value: object, name: str) -> float:
    """A real number (numpy scalars included; not bool or text); inf and NaN allowed."""
    if isinstance(value, (float, np.floating)):
        return float(value)
    return check_finite(value, name)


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
    xf = _real(x, "x")
    if math.isnan(xf):
        raise ConfigurationError("x must not be NaN")
    return _chi2_tails(xf, dof)[0]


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
    pf = check_finite(p, "gate_probability")
    if not 0.0 < pf < 1.0:
        raise ConfigurationError(f"gate_probability must be in (0, 1), got {p!r}")
    return _chi2_quantile_cached(pf, dof)


def gate_threshold(dof: int, probability: float | None, distance: float | None) -> float:
    """The NIS threshold of a gate: chi2_quantile(probability, dof), distance^2, or inf.

    Raises:
        ConfigurationError: both forms given, or a value out of range.
    """
    if probability is None:
        if distance is None:
            return math.inf
        d = check_positive(distance, "gate_distance")
        return d * d
    if distance is not None:
        raise ConfigurationError(
            f"give gate_probability or gate_distance, not both ({probability!r}, {distance!r})"
        )
    return chi2_quantile(probability, dof)
