"""The fusion kernels' inline sin/cos against libm (math.sin, math.cos)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mssr.fusion.kernels import _sincos


def _angles() -> list[float]:
    rng = np.random.default_rng(11)
    special = [0.0, -0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, math.pi / 4,
               3 * math.pi, -3 * math.pi, 63.99, -63.99, 1e-300, -1e-12, 64.0, -100.0, 1e6]
    near_quadrants = [k * math.pi / 4 + e for k in range(-12, 13) for e in (-1e-15, 0.0, 1e-15)]
    return special + near_quadrants + list(rng.uniform(-64.0, 64.0, 2000))


@pytest.mark.kernel
def test_inline_sincos_matches_libm_to_a_few_ulp() -> None:
    for a in _angles():
        s, c = _sincos(a)
        assert abs(s - math.sin(a)) <= 3e-16 + 4 * math.ulp(math.sin(a)), a
        assert abs(c - math.cos(a)) <= 3e-16 + 4 * math.ulp(math.cos(a)), a
        assert s * s + c * c == pytest.approx(1.0, abs=1e-15)


def test_inline_sincos_passes_non_finite_through() -> None:
    # Jitted only: as pure Python (NUMBA_DISABLE_JIT) math.sin(inf) raises instead.
    for a in (math.inf, -math.inf, math.nan):
        s, c = _sincos(a)
        assert math.isnan(s)
        assert math.isnan(c)
