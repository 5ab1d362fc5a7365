"""Find the mirror centre and a usable ring in a catadioptric image.

Method (no user input needed beyond the image):

1. a coarse circle candidate list from OpenCV's Hough gradient transform on a 1/4-scale,
   blurred grey image;
2. for each candidate, radial profiles are sampled along 360 rays; on each ray the strongest
   bright-to-dark step (outwards) near the candidate radius is the rim point; an algebraic
   (Kasa) least-squares circle is fitted to those points with outlier rejection, and the band
   is narrowed and the fit repeated;
3. the candidate whose fitted rim is supported by most rays wins;
4. the inner edge of the ring is the camera's own dark reflection: the strongest dark-to-bright
   step outwards between 10 % and 70 % of the rim radius, fitted the same way.

The centre is that of the rim circle. OCamCalib's optical centre can differ by ~1 % of the
radius when the camera is slightly tilted; for bearings that error is small near the ring's
middle, and an OCamCalib centre can be passed to :class:`Unwarper` instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError
from mssr.messages import Image

__all__ = ["CalibrationError", "MirrorCalibration", "find_mirror"]

FloatArray = npt.NDArray[np.float64]


class CalibrationError(ConfigurationError):
    """The mirror could not be found in the image."""


@dataclass(frozen=True, slots=True)
class MirrorCalibration:
    """Result of :func:`find_mirror`.

    Attributes:
        cx, cy: mirror centre, px.
        rim_radius: radius of the mirror's outer rim, px.
        inner_radius: radius of the camera's own reflection (the dark central disc), px.
        r_inner: suggested inner radius of the usable ring, px.
        r_outer: suggested outer radius of the usable ring, px.
        rim_support: fraction of the rays inside the image along which the rim edge was
            found and the mirror side is brighter than the outside by 10 % of the image's
            dynamic range.
        rim_residual: median distance of the rim points from the fitted circle, px.
    """

    cx: float
    cy: float
    rim_radius: float
    inner_radius: float
    r_inner: float
    r_outer: float
    rim_support: float
    rim_residual: float

    @property
    def center(self) -> tuple[float, float]:
        """(cx, cy), px."""
        return (self.cx, self.cy)


def _fit_circle(x: FloatArray, y: FloatArray) -> tuple[float, float, float]:
    """Kasa algebraic least-squares circle through points (x, y)."""
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + cx * cx + cy * cy
    return float(cx), float(cy), float(math.sqrt(r2)) if r2 > 0 else 0.0


@dataclass(frozen=True, slots=True)
class _Fit:
    cx: float
    cy: float
    r: float
    support: float
    residual: float
    n: int


def _ray_edges(
    grey: np.ndarray, cx: float, cy: float, r_lo: float, r_hi: float, sign: float,
    n_rays: int,
) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Strongest step of the wanted sign along each ray; (angles, radii, strengths, valid)."""
    th = np.linspace(0.0, 2.0 * math.pi, n_rays, endpoint=False)
    rs = np.arange(max(r_lo, 1.0), r_hi, 1.0)
    if rs.size < 5:
        return th, np.zeros(n_rays), np.zeros(n_rays), np.zeros(n_rays, dtype=bool)
    X = (cx + rs[None, :] * np.cos(th)[:, None]).astype(np.float32)
    Y = (cy + rs[None, :] * np.sin(th)[:, None]).astype(np.float32)
    x_max, y_max = grey.shape[1] - 2, grey.shape[0] - 2
    inside = (X >= 1) & (x_max > X) & (Y >= 1) & (y_max > Y)
    prof = cv2.remap(grey, X, Y, cv2.INTER_LINEAR).astype(np.float64)
    d = np.gradient(prof, axis=1) * sign
    d[~inside] = 0.0
    d[:, :2] = 0.0
    d[:, -2:] = 0.0
    k = d.argmax(axis=1)
    strength = d[np.arange(n_rays), k]
    valid = inside.all(axis=1)
    return th, rs[k], strength, valid


def _contrast_support(
    grey: np.ndarray, cx: float, cy: float, r: float, sign: float, min_contrast: float,
    n_rays: int = 360,
) -> float:
    """Fraction of in-image rays whose mean grey just inside the circle exceeds (sign -1)
    or falls short of (sign +1) the mean just outside by ``min_contrast``."""
    th = np.linspace(0.0, 2.0 * math.pi, n_rays, endpoint=False)
    d_in = np.linspace(0.03, 0.10, 6) * r + 1.0
    rs = np.concatenate([r - d_in, r + d_in])
    X = (cx + rs[None, :] * np.cos(th)[:, None]).astype(np.float32)
    Y = (cy + rs[None, :] * np.sin(th)[:, None]).astype(np.float32)
    x_max, y_max = grey.shape[1] - 1, grey.shape[0] - 1
    valid = ((X >= 0) & (x_max >= X) & (Y >= 0) & (y_max >= Y)).all(axis=1)
    if valid.sum() < 12:
        return 0.0
    prof = cv2.remap(grey, X, Y, cv2.INTER_LINEAR).astype(np.float64)[valid]
    k = d_in.size
    contrast = (prof[:, :k].mean(axis=1) - prof[:, k:].mean(axis=1)) * -sign
    return float((contrast >= min_contrast).mean())


def _refine(
    grey: np.ndarray, cx: float, cy: float, r: float, *, band: float, sign: float,
    min_step: float, min_contrast: float, n_rays: int = 360, iterations: int = 4,
) -> _Fit | None:
    fit: _Fit | None = None
    for _ in range(iterations):
        th, rr, s, valid = _ray_edges(grey, cx, cy, r * (1 - band), r * (1 + band), sign, n_rays)
        n_valid = int(valid.sum())
        if n_valid < 12:
            return None
        ok = valid & (s >= min_step)
        x = cx + rr[ok] * np.cos(th[ok])
        y = cy + rr[ok] * np.sin(th[ok])
        if x.size < 12:
            return None
        res = np.zeros(0)
        for _ in range(3):
            ncx, ncy, nr = _fit_circle(x, y)
            res = np.abs(np.hypot(x - ncx, y - ncy) - nr)
            keep = res <= max(2.0, 2.5 * float(np.median(res)))
            if keep.sum() < 12:
                return None
            x, y = x[keep], y[keep]
        ncx, ncy, nr = _fit_circle(x, y)
        res = np.abs(np.hypot(x - ncx, y - ncy) - nr)
        if not (nr > 0 and math.isfinite(ncx) and math.isfinite(ncy)):
            return None
        cx, cy, r = ncx, ncy, nr
        support = min(
            x.size / n_valid, _contrast_support(grey, cx, cy, r, sign, min_contrast)
        )
        fit = _Fit(cx, cy, r, support, float(np.median(res)), int(x.size))
        band = max(0.5 * band, 0.03)
    return fit


def find_mirror(
    image: np.ndarray | Image,
    *,
    radius_range: tuple[float, float] | None = None,
    center_guess: tuple[float, float] | None = None,
    inner_margin: float = 0.03,
    outer_margin: float = 0.08,
    min_support: float = 0.5,
    max_residual: float = 3.0,
) -> MirrorCalibration:
    """Locate the mirror rim and the camera's reflection; suggest a usable ring.

    Args:
        image: a BGR or grey catadioptric image (array or :class:`~mssr.messages.Image`).
        radius_range: (min, max) rim radius to consider, px; default 10 % .. 75 % of the
            image's larger side.
        center_guess: a rough centre, px, tried before the Hough candidates.
        inner_margin: the ring starts this fraction outside the camera's reflection.
        outer_margin: the ring ends this fraction inside the rim (the rim region is blurred
            and shows the mirror's mount).
        min_support: least fraction of in-image rays that must show the rim edge.
        max_residual: largest median distance of rim points from the circle, px.

    Returns:
        The fitted :class:`MirrorCalibration`.

    Raises:
        CalibrationError: no circle with enough support, or no inner disc, was found; the
            message gives the best support and residual seen.
        ConfigurationError: the image or an argument is malformed.
    """
    data = image.data if isinstance(image, Image) else image
    if not isinstance(data, np.ndarray) or data.ndim not in (2, 3) or min(data.shape[:2]) < 32:
        raise ConfigurationError(
            f"image must be an (H, W[, C]) array of at least 32x32 px, got shape "
            f"{getattr(data, 'shape', None)!r}"
        )
    if not (0.0 <= inner_margin < 1.0 and 0.0 <= outer_margin < 1.0):
        raise ConfigurationError(
            f"margins must be fractions in [0, 1), got inner_margin={inner_margin!r}, "
            f"outer_margin={outer_margin!r}"
        )
    g8 = data if data.ndim == 2 else cv2.cvtColor(data[:, :, :3], cv2.COLOR_BGR2GRAY)
    if g8.dtype != np.uint8:
        g8 = cv2.normalize(g8.astype(np.float32), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    h, w = g8.shape
    big = max(h, w)
    r_min, r_max = radius_range if radius_range is not None else (0.1 * big, 0.75 * big)
    if not (0 < r_min < r_max):
        raise ConfigurationError(f"radius_range must satisfy 0 < min < max, got {radius_range!r}")
    grey = cv2.GaussianBlur(g8.astype(np.float32), (0, 0), max(1.0, big / 1000.0))
    # A step must be clearly above the image's noise: 2 % of its dynamic range per pixel.
    lo, hi = np.percentile(grey, [2.0, 98.0])
    min_step = max(0.5, 0.02 * float(hi - lo))
    # Across the rim, the two sides must differ by 10 % of the dynamic range.
    min_contrast = 0.1 * float(hi - lo)
    if hi - lo < 10.0:
        raise CalibrationError(
            f"image has almost no contrast (2..98 percentile {lo:.1f}..{hi:.1f}); "
            "no mirror rim can be found"
        )

    scale = min(1.0, 480.0 / big)
    small = cv2.resize(g8, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (5, 5), 1.5)
    candidates: list[tuple[float, float, float]] = []
    if center_guess is not None:
        gx, gy = center_guess
        for r0 in np.linspace(r_min, r_max, 6):
            candidates.append((float(gx), float(gy), float(r0)))
    circles = cv2.HoughCircles(
        small, cv2.HOUGH_GRADIENT, dp=1, minDist=1, param1=80, param2=30,
        minRadius=max(5, int(r_min * scale)), maxRadius=int(r_max * scale),
    )
    if circles is not None:
        for c in circles[0][:6]:
            candidates.append((float(c[0]) / scale, float(c[1]) / scale, float(c[2]) / scale))
    if not candidates:
        raise CalibrationError(
            f"no circle of radius {r_min:.0f}..{r_max:.0f} px found in a {w}x{h} image"
        )

    best: _Fit | None = None
    for cx, cy, r0 in candidates:
        fit = _refine(grey, cx, cy, r0, band=0.15, sign=-1.0, min_step=min_step,
                      min_contrast=min_contrast)
        if fit is None or not (r_min <= fit.r <= r_max):
            continue
        # Prefer fits within the residual limit, then the best supported.
        key = (fit.residual <= max_residual, fit.support)
        if best is None or key > (best.residual <= max_residual, best.support):
            best = fit
    if best is None or best.support < min_support or best.residual > max_residual:
        seen = (
            "no candidate survived the fit" if best is None
            else f"best support {best.support:.2f}, residual {best.residual:.2f} px"
        )
        raise CalibrationError(
            f"mirror rim not found (need support >= {min_support} and residual <= "
            f"{max_residual} px; {seen})"
        )
    # The camera's own dark reflection: strongest dark-to-bright step inside the rim.
    inner: _Fit | None = None
    for frac in (0.25, 0.4, 0.55):
        fit = _refine(
            grey, best.cx, best.cy, frac * best.r, band=0.5 if frac < 0.3 else 0.3, sign=1.0,
            min_step=min_step, min_contrast=min_contrast,
        )
        if fit is None or not (0.1 * best.r <= fit.r <= 0.7 * best.r):
            continue
        if math.hypot(fit.cx - best.cx, fit.cy - best.cy) > 0.05 * best.r:
            continue
        if inner is None or fit.support > inner.support:
            inner = fit
    if inner is None or inner.support < min_support:
        seen = "none" if inner is None else f"best support {inner.support:.2f}"
        raise CalibrationError(
            f"rim found at ({best.cx:.1f}, {best.cy:.1f}) r={best.r:.1f} px, but no "
            f"concentric inner disc (camera reflection) between {0.1 * best.r:.0f} and "
            f"{0.7 * best.r:.0f} px ({seen})"
        )
    r_in = inner.r * (1.0 + inner_margin)
    r_out = best.r * (1.0 - outer_margin)
    if not r_in < r_out:
        raise CalibrationError(
            f"usable ring is empty: inner {r_in:.1f} px >= outer {r_out:.1f} px"
        )
    return MirrorCalibration(
        best.cx, best.cy, best.r, inner.r, r_in, r_out, best.support, best.residual
    )
