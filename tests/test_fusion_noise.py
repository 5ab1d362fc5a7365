"""Noise models: eq (12) input covariance, eq (13) adaptive r33 (batch and streaming), chi2."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from mssr.errors import ConfigurationError
from mssr.fusion import (
    AdaptiveR33,
    adaptive_r33,
    chi2_cdf,
    chi2_quantile,
    delta_input_covariance,
    gate_threshold,
)

PI = math.pi


def naive_r33(thc: np.ndarray, the: np.ndarray, window: int, floor: float) -> np.ndarray:
    d = np.angle(np.exp(1j * (thc - the)))  # wrapped difference, independent of mssr
    out = []
    for k in range(len(d)):
        seg = d[max(0, k - window + 1) : k + 1]
        out.append(max(floor, float(np.mean(seg**2))))
    return np.array(out)


def test_delta_input_covariance_is_eq12_on_increments() -> None:
    Q = delta_input_covariance(0.03, -0.01, 0.02)
    np.testing.assert_allclose(Q, [[0.02 * 0.03**2, 0.0], [0.0, 0.02 * 0.01**2]])
    with pytest.raises(ConfigurationError, match="delta"):
        delta_input_covariance(0.1, 0.1, -1.0)
    with pytest.raises(ConfigurationError, match="nan"):
        delta_input_covariance(math.nan, 0.1)


@pytest.mark.kernel
@pytest.mark.parametrize("window", [1, 3, 10, 64])
def test_adaptive_r33_window_semantics(window: int) -> None:
    rng = np.random.default_rng(window)
    n = 300
    the = rng.uniform(-PI, PI, n)
    thc = the + rng.normal(0, 0.05, n)
    thc[::17] += 2 * PI  # the same heading, written one turn off: must not count
    out = adaptive_r33(thc, the, window)
    np.testing.assert_allclose(out, naive_r33(thc, the, window, 0.0), rtol=1e-12, atol=1e-18)
    # the start: fewer samples, mean of what there is
    d0 = math.remainder(thc[0] - the[0], 2 * PI)
    assert out[0] == pytest.approx(d0**2)
    if window >= 2:
        d1 = math.remainder(thc[1] - the[1], 2 * PI)
        assert out[1] == pytest.approx((d0**2 + d1**2) / 2)


@pytest.mark.kernel
def test_adaptive_r33_floor_and_wrap_across_pi() -> None:
    thc = np.array([PI - 0.01, -PI + 0.01, 0.5, 0.5])
    the = np.array([-PI + 0.01, PI - 0.01, 0.5, 0.5])
    out = adaptive_r33(thc, the, window=2, floor=1e-6)
    assert out[0] == pytest.approx(0.02**2)  # 0.02 across the cut, not 2 pi - 0.02
    assert out[1] == pytest.approx(0.02**2)
    assert out[2] == pytest.approx(0.02**2 / 2)
    assert out[3] == 1e-6  # both agree exactly: the floor


@pytest.mark.kernel
def test_adaptive_r33_long_sequence_does_not_drift() -> None:
    n = 20_000
    rng = np.random.default_rng(0)
    the = np.zeros(n)
    thc = rng.normal(0, 1.0, n)
    thc[: n // 2] *= 1e3  # huge early values, then small ones: a running sum would drift
    thc = np.angle(np.exp(1j * thc))
    out = adaptive_r33(thc, the, window=50)
    np.testing.assert_allclose(
        out[-100:], naive_r33(thc[-200:], the[-200:], 50, 0.0)[-100:], rtol=1e-10
    )


def test_streaming_r33_equals_batch() -> None:
    rng = np.random.default_rng(11)
    n = 500
    the = rng.uniform(-PI, PI, n)
    thc = np.angle(np.exp(1j * (the + rng.normal(0, 0.1, n))))
    batch = adaptive_r33(thc, the, window=25, floor=1e-4)
    live = AdaptiveR33(window=25, floor=1e-4)
    assert math.isnan(live.value)
    stream = [live.update(c, e) for c, e in zip(thc, the, strict=True)]
    np.testing.assert_allclose(stream, batch, rtol=1e-12)
    assert live.count == 25
    assert live.value == stream[-1]
    live.reset()
    assert live.count == 0
    assert math.isnan(live.value)


def test_r33_rejects_bad_input() -> None:
    with pytest.raises(ConfigurationError, match="window"):
        adaptive_r33([0.0], [0.0], 0)
    with pytest.raises(ConfigurationError, match="window"):
        AdaptiveR33(2.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="floor"):
        AdaptiveR33(3, floor=-1.0)
    with pytest.raises(ConfigurationError, match="shapes"):
        adaptive_r33([0.0, 1.0], [0.0], 3)
    with pytest.raises(ConfigurationError, match=r"theta_compass\[1\]"):
        adaptive_r33([0.0, math.nan], [0.0, 0.0], 3)
    with pytest.raises(ConfigurationError, match="finite"):
        AdaptiveR33(3).update(math.inf, 0.0)


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 5, 7, 10, 30])
@pytest.mark.parametrize("p", [1e-6, 0.01, 0.3, 0.5, 0.9, 0.95, 0.99, 0.999999])
def test_chi2_quantile_matches_scipy(p: float, dof: int) -> None:
    q = chi2_quantile(p, dof)
    assert q == pytest.approx(stats.chi2.ppf(p, dof), rel=1e-9)
    assert chi2_cdf(q, dof) == pytest.approx(p, rel=1e-9)


def test_chi2_cdf_matches_scipy() -> None:
    for dof in (1, 2, 3, 6, 11):
        for x in (0.0, 1e-3, 0.5, 3.0, 20.0, 200.0):
            assert chi2_cdf(x, dof) == pytest.approx(stats.chi2.cdf(x, dof), rel=1e-10, abs=1e-300)
    assert chi2_cdf(math.inf, 3) == 1.0
    assert chi2_cdf(-1.0, 3) == 0.0


def test_gate_threshold_forms() -> None:
    assert gate_threshold(3, None, None) == math.inf
    assert gate_threshold(2, None, 3.0) == 9.0
    assert gate_threshold(1, 0.95, None) == pytest.approx(3.841458820694124)
    for args in ((0.0, None), (1.0, None), (math.nan, None), (None, 0.0), (None, -2.0), (0.9, 3.0)):
        with pytest.raises(ConfigurationError):
            gate_threshold(3, *args)
    with pytest.raises(ConfigurationError, match="dof"):
        chi2_quantile(0.5, 0)
