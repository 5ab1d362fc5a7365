"""DiffDriveEKF: parity with an independent numpy EKF and FilterPy, wrapping, gating, errors."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numba
import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr.errors import ConfigurationError
from mssr.fusion import CalibratingDiffDriveEKF, DiffDriveEKF, UpdateResult, chi2_quantile, kernels
from mssr.fusion.ekf import check_covariance, input_covariance

PI = math.pi
L = 0.6
DELTA = 0.01


def wrap(a: float) -> float:
    """Reference wrap into (-pi, pi], written independently of mssr."""
    w = a - 2 * PI * math.floor((a + PI) / (2 * PI))
    return PI if w <= -PI else w


# ------------------------------------------------------------------ the reference filter


def f_model(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    dr, dl = u
    ds = 0.5 * (dr + dl)
    dth = (dr - dl) / L
    phi = x[2] + dth / 2
    return np.array([x[0] + ds * math.cos(phi), x[1] + ds * math.sin(phi), x[2] + dth])


def numeric_jacobian(
    fun: Callable[[np.ndarray], np.ndarray], at: np.ndarray, angle_rows: tuple[int, ...] = ()
) -> np.ndarray:
    """Central differences, so the reference does not share the analytic Jacobians.

    Rows listed in ``angle_rows`` are angles: their differences are wrapped (atan2 has a cut).
    """
    cols = []
    for i in range(at.size):
        h = 1e-6 * max(1.0, abs(at[i]))
        e = np.zeros(at.size)
        e[i] = h
        d = fun(at + e) - fun(at - e)
        for r in angle_rows:
            d[r] = wrap(d[r])
        cols.append(d / (2 * h))
    return np.stack(cols, axis=1)


def analytic_AW(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dr, dl = u
    ds = 0.5 * (dr + dl)
    phi = x[2] + (dr - dl) / (2 * L)
    c, s = math.cos(phi), math.sin(phi)
    A = np.array([[1, 0, -ds * s], [0, 1, ds * c], [0, 0, 1.0]])
    W = np.array(
        [
            [0.5 * c - ds * s / (2 * L), 0.5 * c + ds * s / (2 * L)],
            [0.5 * s + ds * c / (2 * L), 0.5 * s - ds * c / (2 * L)],
            [1 / L, -1 / L],
        ]
    )
    return A, W


class RefEKF:
    """Plain numpy EKF, the issue's semantics, matrix algebra with np.linalg."""

    def __init__(self, x: np.ndarray, P: np.ndarray) -> None:
        self.x = np.array(x, dtype=float)
        self.P = np.array(P, dtype=float)

    def predict(self, dr: float, dl: float, Q: np.ndarray | None = None) -> None:
        u = np.array([dr, dl])
        A, W = analytic_AW(self.x, u)
        if Q is None:
            Q = np.diag([DELTA * dr**2, DELTA * dl**2])
        self.x = f_model(self.x, u)
        self.x[2] = wrap(self.x[2])
        self.P = A @ self.P @ A.T + W @ Q @ W.T

    def update(
        self, y: np.ndarray, H: np.ndarray, R: np.ndarray, gate2: float = math.inf
    ) -> tuple[bool, float]:
        S = H @ self.P @ H.T + R
        Si = np.linalg.inv(S)
        nis = float(y @ Si @ y)
        if nis > gate2:
            return False, nis
        Kg = self.P @ H.T @ Si
        self.x = self.x + Kg @ y
        self.x[2] = wrap(self.x[2])
        IKH = np.eye(3) - Kg @ H
        self.P = IKH @ self.P @ IKH.T + Kg @ R @ Kg.T
        return True, nis

    def pose(self, z: np.ndarray, R: np.ndarray) -> tuple[bool, float]:
        y = np.asarray(z, float) - self.x
        y[2] = wrap(y[2])
        return self.update(y, np.eye(3), R)

    def heading(self, th: float, var: float) -> tuple[bool, float]:
        y = np.array([wrap(th - self.x[2])])
        return self.update(y, np.array([[0, 0, 1.0]]), np.array([[var]]))

    def position(self, z: np.ndarray, R: np.ndarray) -> tuple[bool, float]:
        return self.update(np.asarray(z, float) - self.x[:2], np.eye(3)[:2], R)

    @staticmethod
    def h_landmark(x: np.ndarray, lm: np.ndarray) -> np.ndarray:
        dx, dy = lm[0] - x[0], lm[1] - x[1]
        return np.array([math.hypot(dx, dy), math.atan2(dy, dx) - x[2]])

    def landmark(self, z: np.ndarray, R: np.ndarray, lm: np.ndarray) -> tuple[bool, float]:
        hx = self.h_landmark(self.x, lm)
        H = numeric_jacobian(lambda v: self.h_landmark(v, lm), self.x, (1,))
        y = np.array([z[0] - hx[0], wrap(z[1] - hx[1])])
        return self.update(y, H, R)

    def bearing(self, b: float, var: float, lm: np.ndarray) -> tuple[bool, float]:
        hx = self.h_landmark(self.x, lm)[1]
        H = numeric_jacobian(lambda v: self.h_landmark(v, lm)[1:], self.x, (0,))
        return self.update(np.array([wrap(b - hx)]), H, np.array([[var]]))


def random_spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T + n * np.eye(n)) / n


# ------------------------------------------------------------------ tests


def test_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform(-3, 3, 3)
        u = rng.uniform(-0.05, 0.05, 2)
        A, W = analytic_AW(x, u)
        num_A = numeric_jacobian(lambda v, u=u: f_model(v, u), x)
        num_W = numeric_jacobian(lambda v, x=x: f_model(x, v), u)
        np.testing.assert_allclose(A, num_A, atol=1e-8)
        np.testing.assert_allclose(W, num_W, atol=1e-8)


@pytest.mark.kernel
def test_parity_with_numpy_reference_all_update_kinds() -> None:
    rng = np.random.default_rng(42)
    x0 = np.array([0.5, -0.2, 3.0])
    P0 = random_spd(rng, 3, 0.01)
    ekf = DiffDriveEKF(wheelbase=L, delta=DELTA, x0=x0, P0=P0)
    ref = RefEKF(x0, P0)
    landmarks = np.array([[5.0, 0.1], [-4.0, 3.0], [0.0, -6.0], [-5.0, -0.01]])
    for k in range(240):
        dr, dl = rng.uniform(-0.01, 0.04, 2)
        if k % 7 == 3:
            Q = random_spd(rng, 2, 1e-5)
            ekf.predict(dr, dl, Q=Q)
            ref.predict(dr, dl, Q)
        else:
            ekf.predict(dr, dl)
            ref.predict(dr, dl)
        kind = k % 6
        truth = ref.x + rng.normal(0, 0.05, 3)
        if kind == 0:
            R = random_spd(rng, 3, 0.01)
            res = ekf.update_pose(truth, R)
            acc, nis = ref.pose(truth, R)
        elif kind == 1:
            th = wrap(truth[2] + rng.normal(0, 0.02))
            res = ekf.update_heading(th, 0.001)
            acc, nis = ref.heading(th, 0.001)
        elif kind == 2:
            R = random_spd(rng, 2, 0.05)
            res = ekf.update_position(truth[:2], R)
            acc, nis = ref.position(truth[:2], R)
        elif kind == 3:
            lm = landmarks[k % 4]
            z = ref.h_landmark(truth, lm)
            z[1] = wrap(z[1])
            R = np.diag([0.01, 0.002])
            res = ekf.update_landmark(z, R, lm)
            acc, nis = ref.landmark(z, R, lm)
        elif kind == 4:
            lm = landmarks[(k + 1) % 4]
            b = wrap(ref.h_landmark(truth, lm)[1])
            res = ekf.update_bearing(b, 0.003, lm)
            acc, nis = ref.bearing(b, 0.003, lm)
        else:
            continue  # predict only
        assert isinstance(res, UpdateResult)
        assert res.accepted is acc
        assert res.nis == pytest.approx(nis, rel=1e-6)
        np.testing.assert_allclose(ekf.x, ref.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ekf.P, ref.P, rtol=0, atol=1e-9)
        assert np.array_equal(ekf.P, ekf.P.T)


class _DiffDriveFP(ExtendedKalmanFilter):  # type: ignore[misc]
    """FilterPy's EKF with the model's f in predict_x (its default is the linear F x)."""

    u: np.ndarray

    def predict_x(self, u: np.ndarray = 0) -> None:  # type: ignore[assignment]
        self.x = f_model(self.x, u)
        self.x[2] = wrap(self.x[2])


@pytest.mark.kernel
def test_parity_with_filterpy_pose_and_heading() -> None:
    rng = np.random.default_rng(7)
    x0 = np.array([0.0, 0.0, PI - 0.05])
    P0 = np.diag([0.01, 0.01, 0.005])
    ekf = DiffDriveEKF(wheelbase=L, delta=DELTA, x0=x0, P0=P0)
    fp = _DiffDriveFP(dim_x=3, dim_z=3)
    fp.x = x0.copy()
    fp.P = P0.copy()

    def pose_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        y = np.asarray(a, float) - np.asarray(b, float)
        y[2] = wrap(y[2])
        return y

    for k in range(150):
        dr, dl = rng.uniform(0.0, 0.04, 2)
        u = np.array([dr, dl])
        A, W = analytic_AW(fp.x, u)
        fp.F = A
        fp.Q = W @ np.diag([DELTA * dr**2, DELTA * dl**2]) @ W.T
        fp.predict(u=u)
        ekf.predict(dr, dl)
        z = fp.x + rng.normal(0, [0.05, 0.05, 0.05])
        z[2] = wrap(z[2])
        if k % 2:
            R = np.diag([0.02, 0.03, 0.004])
            fp.update(z, lambda x: np.eye(3), lambda x: x, R=R, residual=pose_residual)
            ekf.update_pose(z, R)
        else:
            fp.update(
                np.array([z[2]]),
                lambda x: np.array([[0.0, 0.0, 1.0]]),
                lambda x: np.array([x[2]]),
                R=np.array([[0.002]]),
                residual=lambda a, b: np.array([wrap(float(a[0] - b[0]))]),
            )
            ekf.update_heading(z[2], 0.002)
        fp.x[2] = wrap(fp.x[2])  # the semantics: theta wrapped after the update
        np.testing.assert_allclose(ekf.x, fp.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ekf.P, fp.P, rtol=0, atol=1e-9)


@pytest.mark.kernel
def test_pose_kernel_equals_the_generic_update_with_identity_H() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        s1 = np.zeros(kernels.STATE_SIZE)
        s1[-2:] = (1e8, 1e6)  # the measurement bounds (m, rad)
        s1[:3] = rng.uniform(-3, 3, 3)
        s1[3:12] = random_spd(rng, 3, 0.02).ravel()
        s2 = s1.copy()
        R = random_spd(rng, 3, 0.01)
        z = rng.uniform(-3, 3, 3)
        y = (z[0] - s1[0], z[1] - s1[1], wrap(z[2] - s1[2]))
        n1 = kernels.pose_update(s1, z, R, math.inf)
        n2 = kernels._update(s2, y, tuple(np.eye(3).ravel()), tuple(R.ravel()), math.inf)
        assert n1 == pytest.approx(n2, rel=1e-12)
        np.testing.assert_allclose(s1, s2, rtol=0, atol=1e-12)


@pytest.mark.kernel
def test_fused_predict_update_equals_two_calls() -> None:
    a = DiffDriveEKF(P0=np.eye(3) * 0.01)
    b = DiffDriveEKF(P0=np.eye(3) * 0.01)
    R = np.diag([0.01, 0.02, 0.003])
    for k in range(20):
        z = np.array([0.03 * k, 0.001 * k, wrap(3.1 + 0.1 * k)])
        ra = a.predict_update_pose(0.03, 0.028, z, R)
        b.predict(0.03, 0.028)
        rb = b.update_pose(z, R)
        assert ra.nis == rb.nis
        np.testing.assert_array_equal(ra.innovation, rb.innovation)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.P, b.P)


# ------------------------------------------------------------------ wrapping across +-pi


def _near_pi_filter() -> DiffDriveEKF:
    return DiffDriveEKF(x0=[0.0, 0.0, PI - 0.02], P0=np.diag([0.01, 0.01, 0.01]))


@pytest.mark.kernel
@pytest.mark.parametrize("kind", ["pose", "heading", "landmark", "bearing", "fused"])
def test_every_angle_update_wraps_its_innovation(kind: str) -> None:
    ekf = _near_pi_filter()
    ref = RefEKF(ekf.x, ekf.P)
    meas = -PI + 0.02  # 0.04 rad away across the cut, not 2 pi - 0.04
    lm = np.array([-5.0, 0.0])  # straight behind: bearing = atan2(0, -5) - theta = pi - theta
    if kind == "pose":
        res = ekf.update_pose([0.0, 0.0, meas], np.diag([0.01, 0.01, 0.01]))
        ref.pose(np.array([0.0, 0.0, meas]), np.diag([0.01, 0.01, 0.01]))
        innov = res.innovation[2]
    elif kind == "heading":
        res = ekf.update_heading(meas, 0.01)
        ref.heading(meas, 0.01)
        innov = res.innovation[0]
    elif kind == "fused":
        res = ekf.predict_update_pose(0.0, 0.0, [0.0, 0.0, meas], np.diag([0.01, 0.01, 0.01]))
        ref.predict(0.0, 0.0)
        ref.pose(np.array([0.0, 0.0, meas]), np.diag([0.01, 0.01, 0.01]))
        innov = res.innovation[2]
    else:
        # predicted bearing = pi - (pi - 0.02) = 0.02... rotate so the prediction is near pi:
        ekf.reset([0.0, 0.0, 0.02], np.diag([0.01, 0.01, 0.01]))
        ref = RefEKF(ekf.x, ekf.P)
        # predicted bearing wrap(pi - 0.02) = pi - 0.02; measured -pi + 0.02 (0.04 across)
        if kind == "landmark":
            res = ekf.update_landmark([5.0, meas], np.diag([0.01, 0.01]), lm)
            ref.landmark(np.array([5.0, meas]), np.diag([0.01, 0.01]), lm)
        else:
            res = ekf.update_bearing(meas, 0.01, lm)
            ref.bearing(meas, 0.01, lm)
        innov = res.innovation[-1]
    assert innov == pytest.approx(0.04, abs=1e-9)
    assert res.nis < 1.0
    assert -PI < ekf.x[2] <= PI
    np.testing.assert_allclose(ekf.x, ref.x, atol=1e-9)
    np.testing.assert_allclose(ekf.P, ref.P, atol=1e-9)


@pytest.mark.kernel
def test_state_theta_wraps_after_update_and_predict() -> None:
    ekf = DiffDriveEKF(x0=[0, 0, PI - 0.001], P0=np.diag([0.0, 0.0, 1.0]))
    ekf.update_heading(-PI + 0.1, 1e-6)  # pulls theta across +pi
    assert ekf.x[2] == pytest.approx(-PI + 0.1, abs=1e-5)
    ekf.predict(-0.05, 0.05)  # turn right (clockwise) back across the cut
    assert -PI < ekf.x[2] <= PI
    assert ekf.x[2] == pytest.approx(wrap(-PI + 0.1 - 0.1 / L), abs=1e-5)


# ------------------------------------------------------------------ gating


def _gated_case() -> tuple[DiffDriveEKF, np.ndarray, np.ndarray, float]:
    ekf = DiffDriveEKF(x0=[1.0, 2.0, 0.3], P0=np.diag([0.01, 0.02, 0.003]))
    z = np.array([1.2, 1.9, 0.35])
    R = np.diag([0.01, 0.01, 0.001])
    probe = DiffDriveEKF(x0=ekf.x, P0=ekf.P)
    nis = probe.update_pose(z, R).nis
    return ekf, z, R, nis


@pytest.mark.kernel
def test_gate_distance_rejects_beyond_and_accepts_within() -> None:
    ekf, z, R, nis = _gated_case()
    x0, P0 = ekf.x, ekf.P
    res = ekf.update_pose(z, R, gate_distance=math.sqrt(nis) * 0.999)
    assert not res.accepted
    assert res.nis == pytest.approx(nis)
    np.testing.assert_array_equal(ekf.x, x0)
    np.testing.assert_array_equal(ekf.P, P0)
    res = ekf.update_pose(z, R, gate_distance=math.sqrt(nis) * 1.001)
    assert res.accepted
    assert not np.array_equal(ekf.x, x0)


@pytest.mark.kernel
def test_gate_probability_uses_the_chi_square_quantile_of_the_measurement_dof() -> None:
    ekf, z, R, nis = _gated_case()
    # choose probabilities whose 3-dof quantiles bracket the NIS
    from mssr.fusion import chi2_cdf

    p_at = chi2_cdf(nis, 3)
    assert not ekf.update_pose(z, R, gate_probability=p_at * 0.99).accepted
    assert ekf.update_pose(z, R, gate_probability=min(0.999999, p_at * 1.01 + 1e-6)).accepted
    # heading: 1 dof
    h = DiffDriveEKF(P0=np.diag([0, 0, 0.01]))
    # innovation 0.2 rad, S = 0.01 + 0.01 -> nis = 0.04 / 0.02 = 2
    res = h.update_heading(0.2, 0.01, gate_probability=0.8)  # chi2(1) 80 % = 1.642
    assert res.nis == pytest.approx(2.0)
    assert not res.accepted
    assert chi2_quantile(0.8, 1) < 2.0 < chi2_quantile(0.9, 1)
    assert h.update_heading(0.2, 0.01, gate_probability=0.9).accepted


@pytest.mark.kernel
def test_gates_on_every_update_kind() -> None:
    lm = [5.0, 0.0]
    calls: list[Callable[[DiffDriveEKF, dict[str, float]], UpdateResult]] = [
        lambda e, g: e.update_heading(1.0, 0.001, **g),
        lambda e, g: e.update_position([3.0, 3.0], np.eye(2) * 0.01, **g),
        lambda e, g: e.update_landmark([2.0, 1.0], np.eye(2) * 0.01, lm, **g),
        lambda e, g: e.update_bearing(1.0, 0.001, lm, **g),
        lambda e, g: e.predict_update_pose(0.0, 0.0, [3.0, 3.0, 1.0], np.eye(3) * 0.01, **g),
    ]
    for call in calls:
        e = DiffDriveEKF(P0=np.eye(3) * 0.01)
        x0, P0 = e.x, e.P
        res = call(e, {"gate_probability": 0.99})
        assert not res.accepted
        assert res.nis > 10
        np.testing.assert_array_equal(e.x, x0)
        np.testing.assert_array_equal(e.P, P0)
        res = call(e, {"gate_distance": 3.0})
        assert not res.accepted
        assert call(e, {"gate_distance": 1e3}).accepted


# ------------------------------------------------------------------ invalid input


BAD_R3 = [
    np.diag([0.01, math.nan, 0.01]),
    np.diag([0.01, math.inf, 0.01]),
    np.array([[0.01, 0.005, 0], [0.0, 0.01, 0], [0, 0, 0.01]]),  # not symmetric
    np.diag([0.01, -0.01, 0.01]),  # not PD
    np.diag([0.01, 0.0, 0.01]),  # singular
    np.array([[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]]),  # symmetric, indefinite
    np.eye(2),  # wrong shape
    "nope",
]


def _assert_untouched(e: DiffDriveEKF, x0: np.ndarray, P0: np.ndarray) -> None:
    np.testing.assert_array_equal(e.x, x0)
    np.testing.assert_array_equal(e.P, P0)


@pytest.mark.kernel
@pytest.mark.parametrize("R", BAD_R3, ids=range(len(BAD_R3)))
def test_bad_R_raises_and_leaves_state(R: object) -> None:
    e = DiffDriveEKF(x0=[1, 2, 3], P0=np.eye(3) * 0.1)
    x0, P0 = e.x, e.P
    with pytest.raises(ConfigurationError, match="R"):
        e.update_pose([1, 2, 3], R)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="R"):
        e.predict_update_pose(0.1, 0.1, [1, 2, 3], R)  # type: ignore[arg-type]
    _assert_untouched(e, x0, P0)


@pytest.mark.kernel
def test_bad_z_and_other_inputs_raise_and_leave_state() -> None:
    e = DiffDriveEKF(x0=[1, 2, 3], P0=np.eye(3) * 0.1)
    x0, P0 = e.x, e.P
    R3, R2 = np.eye(3) * 0.01, np.eye(2) * 0.01
    bad_calls: list[Callable[[], object]] = [
        lambda: e.update_pose([math.nan, 0, 0], R3),
        lambda: e.update_pose([0, math.inf, 0], R3),
        lambda: e.update_pose([0, 0], R3),
        lambda: e.update_pose(np.zeros((3, 1)), R3),
        lambda: e.update_pose(["a", "b", "c"], R3),
        lambda: e.update_heading(math.nan, 0.01),
        lambda: e.update_heading(0.1, 0.0),
        lambda: e.update_heading(0.1, -1.0),
        lambda: e.update_heading(0.1, math.inf),
        lambda: e.update_heading("north", 0.01),  # type: ignore[arg-type]
        lambda: e.update_position([0, math.nan], R2),
        lambda: e.update_position([0, 0], np.array([[0.01, 0.02], [0.02, 0.01]])),
        lambda: e.update_position([0, 0, 0], R2),
        lambda: e.update_landmark([-1.0, 0.1], R2, [5, 5]),  # negative range
        lambda: e.update_landmark([1.0, math.nan], R2, [5, 5]),
        lambda: e.update_landmark([1.0, 0.1], R2, [1.0, 2.0]),  # robot on the landmark
        lambda: e.update_landmark([1.0, 0.1], R2, [math.nan, 2.0]),
        lambda: e.update_landmark([1.0, 0.1], np.eye(3), [5, 5]),
        lambda: e.update_bearing(0.1, 0.01, [1.0, 2.0]),
        lambda: e.update_bearing(math.inf, 0.01, [5.0, 2.0]),
        lambda: e.update_bearing(0.1, 0.01, [5.0]),
        lambda: e.predict(math.nan, 0.1),
        lambda: e.predict(0.1, math.inf),
        lambda: e.predict("x", 0.1),  # type: ignore[arg-type]
        lambda: e.predict(0.1, 0.1, Q=np.diag([1.0, -1.0])),
        lambda: e.predict(0.1, 0.1, Q=np.array([[1.0, 0.5], [0.0, 1.0]])),
        lambda: e.predict(0.1, 0.1, Q=np.eye(3)),
        lambda: e.predict_update_pose(math.nan, 0.0, [0, 0, 0], R3),
        lambda: e.predict_update_pose(0.0, 0.0, [0, 0, math.nan], R3),
        lambda: e.update_pose([0, 0, 0], R3, gate_probability=1.0),
        lambda: e.update_pose([0, 0, 0], R3, gate_probability=0.0),
        lambda: e.update_pose([0, 0, 0], R3, gate_probability=0.9, gate_distance=3.0),
        lambda: e.update_heading(0.0, 0.1, gate_distance=-1.0),
        lambda: e.reset([0, 0, math.nan], np.eye(3)),
        lambda: e.reset([0, 0, 0], np.diag([1.0, -1.0, 1.0])),
        lambda: e.reset([0, 0, 0], np.eye(2)),
    ]
    for i, call in enumerate(bad_calls):
        with pytest.raises(ConfigurationError):
            call()
        try:
            _assert_untouched(e, x0, P0)
        except AssertionError as exc:  # pragma: no cover - diagnostic
            raise AssertionError(f"bad call #{i} changed the state") from exc


def test_error_messages_name_the_bad_value() -> None:
    e = DiffDriveEKF()
    with pytest.raises(ConfigurationError, match="nan"):
        e.update_pose([math.nan, 0.0, 0.0], np.eye(3))
    with pytest.raises(ConfigurationError, match=r"-1\.0"):
        e.update_heading(0.0, -1.0)
    with pytest.raises(ConfigurationError, match=r"0\.25"):
        e.update_pose([0, 0, 0], np.diag([0.25, -1.0, 1.0]))
    with pytest.raises(ConfigurationError, match="wheelbase"):
        DiffDriveEKF(wheelbase=0.0)
    with pytest.raises(ConfigurationError, match="delta"):
        DiffDriveEKF(delta=-0.1)
    with pytest.raises(ConfigurationError, match="P"):
        DiffDriveEKF(P0=[[1, 2], [3, 4]])
    # Text is not a number even when float() would parse it.
    x0, P0 = e.x, e.P
    with pytest.raises(ConfigurationError, match=r"d_right must be a finite number, got '0\.1'"):
        e.predict("0.1", 0.1)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match=r"theta must be a finite number, got b'0\.2'"):
        e.update_heading(b"0.2", 0.01)  # type: ignore[arg-type]
    np.testing.assert_array_equal(e.x, x0)
    np.testing.assert_array_equal(e.P, P0)


def test_accepts_lists_readonly_and_non_contiguous_arrays() -> None:
    a = DiffDriveEKF(P0=np.eye(3) * 0.01)
    b = DiffDriveEKF(P0=np.eye(3) * 0.01)
    big = np.zeros((3, 6))
    big[:, ::2] = np.diag([0.01, 0.02, 0.003])
    R_view = big[:, ::2]  # not contiguous
    z = np.array([0.1, 0.2, 0.3])
    z.flags.writeable = False
    a.update_pose([0.1, 0.2, 0.3], [[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.003]])
    b.update_pose(z, R_view)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.P, b.P)
    a.predict(np.float32(0.1), 1)  # numpy and int scalars
    b.predict(0.10000000149011612, 1.0)
    np.testing.assert_array_equal(a.x, b.x)


def test_x_and_P_are_copies_and_reset_sets_them() -> None:
    e = DiffDriveEKF()
    x = e.x
    x[0] = 99.0
    P = e.P
    P[0, 0] = 99.0
    assert e.x[0] == 0.0
    assert e.P[0, 0] == 0.0
    e.reset([1.0, 2.0, 3 * PI], np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(e.x, [1.0, 2.0, PI])
    np.testing.assert_array_equal(e.P, np.diag([1.0, 2.0, 3.0]))
    assert "DiffDriveEKF" in repr(e)
    assert e.wheelbase == 0.6
    assert e.delta == 0.01


def test_update_result_is_frozen_and_typed() -> None:
    e = DiffDriveEKF(P0=np.eye(3))
    res = e.update_pose([0.1, 0.0, 0.0], np.eye(3))
    assert type(res.accepted) is bool
    assert type(res.nis) is float
    assert res.innovation.shape == (3,)
    with pytest.raises(AttributeError):
        res.nis = 0.0  # type: ignore[misc]
    # the innovation is a copy, not a view of the filter's buffer
    res2 = e.update_pose([0.5, 0.0, 0.0], np.eye(3))
    assert res.innovation[0] == pytest.approx(0.1)
    assert res2.innovation[0] != res.innovation[0]


@pytest.mark.kernel
def test_zero_increment_predict_is_identity_and_delta_model_scales() -> None:
    e = DiffDriveEKF(x0=[1, 2, 0.5], P0=np.eye(3) * 0.1)
    x0, P0 = e.x, e.P
    e.predict(0.0, 0.0)
    _assert_untouched(e, x0, P0)
    # explicit Q equal to the delta model gives the same result
    a = DiffDriveEKF(delta=0.02, P0=np.eye(3) * 0.1)
    b = DiffDriveEKF(delta=0.02, P0=np.eye(3) * 0.1)
    a.predict(0.03, 0.01)
    b.predict(0.03, 0.01, Q=np.diag([0.02 * 0.03**2, 0.02 * 0.01**2]))
    np.testing.assert_allclose(a.P, b.P, atol=1e-15)
    np.testing.assert_array_equal(a.x, b.x)


# ------------------------------------------------------------------ properties

_finite = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    z=st.tuples(_finite, _finite, st.floats(min_value=-10.0, max_value=10.0)),
    p_scale=st.floats(min_value=1e-6, max_value=10.0),
    r_scale=st.floats(min_value=1e-6, max_value=10.0),
)
def test_pose_update_keeps_P_spd_and_never_increases_it(
    seed: int, z: tuple[float, float, float], p_scale: float, r_scale: float
) -> None:
    rng = np.random.default_rng(seed)
    P0 = random_spd(rng, 3, p_scale)
    R = random_spd(rng, 3, r_scale)
    e = DiffDriveEKF(x0=rng.uniform(-3, 3, 3), P0=P0)
    res = e.update_pose(np.array(z), R)
    P = e.P
    assert res.nis >= 0.0
    assert np.all(np.isfinite(e.x))
    assert -PI < e.x[2] <= PI
    assert np.array_equal(P, P.T)
    scale = np.abs(P0).max()
    assert np.linalg.eigvalsh(P).min() > -1e-12 * scale
    # a measurement only adds information: P0 - P is positive semi-definite
    assert np.linalg.eigvalsh(P0 - P).min() > -1e-9 * scale


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dr=st.floats(min_value=-1.0, max_value=1.0),
    dl=st.floats(min_value=-1.0, max_value=1.0),
)
def test_predict_only_adds_uncertainty(seed: int, dr: float, dl: float) -> None:
    rng = np.random.default_rng(seed)
    P0 = random_spd(rng, 3, 0.01)
    x0 = rng.uniform(-3, 3, 3)
    e = DiffDriveEKF(x0=x0, P0=P0)
    e.predict(dr, dl)
    A, W = analytic_AW(x0, np.array([dr, dl]))
    APA = A @ P0 @ A.T
    P = e.P
    assert np.array_equal(P, P.T)
    # P - A P0 A^T = W Q W^T, positive semi-definite
    WQW = W @ np.diag([DELTA * dr**2, DELTA * dl**2]) @ W.T
    np.testing.assert_allclose(P - APA, WQW, rtol=0, atol=1e-12 * max(1.0, np.abs(APA).max()))
    assert np.linalg.eigvalsh(P - APA).min() > -1e-12 * max(1.0, np.abs(APA).max())
    assert -PI < e.x[2] <= PI


@pytest.mark.kernel
@pytest.mark.parametrize("filter_class", [DiffDriveEKF, CalibratingDiffDriveEKF])
@pytest.mark.parametrize(
    ("d_right", "d_left", "Q"),
    [
        (1e200, 1e200, None),  # finite, but P would overflow
        (1e308, -1e308, None),
        (0.1, 0.1, [[1e308, 0.0], [0.0, 1e308]]),  # finite Q whose W Q W^T overflows
        (0.1, 0.1, [[1.7e308, 1.7e308], [1.7e308, 1.7e308]]),  # (a + a^T) / 2 overflowed
    ],
)
def test_a_predict_that_would_overflow_raises_and_leaves_state(
    filter_class: type[DiffDriveEKF] | type[CalibratingDiffDriveEKF],
    d_right: float,
    d_left: float,
    Q: list[list[float]] | None,
) -> None:
    if numba.config.DISABLE_JIT and not math.isfinite(d_right - d_left):
        pytest.skip("as Python, math.sin of the infinite turn raises before the check")
    ekf = filter_class(wheelbase=0.5, x0=[1.0, 2.0, 0.3], P0=np.diag([0.01, 0.02, 0.003]))
    x0, P0 = ekf.x, ekf.P
    with warnings.catch_warnings():
        # Compiled, no overflow warning on the way; run as Python (NUMBA_DISABLE_JIT=1) the
        # kernels' numpy scalars warn as they overflow, which is expected there.
        warnings.simplefilter("ignore" if numba.config.DISABLE_JIT else "error")
        with pytest.raises(ConfigurationError, match=r"overflow|too large") as info:
            ekf.predict(d_right, d_left, Q=Q)
    assert repr(d_right) in str(info.value) or "Q" in str(info.value)
    np.testing.assert_array_equal(ekf.x, x0)
    np.testing.assert_array_equal(ekf.P, P0)
    ekf.predict(0.1, 0.12)  # and it still works
    assert np.all(np.isfinite(ekf.P))


# ------------------------------------------------------------------ the predict's Q check


def _q_outcome(check: Callable[[np.ndarray], object], Q: np.ndarray) -> object:
    try:
        out = check(Q)
    except ConfigurationError as exc:
        return ("error", str(exc))
    return tuple(float(v) for v in np.ravel(out))


def _general(Q: np.ndarray) -> tuple[float, float, float]:
    q = check_covariance("Q", Q, 2, definite=False)
    return float(q[0, 0]), float(q[0, 1]), float(q[1, 1])


def test_input_covariance_closed_form_agrees_with_the_general_check() -> None:
    rng = np.random.default_rng(7)
    special = [0.0, -0.0, 1.0, -1.0, 1e-300, 1e300, 1.7e308, math.inf, -math.inf, math.nan]
    cases: list[np.ndarray] = []
    for _ in range(3000):
        a = rng.normal(size=(2, 2)) * 10.0 ** rng.integers(-6, 4)
        cases += [a @ a.T, a, a + a.T]  # PSD, unsymmetric, symmetric indefinite
        u = rng.normal(size=2)
        cases.append(np.outer(u, u))  # singular: the smaller eigenvalue is 0 up to rounding
    for _ in range(3000):
        q = rng.choice(special, size=(2, 2))
        with np.errstate(all="ignore"):
            cases += [q, 0.5 * (q + q.T)]
    accepted = 0
    for Q in cases:
        with np.errstate(all="ignore"):
            got, want = _q_outcome(input_covariance, Q), _q_outcome(_general, Q)
        if want[0] == "error":
            assert got == want, Q
        else:
            accepted += 1
            assert got == pytest.approx(want, rel=1e-15, abs=0.0), Q
    assert 3000 < accepted < len(cases) - 3000  # both outcomes are well represented


def test_input_covariance_agrees_near_the_semi_definite_boundary() -> None:
    # Smaller eigenvalue within a few 1e-4 of the tolerance -1e-12 * (largest entry): where
    # the closed form's cancellation error could flip the outcome, the general check decides.
    rng = np.random.default_rng(11)
    cases = [np.array([[0.00020264526546149574, 5.0490044828413005e-06],
                       [5.0490044828413005e-06, 1.2579838057703228e-07]])]  # found in review
    for _ in range(20_000):
        phi = rng.uniform(0, PI)
        c, s = math.cos(phi), math.sin(phi)
        big = 10.0 ** rng.uniform(-8, 2)
        V = np.array([[c, -s], [s, c]])
        Q = V @ np.diag([big, -1e-12 * big * rng.uniform(0.9, 1.1)]) @ V.T
        Q = 0.5 * (Q + Q.T)
        cases.append(Q)
        cases.append(Q * np.array([[1.0, 1.0 + 1e-12], [1.0, 1.0]]))  # barely unsymmetric
    outcomes = {"error": 0, "ok": 0}
    for Q in cases:
        got, want = _q_outcome(input_covariance, Q), _q_outcome(_general, Q)
        assert got == want, Q.tolist()
        outcomes["error" if want[0] == "error" else "ok"] += 1
    assert min(outcomes.values()) > 1000  # both sides of the boundary are sampled


def test_input_covariance_returns_the_general_checks_values_for_tiny_entries() -> None:
    for Q in ([[5e-324, 0.0], [0.0, 1.0]], [[1.5e-323, 0.0], [0.0, 1.0]], [[0.0, 0.0], [0.0, 0.0]]):
        a = np.array(Q)
        assert input_covariance(a) == _general(a)


def test_input_covariance_takes_array_likes_and_names_the_bad_value() -> None:
    assert input_covariance([[1.0, 0.5], [0.5, 1.0]]) == (1.0, 0.5, 1.0)
    assert input_covariance(np.eye(2, dtype=np.float32)) == (1.0, 0.0, 1.0)
    with pytest.raises(ConfigurationError, match="positive semi-definite"):
        input_covariance(np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(ConfigurationError, match=r"shape \(2, 2\)"):
        input_covariance(np.eye(3))
    with pytest.raises(ConfigurationError, match="finite"):
        input_covariance(np.array([[math.nan, 0.0], [0.0, 1.0]]))


@pytest.mark.parametrize("cls", [DiffDriveEKF, CalibratingDiffDriveEKF])
def test_predict_with_a_bad_q_leaves_the_state(cls: type) -> None:
    ekf = cls(wheelbase=L)
    ekf.predict(0.1, 0.12, Q=np.diag([1e-4, 2e-4]))
    x, P = ekf.x.copy(), ekf.P.copy()
    for bad in (np.array([[1e-4, 1e-3], [1e-3, 1e-4]]), np.array([[1e-4, 0.0], [1e-5, 1e-4]])):
        with pytest.raises(ConfigurationError, match="Q must be"):
            ekf.predict(0.1, 0.12, Q=bad)
    np.testing.assert_array_equal(ekf.x, x)
    np.testing.assert_array_equal(ekf.P, P)
