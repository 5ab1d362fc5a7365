"""WGS84 geodesy: geodetic <-> ECEF <-> local ENU, and GPS fixes as EKF position updates.

Conventions: latitude and longitude in degrees (north and east positive), heights above the
WGS84 ellipsoid in metres, ECEF and ENU coordinates in metres. ENU is the local tangent
plane of REP-103 geographic frames: x east, y north, z up, about a datum point.

The conversions are exact: geodetic -> ECEF is closed form; ECEF -> geodetic iterates
``phi <- atan2(z + e^2 N(phi) sin(phi), p)`` (a contraction with factor ~ e^2, converged to
1e-15 rad within a few steps, valid at the poles and at any height) and takes the height
from ``h = p cos(phi) + z sin(phi) - a sqrt(1 - e^2 sin^2(phi))``, which has no
singularity. Round trips agree far below a millimetre.

All functions accept scalars or numpy arrays (broadcast elementwise).

:class:`LocalTangentPlane` holds a datum and converts between ENU about it, ECEF and geodetic
coordinates (``LocalTangentPlane(lat0, lon0, h0).to_enu(lat, lon, h)`` and the inverse
``to_geodetic``, ``ecef_to_enu`` and ``enu_to_ecef``); :class:`GpsPositionConverter` turns each
:class:`~mssr.messages.NavSatFix` into ``(z, R)`` for ``DiffDriveEKF.update_position`` in the
robot's map frame, with the datum taken from the first fix unless given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike

from mssr._validate import check_finite, check_finite_tuple, check_positive
from mssr.errors import ConfigurationError
from mssr.messages import NavSatFix

__all__ = [
    "WGS84_A",
    "WGS84_B",
    "WGS84_E2",
    "WGS84_F",
    "GpsPositionConverter",
    "LocalTangentPlane",
    "ecef_to_geodetic",
    "geodetic_to_ecef",
]

FloatArray = npt.NDArray[np.float64]

WGS84_A = 6378137.0
"""Semi-major axis, m."""
WGS84_F = 1.0 / 298.257223563
"""Flattening."""
WGS84_B = WGS84_A * (1.0 - WGS84_F)
"""Semi-minor axis, m (6356752.314245...)."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""First eccentricity squared."""


def _check_latlon(lat: FloatArray, lon: FloatArray) -> None:
    if not np.all(np.abs(lat) <= 90.0):
        raise ConfigurationError(f"latitude must be within [-90, 90] degrees, got {lat!r}")
    if not np.all(np.isfinite(lon)):
        raise ConfigurationError(f"longitude must be finite, got {lon!r}")


def _out(*arrays: FloatArray) -> tuple[FloatArray, ...] | tuple[float, ...]:
    if all(a.ndim == 0 for a in arrays):
        return tuple(float(a) for a in arrays)
    return arrays


def geodetic_to_ecef(
    lat_deg: ArrayLike, lon_deg: ArrayLike, h: ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray] | tuple[float, float, float]:
    """Geodetic latitude, longitude (degrees) and ellipsoidal height (m) -> ECEF x, y, z (m).

    Raises:
        ConfigurationError: a latitude outside [-90, 90] or a non-finite longitude.
    """
    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    hh = np.asarray(h, dtype=np.float64)
    _check_latlon(lat, lon)
    phi = np.radians(lat)
    lam = np.radians(lon)
    s = np.sin(phi)
    c = np.cos(phi)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
    x = (n + hh) * c * np.cos(lam)
    y = (n + hh) * c * np.sin(lam)
    z = (n * (1.0 - WGS84_E2) + hh) * s
    return _out(x, y, z)  # type: ignore[return-value]


def ecef_to_geodetic(
    x: ArrayLike, y: ArrayLike, z: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray] | tuple[float, float, float]:
    """ECEF x, y, z (m) -> geodetic latitude, longitude (degrees) and ellipsoidal height (m).

    Exact to far below a millimetre anywhere outside a few km of the Earth's centre (where
    geodetic coordinates stop being unique).

    Raises:
        ConfigurationError: non-finite coordinates.
    """
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    za = np.asarray(z, dtype=np.float64)
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya)) and np.all(np.isfinite(za))):
        raise ConfigurationError(f"ECEF coordinates must be finite, got ({x!r}, {y!r}, {z!r})")
    p = np.hypot(xa, ya)
    lam = np.arctan2(ya, xa)
    phi = np.arctan2(za, p * (1.0 - WGS84_E2))
    for _ in range(12):
        s = np.sin(phi)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
        nxt = np.arctan2(za + WGS84_E2 * n * s, p)
        done = bool(np.all(np.abs(nxt - phi) < 1e-15))
        phi = nxt
        if done:
            break
    s = np.sin(phi)
    c = np.cos(phi)
    h = p * c + za * s - WGS84_A * np.sqrt(1.0 - WGS84_E2 * s * s)
    return _out(np.degrees(phi), np.degrees(lam), h)  # type: ignore[return-value]


def _rotation(lat0: float, lon0: float) -> FloatArray:
    """Rows: the east, north and up unit vectors at the datum, in ECEF."""
    phi = math.radians(lat0)
    lam = math.radians(lon0)
    sp, cp = math.sin(phi), math.cos(phi)
    sl, cl = math.sin(lam), math.cos(lam)
    return np.array(
        [[-sl, cl, 0.0], [-sp * cl, -sp * sl, cp], [cp * cl, cp * sl, sp]], dtype=np.float64
    )


@dataclass(frozen=True, slots=True)
class LocalTangentPlane:
    """A local ENU frame about a datum.

    Attributes:
        lat0: datum latitude, degrees.
        lon0: datum longitude, degrees.
        h0: datum ellipsoidal height, m.
    """

    lat0: float
    lon0: float
    h0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "lat0", check_finite(self.lat0, "lat0", min=-90.0, max=90.0))
        object.__setattr__(self, "lon0", check_finite(self.lon0, "lon0"))
        object.__setattr__(self, "h0", check_finite(self.h0, "h0"))

    @property
    def origin_ecef(self) -> tuple[float, float, float]:
        """The datum in ECEF, m."""
        x, y, z = geodetic_to_ecef(self.lat0, self.lon0, self.h0)
        return float(x), float(y), float(z)

    @property
    def rotation(self) -> FloatArray:
        """3x3 matrix whose rows are the E, N, U unit vectors in ECEF."""
        return _rotation(self.lat0, self.lon0)

    def ecef_to_enu(
        self, x: ArrayLike, y: ArrayLike, z: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray] | tuple[float, float, float]:
        """ECEF (m) -> ENU east, north, up (m) about the datum."""
        x0, y0, z0 = self.origin_ecef
        r = self.rotation
        dx = np.asarray(x, dtype=np.float64) - x0
        dy = np.asarray(y, dtype=np.float64) - y0
        dz = np.asarray(z, dtype=np.float64) - z0
        e = r[0, 0] * dx + r[0, 1] * dy + r[0, 2] * dz
        n = r[1, 0] * dx + r[1, 1] * dy + r[1, 2] * dz
        u = r[2, 0] * dx + r[2, 1] * dy + r[2, 2] * dz
        return _out(e, n, u)  # type: ignore[return-value]

    def enu_to_ecef(
        self, e: ArrayLike, n: ArrayLike, u: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray] | tuple[float, float, float]:
        """ENU (m) about the datum -> ECEF (m)."""
        x0, y0, z0 = self.origin_ecef
        r = self.rotation
        ea = np.asarray(e, dtype=np.float64)
        na = np.asarray(n, dtype=np.float64)
        ua = np.asarray(u, dtype=np.float64)
        x = x0 + r[0, 0] * ea + r[1, 0] * na + r[2, 0] * ua
        y = y0 + r[0, 1] * ea + r[1, 1] * na + r[2, 1] * ua
        z = z0 + r[0, 2] * ea + r[1, 2] * na + r[2, 2] * ua
        return _out(x, y, z)  # type: ignore[return-value]

    def to_enu(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, h: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray] | tuple[float, float, float]:
        """Geodetic (degrees, m) -> ENU (m) about the datum."""
        return self.ecef_to_enu(*geodetic_to_ecef(lat_deg, lon_deg, h))

    def to_geodetic(
        self, e: ArrayLike, n: ArrayLike, u: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray] | tuple[float, float, float]:
        """ENU (m) about the datum -> geodetic latitude, longitude (degrees), height (m)."""
        return ecef_to_geodetic(*self.enu_to_ecef(e, n, u))


class GpsPositionConverter:
    """Turn NavSatFix messages into EKF position updates ``(z, R)`` in the robot's frame.

    ``z`` is the fix's (x, y) in the map frame, m, and ``R`` its 2x2 covariance, m^2, ready
    for ``DiffDriveEKF.update_position(z, R)``. The map frame is the local ENU plane about
    the datum, rotated by ``map_yaw`` and shifted by ``map_origin``: a point at ENU (e, n)
    is at ``map_origin + Rot(map_yaw) @ (e, n)`` (``map_yaw`` = angle from east to the map's
    x axis, counter-clockwise, rad). The default (identity) makes the map frame ENU itself,
    as REP-103 geographic frames are.

    Args:
        datum: (lat deg, lon deg, h m) of the ENU origin; ``None`` takes the first fix.
        map_yaw: rad. map_origin: the datum's position in the map frame, m.
        min_variance: floor of each variance, m^2 (a fix with an unknown covariance gets
            ``default_variance``).
        default_variance: m^2, used when a fix has no covariance (COVARIANCE_TYPE_UNKNOWN).
    """

    def __init__(
        self,
        datum: tuple[float, float, float] | None = None,
        *,
        map_yaw: float = 0.0,
        map_origin: tuple[float, float] = (0.0, 0.0),
        min_variance: float = 1e-4,
        default_variance: float = 25.0,
    ) -> None:
        self.map_yaw = check_finite(map_yaw, "map_yaw")
        self.min_variance = check_positive(min_variance, "min_variance")
        self.default_variance = check_positive(default_variance, "default_variance")
        self.plane: LocalTangentPlane | None = None
        if datum is not None:
            self.plane = LocalTangentPlane(
                *check_finite_tuple(datum, "datum", 3, form="(lat deg, lon deg, h m)")
            )
        ox, oy = check_finite_tuple(map_origin, "map_origin", 2, form="(x m, y m)")
        self.map_origin = (ox, oy)

    def __call__(self, fix: NavSatFix) -> tuple[FloatArray, FloatArray]:
        """``(z, R)`` of ``fix``: z (2,) in m, R (2, 2) in m^2.

        Raises:
            ConfigurationError: the fix has no valid position (status NO_FIX or NaN).
        """
        if not fix.has_fix:
            raise ConfigurationError(
                f"fix has no valid position (status {fix.status.name}, lat {fix.latitude!r})"
            )
        alt = fix.altitude if math.isfinite(fix.altitude) else 0.0
        if self.plane is None:
            self.plane = LocalTangentPlane(fix.latitude, fix.longitude, alt)
        e, n, _u = self.plane.to_enu(fix.latitude, fix.longitude, alt)
        cov = np.array(fix.position_covariance[:2, :2], dtype=np.float64)
        if fix.position_covariance_type == 0 or not np.all(np.isfinite(cov)):
            cov = np.eye(2) * self.default_variance
        c, s = math.cos(self.map_yaw), math.sin(self.map_yaw)
        rot = np.array([[c, -s], [s, c]])
        z = np.array([self.map_origin[0] + c * e - s * n, self.map_origin[1] + s * e + c * n])
        R = rot @ cov @ rot.T
        R = 0.5 * (R + R.T)
        R[0, 0] = max(R[0, 0], self.min_variance)
        R[1, 1] = max(R[1, 1], self.min_variance)
        return z, R
