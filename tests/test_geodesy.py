"""WGS84 geodesy against published reference points, and the EKF position helper."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr.errors import ConfigurationError
from mssr.fusion import geodesy as g
from mssr.messages import CovarianceType, Header, NavSatFix, NavSatStatus

MM = 1e-3


def test_wgs84_constants() -> None:
    # NIMA TR8350.2: a = 6378137 m, 1/f = 298.257223563, b = 6356752.3142 m,
    # e^2 = 0.00669437999014.
    assert pytest.approx(6356752.3142, abs=1e-4) == g.WGS84_B
    assert pytest.approx(0.00669437999014, abs=1e-14) == g.WGS84_E2


@pytest.mark.parametrize(
    ("lla", "xyz"),
    [
        ((0.0, 0.0, 0.0), (6378137.0, 0.0, 0.0)),
        ((0.0, 90.0, 0.0), (0.0, 6378137.0, 0.0)),
        ((0.0, 180.0, 100.0), (-6378237.0, 0.0, 0.0)),
        ((90.0, 0.0, 0.0), (0.0, 0.0, 6356752.314245)),
        ((-90.0, 0.0, 1000.0), (0.0, 0.0, -6357752.314245)),
    ],
)
def test_closed_form_reference_points(lla: tuple[float, float, float],
                                      xyz: tuple[float, float, float]) -> None:
    got = g.geodetic_to_ecef(*lla)
    assert np.allclose(got, xyz, atol=MM, rtol=0)
    back = g.ecef_to_geodetic(*xyz)
    assert back[0] == pytest.approx(lla[0], abs=1e-10)
    assert back[2] == pytest.approx(lla[2], abs=MM)


def test_epsg_guidance_note_7_2_geocentric_example() -> None:
    # IOGP/EPSG Guidance Note 7-2, method 9602 worked example (WGS 84):
    # 53 deg 48' 33.820" N, 2 deg 07' 46.380" E, h = 73.000 m
    # -> X = 3771793.968 m, Y = 140253.342 m, Z = 5124304.349 m.
    lat = 53 + 48 / 60 + 33.820 / 3600
    lon = 2 + 7 / 60 + 46.380 / 3600
    x, y, z = g.geodetic_to_ecef(lat, lon, 73.0)
    assert (x, y, z) == pytest.approx((3771793.968, 140253.342, 5124304.349), abs=MM)
    lat2, lon2, h2 = g.ecef_to_geodetic(3771793.968, 140253.342, 5124304.349)
    assert lat2 == pytest.approx(lat, abs=1e-8)  # 1e-8 deg ~ 1 mm
    assert lon2 == pytest.approx(lon, abs=1e-8)
    assert h2 == pytest.approx(73.0, abs=MM)


def test_epsg_guidance_note_7_2_topocentric_example() -> None:
    # EPSG method 9836 worked example: topocentric origin 55 N, 5 E, h0 = 200 m
    # (geocentric 3652755.3058, 319574.6799, 5201547.3536); the point above is at
    # U = -189013.869, V = -128642.040, W = -4220.171 m (east, north, up).
    plane = g.LocalTangentPlane(55.0, 5.0, 200.0)
    assert plane.origin_ecef == pytest.approx((3652755.3058, 319574.6799, 5201547.3536),
                                              abs=MM)
    enu = plane.ecef_to_enu(3771793.968, 140253.342, 5124304.349)
    assert enu == pytest.approx((-189013.869, -128642.040, -4220.171), abs=MM)
    back = plane.enu_to_ecef(*enu)
    assert back == pytest.approx((3771793.968, 140253.342, 5124304.349), abs=MM)


def test_vallado_site_reference() -> None:
    # Vallado, Fundamentals of Astrodynamics and Applications: site at 39.007 deg N,
    # 104.883 deg W, 2187 m above the WGS84 ellipsoid -> ECEF
    # (-1275.1219, -4797.9890, 3994.2975) km (published to 0.1 m).
    x, y, z = g.geodetic_to_ecef(39.007, -104.883, 2187.0)
    assert (x, y, z) == pytest.approx((-1275121.9, -4797989.0, 3994297.5), abs=0.06)
    lat, lon, h = g.ecef_to_geodetic(x, y, z)
    assert (lat, lon) == pytest.approx((39.007, -104.883), abs=1e-11)
    assert h == pytest.approx(2187.0, abs=MM)


def test_ecef_to_geodetic_on_the_axis_and_high_up() -> None:
    lat, lon, h = g.ecef_to_geodetic(0.0, 0.0, g.WGS84_B + 10.0)
    assert (lat, h) == pytest.approx((90.0, 10.0), abs=1e-9)
    lat, lon, h = g.ecef_to_geodetic(*g.geodetic_to_ecef(-33.0, 151.0, 35_786_000.0))
    assert (lat, lon) == pytest.approx((-33.0, 151.0), abs=1e-11)
    assert h == pytest.approx(35_786_000.0, abs=MM)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-90.0, 90.0),
    st.floats(-180.0, 180.0),
    st.floats(-10_000.0, 100_000.0),
)
def test_round_trip_below_a_millimetre(lat: float, lon: float, h: float) -> None:
    x, y, z = g.geodetic_to_ecef(lat, lon, h)
    lat2, lon2, h2 = g.ecef_to_geodetic(x, y, z)
    x2, y2, z2 = g.geodetic_to_ecef(lat2, lon2, h2)
    assert math.dist((x, y, z), (x2, y2, z2)) < 1e-4
    assert h2 == pytest.approx(h, abs=1e-4)


def test_vectorised_inputs() -> None:
    lat = np.array([0.0, 45.0, -60.0])
    lon = np.array([0.0, 10.0, -170.0])
    x, y, z = g.geodetic_to_ecef(lat, lon, np.zeros(3))
    assert isinstance(x, np.ndarray)
    assert x.shape == (3,)
    lat2, lon2, _ = g.ecef_to_geodetic(x, y, z)
    assert np.allclose(lat2, lat, atol=1e-12)
    assert np.allclose(lon2, lon, atol=1e-12)


def test_enu_axes_at_the_datum() -> None:
    plane = g.LocalTangentPlane(48.0, 11.0, 500.0)
    e, n, u = plane.to_enu(48.0, 11.0, 600.0)
    assert (e, n, u) == pytest.approx((0.0, 0.0, 100.0), abs=MM)
    # One arc-second of latitude north is M * dphi (meridian radius of curvature).
    phi = math.radians(48.0)
    m = g.WGS84_A * (1 - g.WGS84_E2) / (1 - g.WGS84_E2 * math.sin(phi) ** 2) ** 1.5
    e, n, u = plane.to_enu(48.0 + 1 / 3600, 11.0, 500.0)
    assert e == pytest.approx(0.0, abs=MM)
    assert n == pytest.approx((m + 500.0) * math.radians(1 / 3600), abs=MM)
    e, n, _ = plane.to_enu(48.0, 11.0 + 1 / 3600, 500.0)
    assert e > 20.0
    assert abs(n) < 0.01


def test_enu_round_trip_about_a_datum() -> None:
    datum = (-33.8568, 151.2153, 20.0)
    plane = g.LocalTangentPlane(*datum)
    lat, lon, h = plane.to_geodetic(1234.5, -678.9, 12.3)
    e, n, u = plane.to_enu(lat, lon, h)
    assert (e, n, u) == pytest.approx((1234.5, -678.9, 12.3), abs=MM)
    x, y, z = plane.enu_to_ecef(1.0, 2.0, 3.0)
    assert plane.ecef_to_enu(x, y, z) == pytest.approx((1.0, 2.0, 3.0), abs=1e-6)
    r = g.LocalTangentPlane(*datum).rotation
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-15)


def test_bad_inputs_name_the_value() -> None:
    with pytest.raises(ConfigurationError, match="latitude"):
        g.geodetic_to_ecef(91.0, 0.0, 0.0)
    with pytest.raises(ConfigurationError, match="lat0"):
        g.LocalTangentPlane(100.0, 0.0)
    with pytest.raises(ConfigurationError, match="finite"):
        g.ecef_to_geodetic(float("nan"), 0.0, 0.0)


def _fix(lat: float, lon: float, alt: float = 0.0, var: float = 4.0,
         status: NavSatStatus = NavSatStatus.STATUS_FIX) -> NavSatFix:
    return NavSatFix(Header(0, "gps"), status, lat, lon, alt, np.diag([var, var, 4 * var]),
                     CovarianceType.COVARIANCE_TYPE_APPROXIMATED)


def test_position_converter_first_fix_is_the_datum() -> None:
    conv = g.GpsPositionConverter()
    z, R = conv(_fix(48.0, 11.0, 500.0))
    assert np.allclose(z, [0.0, 0.0])
    assert np.allclose(R, np.diag([4.0, 4.0]))
    lat, lon, h = g.LocalTangentPlane(48.0, 11.0, 500.0).to_geodetic(30.0, -40.0, 0.0)
    z, _ = conv(_fix(lat, lon, h))
    assert z == pytest.approx([30.0, -40.0], abs=MM)


def test_position_converter_map_rotation_and_unknown_covariance() -> None:
    conv = g.GpsPositionConverter((48.0, 11.0, 0.0), map_yaw=math.pi / 2,
                                  map_origin=(1.0, 2.0))
    lat, lon, h = conv.plane.to_geodetic(10.0, 0.0, 0.0) if conv.plane else (0, 0, 0)
    f = NavSatFix(Header(0), NavSatStatus.STATUS_FIX, lat, lon, h)
    z, R = conv(f)
    assert z == pytest.approx([1.0, 12.0], abs=MM)  # east becomes map +y
    assert np.allclose(R, np.eye(2) * 25.0)
    aniso = g.GpsPositionConverter((48.0, 11.0, 0.0), map_yaw=math.pi / 2)
    cov = np.diag([1.0, 9.0, 1.0])
    _, R2 = aniso(NavSatFix(Header(0), NavSatStatus.STATUS_FIX, 48.0, 11.0, 0.0, cov,
                            CovarianceType.COVARIANCE_TYPE_DIAGONAL_KNOWN))
    assert np.allclose(R2, np.diag([9.0, 1.0]))
    with pytest.raises(ConfigurationError, match="no valid position"):
        conv(NavSatFix(Header(0), NavSatStatus.STATUS_NO_FIX, math.nan, math.nan, math.nan))
