"""Catadioptric image -> panorama, with maps built once and ``cv2.remap`` per frame.

Panorama layout (``W`` columns, ``H`` rows):

* row ``v`` has the elevation
  ``e(v) = elevation_outer - (elevation_outer - elevation_inner) * v / (H - 1)`` and samples
  the image circle of radius ``r(v)``: the top row is the outer edge of the ring, the bottom
  row the inner edge, so a camera below its mirror gives an upright panorama (sky up, floor
  down). Two radial models:

  - linear (the constructor): ``r(v) = r_outer - (r_outer - r_inner) * v / (H - 1)``, i.e.
    radius assumed linear in elevation;
  - OCamCalib (:meth:`Unwarper.from_ocam`): ``r(v)`` is the calibrated model's radius of
    elevation ``e(v)``, so every row is one fixed elevation, and the circle is taken through
    the model's affine sensor-to-pixel map (an ellipse in pixels when the affine part is not
    the identity);
* column ``u`` samples the image angle ``alpha(u) = theta0 + handedness * 2 pi u / W``, so
  robot-frame bearing falls by ``2 pi / W`` per column from left to right whatever the
  handedness: the panorama is never mirrored, it reads like an ordinary camera's view.

With ``handedness=+1`` this is OpenCV's ``warpPolar`` output rotated by 90 degrees
counter-clockwise (rotated, not flipped).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from mssr._validate import (
    check_bool,
    check_finite,
    check_finite_tuple,
    check_instance,
    check_int,
)
from mssr.drivers.omnicam.geometry import OmniGeometry
from mssr.drivers.omnicam.ocam import OcamModel
from mssr.errors import ConfigurationError
from mssr.kinematics.geometry import wrap_angles
from mssr.messages import Image
from mssr.units import wrap_angle

__all__ = ["MAX_PIXELS", "MAX_SIDE", "Unwarper"]

FloatArray = npt.NDArray[np.float64]
_TWO_PI = 2.0 * math.pi

#: Largest panorama side, px (``cv2.remap`` needs both sides below 32767).
MAX_SIDE = 32766
#: Largest panorama, px: the maps of 2^24 px take 224 MiB (float x and y maps, 8 B/px, plus
#: the fixed-point pair, 6 B/px), so a mistyped width fails at once instead of exhausting
#: memory.
MAX_PIXELS = 2**24

_INTERPOLATIONS = {
    cv2.INTER_NEAREST: "nearest",
    cv2.INTER_LINEAR: "linear",
    cv2.INTER_CUBIC: "cubic",
    cv2.INTER_LANCZOS4: "lanczos4",
}


class Unwarper:
    """Unwarp catadioptric images into panoramas and convert columns to bearings.

    The constructor takes radius as linear in elevation; :meth:`from_ocam` builds the maps
    from an OCamCalib calibration so that each row is one elevation.

    Args:
        center: mirror centre (cx, cy), px.
        r_inner: inner ring radius (bottom panorama row), px.
        r_outer: outer ring radius (top panorama row), px.
        width: panorama columns, px (8 .. :data:`MAX_SIDE`; width x height at most
            :data:`MAX_PIXELS`).
        theta0: image angle of column 0, rad, measured clockwise on screen from the image's
            +x axis (0 = the panorama starts at the direction right of the centre).
        height: panorama rows (>= 2); default ``round(r_outer - r_inner)``, one row per
            radial pixel.
        mounting_yaw: robot-frame bearing of the image's +x axis direction, rad (REP-103).
        handedness: +1 image seen as from above, -1 mirrored image (see
            :class:`~mssr.drivers.omnicam.geometry.OmniGeometry`).
        elevation_inner, elevation_outer: elevations of the inner and outer ring, rad; only
            used by :meth:`elevation_of_row` and :meth:`row_of_elevation` (this model assumes
            elevation linear in radius; :meth:`from_ocam` uses a calibrated one).
        interpolation: an OpenCV interpolation flag (default bilinear).
        fixed_point: convert the maps to OpenCV's 16-bit fixed-point form (1/32 px
            resolution), which remaps about twice as fast as float maps.

    Raises:
        ConfigurationError: a value is out of range; the message names it.
    """

    def __init__(
        self,
        center: tuple[float, float],
        r_inner: float,
        r_outer: float,
        width: int,
        theta0: float = 0.0,
        *,
        height: int | None = None,
        mounting_yaw: float = 0.0,
        handedness: int = 1,
        elevation_inner: float = -0.5,
        elevation_outer: float = 0.3,
        interpolation: int = cv2.INTER_LINEAR,
        fixed_point: bool = True,
    ) -> None:
        cx, cy = check_finite_tuple(center, "center", 2, form="(cx, cy) px")
        geometry = OmniGeometry(
            cx, cy, r_inner, r_outer, mounting_yaw, handedness, elevation_inner, elevation_outer
        )
        self._init(geometry, width, theta0, height, interpolation, fixed_point)

    @classmethod
    def from_geometry(
        cls,
        geometry: OmniGeometry,
        width: int,
        theta0: float = 0.0,
        *,
        height: int | None = None,
        interpolation: int = cv2.INTER_LINEAR,
        fixed_point: bool = True,
    ) -> Unwarper:
        """An unwarper for an existing :class:`OmniGeometry`."""
        self = cls.__new__(cls)
        self._init(geometry, width, theta0, height, interpolation, fixed_point)
        return self

    @classmethod
    def from_ocam(
        cls,
        model: OcamModel,
        width: int,
        theta0: float = 0.0,
        *,
        height: int | None = None,
        elevation_range: tuple[float, float] | None = None,
        mounting_yaw: float = 0.0,
        handedness: int = 1,
        interpolation: int = cv2.INTER_LINEAR,
        fixed_point: bool = True,
    ) -> Unwarper:
        """An elevation-correct unwarper for an OCamCalib model: row ``v`` is elevation
        ``e(v)``, linear from ``elevation_range[1]`` (top row) to ``elevation_range[0]``
        (bottom row); columns and bearings exactly as for the constructor.

        Args:
            model: the camera, in the pixel coordinates of the frames to unwarp (see
                :meth:`OcamModel.for_image_size`).
            width, theta0, mounting_yaw, handedness, interpolation, fixed_point: as for the
                constructor; image angles are measured in the model's sensor plane.
            height: panorama rows (>= 2); default one row per radial pixel of the ring.
            elevation_range: ``(lowest, highest)`` elevation, rad, with lowest < highest,
                both in (-pi/2, pi/2); default the elevations of the model's ROI radii.

        Raises:
            ConfigurationError: a value is out of range, or the model has no ROI radii and no
                ``elevation_range`` is given; the message names the value.
        """
        check_instance(model, "model", OcamModel)
        if elevation_range is None:
            if model.roi is None:
                raise ConfigurationError(
                    f"elevation_range is needed: {model.source} gives no ROI radii"
                )
            e_lo, e_hi = (float(x) for x in model.elevation_of_radius(model.roi))
        else:
            try:
                lo, hi = elevation_range
            except (TypeError, ValueError):
                raise ConfigurationError(
                    f"elevation_range must be a pair (lowest, highest) in rad, got "
                    f"{elevation_range!r}"
                ) from None
            e_lo = check_finite(lo, "elevation_range[0]")
            e_hi = check_finite(hi, "elevation_range[1]")
            if not -math.pi / 2 < e_lo < e_hi < math.pi / 2:
                raise ConfigurationError(
                    f"elevation_range must satisfy -pi/2 < lowest < highest < pi/2 rad, got "
                    f"{elevation_range!r}"
                )
        r_in, r_out = (float(x) for x in model.radius_of_elevation([e_lo, e_hi]))
        if not (math.isfinite(r_in) and math.isfinite(r_out)):
            raise ConfigurationError(
                f"elevation_range {(e_lo, e_hi)!r} rad leaves the field of view of "
                f"{model.source}"
            )
        cu, cv = model.center
        geometry = OmniGeometry(cu, cv, r_in, r_out, mounting_yaw, handedness, e_lo, e_hi)
        self = cls.__new__(cls)
        self._init(geometry, width, theta0, height, interpolation, fixed_point, model)
        return self

    def _init(
        self,
        geometry: OmniGeometry,
        width: int,
        theta0: float,
        height: int | None,
        interpolation: int,
        fixed_point: bool,
        ocam: OcamModel | None = None,
    ) -> None:
        check_instance(geometry, "geometry", OmniGeometry)
        width = check_int(width, "width", min=8, max=MAX_SIDE)
        if height is None:
            ring = geometry.r_outer - geometry.r_inner
            if ring > MAX_SIDE:
                raise ConfigurationError(
                    f"height (default: one row per radial pixel) would be {ring:.0f} px for the "
                    f"ring r = {geometry.r_inner:g} .. {geometry.r_outer:g} px; at most "
                    f"{MAX_SIDE} rows: pass a smaller ring or a height"
                )
            height = max(2, round(ring))
        height = check_int(height, "height", min=2, max=MAX_SIDE)
        if width * height > MAX_PIXELS:
            raise ConfigurationError(
                f"a {width}x{height} panorama has {width * height} px, more than the "
                f"{MAX_PIXELS} px allowed (its maps would take {width * height * 14 / 2**30:.1f} "
                f"GiB): use a smaller width or height"
            )
        if interpolation not in _INTERPOLATIONS:
            raise ConfigurationError(
                f"interpolation must be one of cv2.INTER_NEAREST/LINEAR/CUBIC/LANCZOS4, "
                f"got {interpolation!r}"
            )
        self.geometry = geometry
        #: The OCamCalib model of an elevation-correct unwarper, else None (linear radii).
        self.ocam: OcamModel | None = ocam
        self.width = int(width)
        self.height = int(height)
        self.theta0 = check_finite(theta0, "theta0")
        self.interpolation = int(interpolation)
        self.fixed_point = check_bool(fixed_point, "fixed_point")
        map_x, map_y = self._build_maps()
        self.map_x: npt.NDArray[np.float32] = map_x
        self.map_y: npt.NDArray[np.float32] = map_y
        if self.fixed_point:
            m1, m2 = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
            self._maps: tuple[np.ndarray, np.ndarray] = (m1, m2)
        else:
            self._maps = (map_x, map_y)

    # -- maps ------------------------------------------------------------------------
    def column_angles(self) -> FloatArray:
        """Image angle of every column, rad (not wrapped)."""
        u = np.arange(self.width, dtype=np.float64)
        out: FloatArray = self.theta0 + self.geometry.handedness * _TWO_PI * u / self.width
        return out

    def row_elevations(self) -> FloatArray:
        """Elevation of every row, rad (elevation_outer at row 0 down to elevation_inner)."""
        g = self.geometry
        v = np.arange(self.height, dtype=np.float64)
        out: FloatArray = g.elevation_outer - (g.elevation_outer - g.elevation_inner) * v / (
            self.height - 1
        )
        return out

    def row_radii(self) -> FloatArray:
        """Image radius of every row, px (r_outer at row 0 down to r_inner); for an OCamCalib
        unwarper the sensor-plane radius of each row's elevation."""
        if self.ocam is not None:
            return self.ocam.radius_of_elevation(self.row_elevations())
        g = self.geometry
        v = np.arange(self.height, dtype=np.float64)
        out: FloatArray = g.r_outer - (g.r_outer - g.r_inner) * v / (self.height - 1)
        return out

    def _build_maps(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        a = self.column_angles()
        r = self.row_radii()
        su = r[:, None] * np.cos(a)[None, :]
        sv = r[:, None] * np.sin(a)[None, :]
        if self.ocam is not None:
            x, y = self.ocam.sensor_to_pixel(su, sv)
        else:
            x, y = self.geometry.cx + su, self.geometry.cy + sv
        return x.astype(np.float32), y.astype(np.float32)

    # -- per frame -------------------------------------------------------------------
    def unwarp(self, image: np.ndarray | Image) -> np.ndarray:
        """The ``(height, width[, C])`` panorama of a catadioptric image.

        Args:
            image: an (H, W) or (H, W, C) array of any OpenCV-supported dtype, or an
                :class:`~mssr.messages.Image`. Pixels of the ring outside the image are 0.
        """
        data = image.data if isinstance(image, Image) else image
        if not isinstance(data, np.ndarray) or data.ndim not in (2, 3) or data.size == 0:
            shape = getattr(data, "shape", None)
            raise ConfigurationError(
                f"image must be a non-empty (H, W) or (H, W, C) array, got shape {shape!r}"
            )
        if data.ndim == 3 and data.shape[2] > 4:
            raise ConfigurationError(f"image has {data.shape[2]} channels; at most 4 allowed")
        out: np.ndarray = cv2.remap(
            data, self._maps[0], self._maps[1], self.interpolation,
            borderMode=cv2.BORDER_CONSTANT, borderValue=0,
        )
        return out

    __call__ = unwarp

    # -- columns <-> bearings --------------------------------------------------------------
    @property
    def bearing0(self) -> float:
        """Robot-frame bearing of column 0, rad."""
        g = self.geometry
        return wrap_angle(g.mounting_yaw - g.handedness * self.theta0)

    def bearing_of_column(self, u: float) -> float:
        """Robot-frame bearing (REP-103, rad in (-pi, pi]) of the (fractional) column ``u``.

        Bearing falls by ``2 pi / width`` per column; 0 is robot forward.
        """
        return wrap_angle(self.bearing0 - _TWO_PI * float(u) / self.width)

    def bearings_of_columns(self, u: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`bearing_of_column`."""
        cols = np.asarray(u, dtype=np.float64)
        return wrap_angles(self.bearing0 - _TWO_PI * cols / self.width)

    def column_of_bearing(self, bearing: float) -> float:
        """The fractional column in ``[0, width)`` at which ``bearing`` (rad) appears."""
        b = check_finite(bearing, "bearing")
        u = ((self.bearing0 - b) / _TWO_PI * self.width) % self.width
        return float(u) if u < self.width else 0.0

    def radius_of_row(self, v: float) -> float:
        """Image radius (px) sampled by the (fractional) row ``v`` (sensor-plane radius for an
        OCamCalib unwarper)."""
        if self.ocam is not None:
            return float(self.ocam.radius_of_elevation(self.elevation_of_row(v)))
        g = self.geometry
        return g.r_outer - (g.r_outer - g.r_inner) * float(v) / (self.height - 1)

    def row_of_radius(self, radius: float) -> float:
        """The fractional row sampling image radius ``radius`` (px)."""
        if self.ocam is not None:
            return self.row_of_elevation(float(self.ocam.elevation_of_radius(float(radius))))
        g = self.geometry
        return (g.r_outer - float(radius)) / (g.r_outer - g.r_inner) * (self.height - 1)

    def elevation_of_row(self, v: float) -> float:
        """Elevation (rad) of the scene points in the (fractional) row ``v``.

        Linear in ``v`` from ``elevation_outer`` (row 0) to ``elevation_inner`` (last row);
        exact for an OCamCalib unwarper, the linear model's assumption otherwise.
        """
        g = self.geometry
        return g.elevation_outer - (g.elevation_outer - g.elevation_inner) * float(v) / (
            self.height - 1
        )

    def row_of_elevation(self, elevation: float) -> float:
        """The fractional row at which scene points of ``elevation`` (rad) appear (may lie
        outside ``[0, height - 1]``)."""
        e = check_finite(elevation, "elevation")
        g = self.geometry
        return (g.elevation_outer - e) / (g.elevation_outer - g.elevation_inner) * (
            self.height - 1
        )

    def __repr__(self) -> str:
        g = self.geometry
        if self.ocam is not None:
            return (
                f"Unwarper.from_ocam({self.ocam.source!r}, width={self.width}, "
                f"theta0={self.theta0:g}, height={self.height}, elevation_range="
                f"({g.elevation_inner:g}, {g.elevation_outer:g}), "
                f"mounting_yaw={g.mounting_yaw:g}, handedness={g.handedness})"
            )
        return (
            f"Unwarper(center=({g.cx:g}, {g.cy:g}), r_inner={g.r_inner:g}, "
            f"r_outer={g.r_outer:g}, width={self.width}, theta0={self.theta0:g}, "
            f"height={self.height}, mounting_yaw={g.mounting_yaw:g}, "
            f"handedness={g.handedness})"
        )
