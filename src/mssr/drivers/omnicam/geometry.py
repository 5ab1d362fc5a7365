"""The catadioptric geometry model shared by the unwarper, the landmark finder and the
simulated camera.

A vertical-axis mirror maps every scene direction (bearing ``beta``, elevation ``e``) to one
image point at polar coordinates (``alpha``, ``r``) about the mirror centre ``(cx, cy)``:

* **image angle** ``alpha`` is measured in the image's pixel frame, from the +x (column)
  axis towards the +y (row, downwards) axis, so it grows *clockwise on screen*;
* **bearing** ``beta`` is in the robot frame, REP-103: counter-clockwise seen from above,
  0 = robot forward. ``beta = mounting_yaw - handedness * alpha``, wrapped into (-pi, pi].

  ``handedness = +1``: the image shows the scene as seen from above (a counter-clockwise
  turn of the world is counter-clockwise on screen), e.g. a camera above a mirror looking
  down. ``handedness = -1``: the image is mirrored, as for a camera below a mirror looking
  up (the SOIOS 55 arrangement; UNCONFIRMED for the paper's unit: check by turning the robot
  to the left and watching which way the image turns). ``mounting_yaw`` is the bearing of
  the direction that appears along the image's +x axis from the centre;
* **radius** ``r`` is linear in elevation between ``r_inner`` (at ``elevation_inner``) and
  ``r_outer`` (at ``elevation_outer``). A real hyperbolic mirror is close to but not exactly
  linear; the ring used for landmarks is narrow enough that bearings, which depend only on
  ``alpha``, are unaffected.

All angles are radians, all lengths pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_int
from mssr.errors import ConfigurationError
from mssr.kinematics.geometry import wrap_angles
from mssr.units import wrap_angle

__all__ = ["OmniGeometry"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class OmniGeometry:
    """Mirror centre, usable ring and orientation of a catadioptric image.

    Attributes:
        cx, cy: mirror centre in pixels (column, row; 0 = first pixel's centre).
        r_inner: radius of the inner edge of the usable ring, px (> 0).
        r_outer: radius of the outer edge of the usable ring, px (> r_inner).
        mounting_yaw: robot-frame bearing of the image's +x axis direction, rad.
        handedness: +1 (image as seen from above) or -1 (mirrored image).
        elevation_inner: elevation of a scene point imaged at ``r_inner``, rad.
        elevation_outer: elevation of a scene point imaged at ``r_outer``, rad. For a camera
            below the mirror the outer ring looks higher than the inner one (the default).
    """

    cx: float
    cy: float
    r_inner: float
    r_outer: float
    mounting_yaw: float = 0.0
    handedness: int = 1
    elevation_inner: float = -0.5
    elevation_outer: float = 0.3

    def __post_init__(self) -> None:
        for name in ("cx", "cy", "r_inner", "r_outer", "mounting_yaw", "elevation_inner",
                     "elevation_outer"):
            object.__setattr__(self, name, check_finite(getattr(self, name), name))
        if not 0.0 < self.r_inner < self.r_outer:
            raise ConfigurationError(
                f"radii must satisfy 0 < r_inner < r_outer, got r_inner={self.r_inner!r}, "
                f"r_outer={self.r_outer!r}"
            )
        if check_int(self.handedness, "handedness", min=-1, max=1) == 0:
            raise ConfigurationError(f"handedness must be +1 or -1, got {self.handedness!r}")
        object.__setattr__(self, "handedness", int(self.handedness))
        if self.elevation_inner == self.elevation_outer:
            raise ConfigurationError(
                f"elevation_inner and elevation_outer must differ, both are "
                f"{self.elevation_inner!r}"
            )
        for name in ("elevation_inner", "elevation_outer"):
            if abs(getattr(self, name)) >= math.pi / 2:
                raise ConfigurationError(
                    f"{name} must lie strictly between -pi/2 and pi/2 rad, "
                    f"got {getattr(self, name)!r}"
                )

    @property
    def center(self) -> tuple[float, float]:
        """(cx, cy), px."""
        return (self.cx, self.cy)

    # -- angles ----------------------------------------------------------------------
    def bearing_of_angle(self, alpha: float) -> float:
        """Robot-frame bearing (rad, (-pi, pi]) of the image angle ``alpha`` (rad)."""
        return wrap_angle(self.mounting_yaw - self.handedness * alpha)

    def angle_of_bearing(self, bearing: float) -> float:
        """Image angle (rad, (-pi, pi]) at which the robot-frame ``bearing`` (rad) appears."""
        return wrap_angle(self.handedness * (self.mounting_yaw - bearing))

    def bearings_of_angles(self, alpha: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`bearing_of_angle`."""
        a = np.asarray(alpha, dtype=np.float64)
        return wrap_angles(self.mounting_yaw - self.handedness * a)

    def angles_of_bearings(self, bearing: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`angle_of_bearing`."""
        b = np.asarray(bearing, dtype=np.float64)
        return wrap_angles(self.handedness * (self.mounting_yaw - b))

    # -- radius <-> elevation -----------------------------------------------------------
    def radius_of_elevation(self, elevation: npt.ArrayLike) -> FloatArray:
        """Image radius (px) of scene points at ``elevation`` (rad); may leave the ring."""
        e = np.asarray(elevation, dtype=np.float64)
        f = (e - self.elevation_inner) / (self.elevation_outer - self.elevation_inner)
        out: FloatArray = self.r_inner + f * (self.r_outer - self.r_inner)
        return out

    def elevation_of_radius(self, radius: npt.ArrayLike) -> FloatArray:
        """Elevation (rad) of the scene points imaged at ``radius`` (px)."""
        r = np.asarray(radius, dtype=np.float64)
        f = (r - self.r_inner) / (self.r_outer - self.r_inner)
        out: FloatArray = self.elevation_inner + f * (
            self.elevation_outer - self.elevation_inner
        )
        return out

    # -- points ----------------------------------------------------------------------
    def project(
        self, bearing: npt.ArrayLike, elevation: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Image pixel (x, y) of robot-frame directions (``bearing``, ``elevation``), rad."""
        a = self.angles_of_bearings(bearing)
        r = self.radius_of_elevation(elevation)
        return self.cx + r * np.cos(a), self.cy + r * np.sin(a)

    def rays(self, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(bearing, elevation) in rad of image pixels (x, y) in px."""
        dx = np.asarray(x, dtype=np.float64) - self.cx
        dy = np.asarray(y, dtype=np.float64) - self.cy
        return (
            self.bearings_of_angles(np.arctan2(dy, dx)),
            self.elevation_of_radius(np.hypot(dx, dy)),
        )
