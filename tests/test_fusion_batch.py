"""run_ekf / run_ekf_many: same maths as DiffDriveEKF, NaN rows, gating, errors, SPD over 1e6."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.fusion import DiffDriveEKF, kernels, run_ekf, run_ekf_many

PI = math.pi


def _sequence(n: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    dr = rng.uniform(0.0, 0.04, n)
    dl = rng.uniform(0.0, 0.04, n)
    z = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 1, n), rng.uniform(-PI, PI, n)])
    z[rng.random(n) < 0.3] = np.nan  # no measurement at ~30 % of the steps
    z[5, 1] = np.nan  # one NaN anywhere in the row is enough
    r = np.column_stack(
        [rng.uniform(0.01, 1, n), rng.uniform(0.01, 1, n), rng.uniform(1e-4, 0.1, n)]
    )
    return dr, dl, z, r


def _loop(x0: np.ndarray, P0: np.ndarray, dr, dl, z, r, **kw) -> tuple[np.ndarray, ...]:  # type: ignore[no-untyped-def]
    gate = {k: v for k, v in kw.items() if k.startswith("gate")}
    ekf = DiffDriveEKF(
        wheelbase=kw.get("wheelbase", 0.6), delta=kw.get("delta", 0.01), x0=x0, P0=P0
    )
    xs, Ps, nis = [], [], []
    for k in range(len(dr)):
        ekf.predict(dr[k], dl[k])
        if np.isnan(z[k]).any():
            nis.append(math.nan)
        else:
            nis.append(ekf.update_pose(z[k], np.diag(r[k]), **gate).nis)
        xs.append(ekf.x)
        Ps.append(ekf.P)
    return np.array(xs), np.array(Ps), np.array(nis)


@pytest.mark.kernel
def test_run_ekf_equals_the_step_by_step_filter() -> None:
    dr, dl, z, r = _sequence(300)
    x0 = np.array([0.1, -0.2, 3.1])
    P0 = np.diag([0.01, 0.02, 0.003])
    xs, Ps, nis = run_ekf(x0, P0, dr, dl, z, r, wheelbase=0.5, delta=0.02, return_nis=True)
    ref_xs, ref_Ps, ref_nis = _loop(x0, P0, dr, dl, z, r, wheelbase=0.5, delta=0.02)
    assert xs.shape == (300, 3)
    assert Ps.shape == (300, 3, 3)
    np.testing.assert_array_equal(xs, ref_xs)  # the same kernels: bit-identical
    np.testing.assert_array_equal(Ps, ref_Ps)
    np.testing.assert_array_equal(np.isnan(nis), np.isnan(z).any(axis=1))
    np.testing.assert_array_equal(nis, ref_nis)
    xs2, Ps2 = run_ekf(x0, P0, dr, dl, z, r, wheelbase=0.5, delta=0.02)
    np.testing.assert_array_equal(xs2, xs)
    np.testing.assert_array_equal(Ps2, Ps)


@pytest.mark.kernel
def test_run_ekf_gating_and_out_buffers() -> None:
    dr, dl, z, r = _sequence(120, seed=1)
    x0, P0 = np.zeros(3), np.diag([0.01, 0.01, 0.01])
    xs, Ps, nis = run_ekf(x0, P0, dr, dl, z, r, gate_probability=0.9, return_nis=True)
    ref_xs, ref_Ps, ref_nis = _loop(x0, P0, dr, dl, z, r, gate_probability=0.9)
    np.testing.assert_array_equal(xs, ref_xs)
    np.testing.assert_array_equal(Ps, ref_Ps)
    np.testing.assert_array_equal(nis, ref_nis)
    assert np.nanmax(nis) > 6.25  # some updates were rejected by the gate
    out = (np.empty((120, 3)), np.empty((120, 3, 3)))
    res = run_ekf(x0, P0, dr, dl, z, r, gate_probability=0.9, out=out)
    assert res[0] is out[0]
    assert res[1] is out[1]
    np.testing.assert_array_equal(out[1], Ps)
    with pytest.raises(ConfigurationError, match="out"):
        run_ekf(x0, P0, dr, dl, z, r, out=(np.empty((120, 3)), np.empty((119, 3, 3))))
    with pytest.raises(ConfigurationError, match="gate"):
        run_ekf(x0, P0, dr, dl, z, r, gate_probability=0.9, gate_distance=2.0)


def test_run_ekf_validates_before_running() -> None:
    dr, dl, z, r = _sequence(20, seed=2)
    x0, P0 = np.zeros(3), np.eye(3)
    bad = [
        ({"x0": [0, 0]}, "x0"),
        ({"x0": [0, 0, math.nan]}, "x0"),
        ({"P0": np.diag([1.0, -1.0, 1.0])}, "P0"),
        ({"P0": np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]])}, "P0"),
        ({"d_left": dl[:-1]}, "d_left"),
        ({"d_right": np.where(np.arange(20) == 4, math.inf, dr)}, r"d_right\[4\]"),
        ({"z": z[:, :2]}, "z"),
        ({"r": r[:-1]}, "r"),
    ]
    for override, match in bad:
        args = {"x0": x0, "P0": P0, "d_right": dr, "d_left": dl, "z": z, "r": r} | override
        with pytest.raises(ConfigurationError, match=match):
            run_ekf(**args)  # type: ignore[arg-type]
    z_inf = z.copy()
    z_inf[0] = [0.0, math.inf, 0.0]
    with pytest.raises(ConfigurationError, match=r"z\[0\]"):
        run_ekf(x0, P0, dr, dl, z_inf, r)
    r_bad = r.copy()
    row = int(np.flatnonzero(~np.isnan(z).any(axis=1))[0])
    r_bad[row, 2] = 0.0
    with pytest.raises(ConfigurationError, match=rf"r\[{row}\]"):
        run_ekf(x0, P0, dr, dl, z, r_bad)
    # r may be anything on rows without a measurement
    r_free = r.copy()
    r_free[np.isnan(z).any(axis=1)] = np.nan
    np.testing.assert_array_equal(
        run_ekf(x0, P0, dr, dl, z, r_free)[0], run_ekf(x0, P0, dr, dl, z, r)[0]
    )
    with pytest.raises(ConfigurationError, match="wheelbase"):
        run_ekf(x0, P0, dr, dl, z, r, wheelbase=-1.0)
    with pytest.raises(ConfigurationError, match="delta"):
        run_ekf(x0, P0, dr, dl, z, r, delta=math.nan)


@pytest.mark.kernel
def test_run_ekf_many_equals_run_ekf_per_filter() -> None:
    m, n = 5, 80
    seqs = [_sequence(n, seed=10 + i) for i in range(m)]
    dr = np.stack([s[0] for s in seqs])
    dl = np.stack([s[1] for s in seqs])
    z = np.stack([s[2] for s in seqs])
    r = np.stack([s[3] for s in seqs])
    deltas = np.array([0.0, 0.005, 0.01, 0.02, 0.05])
    x0 = np.array([[0, 0, 0.1 * i] for i in range(m)], dtype=float)
    P0 = np.diag([0.01, 0.01, 0.001])
    xs, Ps, nis = run_ekf_many(x0, P0, dr, dl, z, r, delta=deltas, wheelbase=0.6)
    assert xs.shape == (m, n, 3)
    assert Ps.shape == (m, n, 3, 3)
    assert nis.shape == (m, n)
    for i in range(m):
        ref_x, ref_P, ref_nis = run_ekf(
            x0[i], P0, dr[i], dl[i], z[i], r[i], delta=deltas[i], return_nis=True
        )
        np.testing.assert_array_equal(xs[i], ref_x)
        np.testing.assert_array_equal(Ps[i], ref_P)
        np.testing.assert_array_equal(nis[i], ref_nis)
    # final covariances only, and thread count choice, give the same numbers
    xs_f, P_f, _ = run_ekf_many(
        x0, P0, dr, dl, z, r, delta=deltas, covariances="final", num_threads=1
    )
    np.testing.assert_array_equal(xs_f, xs)
    assert P_f.shape == (m, 3, 3)
    np.testing.assert_array_equal(P_f, Ps[:, -1])


@pytest.mark.kernel
def test_run_ekf_many_broadcasts_shared_inputs() -> None:
    dr, dl, z, r = _sequence(50, seed=3)
    # Monte-Carlo over R: one shared trajectory, per-filter r scales
    scales = np.array([0.5, 1.0, 2.0])
    rs = r[None] * scales[:, None, None]
    xs, _, _ = run_ekf_many(np.zeros(3), np.eye(3) * 0.01, dr, dl, z, rs)
    for i, sc in enumerate(scales):
        np.testing.assert_array_equal(
            xs[i], run_ekf(np.zeros(3), np.eye(3) * 0.01, dr, dl, z, r * sc)[0]
        )
    # everything shared: a single filter
    xs1, _, _ = run_ekf_many(np.zeros(3), np.eye(3) * 0.01, dr, dl, z, r)
    assert xs1.shape == (1, 50, 3)
    # per-filter wheelbase and P0 with a shared x0
    P0s = np.stack([np.eye(3) * 0.01, np.eye(3) * 0.1])
    xs2, _, _ = run_ekf_many(np.zeros(3), P0s, dr, dl, z, r, wheelbase=[0.5, 0.7])
    np.testing.assert_array_equal(
        xs2[1], run_ekf(np.zeros(3), P0s[1], dr, dl, z, r, wheelbase=0.7)[0]
    )


def test_run_ekf_many_validation() -> None:
    dr, dl, z, r = _sequence(10, seed=4)
    x0, P0 = np.zeros(3), np.eye(3)
    with pytest.raises(ConfigurationError, match="filters"):
        run_ekf_many(np.zeros((2, 3)), P0, np.stack([dr] * 3), dl, z, r)
    with pytest.raises(ConfigurationError, match="covariances"):
        run_ekf_many(x0, P0, dr, dl, z, r, covariances="some")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="num_threads"):
        run_ekf_many(x0, P0, dr, dl, z, r, num_threads=0)
    with pytest.raises(ConfigurationError, match="num_threads"):
        run_ekf_many(x0, P0, dr, dl, z, r, num_threads=10_000)
    with pytest.raises(ConfigurationError, match="delta"):
        run_ekf_many(x0, P0, dr, dl, z, r, delta=[0.01, -1.0])
    with pytest.raises(ConfigurationError, match=r"P0\[1\]"):
        run_ekf_many(x0, np.stack([np.eye(3), -np.eye(3)]), dr, dl, z, r)
    bad = np.stack([dr, dr])
    bad[1, 3] = math.nan
    with pytest.raises(ConfigurationError, match=r"d_right\[1, 3\]"):
        run_ekf_many(x0, P0, bad, dl, z, r)


def test_covariance_stays_symmetric_positive_definite_over_a_million_steps() -> None:
    n = 1_000_000
    rng = np.random.default_rng(99)
    dr = rng.uniform(-0.01, 0.05, n)
    dl = rng.uniform(-0.01, 0.05, n)
    theta = np.cumsum((dr - dl) / 0.6)
    z = np.column_stack([rng.normal(0, 5, n), rng.normal(0, 5, n), np.angle(np.exp(1j * theta))])
    z[rng.random(n) < 0.5] = np.nan
    z[200_000:260_000] = np.nan  # a long stretch of dead reckoning
    r = np.column_stack(
        [rng.uniform(1e-4, 10, n), rng.uniform(1e-4, 10, n), rng.uniform(1e-6, 1, n)]
    )
    xs, Ps = run_ekf(np.zeros(3), np.zeros((3, 3)), dr, dl, z, r)
    assert np.all(np.isfinite(xs))
    assert np.array_equal(Ps, np.swapaxes(Ps, 1, 2))  # exactly symmetric
    # Sylvester's criterion from step 10 on. P0 = 0, and one predict adds noise of rank 2
    # (the two wheel increments), so P is singular for the first step or two (det 0 in exact
    # arithmetic, either sign in floating point); once predicts along different headings
    # have added up, P is positive definite and must stay so.
    P = Ps[10:]
    m1 = P[:, 0, 0]
    m2 = P[:, 0, 0] * P[:, 1, 1] - P[:, 0, 1] ** 2
    m3 = np.linalg.det(P)
    assert (m1 > 0).all()
    assert (m2 > 0).all()
    assert (m3 > 0).all()
    assert np.all(np.abs(xs[:, 2]) <= PI)


@pytest.mark.kernel
def test_first_invalid_accepts_strided_views() -> None:
    # The all-valid fast pass must not need contiguous arrays (first_invalid never did).
    d = np.zeros((1, 4))
    z_full = np.zeros((1, 4, 6))
    r_full = np.ones((1, 4, 6))
    z, r = z_full[:, :, ::2], r_full[:, :, ::2]
    assert not z.flags.c_contiguous
    assert kernels.first_invalid(d, d, z, r) == kernels.first_invalid(
        d, d, np.ascontiguousarray(z), np.ascontiguousarray(r)
    )
    r_full[0, 2, 2] = -1.0  # a negative variance in the strided view, step 2
    bad = kernels.first_invalid(d, d, z, r)
    assert bad == kernels.first_invalid(d, d, np.ascontiguousarray(z), np.ascontiguousarray(r))
    assert tuple(bad) == (4, 0, 2)  # kind 4 (r), filter 0, step 2
