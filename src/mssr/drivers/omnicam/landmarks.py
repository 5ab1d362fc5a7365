"""Coloured landmarks in a panorama -> robot-frame bearings with uncertainties.

Each landmark class is an HSV box (OpenCV's HSV: H in 0..179, S and V in 0..255; a box whose
``lower`` hue exceeds its ``upper`` hue wraps through red). Pixels inside the box form a mask,
which is opened to drop speckle; every connected blob of at least ``min_area`` pixels is one
detection. The panorama is circular: the mask is rolled so that its seam falls on an empty
column, so a landmark straddling column 0 is one blob, not two.

A detection's bearing is that of the blob's pixel-weighted mean column. Its variance is

    sigma_calibration**2 + (2 pi / W)**2 / 12 * (1 + 1 / n_columns)

the calibration term (centre and mounting-yaw errors, configurable) plus the quantisation of
the blob's edge columns.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from mssr._validate import check_finite, check_instance, check_int
from mssr.drivers.omnicam.unwarp import Unwarper
from mssr.errors import ConfigurationError
from mssr.messages import Image, LandmarkBearing

__all__ = ["HsvRange", "LandmarkDetector", "hsv_range_for_bgr"]


def _hsv_triple(name: str, value: Iterable[int]) -> tuple[int, int, int]:
    try:
        h, s, v = value
    except (TypeError, ValueError):
        raise ConfigurationError(
            f"{name} must be three integers (H, S, V), got {value!r}"
        ) from None
    return (
        check_int(h, f"{name} hue (OpenCV H)", min=0, max=179),
        check_int(s, f"{name} saturation", min=0, max=255),
        check_int(v, f"{name} value", min=0, max=255),
    )


@dataclass(frozen=True, slots=True)
class HsvRange:
    """An HSV box (OpenCV ranges: H 0..179, S 0..255, V 0..255), inclusive.

    When ``lower[0] > upper[0]`` the hue range wraps through 0 (reds).
    """

    lower: tuple[int, int, int]
    upper: tuple[int, int, int]

    def __post_init__(self) -> None:
        lo = _hsv_triple("lower", self.lower)
        hi = _hsv_triple("upper", self.upper)
        if lo[1] > hi[1] or lo[2] > hi[2]:
            raise ConfigurationError(
                f"lower S and V must not exceed upper ones, got lower={lo!r}, upper={hi!r}"
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """uint8 mask (255 inside) of an HSV image."""
        lo, hi = self.lower, self.upper
        if lo[0] <= hi[0]:
            out: np.ndarray = cv2.inRange(hsv, np.array(lo), np.array(hi))
            return out
        a = cv2.inRange(hsv, np.array(lo), np.array((179, hi[1], hi[2])))
        b = cv2.inRange(hsv, np.array((0, lo[1], lo[2])), np.array(hi))
        both: np.ndarray = cv2.bitwise_or(a, b)
        return both


def hsv_range_for_bgr(
    color: tuple[int, int, int], *, hue_tol: int = 10, min_saturation: int = 100,
    min_value: int = 60,
) -> HsvRange:
    """An HSV box around a saturated BGR colour (for instance a simulated landmark's).

    Args:
        color: (B, G, R) bytes of a saturated colour.
        hue_tol: +- hue tolerance in OpenCV hue units (2 deg each).
        min_saturation, min_value: lower S and V bounds.
    """
    hue_tol = check_int(hue_tol, "hue_tol", min=0, max=89)
    try:
        px = np.array([[[check_int(c, "color", min=0, max=255) for c in color]]], dtype=np.uint8)
    except TypeError:
        raise ConfigurationError(f"color must be three bytes (B, G, R), got {color!r}") from None
    if px.shape != (1, 1, 3):
        raise ConfigurationError(f"color must be three bytes (B, G, R), got {color!r}")
    h = int(cv2.cvtColor(px, cv2.COLOR_BGR2HSV)[0, 0, 0])
    return HsvRange(((h - hue_tol) % 180, min_saturation, min_value),
                    ((h + hue_tol) % 180, 255, 255))


class LandmarkDetector:
    """Find coloured blobs in panoramas and return their bearings.

    Args:
        unwarper: converts columns to bearings (and raw images to panoramas).
        ranges: label -> :class:`HsvRange` (or a (lower, upper) pair).
        min_area: least blob area to report, px.
        sigma_calibration: bearing standard deviation from calibration errors, rad
            (default 0.3 deg).
        open_kernel: side of the square opening kernel that removes speckle, px (0 = none).
    """

    def __init__(
        self,
        unwarper: Unwarper,
        ranges: Mapping[str, HsvRange | tuple[Iterable[int], Iterable[int]]],
        *,
        min_area: int = 20,
        sigma_calibration: float = math.radians(0.3),
        open_kernel: int = 3,
    ) -> None:
        check_instance(unwarper, "unwarper", Unwarper)
        if not ranges:
            raise ConfigurationError("ranges must name at least one landmark colour")
        self.unwarper = unwarper
        self.ranges: dict[str, HsvRange] = {}
        for label, rng in ranges.items():
            if isinstance(rng, HsvRange):
                self.ranges[str(label)] = rng
            else:
                try:
                    lo, hi = rng
                except (TypeError, ValueError):
                    raise ConfigurationError(
                        f"range for {label!r} must be an HsvRange or (lower, upper), got {rng!r}"
                    ) from None
                self.ranges[str(label)] = HsvRange(tuple(lo), tuple(hi))  # type: ignore[arg-type]
        self.min_area = check_int(min_area, "min_area", min=1)
        self.sigma_calibration = check_finite(sigma_calibration, "sigma_calibration", min=0.0)
        open_kernel = check_int(open_kernel, "open_kernel", min=0)
        self._kernel = (
            cv2.getStructuringElement(cv2.MORPH_RECT, (open_kernel, open_kernel))
            if open_kernel > 1 else None
        )

    def detect_image(self, image: np.ndarray | Image) -> list[LandmarkBearing]:
        """Unwarp a catadioptric image and :meth:`detect` in its panorama."""
        return self.detect(self.unwarper.unwarp(image))

    def detect(self, panorama: np.ndarray) -> list[LandmarkBearing]:
        """Landmarks in a BGR panorama of this detector's unwarper, sorted by column."""
        uw = self.unwarper
        if (
            not isinstance(panorama, np.ndarray) or panorama.ndim != 3
            or panorama.shape[2] != 3 or panorama.shape[:2] != (uw.height, uw.width)
        ):
            raise ConfigurationError(
                f"panorama must be a ({uw.height}, {uw.width}, 3) BGR array, got shape "
                f"{getattr(panorama, 'shape', None)!r}"
            )
        pano8 = panorama if panorama.dtype == np.uint8 else cv2.convertScaleAbs(panorama)
        hsv = cv2.cvtColor(pano8, cv2.COLOR_BGR2HSV)
        found: list[LandmarkBearing] = []
        for label, rng in self.ranges.items():
            found.extend(self._blobs(label, rng.mask(hsv)))
        found.sort(key=lambda d: d.column)
        return found

    def _blobs(self, label: str, mask: np.ndarray) -> list[LandmarkBearing]:
        W = self.unwarper.width
        if self._kernel is not None:
            # Open with circular wrap so blobs at the seam are treated like any other.
            k = self._kernel.shape[1]
            padded = np.concatenate([mask[:, -k:], mask, mask[:, :k]], axis=1)
            mask = cv2.morphologyEx(padded, cv2.MORPH_OPEN, self._kernel)[:, k:-k]
        occupied = mask.any(axis=0)
        if not occupied.any():
            return []
        empty = np.flatnonzero(~occupied)
        shift = int(empty[0]) if empty.size else 0
        rolled = np.ascontiguousarray(np.roll(mask, -shift, axis=1))
        n, _, stats, centroids = cv2.connectedComponentsWithStats(rolled, connectivity=8)
        step = 2.0 * math.pi / W
        out: list[LandmarkBearing] = []
        for i in range(1, n):
            area = int(stats[i, cv2.CC_STAT_AREA])
            if area < self.min_area:
                continue
            # connectedComponentsWithStats' centroid is the pixel-weighted mean (x, y).
            col = (float(centroids[i, 0]) + shift) % W
            ncols = int(stats[i, cv2.CC_STAT_WIDTH])
            var = self.sigma_calibration**2 + step * step / 12.0 * (1.0 + 1.0 / ncols)
            out.append(
                LandmarkBearing(
                    label, self.unwarper.bearing_of_column(col), var, col,
                    float(centroids[i, 1]), ncols, area,
                )
            )
        return out
