"""Filter consistency over seeded Monte-Carlo runs: NEES and NIS within chi-square bounds.

Truth follows the filter's own model: the encoder reports increments u, the wheels truly moved
u - w with w ~ N(0, diag(delta u^2)) (eq (12) on increments), and pose measurements carry
N(0, R) noise. Then for M runs the M-run average NEES at each step satisfies
M * ANEES ~ chi2(3 M), and likewise the NIS of each update.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from mssr.fusion import DiffDriveEKF, run_ekf_many

PI = math.pi
L = 0.6
DELTA = 0.01


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * a))


def _simulate(m: int, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    # the paper's speeds: 0.3 m/s straight, inner wheel 0.05 m/s in turns, dT = 0.1 s
    turning = (t // 40) % 2 == 1
    dr = np.where(turning, 0.03, 0.03) * np.ones((m, n))
    dl = np.where(turning, 0.005, 0.03) * np.ones((m, n))
    w_r = rng.normal(0, 1, (m, n)) * np.sqrt(DELTA) * np.abs(dr)
    w_l = rng.normal(0, 1, (m, n)) * np.sqrt(DELTA) * np.abs(dl)
    true_dr, true_dl = dr - w_r, dl - w_l
    P0 = np.diag([0.01, 0.01, 0.004])
    x0_true = rng.multivariate_normal(np.zeros(3), P0, m)
    xt = np.empty((m, n, 3))
    x = x0_true.copy()
    for k in range(n):
        ds = 0.5 * (true_dr[:, k] + true_dl[:, k])
        dth = (true_dr[:, k] - true_dl[:, k]) / L
        phi = x[:, 2] + dth / 2
        x = np.column_stack([x[:, 0] + ds * np.cos(phi), x[:, 1] + ds * np.sin(phi), x[:, 2] + dth])
        x[:, 2] = _wrap(x[:, 2])
        xt[:, k] = x
    r = np.array([0.02**2, 0.02**2, 0.01**2])
    z = xt + rng.normal(0, 1, (m, n, 3)) * np.sqrt(r)
    z[..., 2] = _wrap(z[..., 2])
    z[:, t % 5 != 4] = np.nan  # a measurement every 5th step: predict-only stretches
    return {
        "dr": dr,
        "dl": dl,
        "z": z,
        "r": np.broadcast_to(r, (n, 3)).copy(),
        "truth": xt,
        "P0": P0,
    }


def _chi2_band(m: int, dof: int, p: float = 0.95) -> tuple[float, float]:
    lo = stats.chi2.ppf((1 - p) / 2, dof * m) / m
    hi = stats.chi2.ppf((1 + p) / 2, dof * m) / m
    return lo, hi


def test_nees_and_nis_are_consistent() -> None:
    m, n = 200, 400
    sim = _simulate(m, n, seed=2024)
    xs, Ps, nis = run_ekf_many(
        np.zeros(3), sim["P0"], sim["dr"], sim["dl"], sim["z"], sim["r"], wheelbase=L, delta=DELTA
    )
    e = sim["truth"] - xs
    e[..., 2] = _wrap(e[..., 2])
    nees = np.einsum("mni,mnij,mnj->mn", e, np.linalg.inv(Ps), e)
    anees = nees.mean(axis=0)
    lo, hi = _chi2_band(m, 3)
    inside = (anees > lo) & (anees < hi)
    # 95 % bands: expect ~95 % of the steps inside (the steps are correlated in time)
    assert inside.mean() > 0.85, f"ANEES inside the 95% band at {inside.mean():.1%} of steps"
    assert 2.8 < nees.mean() < 3.2
    has = ~np.isnan(nis[0])
    anis = nis[:, has].mean(axis=0)
    lo, hi = _chi2_band(m, 3)
    inside = (anis > lo) & (anis < hi)
    assert inside.mean() > 0.85, f"ANIS inside the 95% band at {inside.mean():.1%} of updates"
    assert 2.8 < np.nanmean(nis) < 3.2


def test_an_overconfident_filter_fails_the_same_check() -> None:
    """The check has teeth: understating the input noise tenfold breaks consistency."""
    m, n = 200, 400
    sim = _simulate(m, n, seed=2024)
    xs, Ps, _ = run_ekf_many(
        np.zeros(3), sim["P0"], sim["dr"], sim["dl"], sim["z"], sim["r"], delta=DELTA / 10
    )
    e = sim["truth"] - xs
    e[..., 2] = _wrap(e[..., 2])
    nees = np.einsum("mni,mnij,mnj->mn", e, np.linalg.inv(Ps), e)
    assert nees.mean() > 3.5


@pytest.mark.kernel
def test_heading_only_updates_are_consistent() -> None:
    """NIS of compass-only updates (1 dof) through the step-by-step filter."""
    m, n = 60, 60
    sim = _simulate(m, n, seed=7)
    var = 0.01**2
    rng = np.random.default_rng(8)
    nis_all = []
    for i in range(m):
        ekf = DiffDriveEKF(wheelbase=L, delta=DELTA, P0=sim["P0"])
        for k in range(n):
            ekf.predict(sim["dr"][i, k], sim["dl"][i, k])
            if k % 3 == 2:
                th = float(_wrap(np.array(sim["truth"][i, k, 2] + rng.normal(0, 0.01))))
                nis_all.append(ekf.update_heading(th, var).nis)
    nis_arr = np.array(nis_all)
    lo, hi = _chi2_band(len(nis_arr), 1, 0.99)
    assert lo < nis_arr.mean() < hi
