"""A simulated omnidirectional camera: the world's walls and coloured poles, rendered into a
synthetic catadioptric image at the simulated robot's true pose.

The image follows the :class:`~mssr.drivers.omnicam.geometry.OmniGeometry` model that the
:class:`~mssr.drivers.omnicam.unwarp.Unwarper` inverts: a scene direction at robot-frame
bearing ``beta`` and elevation ``e`` lands at image angle ``alpha(beta)`` and radius
``r(e)``. So bearings measured in a simulated image test the whole chain (rendering,
unwarping, colour segmentation, bearing conversion) against the ground truth.

What is drawn, per pixel, from the robot's true pose (the camera sits on the robot's centre,
``camera_height`` metres above the floor):

* outside the mirror rim: black (the mirror's mount);
* inside ``reflection_radius``: the camera's own dark reflection;
* elsewhere the scene along the pixel's ray: a landmark pole (``Landmark.color``, BGR) when
  one is nearer than the wall in that direction and the elevation falls on it, else the wall
  (shaded by distance) between the floor and ``wall_height``, else floor or ceiling.

Seeded Gaussian pixel noise can be added.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from mssr.drivers.omnicam.geometry import OmniGeometry
from mssr.errors import ConfigurationError
from mssr.kinematics.geometry import wrap_angle
from mssr.messages import Header, Image
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World

__all__ = ["SimulatedOmniCamera", "default_geometry"]

FloatArray = npt.NDArray[np.float64]
_TWO_PI = 2.0 * math.pi

_FLOOR = np.array([105, 110, 115], dtype=np.float64)
_CEILING = np.array([215, 215, 210], dtype=np.float64)
_WALL = np.array([190, 200, 205], dtype=np.float64)
_REFLECTION = np.array([30, 30, 30], dtype=np.float64)


def default_geometry(
    image_size: tuple[int, int] = (640, 480), *, mounting_yaw: float = 0.0, handedness: int = 1
) -> OmniGeometry:
    """A geometry that fits an image of ``image_size`` (width, height) px: centre in the
    middle, ring from 10 % to 42 % of the smaller side, elevations -0.6 .. +0.25 rad."""
    w, h = image_size
    s = min(w, h)
    return OmniGeometry(
        (w - 1) / 2.0, (h - 1) / 2.0, 0.1 * s, 0.42 * s, mounting_yaw, handedness, -0.6, 0.25
    )


class SimulatedOmniCamera:
    """Render catadioptric images of a :class:`SimulatedRobot`'s world.

    Args:
        robot: the ground truth (its ``world`` provides walls and landmarks).
        geometry: the camera model; default :func:`default_geometry` of ``image_size``.
        image_size: (width, height) of the rendered images, px.
        rim_radius: radius of the mirror rim, px (default 1.07 * ``r_outer``).
        reflection_radius: radius of the camera's reflection, px (default 0.9 * ``r_inner``).
        camera_height: height of the mirror's viewpoint above the floor, m.
        wall_height: height of the walls, m.
        pole_height: height of every landmark pole, m.
        bearing_bins: angular resolution of the wall ray casting, rays per turn.
        noise_std: standard deviation of additive Gaussian pixel noise, grey levels.
        seed: seed of the noise.
    """

    def __init__(
        self,
        robot: SimulatedRobot,
        geometry: OmniGeometry | None = None,
        *,
        image_size: tuple[int, int] = (640, 480),
        rim_radius: float | None = None,
        reflection_radius: float | None = None,
        camera_height: float = 0.5,
        wall_height: float = 2.5,
        pole_height: float = 1.5,
        bearing_bins: int = 4096,
        noise_std: float = 0.0,
        seed: int = 0,
    ) -> None:
        if not isinstance(robot, SimulatedRobot):
            raise ConfigurationError(f"robot must be a SimulatedRobot, got {robot!r}")
        try:
            w, h = (int(v) for v in image_size)
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"image_size must be (width, height), got {image_size!r}"
            ) from None
        if w < 32 or h < 32:
            raise ConfigurationError(f"image_size must be at least 32x32 px, got {image_size!r}")
        self.robot = robot
        self.geometry = geometry if geometry is not None else default_geometry((w, h))
        if not isinstance(self.geometry, OmniGeometry):
            raise ConfigurationError(f"geometry must be an OmniGeometry, got {geometry!r}")
        g = self.geometry
        if not (0.0 <= g.cx < w and 0.0 <= g.cy < h):
            raise ConfigurationError(
                f"the geometry's centre ({g.cx:g}, {g.cy:g}) lies outside the {w}x{h} image"
            )
        self.image_size = (w, h)
        self.rim_radius = 1.07 * g.r_outer if rim_radius is None else float(rim_radius)
        self.reflection_radius = (
            0.9 * g.r_inner if reflection_radius is None else float(reflection_radius)
        )
        if not 0.0 <= self.reflection_radius < self.rim_radius:
            raise ConfigurationError(
                f"need 0 <= reflection_radius < rim_radius, got {self.reflection_radius!r} "
                f"and {self.rim_radius!r}"
            )
        for name, v in (("camera_height", camera_height), ("wall_height", wall_height),
                        ("pole_height", pole_height)):
            if not (v > 0 and math.isfinite(v)):
                raise ConfigurationError(f"{name} must be positive and finite, got {v!r} m")
        if not (noise_std >= 0 and math.isfinite(noise_std)):
            raise ConfigurationError(f"noise_std must be >= 0, got {noise_std!r}")
        if isinstance(bearing_bins, bool) or not isinstance(bearing_bins, int) or bearing_bins < 64:
            raise ConfigurationError(f"bearing_bins must be an integer >= 64, got {bearing_bins!r}")
        self.camera_height = float(camera_height)
        self.wall_height = float(wall_height)
        self.pole_height = float(pole_height)
        self.noise_std = float(noise_std)
        self.bearing_bins = bearing_bins
        self._rng = np.random.default_rng(seed)
        self._walls_only = World(robot.world.walls)
        # Per-pixel rays, computed once.
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
        r = np.hypot(xs - g.cx, ys - g.cy)
        beta, elev = g.rays(xs, ys)
        self._scene = (r >= self.reflection_radius) & (r <= self.rim_radius)
        self._reflection = r < self.reflection_radius
        self._beta = beta[self._scene]
        self._tan_e = np.tan(np.clip(elev[self._scene], -1.5, 1.5))
        self._bin_angles = (np.arange(bearing_bins) + 0.5) * (_TWO_PI / bearing_bins)

    def render(self, pose: tuple[float, float, float] | None = None) -> np.ndarray:
        """A (height, width, 3) uint8 BGR image at ``pose`` (default the robot's true pose)."""
        x, y, theta = self.robot.pose if pose is None else pose
        w, h = self.image_size
        world_bearing = np.mod(self._beta + theta, _TWO_PI)
        bins = np.minimum(
            (world_bearing * (self.bearing_bins / _TWO_PI)).astype(np.intp), self.bearing_bins - 1
        )
        d_wall_bins = self._walls_only.raycast(x, y, self._bin_angles)
        d_wall = d_wall_bins[bins]
        # Height of the ray's hit on a vertical surface at distance d: h_cam + d tan(e).
        with np.errstate(invalid="ignore", over="ignore"):
            z_wall = self.camera_height + d_wall * self._tan_e
        colour = np.empty((self._beta.size, 3), dtype=np.float64)
        below = ~(z_wall >= 0.0)  # NaN / -inf (no wall) fall to the floor/ceiling test
        above = z_wall > self.wall_height
        on_wall = ~below & ~above
        ceiling = above | (~np.isfinite(d_wall) & (self._tan_e > 0))
        colour[:] = _FLOOR
        colour[ceiling] = _CEILING
        shade = np.clip(1.0 - 0.05 * np.nan_to_num(d_wall, posinf=10.0), 0.5, 1.0)
        colour[on_wall] = _WALL * shade[on_wall, None]
        # Landmark poles, far to near (painter's algorithm), hidden behind nearer walls.
        poles = []
        for lm in self.robot.world.landmarks:
            d = math.hypot(lm.x - x, lm.y - y)
            if d <= max(lm.radius, 1e-6):
                continue
            poles.append((d, lm))
        poles.sort(key=lambda p: -p[0])
        for d, lm in poles:
            phi = math.atan2(lm.y - y, lm.x - x)
            half = math.asin(min(1.0, max(lm.radius, 1e-3) / d))
            diff = np.abs(np.mod(world_bearing - phi + math.pi, _TWO_PI) - math.pi)
            z = self.camera_height + d * self._tan_e
            hit = (diff <= half) & (z >= 0.0) & (z <= self.pole_height) & (d < d_wall)
            b, gr, rd = lm.color
            colour[hit] = (b, gr, rd)
        img = np.zeros((h, w, 3), dtype=np.float64)
        img[self._scene] = colour
        img[self._reflection] = _REFLECTION
        if self.noise_std > 0:
            img += self._rng.normal(0.0, self.noise_std, img.shape)
        out: np.ndarray = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return out

    def frame(self, stamp_ns: int | None = None) -> Image:
        """:meth:`render` as an :class:`~mssr.messages.Image` (``bgr8``, frame ``omnicam``);
        stamped ``stamp_ns`` or with the robot's simulated time."""
        stamp = round(self.robot.state.t * 1e9) if stamp_ns is None else stamp_ns
        return Image(Header(stamp, "omnicam"), self.render(), "bgr8")

    def true_bearings(
        self, pose: tuple[float, float, float] | None = None
    ) -> dict[int, float]:
        """Robot-frame bearing (rad) of every landmark's centre at ``pose``, by id."""
        x, y, theta = self.robot.pose if pose is None else pose
        out: dict[int, float] = {}
        for lm in self.robot.world.landmarks:
            out[lm.id] = wrap_angle(math.atan2(lm.y - y, lm.x - x) - theta)
        return out
