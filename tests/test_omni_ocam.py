"""OCamCalib model: parsing a real calib_results.txt, cam2world/world2cam, elevation-correct
unwarping (synthetic rings and spokes rendered through world2cam, the real image), the
``--ocam`` command-line option and the example."""

from __future__ import annotations

import argparse
import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mssr.commands import omni
from mssr.data import data_path
from mssr.drivers.omnicam import OcamModel, Unwarper
from mssr.drivers.omnicam.ocam import OCAM_TO_OPTICAL
from mssr.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = data_path("omni/example_960x540.jpg")
SHARED = Path("/work/shared/data/omni")
EXAMPLE = ROOT / "examples" / "omni_ocam.py"

# The calibration of ../shared/data/omni/example.jpg, byte for byte (pyomniunwarp project, MIT
# licence), kept here so the tests run from a plain clone.
REAL = "\n".join([
    "#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). These are used by cam2world",  # noqa: E501
    "",
    "5 -2.665880e+02 0.000000e+00 1.220001e-03 -5.781730e-07 2.003631e-09 ",
    "",
    "#polynomial coefficients for the inverse mapping function (ocam_model.invpol in MATLAB). These are used by world2cam",  # noqa: E501
    "",
    "12 443.183827 308.133563 28.505708 27.497972 26.856912 9.619478 1.117213 2.966127 3.206510 2.026977 0.948490 0.200601 ",  # noqa: E501
    "",
    '#center: "row" and "column", starting from 0 (C convention)',
    "",
    "545.872616 674.318875",
    "",
    '#affine parameters "c", "d", "e"',
    "",
    "0.999998 0.000003 0.000026",
    "",
    '#image size: "height" and "width"',
    "",
    "1080 1300",
    "",
    "#ROI max min radius",
    "",
    "600 235",
    "",
    "#left right cropped pixel",
    "",
    "300 320",
])

SS = (-2.665880e02, 0.0, 1.220001e-03, -5.781730e-07, 2.003631e-09)


@pytest.fixture(scope="module")
def model() -> OcamModel:
    return OcamModel.parse(REAL, source="calib_results.txt")


def _f(rho: float) -> float:
    return sum(a * rho**i for i, a in enumerate(SS))


def _skewed(m: OcamModel) -> OcamModel:
    """The real polynomials at 1/3 scale with a strongly non-identity affine part, placed in
    a 640x640 frame with room for the whole ROI ring."""
    third = m.scaled(1 / 3)
    return dataclasses.replace(
        third, c=1.06, d=0.04, e=-0.05, crop_offset=(third.crop_offset[0], 140.0),
        frame_size=(640, 640), source="skewed",
    )


# -- parsing -------------------------------------------------------------------------------
def test_parses_the_real_file(model: OcamModel) -> None:
    assert model.ss == SS
    assert len(model.invpol) == 12
    assert model.invpol[0] == 443.183827
    assert model.invpol[-1] == 0.200601
    assert (model.center_row, model.center_col) == (545.872616, 674.318875)
    assert (model.c, model.d, model.e) == (0.999998, 0.000003, 0.000026)
    assert (model.height, model.width) == (1080, 1300)
    assert model.roi == (235.0, 600.0)  # the file writes max first
    assert model.crop == (300.0, 320.0)
    # The centre is given in a crop starting 300 px from the left of the 1920x1080 frame.
    assert model.crop_offset == (300.0, 0.0)
    assert model.center == pytest.approx((974.318875, 545.872616), abs=1e-9)
    assert model.frame_size == (1920, 1080)
    # Working in the cropped image instead.
    crop = OcamModel.parse(REAL, crop_offset=(0, 0))
    assert crop.center == pytest.approx((674.318875, 545.872616), abs=1e-9)
    assert crop.frame_size == (1300, 1080)


@pytest.mark.skipif(not (SHARED / "calib_results.txt").exists(), reason="shared data absent")
def test_the_shared_file_is_the_one_embedded_here(model: OcamModel) -> None:
    assert (SHARED / "calib_results.txt").read_text() == REAL
    m = OcamModel.from_file(SHARED / "calib_results.txt")
    assert m.source.endswith("calib_results.txt")
    assert dataclasses.replace(m, source=model.source) == model


_BAD = [
    ("12 443.183827 308.133563", "12 453.183827 308.133563", "invpol does not invert ss"),
    ("5 -2.665880e+02 0.000000e+00 1.220001e-03 -5.781730e-07 2.003631e-09",
     "5 -2.665880e+02 0.000000e+00 1.220001e-03 -5.781730e-07", "count says 5 .* 4 follow"),
    ("5 -2.665880e+02", "5 2.665880e+02", r"a0\) must be negative"),
    ("5 -2.665880e+02", "2.5 -2.665880e+02", "coefficient count"),
    ("545.872616 674.318875", "545.872616 abc", r"line 11: centre \(row, column\): 'abc' is"),
    ("545.872616 674.318875", "545.872616", "centre.*expected 2 numbers, got 1"),
    ("545.872616 674.318875", "545.872616 1674.3", "centre column 1674.3 lies outside"),
    ("0.999998 0.000003 0.000026", "0.999998 nan 0.000026", "'nan' is not finite"),
    ("0.999998 0.000003 0.000026", "0 1 0", "affine matrix .* is singular"),
    ("1080 1300", "1080.5 1300", "height must be an integer"),
    ("600 235", "235 600", "ROI radii.*max=235.0"),
    ("300 320", "-300 320", "cropped pixels.*left=-300"),
    ("300 320", "300 320\n7 7", "line 28: unexpected extra data '7 7'"),
    ("300 320", "300 320\n#ROI again\n500 200", r"line 29: a second ROI .* line 23\)"),
    ("\n545.872616 674.318875\n", "\n", r"centre \(row, column\) line is missing"),
]


@pytest.mark.parametrize(("old", "new", "match"), _BAD)
def test_malformed_files_are_refused_naming_the_value(
    tmp_path: Path, old: str, new: str, match: str
) -> None:
    assert old in REAL
    path = tmp_path / "calib_results.txt"
    path.write_text(REAL.replace(old, new, 1))
    with pytest.raises(ConfigurationError, match=match) as info:
        OcamModel.from_file(path)
    assert str(path) in str(info.value)


def test_section_comments_match_whole_words() -> None:
    # "directory" must not be read as the direct polynomial's comment, "cropped" is crop.
    text = REAL.replace('#affine parameters "c", "d", "e"',
                        "#affine parameters (see the directory README)", 1)
    assert text != REAL
    model = OcamModel.parse(text)
    assert model == OcamModel.parse(REAL, source=model.source)
    assert model.crop == (300, 320)


def test_missing_empty_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="does not exist"):
        OcamModel.from_file(tmp_path / "nope.txt")
    with pytest.raises(ConfigurationError, match=r"direct polynomial \(ss\) line is missing"):
        OcamModel.parse("# only a comment\n\n")
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigurationError, match="cannot read"):
        OcamModel.from_file(tmp_path / "bin.txt")
    with pytest.raises(ConfigurationError, match="crop_offset"):
        OcamModel.parse(REAL, crop_offset=(1.0,))  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="frame_size height must be an integer"):
        OcamModel.parse(REAL, frame_size=(1920, 10.5))  # type: ignore[arg-type]
    assert OcamModel.parse(REAL, crop_offset=(300, 0), frame_size=(2000, 1100)).frame_size == (
        2000, 1100)


# -- the model -----------------------------------------------------------------------------
def _full_frame_grid(step: float = 5.0) -> np.ndarray:
    u, v = np.meshgrid(np.arange(0.0, 1920.0, step), np.arange(0.0, 1080.0, step))
    pts = np.column_stack([u.ravel(), v.ravel()])
    return np.vstack([pts, [[1919.0, 1079.0], [0.0, 1079.0], [1919.0, 0.0]]])


def test_round_trip_over_the_whole_frame(model: OcamModel) -> None:
    pts = _full_frame_grid()
    rays = model.cam2world(pts)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    err = np.hypot(*(model.world2cam(rays) - pts).T)
    assert err.max() < 0.01
    # The file's own inverse polynomial is good inside the calibrated crop (u 300..1599) but
    # not at the frame's corners, which is why world2cam refines it by default.
    plain = np.hypot(*(model.world2cam(rays, refine=False) - pts).T)
    in_crop = (pts[:, 0] >= 300) & (pts[:, 0] < 1600)
    assert plain[in_crop].max() < 0.1
    assert plain.max() > 1.0
    # And rays -> pixels -> rays, for any length of ray.
    rng = np.random.default_rng(1)
    r = model.cam2world(rng.uniform([0, 0], [1920, 1080], (500, 2))) * rng.uniform(
        0.1, 10, (500, 1)
    )
    back = model.cam2world(model.world2cam(r))
    np.testing.assert_allclose(back, r / np.linalg.norm(r, axis=1, keepdims=True), atol=1e-9)


def test_centre_maps_to_the_optical_axis_and_axes_follow_u_v(model: OcamModel) -> None:
    cu, cv = model.center
    np.testing.assert_allclose(model.cam2world([cu, cv]), [[0.0, 0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(model.world2cam([[0.0, 0.0, 2.0]]), [[cu, cv]], atol=1e-9)
    right = model.cam2world([cu + 300.0, cv])[0]
    below = model.cam2world([cu, cv + 300.0])[0]
    assert right[0] > 0.5
    assert abs(right[1]) < 1e-3
    assert below[1] > 0.5
    assert abs(below[0]) < 1e-3
    # The ray straight against the centre's view is not imaged.
    assert np.isnan(model.world2cam([[0.0, 0.0, -1.0]])).all()


def test_matches_ocamcalib_equations_in_their_own_row_column_convention(
    model: OcamModel,
) -> None:
    for m in (model, _skewed(model)):
        A = np.array([[m.c, m.d], [m.e, 1.0]])
        rng = np.random.default_rng(2)
        rows = rng.uniform(0, m.height - 1, 50)
        cols = rng.uniform(0, m.width - 1, 50)
        expected = []
        for row, col in zip(rows, cols, strict=True):
            # [row - xc, col - yc] = A [x', y'];  ray (x', y', f(rho)) in OCamCalib's frame.
            xp, yp = np.linalg.solve(A, [row - m.center_row, col - m.center_col])
            rho = math.hypot(xp, yp)
            ray = np.array([xp, yp, sum(a * rho**i for i, a in enumerate(m.ss))])
            expected.append(OCAM_TO_OPTICAL @ (ray / np.linalg.norm(ray)))
        # The API takes full-frame (u, v) = (column, row) pixels.
        uv = np.column_stack([cols + m.crop_offset[0], rows + m.crop_offset[1]])
        np.testing.assert_allclose(m.cam2world(uv), np.array(expected), atol=1e-12)
        np.testing.assert_allclose(m.world2cam(np.array(expected)), uv, atol=1e-6)


def test_rays_at_the_roi_radii_have_the_polynomials_elevation(model: OcamModel) -> None:
    for r in (235.0, 600.0):
        expected = math.atan2(_f(r), r)
        phis = np.linspace(0, 2 * math.pi, 12, endpoint=False)
        u, v = model.sensor_to_pixel(r * np.cos(phis), r * np.sin(phis))
        rays = model.cam2world(np.column_stack([u, v]))
        np.testing.assert_allclose(np.arcsin(-rays[:, 2]), expected, atol=1e-12)
        np.testing.assert_allclose(np.arctan2(rays[:, 1], rays[:, 0]) % (2 * math.pi), phis,
                                   atol=1e-12)
        assert model.radius_of_elevation(expected) == pytest.approx(r, abs=1e-6)
    assert math.degrees(math.atan2(_f(235.0), 235.0)) == pytest.approx(-40.4855, abs=1e-3)
    assert math.degrees(math.atan2(_f(600.0), 600.0)) == pytest.approx(27.1274, abs=1e-3)
    e = model.elevation_of_radius(np.linspace(0, 1100, 200))
    assert e[0] == -math.pi / 2
    assert np.all(np.diff(e) > 0)


def test_scaled_model_sees_the_same_rays(model: OcamModel) -> None:
    pts = _full_frame_grid(97.0)
    for s in (0.5, 1 / 3, 2.0):
        m = model.scaled(s)
        np.testing.assert_allclose(m.cam2world(s * (pts + 0.5) - 0.5), model.cam2world(pts),
                                   atol=1e-12)
    half = model.for_image_size(960, 540)
    assert half.frame_size == (960, 540)
    assert half.center == pytest.approx((486.909, 272.686), abs=1e-3)
    assert model.for_image_size(1920, 1080) is model
    with pytest.raises(ConfigurationError, match=r"1000x1080 px but .* 1920x1080"):
        model.for_image_size(1000, 1080)
    with pytest.raises(ConfigurationError, match="scale factor"):
        model.scaled(0.0)


def test_bad_points_and_rays_are_refused(model: OcamModel) -> None:
    with pytest.raises(ConfigurationError, match=r"points_uv must have shape \(N, 2\)"):
        model.cam2world(np.zeros((4, 3)))
    with pytest.raises(ConfigurationError, match=r"points_uv\[1\] = \[nan, 2.0\] is not finite"):
        model.cam2world([[1.0, 2.0], [math.nan, 2.0]])
    with pytest.raises(ConfigurationError, match=r"rays\[0\] is the zero vector"):
        model.world2cam([[0.0, 0.0, 0.0]])
    with pytest.raises(ConfigurationError, match="rays must be numbers"):
        model.world2cam("abc")


# -- elevation-correct unwarping ------------------------------------------------------------
def _ray(phi: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(elevation) * np.cos(phi), np.cos(elevation) * np.sin(phi),
                            -np.sin(elevation)])


def _draw(img: np.ndarray, m: OcamModel, phi: np.ndarray, elev: np.ndarray,
          colour: tuple[int, int, int], closed: bool, thickness: int = 1) -> None:
    pts = np.round(m.world2cam(_ray(phi, elev)) * 16).astype(np.int32)
    cv2.polylines(img, [pts], closed, colour, thickness, cv2.LINE_AA, shift=4)


RING_E = 0.1  # rad
SPOKES = {20.0: (0, 0, 255), 110.0: (0, 255, 0), 250.0: (255, 0, 0)}  # image angle deg: BGR


def _ring_rows(pano: np.ndarray) -> np.ndarray:
    grey = pano.min(axis=2).astype(float)
    rows: np.ndarray = np.argmax(grey, axis=0)
    return rows


@pytest.mark.parametrize("skew", [False, True])
def test_a_ring_at_one_elevation_lands_in_one_row(model: OcamModel, skew: bool) -> None:
    m = _skewed(model) if skew else model.scaled(1 / 3)
    assert m.frame_size is not None
    w, h = m.frame_size
    img = np.zeros((h, w, 3), np.uint8)
    phi = np.linspace(0, 2 * math.pi, 3000, endpoint=False)
    _draw(img, m, phi, np.full_like(phi, RING_E), (255, 255, 255), True)
    uw = Unwarper.from_ocam(m, 720)
    rows = _ring_rows(uw.unwarp(img))
    expected = uw.row_of_elevation(RING_E)
    assert abs(rows.mean() - expected) < 0.5
    assert np.abs(rows - expected).max() <= 1.0
    # The linear model between the same radii puts it elsewhere (and, ignoring the affine
    # part, on a wavy line): the test can tell the two apart.
    g = uw.geometry
    lin = Unwarper(g.center, g.r_inner, g.r_outer, 720, height=uw.height)
    lin_rows = _ring_rows(lin.unwarp(img))
    if skew:
        assert np.ptp(lin_rows) > 8
    else:
        assert np.ptp(lin_rows) == 0
        assert abs(lin_rows.mean() - expected) > 3.0


@pytest.mark.parametrize(("handedness", "theta0", "yaw"), [(1, 0.0, 0.0), (-1, 0.7, 1.2),
                                                            (1, -2.0, -0.4)])
def test_spokes_land_in_the_columns_of_their_bearing(
    model: OcamModel, handedness: int, theta0: float, yaw: float
) -> None:
    m = _skewed(model)
    assert m.frame_size is not None
    w, h = m.frame_size
    img = np.zeros((h, w, 3), np.uint8)
    elev = np.linspace(-0.65, 0.45, 200)
    for deg, colour in SPOKES.items():
        _draw(img, m, np.full_like(elev, math.radians(deg)), elev, colour, False, 3)
    W = 720
    uw = Unwarper.from_ocam(m, W, theta0, mounting_yaw=yaw, handedness=handedness)
    pano = uw.unwarp(img).astype(int)
    for deg, colour in SPOKES.items():
        hit = np.all(np.abs(pano - np.array(colour)) < 100, axis=2)
        cols = np.flatnonzero(hit.sum(axis=0) > 0.8 * uw.height)
        assert cols.size > 0, f"spoke at {deg} deg not found"
        bearing = uw.geometry.bearing_of_angle(math.radians(deg))
        expected = uw.column_of_bearing(bearing)
        a = cols * 2 * math.pi / W
        col = (math.atan2(np.sin(a).mean(), np.cos(a).mean()) % (2 * math.pi)) * W / (2 * math.pi)
        d = abs(col - expected) % W
        assert min(d, W - d) <= 1.0
        assert math.cos(uw.bearing_of_column(col) - bearing) > math.cos(math.radians(0.6))


def test_columns_and_bearings_are_the_linear_unwarpers(model: OcamModel) -> None:
    for hand, theta0, yaw in [(1, 0.0, 0.0), (-1, 1.0, -2.0)]:
        uw = Unwarper.from_ocam(model, 1000, theta0, mounting_yaw=yaw, handedness=hand)
        lin = Unwarper(model.center, 235.0, 600.0, 1000, theta0, mounting_yaw=yaw,
                       handedness=hand)
        np.testing.assert_array_equal(uw.column_angles(), lin.column_angles())
        us = np.linspace(0, 999.5, 41)
        np.testing.assert_array_equal(uw.bearings_of_columns(us), lin.bearings_of_columns(us))
        assert uw.bearing0 == lin.bearing0
        for u in us:
            assert uw.column_of_bearing(uw.bearing_of_column(u)) == pytest.approx(u, abs=1e-9)


def test_rows_elevations_and_radii(model: OcamModel) -> None:
    uw = Unwarper.from_ocam(model, 512)
    e_lo, e_hi = math.atan2(_f(235.0), 235.0), math.atan2(_f(600.0), 600.0)
    assert uw.height == 365
    assert uw.elevation_of_row(0) == pytest.approx(e_hi, abs=1e-12)
    assert uw.elevation_of_row(uw.height - 1) == pytest.approx(e_lo, abs=1e-12)
    assert uw.radius_of_row(0) == pytest.approx(600.0, abs=1e-6)
    assert uw.radius_of_row(uw.height - 1) == pytest.approx(235.0, abs=1e-6)
    np.testing.assert_allclose(np.diff(uw.row_elevations()), (e_lo - e_hi) / (uw.height - 1))
    for v in (0.0, 17.25, 200.0, 364.0):
        assert uw.row_of_elevation(uw.elevation_of_row(v)) == pytest.approx(v, abs=1e-9)
        assert uw.row_of_radius(uw.radius_of_row(v)) == pytest.approx(v, abs=1e-6)
    # Every map pixel's ray has its row's elevation.
    rows = np.arange(0, uw.height, 23)
    cols = np.arange(0, uw.width, 37)
    px = np.column_stack([uw.map_x[np.ix_(rows, cols)].ravel(),
                          uw.map_y[np.ix_(rows, cols)].ravel()])
    e = np.arcsin(-model.cam2world(px)[:, 2]).reshape(rows.size, cols.size)
    np.testing.assert_allclose(e, uw.row_elevations()[rows][:, None] + 0 * cols, atol=2e-4)
    # An explicit range.
    uw2 = Unwarper.from_ocam(model, 512, height=101, elevation_range=(-0.5, 0.25))
    assert uw2.row_of_elevation(0.0) == pytest.approx(100 / 3)
    assert "from_ocam" in repr(uw2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"elevation_range": (0.3, -0.3)}, "lowest < highest"),
        ({"elevation_range": (-2.0, 0.3)}, "lowest < highest"),
        ({"elevation_range": (math.nan, 0.3)}, r"elevation_range\[0\]"),
        ({"elevation_range": 0.3}, "pair"),
        ({"width": 4}, "width"),
        ({"handedness": 0}, "handedness"),
    ],
)
def test_bad_ocam_unwarper_settings(
    model: OcamModel, kwargs: dict[str, object], match: str
) -> None:
    args: dict[str, object] = {"width": 64}
    args.update(kwargs)
    with pytest.raises(ConfigurationError, match=match):
        Unwarper.from_ocam(model, **args)  # type: ignore[arg-type]


def test_without_roi_an_elevation_range_is_needed(model: OcamModel) -> None:
    bare = dataclasses.replace(model, roi=None, source="bare.txt")
    with pytest.raises(ConfigurationError, match=r"elevation_range is needed: bare\.txt"):
        Unwarper.from_ocam(bare, 64)
    assert Unwarper.from_ocam(bare, 64, elevation_range=(-0.3, 0.3)).height > 2
    with pytest.raises(ConfigurationError, match="OcamModel"):
        Unwarper.from_ocam("calib_results.txt", 64)  # type: ignore[arg-type]


# -- the real image --------------------------------------------------------------------------
def _assert_upright(pano: np.ndarray) -> None:
    # The camera's tan mounting plate is just outside the inner ring: at the bottom.
    hsv = cv2.cvtColor(pano, cv2.COLOR_BGR2HSV)
    tan = cv2.inRange(hsv, (5, 60, 100), (25, 255, 255)) > 0
    q = pano.shape[0] // 4
    assert tan[-q:].mean() > 0.1
    assert tan[:q].mean() < 0.03


def _real(path: Path, model: OcamModel, width: int) -> tuple[Unwarper, np.ndarray]:
    img = _imread(path)
    m = model.for_image_size(img.shape[1], img.shape[0])
    uw = Unwarper.from_ocam(m, width)
    return uw, uw.unwarp(img)


def test_real_image_unwarps_upright_with_the_chessboard_in_place(model: OcamModel) -> None:
    uw, pano = _real(FIXTURE, model, 1024)
    assert pano.shape == (182, 1024, 3)
    _assert_upright(pano)
    ok, corners = cv2.findChessboardCornersSB(cv2.cvtColor(pano, cv2.COLOR_BGR2GRAY), (9, 6))
    assert ok
    col = float(corners.reshape(-1, 2)[:, 0].mean())
    # The board's centre is near (670, 395) px in this half-size image.
    cu, cv = uw.geometry.center
    expected = (math.atan2(395 - cv, 670 - cu) % (2 * math.pi)) / (2 * math.pi) * uw.width
    assert abs(col - expected) < 0.03 * uw.width


@pytest.mark.skipif(not (SHARED / "example.jpg").exists(), reason="shared data absent")
def test_full_resolution_real_image(model: OcamModel) -> None:
    _, pano = _real(SHARED / "example.jpg", model, 2048)
    assert pano.shape == (365, 2048, 3)
    _assert_upright(pano)


# -- command line and example ----------------------------------------------------------------
def _imread(path: Path) -> np.ndarray:
    img = cv2.imread(str(path))
    assert img is not None, f"cannot read {path}"
    return img


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="mssr")
    omni.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_cli_unwarp_with_ocam(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    calib = tmp_path / "calib_results.txt"
    calib.write_text(REAL)
    out = tmp_path / "pano.png"
    assert _cli(["omni", "unwarp", str(FIXTURE), "--ocam", str(calib), "--width", "1024",
                 "-o", str(out)]) == 0
    assert _imread(out).shape == (182, 1024, 3)
    assert "1024x182" in capsys.readouterr().out
    assert _cli(["omni", "unwarp", str(FIXTURE), "--ocam", str(calib), "--elevations=-30,20",
                 "--height", "100", "-o", str(out)]) == 0
    pano = _imread(out)
    # Default width: the circumference of the top row's ring (20 deg at half size).
    r_top = float(model_for(calib).radius_of_elevation(math.radians(20.0)))
    assert pano.shape == (100, round(2 * math.pi * r_top), 3)
    assert _cli(["omni", "bearings", str(FIXTURE), "--ocam", str(calib), "--json"]) == 0


def model_for(calib: Path) -> OcamModel:
    return OcamModel.from_file(calib).for_image_size(960, 540)


def test_cli_ocam_errors(tmp_path: Path) -> None:
    calib = tmp_path / "calib_results.txt"
    calib.write_text(REAL)
    out = str(tmp_path / "o.png")
    for extra in (["--ocam", str(calib), "--center", "1,2"], [], ["--elevations=1,2"],
                  ["--center", "1,2"]):
        with pytest.raises(SystemExit):
            _cli(["omni", "unwarp", str(FIXTURE), *extra, "-o", out])
    with pytest.raises(ConfigurationError, match="does not exist"):
        _cli(["omni", "unwarp", str(FIXTURE), "--ocam", str(tmp_path / "x.txt"), "-o", out])
    with pytest.raises(ConfigurationError, match="lowest < highest"):
        _cli(["omni", "unwarp", str(FIXTURE), "--ocam", str(calib), "--elevations=20,-30",
              "-o", out])
    odd = tmp_path / "odd.png"
    cv2.imwrite(str(odd), np.zeros((100, 300, 3), np.uint8))
    with pytest.raises(ConfigurationError, match="300x100 px"):
        _cli(["omni", "unwarp", str(odd), "--ocam", str(calib), "-o", out])


def _example(tmp_path: Path, *args: str) -> str:
    proc = subprocess.run([sys.executable, str(EXAMPLE), *args], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, f"{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_example_writes_the_real_panorama(tmp_path: Path) -> None:
    (tmp_path / "calib_results.txt").write_text(REAL)
    out = _example(tmp_path, str(FIXTURE), "calib_results.txt", "--out", "pano.png",
                   "--width", "1024")
    assert "scaling the model" in out
    assert "horizon at row" in out
    pano = _imread(tmp_path / "pano.png")
    assert pano.shape == (182, 1024, 3)
    _assert_upright(pano)
    if (SHARED / "example.jpg").exists():
        _example(tmp_path, str(SHARED / "example.jpg"), "calib_results.txt", "--out",
                 "full.png")
        assert _imread(tmp_path / "full.png").shape == (365, 2048, 3)
    proc = subprocess.run([sys.executable, str(EXAMPLE), str(FIXTURE), "missing.txt",
                           "--out", "x.png"], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 1
    assert "does not exist" in proc.stderr
