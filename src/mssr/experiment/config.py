"""The experiment's settings: :class:`ExperimentConfig`, with the paper's values as defaults."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from mssr._validate import (
    check_bool,
    check_choice,
    check_finite,
    check_int,
    check_nonnegative,
    check_positive,
)
from mssr.control.follower import min_turn_radius
from mssr.control.path import Path
from mssr.errors import ConfigurationError
from mssr.fusion.pipeline import R33_REFERENCES, Fusion
from mssr.kinematics import DiffDriveGeometry
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World

__all__ = ["MAX_ROOM", "ExperimentConfig"]

#: The largest side of the simulated room, m.
MAX_ROOM = 1000.0


@dataclass(frozen=True)
class ExperimentConfig:
    """Parameters of one experiment run. Defaults are the paper's (Section IV).

    Attributes:
        dt: sampling period dT, s.
        laps: laps of a closed path.
        seed: seed of every random draw (wheel speed noise, slip, compass noise), >= 0.
        wheel_radius: nominal wheel radius, m (10 cm wheels).
        wheelbase: distance between the wheels L, m.
        ticks_per_rev: encoder ticks per wheel revolution.
        gear_ratio: motor revolutions per wheel revolution.
        encoder_bits: width of the encoder counters (16 exercises the wrap-around).
        radius_scale: (right, left) true / nominal wheel radius: the systematic error.
        speed_noise: relative wheel speed error, uniform in +-speed_noise (paper: +-5 %).
        slip_std: relative per-step wheel slip (standard deviation).
        compass_noise_std: compass heading noise, rad (before the 0.1 deg quantisation).
        compass_sigma: the filter's assumed compass accuracy, rad: the floor of r33.
        delta: the factor of the input-noise covariance Q, eq. (12).
        r33_window: samples N in the mean of eq. (13).
        steer_by: the estimate the path follower steers by: ``"ekf"`` (the paper's robot with
            the EKF) or ``"odometry"`` (without it: Fig. 11's other trajectory).
        r33_reference: the heading theta^E the compass is compared with in eq. (13):
            ``"odometry"`` (the paper: the encoders' dead-reckoned heading) or
            ``"prediction"`` (the EKF's predicted heading, an innovation-based variant).
        p0_std: initial state standard deviations (x, y, theta), m, m, rad.
        gps_variance: variance of each GPS coordinate for the EKF's position update, m^2;
            None records GPS fixes without fusing them (the default: indoors, and GPS errors
            are correlated over tens of seconds, which a white-noise update misjudges).
        room: (width, height) of the rectangular flat-walled room, m (origin at a corner).
        landmarks: put the four coloured poles of :meth:`World.default_landmarks` in it.
        realtime_factor: 0 runs as fast as possible; 1.0 paces the steps to the wall clock
            (:class:`~mssr.sim.robot.SimClock`); 2.0 twice as fast as real time.
        laser_every: steps between laser scans (0: no laser).
        laser_beams: beams per scan over 180 deg.
        laser_max_range: laser range limit, m.
        max_time: safety limit of simulated time, s (None: 3x the path's nominal time).
    """

    dt: float = 0.1
    laps: int = 3
    seed: int = 0
    wheel_radius: float = 0.05
    wheelbase: float = 0.6
    ticks_per_rev: int = 500
    gear_ratio: float = 1.0
    encoder_bits: int = 16
    radius_scale: tuple[float, float] = (1.005, 0.995)
    speed_noise: float = 0.05
    slip_std: float = 0.01
    compass_noise_std: float = math.radians(0.5)
    compass_sigma: float = math.radians(0.5)
    delta: float = 0.01
    r33_window: int = 10
    r33_reference: str = "odometry"
    steer_by: str = "ekf"
    p0_std: tuple[float, float, float] = (0.001, 0.001, math.radians(0.1))
    gps_variance: float | None = None
    room: tuple[float, float] = (8.0, 6.0)
    landmarks: bool = True
    realtime_factor: float = 0.0
    laser_every: int = 5
    laser_beams: int = 181
    laser_max_range: float = 8.0
    max_time: float | None = None

    def __post_init__(self) -> None:
        for name in ("dt", "wheel_radius", "wheelbase", "gear_ratio", "delta", "compass_sigma",
                     "laser_max_range"):
            check_positive(getattr(self, name), name)
        for name in ("laps", "ticks_per_rev", "r33_window", "laser_beams"):
            check_int(getattr(self, name), name, min=1)
        check_int(self.seed, "seed", min=0)  # numpy seeds are non-negative
        check_int(self.laser_every, "laser_every", min=0)
        check_choice(self.r33_reference, "r33_reference", R33_REFERENCES)
        check_choice(self.steer_by, "steer_by", ("ekf", "odometry"))
        check_choice(self.encoder_bits, "encoder_bits", (16, 32))
        for name in ("slip_std", "compass_noise_std", "realtime_factor"):
            check_nonnegative(getattr(self, name), name)
        check_finite(self.speed_noise, "speed_noise", min=0.0)
        if self.speed_noise >= 1:
            raise ConfigurationError(f"speed_noise must be below 1, got {self.speed_noise!r}")
        check_bool(self.landmarks, "landmarks")
        if self.gps_variance is not None:
            check_positive(self.gps_variance, "gps_variance")
        if self.max_time is not None:
            check_positive(self.max_time, "max_time")
        if len(self.room) != 2 or not all(
            isinstance(v, (int, float)) and 0 < v <= MAX_ROOM for v in self.room
        ):
            raise ConfigurationError(
                f"room must be (width, height), each > 0 and at most {MAX_ROOM:g} m, "
                f"got {self.room!r}"
            )
        for name, n, check in (("radius_scale", 2, check_positive),
                               ("p0_std", 3, check_nonnegative)):
            v = getattr(self, name)
            if len(v) != n:
                raise ConfigurationError(f"{name} must hold {n} numbers, got {v!r}")
            for i, x in enumerate(v):
                check(x, f"{name}[{i}]")

    @property
    def geometry(self) -> DiffDriveGeometry:
        """The nominal wheel geometry odometry assumes."""
        return DiffDriveGeometry(
            wheel_radius=self.wheel_radius,
            wheelbase=self.wheelbase,
            ticks_per_rev=self.ticks_per_rev,
            gear_ratio=self.gear_ratio,
        )

    def world(self) -> World:
        """The room: four walls, with the default landmarks when ``landmarks``."""
        w, h = self.room
        return World.rectangle(w, h, landmarks=World.default_landmarks(w, h) if self.landmarks
                               else ())

    def default_path(self) -> Path:
        """The paper's rounded rectangle, centred in the room, 1.5 m (sides) and 1.25 m (ends)
        in from the walls (5 x 3.5 m in the default 8 x 6 m room)."""
        w, h = self.room
        need_w, need_h = 3.0 + 2 * min_turn_radius(), 2.5 + 2 * min_turn_radius()
        if not (w > need_w and h > need_h):
            raise ConfigurationError(
                f"room {w!r} x {h!r} m is too small for the default path (1.5 m from the side "
                f"walls, 1.25 m from the ends, turns of {min_turn_radius():.2f} m): it needs "
                f"more than {need_w:.2f} x {need_h:.2f} m, or a path of your own"
            )
        return Path.rounded_rectangle(w - 3.0, h - 2.5, center=(w / 2, h / 2))

    @property
    def r33_floor(self) -> float:
        """Lower bound of r33: the compass accuracy squared plus its quantisation, rad^2."""
        return float(self.compass_sigma**2 + math.radians(0.1) ** 2 / 12.0)

    def fusion(self, pose0: tuple[float, float, float]) -> Fusion:
        """The estimators with these settings, starting at ``pose0`` (m, rad)."""
        return Fusion(pose0, wheelbase=self.wheelbase, delta=self.delta,
                      r33_window=self.r33_window, r33_floor=self.r33_floor,
                      r33_reference=self.r33_reference, p0_std=self.p0_std,
                      gps_variance=self.gps_variance)

    def robot(self, pose0: tuple[float, float, float], world: World) -> SimulatedRobot:
        """The true robot with these settings (radius mismatch, slip, seed) at ``pose0``."""
        return SimulatedRobot(world, pose=pose0, wheel_radius=self.wheel_radius,
                              wheelbase=self.wheelbase, radius_scale=self.radius_scale,
                              slip_std=self.slip_std, seed=self.seed)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (tuples become lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ExperimentConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigurationError."""
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ConfigurationError(f"unknown experiment settings: {sorted(unknown)}")
        kw: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}
        return cls(**kw)
