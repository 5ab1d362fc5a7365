"""Kinematics: angle wrapping, wheel geometry (eq 2 corrected, tick wrap), odometry (eqs 3-5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr.errors import ConfigurationError
from mssr.kinematics import (
    DiffDriveGeometry,
    integrate_odometry,
    integrate_velocity,
    wrap_angle,
    wrap_angle_nb,
    wrap_angles,
)

PI = math.pi

# ------------------------------------------------------------------------------ wrap_angle


@pytest.mark.kernel
@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (PI, PI),
        (-PI, PI),  # half-open interval: -pi maps to +pi
        (3 * PI, PI),
        (-3 * PI, PI),
        (2 * PI, 0.0),
        (-2 * PI, 0.0),
        (PI + 0.5, -PI + 0.5),
        (-PI - 0.5, PI - 0.5),
        (7.0, 7.0 - 2 * PI),
        (1e6, math.remainder(1e6, 2 * PI)),
    ],
)
def test_wrap_angle_values(a: float, expected: float) -> None:
    for f in (wrap_angle, wrap_angle_nb):
        assert f(a) == pytest.approx(expected, abs=1e-9)
        assert -PI < f(a) <= PI
    assert wrap_angles(np.array([a]))[0] == pytest.approx(expected, abs=1e-9)


@pytest.mark.kernel
def test_wrap_angle_non_finite_is_nan() -> None:
    for v in (math.nan, math.inf, -math.inf):
        assert math.isnan(wrap_angle(v))
        assert math.isnan(wrap_angle_nb(v))
    assert np.isnan(wrap_angles([math.inf, math.nan])).all()


def test_wrap_angle_keeps_in_range_values_identical() -> None:
    a = np.linspace(-PI + 1e-12, PI, 1001)
    assert np.array_equal(wrap_angles(a), a)
    assert all(wrap_angle(float(v)) == v for v in a)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_wrap_angle_property(a: float) -> None:
    w = wrap_angle(a)
    assert -PI < w <= PI
    # same direction: the difference is a whole number of turns
    turns = (a - w) / (2 * PI)
    assert abs(turns - round(turns)) < 1e-9
    assert wrap_angle_nb(a) == pytest.approx(w, abs=1e-12)
    assert float(wrap_angles([a])[0]) == pytest.approx(w, abs=1e-12)


# ------------------------------------------------------------------------------ geometry


def test_geometry_defaults_are_the_papers_robot() -> None:
    g = DiffDriveGeometry()
    assert (g.wheel_radius, g.wheelbase, g.ticks_per_rev, g.gear_ratio) == (0.05, 0.6, 500, 1.0)
    assert g.metres_per_tick == pytest.approx(2 * PI * 0.05 / 500)
    assert g.ticks_per_metre * g.metres_per_tick == pytest.approx(1.0)
    assert DiffDriveGeometry(gear_ratio=10.0).metres_per_tick == pytest.approx(
        g.metres_per_tick / 10
    )


@pytest.mark.parametrize(
    "kwargs",
    [
        {"wheel_radius": 0.0},
        {"wheel_radius": -0.05},
        {"wheelbase": math.nan},
        {"wheelbase": math.inf},
        {"ticks_per_rev": 0},
        {"ticks_per_rev": 500.5},
        {"ticks_per_rev": True},
        {"gear_ratio": 0.0},
        {"wheel_radius": "big"},
    ],
)
def test_geometry_rejects_bad_values(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigurationError, match=next(iter(kwargs))):
        DiffDriveGeometry(**kwargs)  # type: ignore[arg-type]


def test_geometry_is_frozen() -> None:
    g = DiffDriveGeometry()
    with pytest.raises(AttributeError):
        g.wheelbase = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("prev", "curr", "bits", "expected"),
    [
        (0, 10, 16, 10),
        (10, 0, 16, -10),
        (65535, 0, 16, 1),  # forward through the wrap: +1, not -65535
        (0, 65535, 16, -1),
        (65530, 5, 16, 11),
        (5, 65530, 16, -11),
        (32767, -32768, 16, 1),  # signed 16-bit readings
        (-32768, 32767, 16, -1),
        (0, 32767, 16, 32767),
        (0, 32768, 16, -32768),  # half a turn of the counter is ambiguous: read as negative
        (2**32 - 1, 0, 32, 1),
        (0, 2**32 - 1, 32, -1),
        (2**31 - 1, -(2**31), 32, 1),
        (123456789, 123456789 + 1000, 32, 1000),
    ],
)
def test_tick_delta_wraps(prev: int, curr: int, bits: int, expected: int) -> None:
    assert DiffDriveGeometry.tick_delta(prev, curr, bits) == expected


@pytest.mark.parametrize(
    ("prev", "curr", "bits"),
    [(0, 65536, 16), (-32769, 0, 16), (0, 2**32, 32), (0.5, 1, 16), (0, 1, 7.5), (0, 1, 65)],
)
def test_tick_delta_rejects_out_of_range(prev: object, curr: object, bits: object) -> None:
    with pytest.raises(ConfigurationError):
        DiffDriveGeometry.tick_delta(prev, curr, bits)  # type: ignore[arg-type]


def test_increments_order_and_units() -> None:
    g = DiffDriveGeometry()
    d_right, d_left = g.increments(
        prev_left=65530, prev_right=0, curr_left=4, curr_right=100, bits=16
    )
    assert d_right == pytest.approx(100 * g.metres_per_tick)
    assert d_left == pytest.approx(10 * g.metres_per_tick)


def test_increments_from_counts_matches_scalar_form() -> None:
    g = DiffDriveGeometry()
    rng = np.random.default_rng(1)
    for bits in (16, 32):
        steps_l = rng.integers(-300, 300, 200)
        steps_r = rng.integers(-300, 300, 200)
        start = (1 << bits) - 1000
        left = (start + np.cumsum(steps_l)) % (1 << bits)
        right = (start + np.cumsum(steps_r)) % (1 << bits)
        d_right, d_left = g.increments_from_counts(left, right, bits=bits)
        assert d_right.shape == (199,)
        np.testing.assert_allclose(d_right, steps_r[1:] * g.metres_per_tick, rtol=0, atol=1e-15)
        np.testing.assert_allclose(d_left, steps_l[1:] * g.metres_per_tick, rtol=0, atol=1e-15)
        scalar = [
            g.increments(int(a), int(b), int(c), int(d), bits)
            for a, b, c, d in zip(left[:-1], right[:-1], left[1:], right[1:], strict=True)
        ]
        np.testing.assert_allclose(np.array(scalar)[:, 0], d_right)


def test_increments_from_counts_wide_and_bad_input() -> None:
    g = DiffDriveGeometry()
    d_right, d_left = g.increments_from_counts(
        np.array([2**64 - 1, 0], dtype=np.uint64), np.array([0, 2**64 - 1], dtype=np.uint64), 64
    )
    assert d_left[0] == pytest.approx(g.metres_per_tick)
    assert d_right[0] == pytest.approx(-g.metres_per_tick)
    with pytest.raises(ConfigurationError, match="shapes"):
        g.increments_from_counts([1, 2], [1, 2, 3])
    with pytest.raises(ConfigurationError, match="integers"):
        g.increments_from_counts([1.0, 2.0], [1.0, 2.0])
    with pytest.raises(ConfigurationError, match="16-bit"):
        g.increments_from_counts([0, 70000], [0, 1], bits=16)


def test_twist_and_wheel_speeds_are_inverse_eq2_corrected() -> None:
    g = DiffDriveGeometry()
    # eq (2) corrected: omega = (v_R - v_L) / L
    v, omega = g.twist(0.3, 0.05)
    assert v == pytest.approx(0.175)
    assert omega == pytest.approx(0.25 / 0.6)
    assert g.wheel_speeds(v, omega) == pytest.approx((0.3, 0.05))
    vr = np.array([0.3, -0.1, 0.0])
    vl = np.array([0.05, 0.1, 0.2])
    v_a, w_a = g.twist(vr, vl)
    back_r, back_l = g.wheel_speeds(v_a, w_a)
    np.testing.assert_allclose(back_r, vr)
    np.testing.assert_allclose(back_l, vl)
    assert g.wheel_angular_speeds(0.3, 0.0) == pytest.approx((6.0, 6.0))


def test_counts_from_wheel_angle_quantises_and_wraps() -> None:
    g = DiffDriveGeometry()
    assert g.counts_from_wheel_angle(2 * PI) == 500
    assert g.counts_from_wheel_angle(2 * PI * 0.999) == 499
    assert g.counts_from_wheel_angle(-1e-9, bits=16) == 65535
    assert g.counts_from_wheel_angle(2 * PI * 200, bits=16) == 100000 % 65536
    with pytest.raises(ConfigurationError):
        g.counts_from_wheel_angle(math.nan)


# ------------------------------------------------------------------------------ odometry


@pytest.mark.kernel
def test_straight_line_closed_form() -> None:
    theta0 = 0.7
    poses = integrate_odometry([1.0, 2.0, theta0], np.full(50, 0.03), np.full(50, 0.03))
    k = np.arange(1, 51)
    np.testing.assert_allclose(poses[:, 0], 1.0 + 0.03 * k * math.cos(theta0), atol=1e-12)
    np.testing.assert_allclose(poses[:, 1], 2.0 + 0.03 * k * math.sin(theta0), atol=1e-12)
    np.testing.assert_allclose(poses[:, 2], theta0, atol=0)


@pytest.mark.kernel
def test_midpoint_rule_on_a_circular_arc() -> None:
    """Derivation: a constant-curvature step turns by dth and covers arc length ds. The exact
    chord from the start has direction theta + dth/2 (the tangent-chord angle is half the arc)
    and length 2 (ds/dth) sin(dth/2). Eq (5) moves ds along theta + dth/2: the direction is
    exact, the length is ds. So the midpoint poses are the vertices of a regular polygon with
    side ds and exterior angle dth: a circle of radius rho' = ds / (2 sin(dth/2)) centred
    (rho' from the start) to the left of the initial heading, i.e. for pose0 = 0:
    p_k = (rho' sin(k dth), rho' (1 - cos(k dth)), k dth)."""
    L = 0.6
    dr, dl = 0.03, 0.005  # the paper's turn: 0.3 and 0.05 m/s for 100 ms
    ds = 0.5 * (dr + dl)
    dth = (dr - dl) / L
    n = 200
    poses = integrate_odometry([0.0, 0.0, 0.0], np.full(n, dr), np.full(n, dl), wheelbase=L)
    k = np.arange(1, n + 1)
    rho_mid = ds / (2 * math.sin(dth / 2))
    np.testing.assert_allclose(poses[:, 0], rho_mid * np.sin(k * dth), atol=1e-12)
    np.testing.assert_allclose(poses[:, 1], rho_mid * (1 - np.cos(k * dth)), atol=1e-12)
    np.testing.assert_allclose(poses[:, 2], wrap_angles(k * dth), atol=1e-12)
    # Against the true arc (radius rho = ds / dth): every pose lies in the exact direction,
    # and its distance from the arc's centre exceeds rho by the factor (dth/2) / sin(dth/2).
    rho = ds / dth
    true_x = rho * np.sin(k * dth)
    true_y = rho * (1 - np.cos(k * dth))
    np.testing.assert_allclose(
        np.arctan2(poses[:, 1], poses[:, 0]), np.arctan2(true_y, true_x), atol=1e-12
    )
    np.testing.assert_allclose(
        np.hypot(poses[:, 0], poses[:, 1]) / np.hypot(true_x, true_y),
        (dth / 2) / math.sin(dth / 2),
        rtol=1e-12,
    )
    # and one step from a rotated pose: the chord direction is theta0 + dth/2 exactly
    one = integrate_odometry([0.5, -0.5, 3.0], [dr], [dl], wheelbase=L)[0]
    assert math.atan2(one[1] + 0.5, one[0] - 0.5) == pytest.approx(3.0 + dth / 2, abs=1e-12)


@pytest.mark.kernel
def test_heading_wraps_across_pi() -> None:
    poses = integrate_odometry([0.0, 0.0, PI - 0.01], [0.01] * 4, [-0.01] * 4, wheelbase=0.6)
    assert np.all(poses[:, 2] <= PI)
    assert np.all(poses[:, 2] > -PI)
    assert poses[-1, 2] == pytest.approx(wrap_angle(PI - 0.01 + 4 * 0.02 / 0.6))
    assert poses[-1, 2] < 0


@pytest.mark.kernel
def test_integrate_velocity_matches_increment_form() -> None:
    rng = np.random.default_rng(3)
    n = 300
    dr = rng.uniform(-0.01, 0.04, n)
    dl = rng.uniform(-0.01, 0.04, n)
    dt = 0.1
    g = DiffDriveGeometry()
    v, omega = g.twist(dr / dt, dl / dt)
    a = integrate_odometry([0.1, 0.2, -3.0], dr, dl)
    b = integrate_velocity([0.1, 0.2, -3.0], v, omega, dt)
    c = integrate_velocity([0.1, 0.2, -3.0], v, omega, np.full(n, dt))
    np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(a, c, atol=1e-12)
    # per-step dt: a zero step changes nothing
    d = integrate_velocity([0, 0, 0], [1.0, 5.0, 1.0], [0.0, 3.0, 0.0], [0.1, 0.0, 0.1])
    np.testing.assert_allclose(d[1], d[0])


def test_integrate_rejects_bad_input() -> None:
    with pytest.raises(ConfigurationError, match="pose0"):
        integrate_odometry([0, 0], [0.1], [0.1])
    with pytest.raises(ConfigurationError, match="same length"):
        integrate_odometry([0, 0, 0], [0.1, 0.1], [0.1])
    with pytest.raises(ConfigurationError, match=r"d_left\[1\]"):
        integrate_odometry([0, 0, 0], [0.1, 0.1], [0.1, math.nan])
    with pytest.raises(ConfigurationError, match="wheelbase"):
        integrate_odometry([0, 0, 0], [0.1], [0.1], wheelbase=0.0)
    with pytest.raises(ConfigurationError, match="1-D"):
        integrate_odometry([0, 0, 0], [[0.1]], [[0.1]])
    with pytest.raises(ConfigurationError, match="dt"):
        integrate_velocity([0, 0, 0], [1.0, 1.0], [0.0, 0.0], [0.1, 0.1, 0.1])
    with pytest.raises(ConfigurationError, match="dt"):
        integrate_velocity([0, 0, 0], [1.0], [0.0], -0.1)
    assert integrate_odometry([0, 0, 0], [], []).shape == (0, 3)
