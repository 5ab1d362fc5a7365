"""Scaramuzza's OCamCalib omnidirectional camera model, read from a ``calib_results.txt``.

The model (D. Scaramuzza, A. Martinelli, R. Siegwart, "A Toolbox for Easily Calibrating
Omnidirectional Cameras", IROS 2006) treats a catadioptric or fisheye camera as one central
projection. A pixel is first taken to the *sensor plane* by removing the centre and a small
affine distortion, then lifted to a ray whose third component is a polynomial of the radius:

* pixel -> sensor plane (OCamCalib writes pixels as (row, column) and calls them (x, y))::

      [row - xc]   [c  d] [x']
      [col - yc] = [e  1] [y']

* sensor plane -> ray: ``rho = hypot(x', y')``, ray ``(x', y', f(rho))`` with
  ``f(rho) = a0 + a1 rho + a2 rho^2 + ...`` (the file's *direct* polynomial ``ss``);
* ray -> sensor plane: ``theta = atan2(z, hypot(x, y))``, ``rho = g(theta)`` with the file's
  *inverse* polynomial ``invpol`` (``g(theta) = p0 + p1 theta + ...``), then
  ``(x', y') = rho (x, y) / hypot(x, y)`` and the affine map back to pixels.

``invpol`` is a least-squares fit of the inverse of ``f``, good to a few thousandths of a pixel
inside the calibrated image. :meth:`OcamModel.world2cam` uses it as the start of a Newton
solve of ``f`` (unless ``refine=False``), so that ``world2cam`` inverts ``cam2world`` exactly.

Conventions of this module:

* Pixels are **(u, v) = (column, row)**, 0 at the centre of the first pixel (OCamCalib's
  "C convention", and OpenCV's), in the coordinates of the *full* camera frame: the file's
  centre is moved by ``crop_offset`` when the calibration was made on a crop.
* Rays are unit vectors in the camera's **optical frame** (as a ROS ``*_optical`` frame):
  x along +u (image right), y along +v (image down), z = x cross y, which is the viewing
  direction of the centre pixel. From OCamCalib's own ray frame (x along rows, y along
  columns, z) this is ``(x, y, z)_optical = (y, x, -z)_ocam`` (:data:`OCAM_TO_OPTICAL`, a
  proper rotation); OCamCalib's ``a0`` is negative, so the centre pixel's ray is its ``-z``.
* **Elevation** is OCamCalib's ``theta``: the angle of a ray above the plane perpendicular to
  the mirror axis, counted positive *away from* the centre pixel's view. For the usual rig (a
  camera below its mirror, axis vertical) the centre pixel sees the camera itself, below, so a
  positive elevation is above the horizontal plane through the viewpoint. In the optical frame
  ``elevation = asin(-z)``; the centre maps to ``-pi/2``.
* The **image angle** of a ray is ``atan2(y, x)`` in the optical frame, i.e. measured in the
  sensor plane from +u towards +v (clockwise on screen), the same angle ``alpha`` that
  :class:`~mssr.drivers.omnicam.geometry.OmniGeometry` turns into robot bearings.

Angles in radians, lengths in pixels.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numpy.polynomial import polynomial as npoly

from mssr.errors import ConfigurationError

__all__ = ["OCAM_TO_OPTICAL", "OcamModel"]

FloatArray = npt.NDArray[np.float64]

#: Rotation taking OCamCalib ray coordinates (x along rows, y along columns, z) to this
#: library's optical frame (x along columns, y along rows, z the centre pixel's view):
#: ``ray_optical = OCAM_TO_OPTICAL @ ray_ocam``. It is its own inverse.
OCAM_TO_OPTICAL: FloatArray = np.array(
    [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], dtype=np.float64
)
OCAM_TO_OPTICAL.setflags(write=False)

# Comment keywords naming the sections of calib_results.txt (the toolbox's export writes the
# first five; the ROI and crop lines are written by some tools, e.g. pyomniunwarp).
# A comment names the section of the data line after it; keywords match whole words
# ("directory" is not "direct"; "cropped" is "crop").
_SECTION_KEYWORDS = tuple(
    (re.compile(pattern), section)
    for pattern, section in (
        (r"\bdirect\b", "ss"),
        (r"\binverse\b", "invpol"),
        (r"\baffine\b", "affine"),
        (r"\bimage size\b", "size"),
        (r"\bcent(?:er|re)\b", "center"),
        (r"\broi\b", "roi"),
        (r"\bcrop(?:ped|ping)?\b", "crop"),
    )
)
_ORDER = ("ss", "invpol", "center", "affine", "size", "roi", "crop")
_REQUIRED = ("ss", "invpol", "center", "affine", "size")
_TITLES = {
    "ss": "direct polynomial (ss)",
    "invpol": "inverse polynomial (invpol)",
    "center": "centre (row, column)",
    "affine": "affine parameters (c, d, e)",
    "size": "image size (height, width)",
    "roi": "ROI radii (max, min)",
    "crop": "cropped pixels (left, right)",
}
# Largest disagreement between invpol and the inverse of ss accepted inside the image, px.
_INVPOL_TOLERANCE = 1.0


def _err(source: str, msg: str, line: int | None = None) -> ConfigurationError:
    where = f"{source}, line {line}" if line is not None else source
    return ConfigurationError(f"{where}: {msg}")


@dataclass(frozen=True, slots=True)
class OcamModel:
    """An OCamCalib camera model, with the library's (u, v) pixel and optical-ray conventions.

    Usually made by :meth:`from_file` or :meth:`parse`. The fields keep the file's own
    conventions; the methods take and return library conventions (see the module docstring).

    Attributes:
        ss: direct polynomial ``a0, a1, ...`` (ascending powers of rho in px; ``a0 < 0``).
        invpol: inverse polynomial ``p0, p1, ...`` (ascending powers of theta in rad; px).
        center_row, center_col: optical centre in the calibrated image, px, from 0 (the file's
            "row" and "column"; OCamCalib's ``xc`` and ``yc``).
        c, d, e: affine parameters (``[row, col] - centre = [[c, d], [e, 1]] [x', y']``).
        height, width: size of the calibrated image, px.
        roi: ``(r_min, r_max)``, the usable ring's radii in px if the file gives them (its
            "ROI max min radius" line, written max first).
        crop: ``(left, right)``, px cut off the camera frame before calibration, if the file
            says so (its "left right cropped pixel" line).
        crop_offset: ``(du, dv)`` px added to calibrated-image coordinates to get full-frame
            ones; :meth:`from_file` uses ``(left, 0)`` from the crop line by default.
        frame_size: ``(width, height)`` px of the frame the (u, v) coordinates refer to;
            default: the calibrated image placed at ``crop_offset``, plus the file's right crop
            when the offset is the file's own. Never None once constructed.
        source: where the model came from (named in error messages).

    Raises:
        ConfigurationError: a value is missing, not finite or inconsistent (``a0 >= 0``, a
            singular affine matrix, a centre outside the image, ``invpol`` not inverting
            ``ss``); the message names the source and the value.
    """

    ss: tuple[float, ...]
    invpol: tuple[float, ...]
    center_row: float
    center_col: float
    c: float
    d: float
    e: float
    height: int
    width: int
    roi: tuple[float, float] | None = None
    crop: tuple[float, float] | None = None
    crop_offset: tuple[float, float] = (0.0, 0.0)
    frame_size: tuple[int, int] | None = None
    source: str = "<OcamModel>"
    _dss: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        src = self.source

        def finite(name: str, value: object) -> float:
            try:
                v = float(value)  # type: ignore[arg-type]
            except (TypeError, ValueError):
                raise _err(src, f"{name} must be a number, got {value!r}") from None
            if not math.isfinite(v):
                raise _err(src, f"{name} must be finite, got {value!r}")
            return v

        for name in ("ss", "invpol"):
            coeffs = getattr(self, name)
            if not isinstance(coeffs, tuple | list | np.ndarray) or len(coeffs) == 0:
                raise _err(src, f"{name} must be a non-empty sequence of numbers, got {coeffs!r}")
            vals = tuple(finite(f"{name}[{i}]", v) for i, v in enumerate(coeffs))
            object.__setattr__(self, name, vals)
        if self.ss[0] >= 0.0:
            raise _err(
                src, f"ss[0] (a0) must be negative (OCamCalib's convention: the centre pixel "
                f"looks along -z), got {self.ss[0]!r}"
            )
        for name in ("center_row", "center_col", "c", "d", "e"):
            object.__setattr__(self, name, finite(name, getattr(self, name)))
        if abs(self.c - self.d * self.e) < 1e-9:
            raise _err(
                src, f"affine matrix [[c, d], [e, 1]] is singular: c={self.c!r}, d={self.d!r}, "
                f"e={self.e!r}"
            )
        for name in ("height", "width"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 2:
                raise _err(src, f"image {name} must be an integer >= 2 px, got {v!r}")
            object.__setattr__(self, name, int(v))
        if not (0.0 <= self.center_row <= self.height - 1):
            raise _err(
                src, f"centre row {self.center_row!r} lies outside the image "
                f"(height {self.height})"
            )
        if not (0.0 <= self.center_col <= self.width - 1):
            raise _err(
                src, f"centre column {self.center_col!r} lies outside the image "
                f"(width {self.width})"
            )
        if self.roi is not None:
            r_min, r_max = (finite("ROI radius", v) for v in self.roi)
            if not 0.0 < r_min < r_max:
                raise _err(
                    src, f"ROI radii must satisfy 0 < min < max, got min={r_min!r}, "
                    f"max={r_max!r}"
                )
            object.__setattr__(self, "roi", (r_min, r_max))
        if self.crop is not None:
            left, right = (finite("cropped pixels", v) for v in self.crop)
            if left < 0 or right < 0:
                raise _err(
                    src, f"cropped pixels must be >= 0, got left={left!r}, right={right!r}"
                )
            object.__setattr__(self, "crop", (left, right))
        ou, ov = (finite("crop_offset", v) for v in self.crop_offset)
        object.__setattr__(self, "crop_offset", (ou, ov))
        if self.frame_size is None:
            extra = self.crop[1] if self.crop is not None and ou == self.crop[0] else 0.0
            size = (round(ou + self.width + extra), round(ov + self.height))
            object.__setattr__(self, "frame_size", size)
        else:
            try:
                fw, fh = self.frame_size
            except (TypeError, ValueError):
                raise _err(
                    src, f"frame_size must be a pair (width, height), got {self.frame_size!r}"
                ) from None
            for name, v in (("width", fw), ("height", fh)):
                if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 2:
                    raise _err(src, f"frame_size {name} must be an integer >= 2 px, got {v!r}")
            object.__setattr__(self, "frame_size", (int(fw), int(fh)))
        object.__setattr__(self, "_dss", tuple(npoly.polyder(np.asarray(self.ss))) or (0.0,))
        self._check_invpol()

    def _check_invpol(self) -> None:
        # invpol must invert ss inside the calibrated image: catches swapped or cut lines.
        corners = np.array([[0, 0], [0, self.height - 1], [self.width - 1, 0],
                            [self.width - 1, self.height - 1]], dtype=np.float64)
        d = corners - np.array([self.center_col, self.center_row])
        r_max = float(np.hypot(d[:, 0], d[:, 1]).max())
        rho = np.linspace(0.0, r_max, 64)
        theta = self.elevation_of_radius(rho)
        back = npoly.polyval(theta, np.asarray(self.invpol))
        worst = int(np.argmax(np.abs(back - rho)))
        if not abs(back[worst] - rho[worst]) <= _INVPOL_TOLERANCE:
            raise _err(
                self.source, f"invpol does not invert ss: at radius {rho[worst]:.1f} px it gives "
                f"{back[worst]:.3f} px (the polynomial lines may be swapped or cut short)"
            )

    # -- reading ---------------------------------------------------------------------------
    @classmethod
    def from_file(
        cls,
        path: str | Path,
        *,
        crop_offset: tuple[float, float] | None = None,
        frame_size: tuple[int, int] | None = None,
    ) -> OcamModel:
        """Read an OCamCalib ``calib_results.txt``.

        Args:
            path: the file.
            crop_offset: ``(du, dv)`` px from calibrated-image to full-frame coordinates;
                default ``(left, 0)`` from the file's "left right cropped pixel" line, or
                ``(0, 0)`` when it has none. Pass ``(0, 0)`` to work in the cropped image.
            frame_size: ``(width, height)`` px of the full frame (see the class docstring).

        Raises:
            ConfigurationError: the file is missing or malformed; the message names the file,
                the line and the bad value.
        """
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8", errors="strict")
        except FileNotFoundError:
            raise ConfigurationError(f"OCamCalib file {str(p)!r} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigurationError(f"cannot read OCamCalib file {str(p)!r}: {exc}") from None
        return cls.parse(text, source=str(p), crop_offset=crop_offset, frame_size=frame_size)

    @classmethod
    def parse(
        cls,
        text: str,
        *,
        source: str = "<string>",
        crop_offset: tuple[float, float] | None = None,
        frame_size: tuple[int, int] | None = None,
    ) -> OcamModel:
        """Parse the text of a ``calib_results.txt`` (see :meth:`from_file`).

        Lines starting with ``#`` are comments and blank lines are skipped. The data lines
        are, in order: the direct polynomial (a count, then that many coefficients), the
        inverse polynomial (likewise), the centre "row column", the affine "c d e", the image
        size "height width", and optionally the ROI radii "max min" and the cropped pixels
        "left right". A data line is assigned by its preceding comment when that names the
        section, otherwise by position.
        """
        sections: dict[str, tuple[int, list[str]]] = {}
        pending: str | None = None
        for lineno, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line:
                continue
            if line.startswith("#"):
                low = line.lower()
                pending = next((s for k, s in _SECTION_KEYWORDS if k.search(low)), None)
                continue
            name = pending
            if name is not None and name in sections:
                raise _err(
                    source, f"a second {_TITLES[name]} line (the first is line "
                    f"{sections[name][0]})", lineno
                )
            if name is None:
                name = next((s for s in _ORDER if s not in sections), None)
                if name is None:
                    raise _err(source, f"unexpected extra data {line!r}", lineno)
            pending = None
            sections[name] = (lineno, line.split())
        for name in _REQUIRED:
            if name not in sections:
                raise _err(source, f"the {_TITLES[name]} line is missing")

        def number(name: str, lineno: int, token: str) -> float:
            try:
                v = float(token)
            except ValueError:
                raise _err(
                    source, f"{_TITLES[name]}: {token!r} is not a number", lineno
                ) from None
            if not math.isfinite(v):
                raise _err(source, f"{_TITLES[name]}: {token!r} is not finite", lineno)
            return v

        def values(name: str, count: int | None = None) -> tuple[int, list[float]]:
            lineno, tokens = sections[name]
            vals = [number(name, lineno, t) for t in tokens]
            if count is not None and len(vals) != count:
                raise _err(
                    source, f"{_TITLES[name]}: expected {count} numbers, got {len(vals)} "
                    f"({' '.join(tokens)!r})", lineno
                )
            return lineno, vals

        def poly(name: str) -> tuple[float, ...]:
            lineno, vals = values(name)
            n = vals[0]
            if n != int(n) or n < 1:
                raise _err(
                    source, f"{_TITLES[name]}: the first number is the coefficient count and "
                    f"must be a positive integer, got {sections[name][1][0]!r}", lineno
                )
            if len(vals) - 1 != int(n):
                raise _err(
                    source, f"{_TITLES[name]}: the count says {int(n)} coefficients but "
                    f"{len(vals) - 1} follow", lineno
                )
            return tuple(vals[1:])

        def integer(name: str, lineno: int, v: float, what: str) -> int:
            if v != int(v) or v < 2:
                raise _err(
                    source, f"{_TITLES[name]}: {what} must be an integer >= 2 px, got {v!r}",
                    lineno
                )
            return int(v)

        ss = poly("ss")
        invpol = poly("invpol")
        _, (row, col) = values("center", 2)
        _, (c, d, e) = values("affine", 3)
        lineno, (h, w) = values("size", 2)
        height = integer("size", lineno, h, "height")
        width = integer("size", lineno, w, "width")
        roi: tuple[float, float] | None = None
        if "roi" in sections:
            lineno, (r_max, r_min) = values("roi", 2)
            if not 0.0 < r_min < r_max:
                raise _err(
                    source, f"{_TITLES['roi']}: need max > min > 0, got max={r_max!r}, "
                    f"min={r_min!r}", lineno
                )
            roi = (r_min, r_max)
        crop: tuple[float, float] | None = None
        if "crop" in sections:
            lineno, (left, right) = values("crop", 2)
            if left < 0 or right < 0:
                raise _err(
                    source, f"{_TITLES['crop']}: must be >= 0, got left={left!r}, "
                    f"right={right!r}", lineno
                )
            crop = (left, right)
        if crop_offset is None:
            crop_offset = (crop[0], 0.0) if crop is not None else (0.0, 0.0)
        else:
            try:
                ou, ov = crop_offset
            except (TypeError, ValueError):
                raise ConfigurationError(
                    f"crop_offset must be a pair (du, dv), got {crop_offset!r}"
                ) from None
            crop_offset = (ou, ov)
        return cls(
            ss, invpol, row, col, c, d, e, height, width, roi=roi, crop=crop,
            crop_offset=crop_offset, frame_size=frame_size, source=source,
        )

    # -- derived ---------------------------------------------------------------------------
    @property
    def center(self) -> tuple[float, float]:
        """Optical centre ``(u, v)`` in full-frame pixels (column, row)."""
        return (self.center_col + self.crop_offset[0], self.center_row + self.crop_offset[1])

    def scaled(self, factor: float) -> OcamModel:
        """The same camera for frames resized by ``factor`` (as ``cv2.resize`` does).

        Pixel centres map as ``u' = factor (u + 0.5) - 0.5``; the direct polynomial becomes
        ``a_i factor^(1 - i)``, the inverse one ``factor p_i``; the affine part is unchanged.
        """
        s = float(factor)
        if not (math.isfinite(s) and s > 0):
            raise ConfigurationError(f"scale factor must be a positive number, got {factor!r}")
        fw, fh = self.frame_size or (self.width, self.height)
        return OcamModel(
            tuple(a * s ** (1 - i) for i, a in enumerate(self.ss)),
            tuple(p * s for p in self.invpol),
            s * (self.center_row + 0.5) - 0.5,
            s * (self.center_col + 0.5) - 0.5,
            self.c, self.d, self.e,
            max(2, round(s * self.height)), max(2, round(s * self.width)),
            roi=None if self.roi is None else (s * self.roi[0], s * self.roi[1]),
            crop=None if self.crop is None else (s * self.crop[0], s * self.crop[1]),
            crop_offset=(s * self.crop_offset[0], s * self.crop_offset[1]),
            frame_size=(round(s * fw), round(s * fh)),
            source=f"{self.source} (scaled by {s:g})",
        )

    def for_image_size(self, width: int, height: int) -> OcamModel:
        """This model for frames of ``width`` x ``height`` px: itself when they are
        :attr:`frame_size`, else :meth:`scaled` when they are a uniformly resized frame.

        Raises:
            ConfigurationError: the size is not a uniform resize of :attr:`frame_size`.
        """
        fw, fh = self.frame_size or (self.width, self.height)
        if (width, height) == (fw, fh):
            return self
        s = width / fw
        if width <= 0 or height <= 0 or abs(s * fh - height) > 1.0:
            raise ConfigurationError(
                f"image is {width}x{height} px but {self.source} describes {fw}x{fh} px frames "
                f"(and the size is not a uniform resize of that)"
            )
        return self.scaled(s)

    # -- pixel <-> sensor plane ------------------------------------------------------------
    def pixel_to_sensor(
        self, u: npt.ArrayLike, v: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Sensor-plane coordinates ``(su, sv)`` (px, along +u and +v) of pixels ``(u, v)``:
        the centre and the affine part removed."""
        cu, cv = self.center
        du = np.asarray(u, dtype=np.float64) - cu
        dv = np.asarray(v, dtype=np.float64) - cv
        det = self.c - self.d * self.e
        # [dv, du] = [[c, d], [e, 1]] [sv, su]  (rows first, as OCamCalib writes it).
        sv = (dv - self.d * du) / det
        su = (self.c * du - self.e * dv) / det
        return su, sv

    def sensor_to_pixel(
        self, su: npt.ArrayLike, sv: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Pixels ``(u, v)`` of sensor-plane coordinates ``(su, sv)`` (px)."""
        cu, cv = self.center
        su_ = np.asarray(su, dtype=np.float64)
        sv_ = np.asarray(sv, dtype=np.float64)
        u = self.e * sv_ + su_ + cu
        v = self.c * sv_ + self.d * su_ + cv
        return u, v

    # -- radius <-> elevation --------------------------------------------------------------
    def elevation_of_radius(self, radius: npt.ArrayLike) -> FloatArray:
        """Elevation (rad) of the rays at sensor-plane ``radius`` (px, >= 0).

        ``atan2(f(rho), rho)``: ``-pi/2`` at the centre.
        """
        rho = np.asarray(radius, dtype=np.float64)
        out: FloatArray = np.arctan2(npoly.polyval(rho, np.asarray(self.ss)), rho)
        return out

    def radius_of_elevation(self, elevation: npt.ArrayLike, *, refine: bool = True) -> FloatArray:
        """Sensor-plane radius (px) of the rays at ``elevation`` (rad, in [-pi/2, pi/2)).

        ``invpol(elevation)``, then (``refine=True``) Newton steps on
        ``f(rho) cos(e) - rho sin(e) = 0`` so that the result inverts
        :meth:`elevation_of_radius` to ~1e-9 px. NaN where the solve does not converge (far
        outside the calibrated field of view).
        """
        theta = np.asarray(elevation, dtype=np.float64)
        rho: FloatArray = npoly.polyval(theta, np.asarray(self.invpol))
        if not refine:
            return rho
        ss = np.asarray(self.ss)
        dss = np.asarray(self._dss)
        ct, st = np.cos(theta), np.sin(theta)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for _ in range(12):
                h = npoly.polyval(rho, ss) * ct - rho * st
                hp = npoly.polyval(rho, dss) * ct - st
                step = h / hp
                rho = rho - step
                if not np.any(np.abs(step) > 1e-10):
                    break
            h = npoly.polyval(rho, ss) * ct - rho * st
            scale = np.abs(npoly.polyval(rho, ss)) + np.abs(rho) + 1.0
            bad = ~(np.abs(h) <= 1e-9 * scale) | (rho < -1e-6)
        out: FloatArray = np.where(bad, np.nan, np.maximum(rho, 0.0))
        return out

    # -- pixels <-> rays -------------------------------------------------------------------
    def cam2world(self, points_uv: npt.ArrayLike) -> FloatArray:
        """Unit rays ``(N, 3)`` in the optical frame of pixels ``(N, 2)`` given as (u, v).

        Raises:
            ConfigurationError: the points are not an (N, 2) array of finite numbers.
        """
        pts = _as_rows(points_uv, 2, "points_uv")
        su, sv = self.pixel_to_sensor(pts[:, 0], pts[:, 1])
        rho = np.hypot(su, sv)
        z = npoly.polyval(rho, np.asarray(self.ss))
        # OCamCalib ray (sv, su, z) -> optical frame (su, sv, -z).
        rays = np.column_stack([su, sv, -z])
        out: FloatArray = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        return out

    def world2cam(self, rays: npt.ArrayLike, *, refine: bool = True) -> FloatArray:
        """Pixels ``(N, 2)`` as (u, v) of rays ``(N, 3)`` in the optical frame (any length).

        ``refine=False`` gives the plain OCamCalib projection through ``invpol``; the default
        refines it to the exact inverse of :meth:`cam2world`. A ray straight against the
        centre pixel's view (``x = y = 0``, ``z < 0``) is not imaged and gives NaN.

        Raises:
            ConfigurationError: the rays are not an (N, 3) array of finite numbers, or one
                is zero.
        """
        r = _as_rows(rays, 3, "rays")
        n = np.hypot(r[:, 0], r[:, 1])
        if np.any((n == 0) & (r[:, 2] == 0)):
            i = int(np.flatnonzero((n == 0) & (r[:, 2] == 0))[0])
            raise ConfigurationError(f"rays[{i}] is the zero vector")
        theta = np.arctan2(-r[:, 2], n)
        rho = self.radius_of_elevation(theta, refine=refine)
        with np.errstate(divide="ignore", invalid="ignore"):
            su = np.where(n > 0, r[:, 0] / n, 0.0) * rho
            sv = np.where(n > 0, r[:, 1] / n, 0.0) * rho
        pole = (n == 0) & (r[:, 2] < 0)
        su = np.where(pole, np.nan, np.where(n > 0, su, 0.0))
        sv = np.where(pole, np.nan, np.where(n > 0, sv, 0.0))
        u, v = self.sensor_to_pixel(su, sv)
        out: FloatArray = np.column_stack([u, v])
        return out

    def __repr__(self) -> str:
        cu, cv = self.center
        return (
            f"OcamModel(source={self.source!r}, center=({cu:g}, {cv:g}), "
            f"frame_size={self.frame_size}, ss={len(self.ss)} coefficients, "
            f"invpol={len(self.invpol)} coefficients, roi={self.roi})"
        )


def _as_rows(values: npt.ArrayLike, k: int, name: str) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} must be numbers, got {values!r}") from None
    if arr.ndim == 1 and arr.shape[0] == k:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != k:
        raise ConfigurationError(f"{name} must have shape (N, {k}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise ConfigurationError(f"{name}[{i}] = {arr[i].tolist()} is not finite")
    return arr
