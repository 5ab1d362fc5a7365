"""Unwarper geometry: asymmetric synthetic patterns, bearings, the real image, calibration."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from mssr.data import data_path
from mssr.drivers.omnicam import (
    CalibrationError,
    OmniGeometry,
    Unwarper,
    find_mirror,
)
from mssr.errors import ConfigurationError
from mssr.messages import Header, Image

FIXTURE = data_path("omni/example_960x540.jpg")
FULL = Path("/work/shared/data/omni/example.jpg")

CX, CY = 200.0, 150.0
R_IN, R_OUT = 40.0, 140.0
RING_R = 100.0
# Spokes at image angles (clockwise on screen), each with its own colour: an asymmetric set.
SPOKES = {20.0: (0, 0, 255), 110.0: (0, 255, 0), 250.0: (255, 0, 0)}


def _pattern(shape: tuple[int, int] = (300, 400)) -> np.ndarray:
    img = np.zeros((*shape, 3), dtype=np.uint8)
    for deg, colour in SPOKES.items():
        a = math.radians(deg)
        p0 = (round(CX + 20 * math.cos(a)), round(CY + 20 * math.sin(a)))
        p1 = (round(CX + 160 * math.cos(a)), round(CY + 160 * math.sin(a)))
        cv2.line(img, p0, p1, colour, 3)
    cv2.circle(img, (round(CX), round(CY)), round(RING_R), (255, 255, 255), 2)
    return img


def _colour_columns(pano: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    hit = np.all(np.abs(pano.astype(int) - np.array(colour)) < 60, axis=2)
    return np.flatnonzero(hit.sum(axis=0) > pano.shape[0] // 2)


def _circ_mean_col(cols: np.ndarray, width: int) -> float:
    a = cols * 2 * math.pi / width
    return (math.atan2(np.sin(a).mean(), np.cos(a).mean()) % (2 * math.pi)) * width / (2 * math.pi)


def _col_dist(a: float, b: float, width: int) -> float:
    d = abs(a - b) % width
    return min(d, width - d)


@pytest.mark.parametrize("theta0", [0.0, 0.7, -2.0])
@pytest.mark.parametrize("handedness", [1, -1])
def test_spokes_land_in_predicted_columns_and_ring_in_predicted_row(
    theta0: float, handedness: int
) -> None:
    W = 720
    uw = Unwarper((CX, CY), R_IN, R_OUT, W, theta0, handedness=handedness)
    pano = uw.unwarp(_pattern())
    assert pano.shape == (100, W, 3)
    for deg, colour in SPOKES.items():
        expected = (handedness * (math.radians(deg) - theta0) / (2 * math.pi) * W) % W
        cols = _colour_columns(pano, colour)
        assert cols.size > 0, f"spoke at {deg} deg not found"
        assert _col_dist(_circ_mean_col(cols, W), expected, W) <= 1.0
    white = np.all(pano > 200, axis=2).sum(axis=1)
    expected_row = (R_OUT - RING_R) / (R_OUT - R_IN) * (uw.height - 1)
    rows = np.flatnonzero(white > W // 2)
    assert rows.size > 0
    assert abs(rows.mean() - expected_row) <= 1.0


def test_handedness_plus_one_is_warp_polar_rotated_not_flipped() -> None:
    img = _pattern()
    W, H = 720, 200
    uw = Unwarper((CX, CY), 1e-3, R_OUT, W, 0.0, height=H, fixed_point=False)
    ours = uw.unwarp(img).astype(int)
    # warpPolar: rows = angle (0..2pi, clockwise on screen), columns = radius 0..maxRadius.
    polar = cv2.warpPolar(img, (H, W), (CX, CY), R_OUT * H / (H - 1), cv2.WARP_POLAR_LINEAR)
    rotated = cv2.rotate(polar, cv2.ROTATE_90_COUNTERCLOCKWISE).astype(int)
    diff = np.abs(ours[5:-5] - rotated[5:-5])
    assert np.median(diff) == 0
    assert diff.mean() < 8.0
    flipped = cv2.flip(rotated, 1)
    assert np.abs(ours[5:-5] - flipped[5:-5]).mean() > 4 * diff.mean()


def test_bearing_of_column_is_rep103_and_inverse() -> None:
    # Image seen from above, +x axis of the image = robot forward.
    uw = Unwarper((CX, CY), R_IN, R_OUT, 360, 0.0, mounting_yaw=0.0, handedness=1)
    assert uw.bearing_of_column(0) == pytest.approx(0.0)
    # Column 90 is image angle +90 deg (clockwise on screen, i.e. downwards): seen from above
    # that is the robot's right, bearing -90 deg.
    assert uw.bearing_of_column(90) == pytest.approx(-math.pi / 2)
    assert uw.bearing_of_column(270) == pytest.approx(math.pi / 2)
    assert uw.bearing_of_column(180) == pytest.approx(math.pi)
    for yaw, hand, theta0 in [(0.3, 1, 0.0), (-2.0, -1, 1.0), (math.pi, 1, -0.5)]:
        uw = Unwarper((CX, CY), R_IN, R_OUT, 1000, theta0, mounting_yaw=yaw, handedness=hand)
        for u in np.linspace(0, 999.5, 37):
            b = uw.bearing_of_column(float(u))
            assert -math.pi < b <= math.pi
            assert _col_dist(uw.column_of_bearing(b), float(u), 1000) < 1e-6
            # The column's image angle maps to the same bearing through the geometry.
            alpha = theta0 + hand * 2 * math.pi * u / 1000
            assert math.isclose(
                math.cos(uw.geometry.bearing_of_angle(alpha) - b), 1.0, abs_tol=1e-12
            )
        np.testing.assert_allclose(
            uw.bearings_of_columns([0.0, 250.0]),
            [uw.bearing_of_column(0.0), uw.bearing_of_column(250.0)],
        )


def test_bearing_decreases_left_to_right_for_both_handednesses() -> None:
    for hand in (1, -1):
        uw = Unwarper((CX, CY), R_IN, R_OUT, 360, 0.4, mounting_yaw=1.0, handedness=hand)
        d = math.remainder(uw.bearing_of_column(11) - uw.bearing_of_column(10), 2 * math.pi)
        assert d == pytest.approx(-math.radians(1.0))


def test_rows_radii_and_elevations() -> None:
    uw = Unwarper((CX, CY), R_IN, R_OUT, 64, height=11, elevation_inner=-0.5,
                  elevation_outer=0.3)
    assert uw.radius_of_row(0) == R_OUT
    assert uw.radius_of_row(10) == R_IN
    assert uw.row_of_radius(90.0) == pytest.approx(5.0)
    assert uw.elevation_of_row(0) == pytest.approx(0.3)
    assert uw.elevation_of_row(10) == pytest.approx(-0.5)


def test_unwarp_accepts_image_messages_and_grey() -> None:
    img = _pattern()
    uw = Unwarper((CX, CY), R_IN, R_OUT, 128)
    msg = Image(Header(1, "omnicam"), img, "bgr8")
    np.testing.assert_array_equal(uw.unwarp(msg), uw.unwarp(img))
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    assert uw(grey).shape == (uw.height, 128)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"r_inner": 0.0}, "r_inner"),
        ({"r_inner": 50.0, "r_outer": 40.0}, "r_outer"),
        ({"width": 4}, "width"),
        ({"width": 10.5}, "width"),
        ({"height": 1}, "height"),
        ({"handedness": 2}, "handedness"),
        ({"theta0": math.nan}, "theta0"),
        ({"center": (1.0,)}, "center"),
        ({"center": (math.inf, 0.0)}, "cx"),
        ({"interpolation": 99}, "interpolation"),
    ],
)
def test_bad_settings_name_the_value(kwargs: dict[str, object], word: str) -> None:
    args: dict[str, object] = {"center": (CX, CY), "r_inner": R_IN, "r_outer": R_OUT,
                               "width": 64}
    args.update(kwargs)
    with pytest.raises(ConfigurationError, match=word):
        Unwarper(**args)  # type: ignore[arg-type]


def test_bad_images_are_refused() -> None:
    uw = Unwarper((CX, CY), R_IN, R_OUT, 64)
    for bad in (np.zeros((0, 0), np.uint8), np.zeros(5, np.uint8), [[1, 2]]):
        with pytest.raises(ConfigurationError, match="image"):
            uw.unwarp(bad)  # type: ignore[arg-type]


def test_geometry_project_and_rays_round_trip() -> None:
    g = OmniGeometry(CX, CY, R_IN, R_OUT, mounting_yaw=0.4, handedness=-1)
    b = np.linspace(-3.0, 3.0, 13)
    e = np.linspace(-0.4, 0.2, 13)
    x, y = g.project(b, e)
    b2, e2 = g.rays(x, y)
    np.testing.assert_allclose(np.cos(b2 - b), 1.0, atol=1e-12)
    np.testing.assert_allclose(e2, e, atol=1e-12)


# -- the real image ------------------------------------------------------------------------
def _real_panorama(path: Path, scale: float, width: int = 1024) -> tuple[Unwarper, np.ndarray]:
    img = cv2.imread(str(path))
    assert img is not None, f"cannot read {path}"
    uw = Unwarper((974.0 * scale, 546.0 * scale), 235.0 * scale, 540.0 * scale, width)
    return uw, uw.unwarp(img)


def _assert_upright(pano: np.ndarray) -> None:
    # The camera's tan mounting plate surrounds its reflection: just outside r_inner. In an
    # upright panorama it is at the bottom (floor side), never at the top.
    hsv = cv2.cvtColor(pano, cv2.COLOR_BGR2HSV)
    tan = cv2.inRange(hsv, (5, 60, 100), (25, 255, 255)) > 0
    q = pano.shape[0] // 4
    assert tan[-q:].mean() > 0.1
    assert tan[:q].mean() < 0.03


def test_real_image_unwarps_upright_with_the_chessboard_where_the_image_has_it() -> None:
    uw, pano = _real_panorama(FIXTURE, 0.5)
    _assert_upright(pano)
    grey = cv2.cvtColor(pano, cv2.COLOR_BGR2GRAY)
    ok, corners = cv2.findChessboardCornersSB(grey, (9, 6))
    assert ok, "the chessboard should be recognisable in an unmirrored, upright panorama"
    col = float(corners.reshape(-1, 2)[:, 0].mean())
    # In the raw image the board's centre is near (670, 395) px at this scale, i.e. at image
    # angle atan2(395 - 273, 670 - 487) = 33.7 deg.
    expected = math.radians(33.7) / (2 * math.pi) * uw.width
    assert _col_dist(col, expected, uw.width) < 0.03 * uw.width


@pytest.mark.skipif(not FULL.exists(), reason="shared data not mounted")
def test_full_resolution_real_image_unwarps_upright() -> None:
    _, pano = _real_panorama(FULL, 1.0, width=2048)
    assert pano.shape == (305, 2048, 3)
    _assert_upright(pano)


def test_find_mirror_on_the_real_image() -> None:
    img = cv2.imread(str(FIXTURE))
    cal = find_mirror(img)
    # The rim's centre lies about 5 px (1.7 % of the radius) from OCamCalib's optical
    # centre (487.2, 272.9): the mirror is not exactly on the optical axis.
    assert math.hypot(cal.cx - 487.2, cal.cy - 272.9) < 0.025 * cal.rim_radius
    assert cal.rim_radius == pytest.approx(296.0, abs=6.0)
    assert cal.inner_radius == pytest.approx(119.0, abs=4.0)
    assert cal.r_inner < cal.r_outer < cal.rim_radius
    assert cal.rim_support > 0.5


def test_find_mirror_on_a_synthetic_mirror() -> None:
    rng = np.random.default_rng(3)
    img = np.zeros((360, 480, 3), np.uint8)
    cv2.circle(img, (251, 183), 150, (170, 180, 190), -1)
    cv2.circle(img, (251, 183), 35, (25, 25, 25), -1)
    img = np.clip(img + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8)
    cal = find_mirror(img)
    assert cal.center == pytest.approx((251.0, 183.0), abs=0.7)
    assert cal.rim_radius == pytest.approx(150.0, abs=1.0)
    assert cal.inner_radius == pytest.approx(35.0, abs=1.0)


@pytest.mark.parametrize("kind", ["flat", "noise", "no_inner"])
def test_find_mirror_fails_clearly(kind: str) -> None:
    rng = np.random.default_rng(5)
    if kind == "flat":
        img = np.full((200, 200, 3), 128, np.uint8)
        match = "contrast"
    elif kind == "noise":
        img = rng.integers(0, 255, (300, 300, 3), dtype=np.uint8)
        match = "rim"
    else:
        img = np.zeros((360, 480, 3), np.uint8)
        cv2.circle(img, (240, 180), 150, (170, 180, 190), -1)
        match = "inner disc"
    with pytest.raises(CalibrationError, match=match):
        find_mirror(img)
    with pytest.raises(ConfigurationError):
        find_mirror(np.zeros((10, 10), np.uint8))
