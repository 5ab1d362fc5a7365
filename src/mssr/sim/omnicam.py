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
  one is nearer than what stands behind it in that direction and the elevation falls on it,
  else the nearest obstacle of the world in that direction (a box, a cylinder, an occupied
  map cell; shaded brown-grey) when the elevation falls on its side, else the wall (shaded
  by distance) between the floor and ``wall_height``, else floor or ceiling.

Seeded Gaussian pixel noise can be added.

Simulated time moves with :meth:`SimulatedOmniCamera.advance`, as for every simulator: each
frame that falls due (at ``fps`` frames per simulated second) is rendered at the robot's pose
of that moment, stamped with its simulated time, and kept until :meth:`take_frames` collects
it (at most ``buffer`` frames; a full buffer drops its oldest frame, as a camera driver's
ring buffer does, counted in ``dropped``). :meth:`render` and :meth:`frame` draw on demand.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import numpy.typing as npt

from mssr._validate import (
    check_finite,
    check_instance,
    check_int,
    check_nonnegative,
    check_positive,
    check_str,
)
from mssr.drivers.omnicam.geometry import OmniGeometry
from mssr.errors import ConfigurationError, DeviceError
from mssr.messages import Header, Image
from mssr.resource import Resource
from mssr.sim.robot import SimulatedRobot
from mssr.units import wrap_angle

__all__ = ["SimulatedOmniCamera", "default_geometry"]

FloatArray = npt.NDArray[np.float64]
_TWO_PI = 2.0 * math.pi

_FLOOR = np.array([105, 110, 115], dtype=np.float64)
_CEILING = np.array([215, 215, 210], dtype=np.float64)
_WALL = np.array([190, 200, 205], dtype=np.float64)
_REFLECTION = np.array([30, 30, 30], dtype=np.float64)
_OBSTACLE = np.array([95, 110, 135], dtype=np.float64)
#: a ray origin above every obstacle of finite height: what it meets is full height
_ABOVE_ALL = 1e9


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


class SimulatedOmniCamera(Resource):
    """Render catadioptric images of a :class:`SimulatedRobot`'s world.

    The camera owns no link (frames are handed over in process), so it derives from
    :class:`~mssr.resource.Resource`, not from the serial simulators' base; close it (or use
    it as a context manager) like any simulator.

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
        fps: frames per simulated second that :meth:`advance` renders, > 0.
        buffer: frames kept for :meth:`take_frames`, >= 1.
        frame_id: frame of the images.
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
        fps: float = 10.0,
        buffer: int = 8,
        frame_id: str = "omnicam",
    ) -> None:
        super().__init__()
        check_instance(robot, "robot", SimulatedRobot)
        try:
            w, h = image_size
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"image_size must be (width, height), got {image_size!r}"
            ) from None
        w = check_int(w, "image_size width", min=32, max=16384)
        h = check_int(h, "image_size height", min=32, max=16384)
        self.robot = robot
        self.geometry = check_instance(
            geometry, "geometry", OmniGeometry, default=lambda: default_geometry((w, h))
        )
        g = self.geometry
        if not (0.0 <= g.cx < w and 0.0 <= g.cy < h):
            raise ConfigurationError(
                f"the geometry's centre ({g.cx:g}, {g.cy:g}) lies outside the {w}x{h} image"
            )
        self.image_size = (w, h)
        self.rim_radius = (
            1.07 * g.r_outer if rim_radius is None else check_finite(rim_radius, "rim_radius")
        )
        self.reflection_radius = (
            0.9 * g.r_inner if reflection_radius is None
            else check_finite(reflection_radius, "reflection_radius")
        )
        if not 0.0 <= self.reflection_radius < self.rim_radius:
            raise ConfigurationError(
                f"need 0 <= reflection_radius < rim_radius, got {self.reflection_radius!r} "
                f"and {self.rim_radius!r}"
            )
        self.camera_height = check_positive(camera_height, "camera_height")
        self.wall_height = check_positive(wall_height, "wall_height")
        self.pole_height = check_positive(pole_height, "pole_height")
        self.noise_std = check_nonnegative(noise_std, "noise_std")
        self.bearing_bins = check_int(bearing_bins, "bearing_bins", min=64)
        self.fps = check_positive(fps, "fps")
        self.frame_id = check_str(frame_id, "frame_id")
        self._frames: deque[Image] = deque(maxlen=check_int(buffer, "buffer", min=1))
        #: frames dropped because :meth:`take_frames` was not called often enough
        self.dropped = 0
        #: the camera's simulated clock, s (moved by :meth:`advance`)
        self.t = 0.0
        self._next_frame = 0  # index of the next frame to fall due, at t = index / fps
        self._on_close(self._frames.clear)
        self._rng = np.random.default_rng(seed)
        self._scenery = robot.world.without_landmarks()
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
        d_wall_bins = self._scenery.raycast(x, y, self._bin_angles, z=_ABOVE_ALL)
        d_near_bins, h_near_bins = self._scenery.raycast_heights(x, y, self._bin_angles)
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
        # The nearest obstacle in front of the wall, where the ray meets its side.
        d_front = d_wall
        nearer = d_near_bins < d_wall_bins
        if np.any(nearer):
            d_near = d_near_bins[bins]
            with np.errstate(invalid="ignore", over="ignore"):
                z_near = self.camera_height + d_near * self._tan_e
            on_obstacle = nearer[bins] & (z_near >= 0.0) & (z_near <= h_near_bins[bins])
            shade_o = np.clip(1.0 - 0.05 * d_near, 0.5, 1.0)
            colour[on_obstacle] = _OBSTACLE * shade_o[on_obstacle, None]
            d_front = np.where(on_obstacle, d_near, d_wall)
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
            hit = (diff <= half) & (z >= 0.0) & (z <= self.pole_height) & (d < d_front)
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
        """:meth:`render` as an :class:`~mssr.messages.Image` (``bgr8``, frame ``frame_id``);
        stamped ``stamp_ns`` or with the robot's simulated time."""
        stamp = round(self.robot.state.t * 1e9) if stamp_ns is None else stamp_ns
        return Image(Header(stamp, self.frame_id), self.render(), "bgr8")

    def advance(self, dt: float) -> None:
        """Move the camera's simulated clock on by ``dt`` s, rendering every frame that falls
        due (at ``k / fps`` s, the first at 0) at the robot's current pose, stamped with its
        simulated time; collect them with :meth:`take_frames`.

        Step the robot first, then the camera, so the frames show where the robot is.

        Raises:
            ConfigurationError: ``dt`` is not a finite number >= 0 s.
            DeviceError: the camera is closed.
        """
        step = check_nonnegative(dt, "dt")
        if self.closed:
            raise DeviceError("SimulatedOmniCamera is closed")
        self.t += step
        # A frame is due when its time has come, to within a nanosecond of rounding.
        while self._next_frame / self.fps <= self.t + 1e-9:
            stamp = round(self._next_frame * 1e9 / self.fps)
            self._next_frame += 1
            if len(self._frames) == self._frames.maxlen:
                self.dropped += 1
            self._frames.append(Image(Header(stamp, self.frame_id), self.render(), "bgr8"))

    def take_frames(self) -> list[Image]:
        """The frames :meth:`advance` rendered since the last call, oldest first."""
        out = list(self._frames)
        self._frames.clear()
        return out

    def true_bearings(
        self, pose: tuple[float, float, float] | None = None
    ) -> dict[int, float]:
        """Robot-frame bearing (rad) of every landmark's centre at ``pose``, by id."""
        x, y, theta = self.robot.pose if pose is None else pose
        out: dict[int, float] = {}
        for lm in self.robot.world.landmarks:
            out[lm.id] = wrap_angle(math.atan2(lm.y - y, lm.x - x) - theta)
        return out
