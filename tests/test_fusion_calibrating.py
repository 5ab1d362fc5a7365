"""CalibratingDiffDriveEKF: parity with a numpy reference, reduction to DiffDriveEKF,
learning a simulated robot's odometry errors, consistency, and invalid input."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.fusion import CalibratingDiffDriveEKF, DiffDriveEKF, UpdateResult, chi2_quantile
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import Landmark, World

PI = math.pi
L = 0.6
DELTA = 0.01


def wrap(a: float) -> float:
    """Reference wrap into (-pi, pi], written independently of mssr."""
    w = a - 2 * PI * math.floor((a + PI) / (2 * PI))
    return PI if w <= -PI else w


def random_spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T + n * np.eye(n)) / n


# ------------------------------------------------------------------ the reference filter


def f6(x: np.ndarray, u: np.ndarray, wheelbase: float = L) -> np.ndarray:
    """The motion model on the full state (no wrap), u = (dR, dL) in m."""
    dr, dl = u
    ds_c = 0.5 * (dr + dl)
    dth_c = (dr - dl) / wheelbase
    ds = x[3] * ds_c
    dth = x[4] * dth_c + x[5] * ds_c
    phi = x[2] + 0.5 * dth
    out = np.array(x, dtype=float)
    out[0] += ds * math.cos(phi)
    out[1] += ds * math.sin(phi)
    out[2] += dth
    return out


def analytic_FG(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F = df/dx (6x6) and G = df/du (6x2), differentiated by hand on (dR, dL) directly."""
    dr, dl = u
    s, w, k = x[3], x[4], x[5]
    ds_c = 0.5 * (dr + dl)
    dth_c = (dr - dl) / L
    ds = s * ds_c
    dth = w * dth_c + k * ds_c
    phi = x[2] + 0.5 * dth
    c, sn = math.cos(phi), math.sin(phi)
    F = np.eye(6)
    F[0, 2], F[1, 2] = -ds * sn, ds * c
    F[0, 3], F[1, 3] = ds_c * c, ds_c * sn
    F[0, 4], F[1, 4], F[2, 4] = -0.5 * ds * sn * dth_c, 0.5 * ds * c * dth_c, dth_c
    F[0, 5], F[1, 5], F[2, 5] = -0.5 * ds * sn * ds_c, 0.5 * ds * c * ds_c, ds_c
    G = np.zeros((6, 2))
    for j, sign in ((0, 1.0), (1, -1.0)):
        dds = 0.5 * s  # d ds / d u_j
        ddth = sign * w / L + 0.5 * k  # d dth / d u_j
        G[0, j] = dds * c - ds * sn * 0.5 * ddth
        G[1, j] = dds * sn + ds * c * 0.5 * ddth
        G[2, j] = ddth
    return F, G


def numeric_jacobian(
    fun: Callable[[np.ndarray], np.ndarray], at: np.ndarray, angle_rows: tuple[int, ...] = ()
) -> np.ndarray:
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


class Ref6:
    """Plain numpy 6-state EKF with full matrices and np.linalg."""

    def __init__(
        self, x: np.ndarray, P: np.ndarray, walk: tuple[float, float, float] = (0, 0, 0)
    ) -> None:
        self.x = np.array(x, dtype=float)
        self.P = np.array(P, dtype=float)
        self.walk = walk

    def predict(self, dr: float, dl: float, Q: np.ndarray | None = None) -> None:
        if dr == 0.0 and dl == 0.0:
            return
        u = np.array([dr, dl])
        F, G = analytic_FG(self.x, u)
        if Q is None:
            Q = np.diag([DELTA * dr**2, DELTA * dl**2])
        self.x = f6(self.x, u)
        self.x[2] = wrap(self.x[2])
        self.P = F @ self.P @ F.T + G @ Q @ G.T
        ds_c, dth_c = abs(dr + dl) / 2, abs(dr - dl) / L
        self.P += np.diag([0, 0, 0, self.walk[0] * ds_c, self.walk[1] * dth_c, self.walk[2] * ds_c])

    def update(
        self, y: np.ndarray, Hp: np.ndarray, R: np.ndarray, gate2: float = math.inf
    ) -> tuple[bool, float]:
        H = np.hstack([Hp, np.zeros((Hp.shape[0], 3))])
        S = H @ self.P @ H.T + R
        Si = np.linalg.inv(S)
        nis = float(y @ Si @ y)
        if nis > gate2:
            return False, nis
        K = self.P @ H.T @ Si
        self.x = self.x + K @ y
        self.x[2] = wrap(self.x[2])
        A = np.eye(6) - K @ H
        self.P = A @ self.P @ A.T + K @ R @ K.T
        return True, nis

    def pose(self, z: np.ndarray, R: np.ndarray) -> tuple[bool, float]:
        y = np.asarray(z, float) - self.x[:3]
        y[2] = wrap(y[2])
        return self.update(y, np.eye(3), R)

    def heading(self, th: float, var: float) -> tuple[bool, float]:
        return self.update(
            np.array([wrap(th - self.x[2])]), np.array([[0, 0, 1.0]]), np.array([[var]])
        )

    def position(self, z: np.ndarray, R: np.ndarray) -> tuple[bool, float]:
        return self.update(np.asarray(z, float) - self.x[:2], np.eye(3)[:2], R)

    @staticmethod
    def h_landmark(x: np.ndarray, lm: np.ndarray) -> np.ndarray:
        dx, dy = lm[0] - x[0], lm[1] - x[1]
        return np.array([math.hypot(dx, dy), math.atan2(dy, dx) - x[2]])

    @staticmethod
    def H_landmark(x: np.ndarray, lm: np.ndarray) -> np.ndarray:
        dx, dy = lm[0] - x[0], lm[1] - x[1]
        q = dx * dx + dy * dy
        r = math.sqrt(q)
        return np.array([[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]])

    def landmark(
        self, z: np.ndarray, R: np.ndarray, lm: np.ndarray, gate2: float = math.inf
    ) -> tuple[bool, float]:
        hx = self.h_landmark(self.x, lm)
        y = np.array([z[0] - hx[0], wrap(z[1] - hx[1])])
        return self.update(y, self.H_landmark(self.x, lm), R, gate2)

    def bearing(self, b: float, var: float, lm: np.ndarray) -> tuple[bool, float]:
        hx = self.h_landmark(self.x, lm)[1]
        H = self.H_landmark(self.x, lm)[1:]
        return self.update(np.array([wrap(b - hx)]), H, np.array([[var]]))


def _assert_untouched(e: CalibratingDiffDriveEKF, x0: np.ndarray, P0: np.ndarray) -> None:
    np.testing.assert_array_equal(e.x, x0)
    np.testing.assert_array_equal(e.P, P0)


# ------------------------------------------------------------------ the model itself


def test_reference_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    for _ in range(30):
        x = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(0.8, 1.2, 2), rng.normal(0, 0.1, 1)])
        u = rng.uniform(-0.05, 0.05, 2)
        F, G = analytic_FG(x, u)
        np.testing.assert_allclose(F, numeric_jacobian(lambda v, u=u: f6(v, u), x), atol=1e-8)
        np.testing.assert_allclose(G, numeric_jacobian(lambda v, x=x: f6(x, v), u), atol=1e-8)
        lm = rng.uniform(-5, 5, 2)
        Hn = numeric_jacobian(lambda v, lm=lm: Ref6.h_landmark(v, lm), x[:3], (1,))
        np.testing.assert_allclose(Ref6.H_landmark(x, lm), Hn, atol=1e-7)


# ------------------------------------------------------------------ 1. parity


def _run_parity(seed: int, x0: np.ndarray, steps: int, turn: float) -> None:
    rng = np.random.default_rng(seed)
    P0 = random_spd(rng, 6, 0.01)
    walk = (1e-4, 2e-4, 3e-4)
    ekf = CalibratingDiffDriveEKF(
        wheelbase=L, delta=DELTA, x0=x0[:3], calibration0=x0[3:], random_walk=walk
    )
    ekf.reset(x0, P0)
    ref = Ref6(x0, P0, walk)
    landmarks = np.array([[5.0, 0.1], [-4.0, 3.0], [0.0, -6.0], [-5.0, -0.01]])
    wrapped = 0
    for k in range(steps):
        base = rng.uniform(-0.01, 0.04)
        dr, dl = base + turn * rng.uniform(-1, 1), base + turn * rng.uniform(-1, 1)
        if k % 7 == 3:
            Q = random_spd(rng, 2, 1e-5)
            ekf.predict(dr, dl, Q=Q)
            ref.predict(dr, dl, Q)
        else:
            ekf.predict(dr, dl)
            ref.predict(dr, dl)
        kind = k % 6
        truth = ref.x[:3] + rng.normal(0, 0.05, 3)
        res: UpdateResult
        if kind == 0:
            R = random_spd(rng, 3, 0.01)
            truth[2] = wrap(truth[2])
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
            R = np.array([[0.01, 0.001], [0.001, 0.002]])
            res = ekf.update_landmark(z, R, lm, gate_probability=0.999)
            acc, nis = ref.landmark(z, R, lm, chi2_quantile(0.999, 2))
        elif kind == 4:
            lm = landmarks[(k + 1) % 4]
            b = wrap(ref.h_landmark(truth, lm)[1])
            res = ekf.update_bearing(b, 0.003, lm)
            acc, nis = ref.bearing(b, 0.003, lm)
        else:
            res = None  # type: ignore[assignment]
        if res is not None:
            assert isinstance(res, UpdateResult)
            assert res.accepted is acc
            assert res.nis == pytest.approx(nis, rel=1e-9, abs=1e-12)
        if abs(ekf.x[2]) > 3.0:
            wrapped += 1
        np.testing.assert_allclose(ekf.x, ref.x, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ekf.P, ref.P, rtol=0, atol=1e-10)
        assert np.array_equal(ekf.P, ekf.P.T)
        assert -PI < ekf.x[2] <= PI
    assert wrapped > 0  # the sequence really ran near the +-pi cut


@pytest.mark.kernel
def test_parity_with_numpy_reference_all_update_kinds() -> None:
    _run_parity(42, np.array([0.5, -0.2, 3.0, 1.05, 0.95, 0.02]), 240, 0.0)


@pytest.mark.kernel
def test_parity_while_spinning_across_pi() -> None:
    # turning increments large enough that theta crosses +-pi repeatedly
    _run_parity(3, np.array([0.0, 0.0, PI - 0.01, 0.9, 1.1, -0.03]), 180, 0.05)


@pytest.mark.kernel
@pytest.mark.parametrize("kind", ["pose", "heading", "landmark", "bearing"])
def test_every_angle_update_wraps_its_innovation(kind: str) -> None:
    meas = -PI + 0.02  # 0.04 rad across the cut from PI - 0.02
    P0 = np.diag([0.01, 0.01, 0.01, 0.01, 0.01, 0.01])
    P0[2, 4] = P0[4, 2] = 0.005
    if kind in ("pose", "heading"):
        x0 = np.array([0.0, 0.0, PI - 0.02, 1.0, 1.0, 0.0])
    else:  # the landmark straight behind: predicted bearing pi - 0.02
        x0 = np.array([0.0, 0.0, 0.02, 1.0, 1.0, 0.0])
    e = CalibratingDiffDriveEKF()
    e.reset(x0, P0)
    ref = Ref6(x0, P0)
    lm = np.array([-5.0, 0.0])
    if kind == "pose":
        res = e.update_pose([0.0, 0.0, meas], np.eye(3) * 0.01)
        ref.pose(np.array([0.0, 0.0, meas]), np.eye(3) * 0.01)
    elif kind == "heading":
        res = e.update_heading(meas, 0.01)
        ref.heading(meas, 0.01)
    elif kind == "landmark":
        res = e.update_landmark([5.0, meas], np.eye(2) * 0.01, lm)
        ref.landmark(np.array([5.0, meas]), np.eye(2) * 0.01, lm)
    else:
        res = e.update_bearing(meas, 0.01, lm)
        ref.bearing(meas, 0.01, lm)
    assert res.innovation[-1] == pytest.approx(0.04, abs=1e-9)
    assert res.nis < 1.0
    np.testing.assert_allclose(e.x, ref.x, atol=1e-12)
    np.testing.assert_allclose(e.P, ref.P, atol=1e-12)
    # the cross-covariance carried the heading correction into w
    assert e.calibration[1] != 1.0


# ------------------------------------------------------------------ 2. reduction to DiffDriveEKF


@pytest.mark.kernel
def test_without_calibration_uncertainty_it_is_diffdrive_ekf() -> None:
    rng = np.random.default_rng(11)
    x0 = np.array([1.0, -2.0, 3.1])
    P0 = random_spd(rng, 3, 0.01)
    a = DiffDriveEKF(wheelbase=L, delta=DELTA, x0=x0, P0=P0)
    b = CalibratingDiffDriveEKF(
        wheelbase=L, delta=DELTA, x0=x0, P0=P0, calibration_std=(0, 0, 0), random_walk=(0, 0, 0)
    )
    lm = np.array([3.0, 4.0])
    for k in range(300):
        dr, dl = 0.02 + 0.04 * rng.uniform(-1, 1), 0.02 + 0.04 * rng.uniform(-1, 1)
        if k % 5 == 1:
            Q = random_spd(rng, 2, 1e-5)
            a.predict(dr, dl, Q=Q)
            b.predict(dr, dl, Q=Q)
        else:
            a.predict(dr, dl)
            b.predict(dr, dl)
        z = a.x + rng.normal(0, 0.05, 3)
        kind = k % 5
        if kind == 0:
            R = random_spd(rng, 3, 0.01)
            ra, rb = a.update_pose(z, R), b.update_pose(z, R)
        elif kind == 1:
            ra, rb = a.update_heading(z[2], 0.002), b.update_heading(z[2], 0.002)
        elif kind == 2:
            R = random_spd(rng, 2, 0.02)
            ra, rb = a.update_position(z[:2], R), b.update_position(z[:2], R)
        elif kind == 3:
            zr = Ref6.h_landmark(z, lm)
            R = np.diag([0.01, 0.002])
            ra = a.update_landmark(zr, R, lm, gate_distance=3.0)
            rb = b.update_landmark(zr, R, lm, gate_distance=3.0)
        else:
            bb = wrap(Ref6.h_landmark(z, lm)[1])
            ra, rb = a.update_bearing(bb, 0.003, lm), b.update_bearing(bb, 0.003, lm)
        assert ra.accepted is rb.accepted
        assert ra.nis == pytest.approx(rb.nis, rel=1e-9)
        np.testing.assert_allclose(ra.innovation, rb.innovation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.pose, a.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.pose_cov, a.P, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(b.calibration, [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(b.calibration_covariance, np.zeros((3, 3)))
    np.testing.assert_array_equal(b.P[:3, 3:], np.zeros((3, 3)))


@pytest.mark.kernel
def test_parked_robot_changes_nothing_and_motion_grows_the_walks() -> None:
    e = CalibratingDiffDriveEKF(P0=np.eye(3) * 0.01, random_walk=(1e-3, 2e-3, 3e-3))
    x0, P0 = e.x, e.P
    e.predict(0.0, 0.0)
    e.predict(-0.0, 0.0, Q=np.zeros((2, 2)))
    _assert_untouched(e, x0, P0)
    # An explicit Q still counts without motion, as in DiffDriveEKF: the pose covariance grows
    # by W Q W^T (W of the nominal robot at this heading), nothing else changes.
    plain = DiffDriveEKF(wheelbase=e.wheelbase, P0=np.eye(3) * 0.01)
    Q = np.array([[0.02, 0.005], [0.005, 0.01]])
    e.predict(0.0, -0.0, Q=Q)
    plain.predict(0.0, -0.0, Q=Q)
    np.testing.assert_array_equal(e.x, x0)
    np.testing.assert_allclose(e.pose_cov, plain.P, rtol=0, atol=1e-15)
    assert not np.allclose(e.pose_cov, P0[:3, :3])
    np.testing.assert_array_equal(e.P[3:, :], P0[3:, :])
    e.reset(x0, P0)
    # straight 0.1 m: s and k variances grow by q |ds_c|, w's by nothing (no turn)
    e.predict(0.1, 0.1, Q=np.zeros((2, 2)))
    C = e.calibration_covariance
    assert C[0, 0] == pytest.approx(0.01 + 1e-4, rel=1e-12)
    assert C[1, 1] == pytest.approx(0.01, rel=1e-12)
    assert C[2, 2] == pytest.approx(0.01 + 3e-4, rel=1e-12)
    # turn on the spot by 0.2 rad: only w's variance grows
    e.predict(0.06, -0.06, Q=np.zeros((2, 2)))
    C2 = e.calibration_covariance
    assert C2[0, 0] == C[0, 0]
    assert C2[1, 1] == pytest.approx(0.01 + 2e-3 * 0.2, rel=1e-12)
    assert C2[2, 2] == C[2, 2]


@pytest.mark.kernel
def test_predict_applies_the_calibration() -> None:
    e = CalibratingDiffDriveEKF(calibration0=(0.9, 1.2, 0.05), calibration_std=(0, 0, 0))
    e.predict(0.5, 0.5)  # straight 0.5 m measured: drift turns it by k * 0.5 = 0.025 rad
    x, y, th = e.pose
    assert th == pytest.approx(0.025, abs=1e-15)
    assert x == pytest.approx(0.45 * math.cos(0.0125), abs=1e-15)
    assert y == pytest.approx(0.45 * math.sin(0.0125), abs=1e-15)
    e.reset([0, 0, 0, 0.9, 1.2, 0.05], np.zeros((6, 6)))
    e.predict(0.06, -0.06)  # on the spot: 0.2 rad measured, 0.24 turned
    np.testing.assert_allclose(e.pose, [0.0, 0.0, 0.24], atol=1e-15)


# ------------------------------------------------------------------ 3. learning


def _truth_calibration(scale: tuple[float, float], wheelbase: float) -> np.ndarray:
    """(s, w, k) implied by the wheels' radius scales (right, left).

    True increments are r_R dR, r_L dL; with ds_c, dth_c the measured ones: true
    dth = (r_R - r_L)/L ds_c + (r_R + r_L)/2 dth_c, true ds = (r_R + r_L)/2 ds_c
    + (r_R - r_L) L/4 dth_c (the last term is not in the model: small while driving forward).
    """
    r_r, r_l = scale
    return np.array([0.5 * (r_r + r_l), 0.5 * (r_r + r_l), (r_r - r_l) / wheelbase])


class _Drive:
    """A seeded drive among landmarks: the simulator and both filters on the same data.

    The calibrating filter's delta matches the simulated slip (1 %: delta = 1e-4 would be
    exact; 4e-4 leaves a margin); the 3-state filter gets the paper's delta = 0.01 (10 %
    per-step std), the inflated input noise that lets it absorb the unmodelled 9 % scale
    error at all (with the small delta its gate rejects the landmarks and it diverges).
    """

    R = np.diag([0.05**2, 0.01**2])

    def __init__(self, seed: int, base_delta: float = 0.01) -> None:
        self.rng = np.random.default_rng(seed)
        self.lms = [(6.0, 2.0), (2.0, 8.0), (-4.0, 6.0), (-5.0, -3.0), (1.0, -6.0), (7.0, -4.0)]
        world = World.rectangle(
            24.0,
            24.0,
            origin=(-12.0, -12.0),
            landmarks=[Landmark(i, x, y, 0.1, "red") for i, (x, y) in enumerate(self.lms)],
        )
        self.robot = SimulatedRobot(
            world, pose=(0.0, 0.0, 0.0), radius_scale=(0.9, 0.92), slip_std=0.01, seed=seed
        )
        self.r = self.robot.wheel_radius
        self.phi = (0.0, 0.0)
        kw = {"wheelbase": self.robot.wheelbase, "delta": 4e-4}
        self.cal = CalibratingDiffDriveEKF(**kw, random_walk=(1e-6, 1e-6, 1e-6))  # type: ignore[arg-type]
        self.base = DiffDriveEKF(wheelbase=self.robot.wheelbase, delta=base_delta)

    def step(self, t: float, landmarks: bool) -> None:
        # a slowly weaving path around the origin: forward ~0.3 m/s, turning both ways
        v = 0.3
        om = 0.35 * math.sin(0.05 * t) + 0.1
        b = self.robot.wheelbase
        self.robot.set_wheel_rates((v + 0.5 * b * om) / self.r, (v - 0.5 * b * om) / self.r)
        st = self.robot.advance(0.1)
        dr = (st.phi_right - self.phi[0]) * self.r
        dl = (st.phi_left - self.phi[1]) * self.r
        self.phi = (st.phi_right, st.phi_left)
        self.cal.predict(dr, dl)
        self.base.predict(dr, dl)
        if not landmarks:
            return
        for lx, ly in self.lms:
            dx, dy = lx - st.x, ly - st.y
            rng = math.hypot(dx, dy)
            if not 0.5 < rng < 9.0:
                continue
            z = np.array(
                [
                    rng + self.rng.normal(0, 0.05),
                    wrap(math.atan2(dy, dx) - st.theta + self.rng.normal(0, 0.01)),
                ]
            )
            self.cal.update_landmark(z, self.R, (lx, ly), gate_probability=0.999)
            self.base.update_landmark(z, self.R, (lx, ly), gate_probability=0.999)

    def errors(self) -> tuple[float, float]:
        tx, ty, _ = self.robot.pose
        ec = math.hypot(self.cal.x[0] - tx, self.cal.x[1] - ty)
        eb = math.hypot(self.base.x[0] - tx, self.base.x[1] - ty)
        return ec, eb


def test_learns_the_wheel_radius_errors_and_then_carries_the_pose() -> None:
    d = _Drive(seed=5)
    truth = _truth_calibration((0.9, 0.92), d.robot.wheelbase)
    err_c, err_b = [], []
    t = 0.0
    for _ in range(3000):  # 300 s with landmarks
        d.step(t, landmarks=True)
        t += 0.1
        if t > 100.0:
            ec, eb = d.errors()
            err_c.append(ec)
            err_b.append(eb)
    cal = d.cal.calibration
    sd = np.sqrt(np.diag(d.cal.calibration_covariance))
    # converged towards the truth: from 0.09 / 0.09 / 0.033 prior errors to small ones
    assert abs(cal[0] - truth[0]) < 0.005
    assert abs(cal[1] - truth[1]) < 0.02
    assert abs(cal[2] - truth[2]) < 0.005
    assert np.all(sd < [0.005, 0.02, 0.005])
    rms_c = math.sqrt(np.mean(np.square(err_c)))
    rms_b = math.sqrt(np.mean(np.square(err_b)))
    assert rms_c < 0.3 * rms_b
    # 30 s without landmarks: the calibrated filter carries the pose, the 3-state one drifts
    ec0, _ = d.errors()
    for _ in range(300):
        d.step(t, landmarks=False)
        t += 0.1
    ec, eb = d.errors()
    assert ec < 0.2 * eb
    assert eb > 0.5  # the uncalibrated odometry really drifted (9 % scale error over 9 m)
    assert ec - ec0 < 0.2


def test_without_absolute_measurements_the_calibration_stays_at_its_prior() -> None:
    d = _Drive(seed=1)
    P_cal0 = d.cal.calibration_covariance
    t = 0.0
    for _ in range(200):
        d.step(t, landmarks=False)
        t += 0.1
    np.testing.assert_array_equal(d.cal.calibration, [1.0, 1.0, 0.0])
    # only the random walks grew its variance
    assert np.all(np.diag(d.cal.calibration_covariance) >= np.diag(P_cal0))
    assert np.all(np.diag(d.cal.calibration_covariance) - np.diag(P_cal0) < 1e-4)


# ------------------------------------------------------------------ 4. P and consistency


def _is_psd(P: np.ndarray) -> bool:
    return bool(np.linalg.eigvalsh(P).min() >= -1e-12 * max(1.0, np.abs(P).max()))


def test_covariance_stays_symmetric_psd_over_a_long_run() -> None:
    rng = np.random.default_rng(9)
    e = CalibratingDiffDriveEKF(P0=np.eye(3) * 0.01, random_walk=(1e-4, 1e-4, 1e-4))
    lms = rng.uniform(-10, 10, (8, 2))
    for k in range(5000):
        dr, dl = rng.uniform(-0.02, 0.05, 2)
        e.predict(dr, dl)
        if k % 3 == 0:
            lm = lms[k % 8]
            z = Ref6.h_landmark(e.pose + rng.normal(0, 0.05, 3), lm)
            e.update_landmark([max(z[0], 0.0), wrap(z[1])], np.diag([0.0025, 1e-4]), lm)
        elif k % 11 == 0:
            e.update_heading(wrap(e.x[2] + rng.normal(0, 0.01)), 1e-6)  # very sharp
        elif k % 13 == 0:
            e.update_pose(e.pose + rng.normal(0, 1e-4, 3), np.eye(3) * 1e-8)  # sharper still
        if k % 50 == 0:
            P = e.P
            assert np.array_equal(P, P.T)
            assert _is_psd(P), (k, np.linalg.eigvalsh(P))
    assert _is_psd(e.P)


def _chi2_bounds(dof: int, p: float) -> tuple[float, float]:
    return chi2_quantile((1 - p) / 2, dof), chi2_quantile((1 + p) / 2, dof)


def test_nees_is_consistent_over_monte_carlo_runs() -> None:
    """Truth drawn from the filter's own model: calibration from its prior, input noise from
    Q; the average NEES over the runs must stay within the chi-square bounds."""
    runs, steps = 12, 400
    std = np.array([0.05, 0.05, 0.05])
    walk = (1e-6, 1e-6, 1e-6)
    R = np.diag([0.05**2, 0.02**2])
    lms = np.array([[5.0, 5.0], [-5.0, 5.0], [-5.0, -5.0], [5.0, -5.0]])
    checkpoints = (50, 100, 200, 399)
    nees = np.zeros((len(checkpoints), runs))
    for run in range(runs):
        rng = np.random.default_rng(1000 + run)
        e = CalibratingDiffDriveEKF(
            delta=DELTA, P0=np.eye(3) * 1e-4, calibration_std=std, random_walk=walk
        )
        truth = np.concatenate([rng.normal(0, 1e-2, 3), 1.0 + rng.normal(0, std)])
        truth[5] = rng.normal(0, std[2])
        for k in range(steps):
            dr = 0.03 + 0.01 * math.sin(0.02 * k + run)
            dl = 0.03 - 0.01 * math.sin(0.02 * k + run)
            u_true = np.array([dr, dl]) + rng.normal(0, math.sqrt(DELTA) * np.abs([dr, dl]))
            truth = f6(truth, u_true)
            truth[2] = wrap(truth[2])
            truth[3] += rng.normal(0, math.sqrt(walk[0] * abs(dr + dl) / 2))
            truth[4] += rng.normal(0, math.sqrt(walk[1] * abs(dr - dl) / L))
            truth[5] += rng.normal(0, math.sqrt(walk[2] * abs(dr + dl) / 2))
            e.predict(dr, dl)
            if k % 5 == 0:
                lm = lms[(k // 5) % 4]
                h = Ref6.h_landmark(truth, lm)
                z = h + rng.multivariate_normal([0, 0], R)
                e.update_landmark([z[0], wrap(z[1])], R, lm)
            if k in checkpoints:
                err = e.x - truth
                err[2] = wrap(err[2])
                nees[checkpoints.index(k), run] = err @ np.linalg.solve(e.P, err)
    lo, hi = _chi2_bounds(6 * runs, 0.99)
    sums = nees.sum(axis=1)
    assert np.all(sums > lo), (sums / runs, lo / runs)
    assert np.all(sums < hi), (sums / runs, hi / runs)


# ------------------------------------------------------------------ 5. invalid input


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


def _filter() -> CalibratingDiffDriveEKF:
    e = CalibratingDiffDriveEKF(x0=[1, 2, 3], P0=np.eye(3) * 0.1)
    P = np.eye(6) * 0.05
    P[0, 3] = P[3, 0] = 0.01
    e.reset([1, 2, 3, 1.01, 0.99, 0.01], P)
    return e


@pytest.mark.kernel
@pytest.mark.parametrize("R", BAD_R3, ids=range(len(BAD_R3)))
def test_bad_R_raises_and_leaves_state(R: object) -> None:
    e = _filter()
    x0, P0 = e.x, e.P
    with pytest.raises(ConfigurationError, match="R"):
        e.update_pose([1, 2, 3], R)  # type: ignore[arg-type]
    if not isinstance(R, str) and np.shape(R) == (3, 3):  # its 2x2 block: the same fault
        with pytest.raises(ConfigurationError, match="R"):
            e.update_landmark([1.0, 0.1], np.asarray(R)[:2, :2], [5, 5])
    _assert_untouched(e, x0, P0)


@pytest.mark.kernel
def test_bad_inputs_raise_and_leave_state() -> None:
    e = _filter()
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
        lambda: e.update_position([0, 0], np.array([[0.01, 0.0], [0.005, 0.01]])),
        lambda: e.update_position([0, 0, 0], R2),
        lambda: e.update_landmark([-1.0, 0.1], R2, [5, 5]),  # negative range
        lambda: e.update_landmark([1.0, math.nan], R2, [5, 5]),
        lambda: e.update_landmark([1.0, 0.1], R2, [1.0, 2.0]),  # robot on the landmark
        lambda: e.update_landmark([1.0, 0.1], R2, [math.nan, 2.0]),
        lambda: e.update_landmark([1.0, 0.1], np.eye(3), [5, 5]),
        lambda: e.update_landmark([1.0, 0.1], np.diag([0.01, math.nan]), [5, 5]),
        lambda: e.update_landmark([1.0, 0.1], np.diag([0.01, -1.0]), [5, 5]),
        lambda: e.update_landmark([1.0, 0.1, 0.0], R2, [5, 5]),
        lambda: e.update_bearing(0.1, 0.01, [1.0, 2.0]),  # robot on the landmark
        lambda: e.update_bearing(math.inf, 0.01, [5.0, 2.0]),
        lambda: e.update_bearing(0.1, 0.0, [5.0, 2.0]),
        lambda: e.update_bearing(0.1, 0.01, [5.0]),
        lambda: e.predict(math.nan, 0.1),
        lambda: e.predict(0.1, math.inf),
        lambda: e.predict(0.1, -math.inf, Q=np.eye(2)),
        lambda: e.predict("x", 0.1),  # type: ignore[arg-type]
        lambda: e.predict(0.1, 0.1, Q=np.diag([1.0, -1.0])),
        lambda: e.predict(0.1, 0.1, Q=np.array([[1.0, 0.5], [0.0, 1.0]])),
        lambda: e.predict(0.1, 0.1, Q=np.diag([1.0, math.nan])),
        lambda: e.predict(0.1, 0.1, Q=np.eye(3)),
        lambda: e.update_pose([0, 0, 0], R3, gate_probability=1.0),
        lambda: e.update_pose([0, 0, 0], R3, gate_probability=0.0),
        lambda: e.update_pose([0, 0, 0], R3, gate_probability=0.9, gate_distance=3.0),
        lambda: e.update_heading(0.0, 0.1, gate_distance=-1.0),
        lambda: e.update_landmark([1.0, 0.1], R2, [5, 5], gate_distance=math.nan),
        lambda: e.update_bearing(0.1, 0.01, [5, 5], gate_probability=1.5),
        lambda: e.update_position([0, 0], R2, gate_probability=-0.1),
        lambda: e.reset([0, 0, 0, 1, 1, math.nan], np.eye(6)),
        lambda: e.reset([0, 0, 0], np.eye(6)),
        lambda: e.reset([0, 0, 0, 1, 1, 0], np.diag([1.0, 1, 1, 1, -1.0, 1])),
        lambda: e.reset([0, 0, 0, 1, 1, 0], np.eye(3)),
        lambda: e.reset([0, 0, 0, 1, 1, 0], np.triu(np.ones((6, 6)))),
    ]
    for i, call in enumerate(bad_calls):
        with pytest.raises(ConfigurationError):
            call()
        try:
            _assert_untouched(e, x0, P0)
        except AssertionError as exc:  # pragma: no cover - diagnostic
            raise AssertionError(f"bad call #{i} changed the state") from exc


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"wheelbase": 0.0}, "wheelbase"),
        ({"wheelbase": math.nan}, "wheelbase"),
        ({"delta": -0.1}, "delta"),
        ({"x0": [0, 0]}, "x0"),
        ({"x0": [0, 0, math.inf]}, "x0"),
        ({"P0": [[1, 2], [3, 4]]}, "P0"),
        ({"P0": -np.eye(3)}, "P0"),
        ({"calibration0": (0.0, 1.0, 0.0)}, "calibration0"),
        ({"calibration0": (1.0, -1.0, 0.0)}, "calibration0"),
        ({"calibration0": (1.0, 1.0, math.nan)}, "calibration0"),
        ({"calibration0": (1.0, 1.0)}, "calibration0"),
        ({"calibration_std": (0.1, -0.1, 0.1)}, r"calibration_std.*-0\.1"),
        ({"calibration_std": (0.1, 0.1, math.inf)}, "calibration_std"),
        ({"random_walk": (1e-4, 1e-4, -1e-4)}, "random_walk"),
        ({"random_walk": "abc"}, "random_walk"),
    ],
)
def test_bad_constructor_arguments_are_named(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        CalibratingDiffDriveEKF(**kwargs)  # type: ignore[arg-type]


def test_error_messages_name_the_bad_value() -> None:
    e = CalibratingDiffDriveEKF()
    with pytest.raises(ConfigurationError, match="nan"):
        e.update_pose([math.nan, 0.0, 0.0], np.eye(3))
    with pytest.raises(ConfigurationError, match=r"-1\.0"):
        e.update_heading(0.0, -1.0)
    with pytest.raises(ConfigurationError, match=r"landmark \[0\.0, 0\.0\]"):
        e.update_landmark([1.0, 0.0], np.eye(2), [0.0, 0.0])
    with pytest.raises(ConfigurationError, match="inf"):
        e.predict(math.inf, 0.0)


# ------------------------------------------------------------------ API


def test_properties_are_copies_and_consistent() -> None:
    e = CalibratingDiffDriveEKF(
        wheelbase=0.5, delta=0.02, x0=[1, 2, 4.0], P0=np.eye(3) * 0.01,
        calibration0=(1.1, 0.9, 0.01), calibration_std=(0.1, 0.2, 0.3),
    )  # fmt: skip
    assert e.wheelbase == 0.5
    assert e.delta == 0.02
    np.testing.assert_allclose(e.pose, [1, 2, wrap(4.0)])
    np.testing.assert_array_equal(e.calibration, [1.1, 0.9, 0.01])
    np.testing.assert_allclose(e.calibration_covariance, np.diag([0.01, 0.04, 0.09]))
    np.testing.assert_array_equal(e.x, np.concatenate([e.pose, e.calibration]))
    C = e.P
    np.testing.assert_array_equal(C[:3, :3], e.pose_cov)
    np.testing.assert_array_equal(C[3:, 3:], e.calibration_covariance)
    for arr in (e.pose, e.pose_cov, e.calibration, e.calibration_covariance, e.x, e.P):
        arr[...] = 123.0
    np.testing.assert_array_equal(e.P, C)
    assert "CalibratingDiffDriveEKF(wheelbase=0.5" in repr(e)
    assert "calibration=[1.1, 0.9, 0.01]" in repr(e)


def test_accepts_lists_and_non_contiguous_arrays() -> None:
    a = CalibratingDiffDriveEKF(P0=np.eye(3) * 0.01)
    b = CalibratingDiffDriveEKF(P0=np.eye(3) * 0.01)
    big = np.zeros((2, 4))
    big[:, ::2] = np.eye(2) * 0.01
    a.predict(np.float32(0.03), 0.02)
    b.predict(0.029999999329447746, 0.02)
    a.update_landmark([5.0, 0.1], big[:, ::2], (5, 1))
    b.update_landmark(np.array([5.0, 0.1]), np.eye(2) * 0.01, np.array([5.0, 1.0]))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.P, b.P)
