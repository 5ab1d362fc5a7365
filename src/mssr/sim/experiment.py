"""The paper's localisation experiment (Section IV): odometry alone against the EKF with compass.

The pieces, each usable on its own:

* :class:`ExperimentConfig`: every parameter (robot, noise, filter), with the paper's values
  as defaults (dT = 100 ms, 0.3 / 0.05 m/s wheel speeds, 500 ticks per revolution, 0.1 deg
  compass resolution, delta = 0.01).
* A *measurement source* (:class:`MeasurementSource`): something that takes wheel speed
  commands and returns what the sensors report after each step. :class:`InProcessSource`
  simulates the sensors directly from the :class:`~mssr.sim.robot.SimulatedRobot`; a device
  source does the same through real drivers talking to device simulators. The loop cannot
  tell them apart.
* :class:`Fusion`: odometry (equations (3)-(5)) and the EKF (7)-(11) with the compass and
  the adaptive r33 of (13), one step at a time. The live run and :func:`replay` both use it,
  so a replay gives bit-identical estimates.
* :class:`Recording`: every measurement the fusion consumed (raw encoder counts, compass
  yaw, optional GPS and laser) plus the truth, saved as ``.npz``.
* :func:`run_experiment`: the loop (path follower -> source -> fusion -> recording), returning
  an :class:`ExperimentResult` with :class:`Metrics` for both estimators, a text table, and
  :func:`write_figures` for the paper's Fig. 8-11 (matplotlib, optional).

Units: metres, seconds, radians, REP-103 (x east/forward, yaw counter-clockwise from east).
"""

from __future__ import annotations

import json
import math
import os
import time
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from mssr.drivers.board.regmap import bearing_to_yaw, yaw_to_bearing
from mssr.errors import ConfigurationError
from mssr.fusion import AdaptiveR33, DiffDriveEKF
from mssr.kinematics import DiffDriveGeometry, integrate_odometry, wrap_angles
from mssr.sim.paths import Path, PathFollower
from mssr.sim.robot import SimClock, SimulatedRobot
from mssr.sim.world import World

__all__ = [
    "RECORDING_VERSION",
    "Estimates",
    "ExperimentConfig",
    "ExperimentResult",
    "Fusion",
    "FusionStep",
    "InProcessSource",
    "MeasurementSource",
    "Metrics",
    "Reading",
    "Recording",
    "SourceFactory",
    "Tracking",
    "distance_to_path",
    "fuse",
    "laser_map_points",
    "laser_occupancy_grid",
    "replay",
    "run_experiment",
    "write_figures",
    "write_laser_map",
    "write_trajectory_comparison",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

RECORDING_VERSION = 1


@dataclass(frozen=True)
class ExperimentConfig:
    """Parameters of one experiment run. Defaults are the paper's (Section IV).

    Attributes:
        dt: sampling period dT, s.
        laps: laps of a closed path.
        seed: seed of every random draw (wheel speed noise, slip, compass noise).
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
        def positive(name: str) -> None:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v)):
                raise ConfigurationError(f"{name} must be positive and finite, got {v!r}")

        for name in ("dt", "wheel_radius", "wheelbase", "gear_ratio", "delta", "compass_sigma"):
            positive(name)
        for name in ("laps", "ticks_per_rev", "r33_window", "laser_beams"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ConfigurationError(f"{name} must be a positive integer, got {v!r}")
        if self.r33_reference not in ("odometry", "prediction"):
            raise ConfigurationError(
                f"r33_reference must be 'odometry' or 'prediction', got {self.r33_reference!r}"
            )
        if self.steer_by not in ("ekf", "odometry"):
            raise ConfigurationError(f"steer_by must be 'ekf' or 'odometry', got {self.steer_by!r}")
        if self.encoder_bits not in (16, 32):
            raise ConfigurationError(f"encoder_bits must be 16 or 32, got {self.encoder_bits!r}")
        for name in ("speed_noise", "slip_std", "compass_noise_std"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ConfigurationError(f"{name} must be >= 0, got {v!r}")
        if self.speed_noise >= 1:
            raise ConfigurationError(f"speed_noise must be below 1, got {self.speed_noise!r}")
        if not isinstance(self.laser_every, int) or self.laser_every < 0:
            raise ConfigurationError(f"laser_every must be >= 0, got {self.laser_every!r}")
        if self.gps_variance is not None and not (
            self.gps_variance > 0 and math.isfinite(self.gps_variance)
        ):
            raise ConfigurationError(f"gps_variance must be positive, got {self.gps_variance!r}")
        if len(self.room) != 2 or not all(v > 0 and math.isfinite(v) for v in self.room):
            raise ConfigurationError(f"room must be (width, height) > 0 m, got {self.room!r}")
        if not (self.realtime_factor >= 0 and math.isfinite(self.realtime_factor)):
            raise ConfigurationError(
                f"realtime_factor must be >= 0, got {self.realtime_factor!r}"
            )
        if self.max_time is not None and not self.max_time > 0:
            raise ConfigurationError(f"max_time must be positive, got {self.max_time!r}")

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
        return Path.rounded_rectangle(w - 3.0, h - 2.5, center=(w / 2, h / 2))

    @property
    def r33_floor(self) -> float:
        """Lower bound of r33: the compass accuracy squared plus its quantisation, rad^2."""
        return float(self.compass_sigma**2 + math.radians(0.1) ** 2 / 12.0)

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


@dataclass(frozen=True)
class Reading:
    """What the sensors report at the end of one step.

    Attributes:
        t: simulated time, s.
        ticks_left, ticks_right: raw encoder counters (wrapping at the counter width).
        compass_yaw: heading from the compass, rad (REP-103), NaN when none was read.
        gps_xy: (east, north) position fix in the world frame, m, or None.
        laser: ranges of a 180 deg scan in the robot frame, m (+inf: no return), or None.
        sonar: the sonar ranges of the latest sweep, m (+inf: no echo), or None.
        truth: the true (x, y, theta) at ``t`` (for the metrics only; the fusion never sees it).
    """

    t: float
    ticks_left: int
    ticks_right: int
    compass_yaw: float
    truth: tuple[float, float, float]
    gps_xy: tuple[float, float] | None = None
    laser: FloatArray | None = None
    sonar: tuple[float, ...] | None = None


@runtime_checkable
class MeasurementSource(Protocol):
    """A robot plus its sensors as the experiment loop sees them.

    ``reset()`` returns the readings at t = 0 (the encoder baseline); each ``step(v_right,
    v_left)`` commands the wheel speeds (m/s) for one period ``dt``, advances the world and
    returns the readings at its end. ``laser_angles`` are the beam angles of a scan in the
    robot frame (rad) or None; ``encoder_bits`` the width of the encoder counters.
    ``close()`` releases every port and thread.
    """

    name: str
    world: World
    laser_angles: FloatArray | None
    encoder_bits: int

    def reset(self) -> Reading: ...

    def step(self, v_right: float, v_left: float) -> Reading: ...

    def close(self) -> None: ...


class InProcessSource:
    """Sensors simulated directly from the :class:`SimulatedRobot`, no device protocol.

    The commanded wheel speeds get a uniform +-``speed_noise`` relative error (the motor
    controller's stability); the robot adds the radius mismatch and slip; encoders count
    ``floor(phi / 2pi * ticks_per_rev * gear_ratio)`` wrapped to ``encoder_bits``
    (:meth:`DiffDriveGeometry.counts_from_wheel_angle`); the compass reports the bearing with
    Gaussian noise quantised to 0.1 deg; the laser ray-casts the room every ``laser_every``
    steps.
    """

    name = "inprocess"

    def __init__(
        self, config: ExperimentConfig, pose0: tuple[float, float, float], world: World
    ) -> None:
        self.config = config
        self.world = world
        self.encoder_bits = config.encoder_bits
        self._rng = np.random.default_rng([config.seed, 1])
        self.robot = SimulatedRobot(
            world,
            pose=pose0,
            wheel_radius=config.wheel_radius,
            wheelbase=config.wheelbase,
            radius_scale=config.radius_scale,
            slip_std=config.slip_std,
            seed=config.seed,
        )
        self.clock = SimClock(config.dt, realtime_factor=config.realtime_factor)
        self._geometry = config.geometry
        self._step = 0
        if config.laser_every:
            self.laser_angles: FloatArray | None = np.linspace(
                -0.5 * math.pi, 0.5 * math.pi, config.laser_beams
            )
        else:
            self.laser_angles = None

    def _read(self) -> Reading:
        s = self.robot.state
        c = self.config
        noisy = s.theta + float(self._rng.normal(0.0, c.compass_noise_std))
        yaw = bearing_to_yaw(yaw_to_bearing(noisy))  # 0.1 deg steps, as the CMPS03
        laser = None
        if self.laser_angles is not None and self._step % c.laser_every == 0:
            laser = self.world.raycast(s.x, s.y, s.theta + self.laser_angles, c.laser_max_range)
        return Reading(
            t=s.t,
            ticks_left=self._geometry.counts_from_wheel_angle(s.phi_left, c.encoder_bits),
            ticks_right=self._geometry.counts_from_wheel_angle(s.phi_right, c.encoder_bits),
            compass_yaw=yaw,
            truth=(s.x, s.y, s.theta),
            laser=laser,
        )

    def reset(self) -> Reading:
        """Readings at the start."""
        return self._read()

    def step(self, v_right: float, v_left: float) -> Reading:
        """Drive at (v_right, v_left) m/s for one dt and read the sensors."""
        c = self.config
        e = self._rng.uniform(-c.speed_noise, c.speed_noise, 2) if c.speed_noise else (0.0, 0.0)
        self.robot.set_wheel_speeds(
            v_right / c.wheel_radius * (1.0 + float(e[0])),
            v_left / c.wheel_radius * (1.0 + float(e[1])),
        )
        self.robot.step(self.clock.dt)
        self.clock.tick()
        self._step += 1
        return self._read()

    def close(self) -> None:
        """Nothing to release (present for the :class:`MeasurementSource` protocol)."""


@dataclass(frozen=True)
class FusionStep:
    """One step's estimates: odometry and EKF poses (x, y, theta), r33 used, gate verdict."""

    odometry: tuple[float, float, float]
    ekf: tuple[float, float, float]
    r33: float
    accepted: bool


class Fusion:
    """Odometry and the EKF with compass, advanced one measurement step at a time.

    Each step integrates the wheel increments with :func:`integrate_odometry` (odometry
    alone), predicts the EKF with them (Q from ``delta``), and, when a compass heading is
    present, updates the EKF heading with variance r33 from :class:`AdaptiveR33` fed with the
    compass and the encoder (odometry) headings, as in eq. (13) (or, with
    ``r33_reference="prediction"``, the EKF's predicted heading). With ``gps_variance`` set
    (m^2), a GPS fix updates the position; with None fixes are ignored.

    Args:
        pose0: initial pose (x, y, theta), m and rad, known to both estimators.
        wheelbase: L, m.
        delta: Q factor, eq. (12).
        r33_window: samples in the r33 mean.
        r33_floor: lower bound of r33, rad^2.
        r33_reference: ``"odometry"`` or ``"prediction"`` (see :class:`ExperimentConfig`).
        p0_std: initial standard deviations of (x, y, theta).
        gps_variance: variance of each GPS coordinate, m^2 (None: do not fuse GPS).
    """

    def __init__(
        self,
        pose0: tuple[float, float, float],
        *,
        wheelbase: float,
        delta: float,
        r33_window: int,
        r33_floor: float,
        r33_reference: str = "odometry",
        p0_std: tuple[float, float, float] = (0.001, 0.001, 0.001),
        gps_variance: float | None = None,
    ) -> None:
        if r33_reference not in ("odometry", "prediction"):
            raise ConfigurationError(
                f"r33_reference must be 'odometry' or 'prediction', got {r33_reference!r}"
            )
        self._use_prediction = r33_reference == "prediction"
        self.wheelbase = float(wheelbase)
        self._odo = np.array(pose0, dtype=np.float64)
        p0 = np.diag(np.square(np.asarray(p0_std, dtype=np.float64)))
        self.ekf = DiffDriveEKF(wheelbase=wheelbase, delta=delta, x0=self._odo.copy(), P0=p0)
        self.r33 = AdaptiveR33(r33_window, r33_floor)
        self.gps_r = None if gps_variance is None else np.eye(2) * float(gps_variance)
        self._dr = np.zeros(1)
        self._dl = np.zeros(1)

    def step(
        self,
        d_right: float,
        d_left: float,
        compass_yaw: float,
        gps_xy: tuple[float, float] | None = None,
    ) -> FusionStep:
        """Advance by wheel increments (m); fuse the compass yaw (rad, NaN: none) and GPS."""
        self._dr[0] = d_right
        self._dl[0] = d_left
        self._odo = integrate_odometry(self._odo, self._dr, self._dl, wheelbase=self.wheelbase)[0]
        self.ekf.predict(d_right, d_left)
        r33 = math.nan
        accepted = False
        if math.isfinite(compass_yaw):
            ref = float(self.ekf.x[2]) if self._use_prediction else float(self._odo[2])
            r33 = self.r33.update(compass_yaw, ref)
            accepted = bool(self.ekf.update_heading(compass_yaw, r33).accepted)
        if gps_xy is not None and self.gps_r is not None:
            self.ekf.update_position(np.asarray(gps_xy, dtype=np.float64), self.gps_r)
        x = self.ekf.x
        o = self._odo
        return FusionStep(
            (float(o[0]), float(o[1]), float(o[2])),
            (float(x[0]), float(x[1]), float(x[2])),
            float(r33),
            accepted,
        )


@dataclass(frozen=True)
class Recording:
    """Every measurement a run's fusion consumed, with the truth and the settings.

    Row 0 is the start (encoder baseline); rows 1..N are the steps.

    Attributes:
        config: the experiment settings (geometry and filter parameters are taken from it).
        pose0: the initial pose given to both estimators.
        t: (N+1,) times, s.
        ticks_left, ticks_right: (N+1,) raw encoder counters.
        compass_yaw: (N+1,) compass headings, rad (NaN: none).
        gps_xy: (N+1, 2) GPS fixes, m (NaN rows: none).
        truth: (N+1, 3) true poses.
        laser_steps: (K,) rows at which a laser scan was taken.
        laser_ranges: (K, B) ranges, m.
        laser_angles: (B,) beam angles in the robot frame, rad.
        sonar: (N+1, S) sonar ranges, m (S = 0 when the source has no sonars).
        path_points: (M, 2) waypoints of the path driven (one lap), m; ``meta["path_closed"]``
            tells whether it is a loop.
        meta: free-form JSON-able information: ``source``, ``path`` (its name),
            ``completed`` (False when the run hit ``max_time`` before the end of the path).
    """

    config: ExperimentConfig
    pose0: tuple[float, float, float]
    t: FloatArray
    ticks_left: IntArray
    ticks_right: IntArray
    compass_yaw: FloatArray
    gps_xy: FloatArray
    truth: FloatArray
    laser_steps: IntArray
    laser_ranges: FloatArray
    laser_angles: FloatArray
    sonar: FloatArray
    path_points: FloatArray
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = (
        "t",
        "ticks_left",
        "ticks_right",
        "compass_yaw",
        "gps_xy",
        "truth",
        "laser_steps",
        "laser_ranges",
        "laser_angles",
        "sonar",
        "path_points",
    )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def save(self, file: str | os.PathLike[str]) -> None:
        """Write to a ``.npz`` file (numpy's zip of arrays; the header as JSON text)."""
        header = {
            "version": RECORDING_VERSION,
            "config": self.config.to_dict(),
            "pose0": list(self.pose0),
            "meta": self.meta,
        }
        arrays = {name: getattr(self, name) for name in self._ARRAYS}
        with open(file, "wb") as fh:
            np.savez_compressed(fh, header=np.array(json.dumps(header)), **arrays)

    @classmethod
    def load(cls, file: str | os.PathLike[str]) -> Recording:
        """Read a file written by :meth:`save` (ConfigurationError when it is not one)."""
        try:
            with open(file, "rb") as fh:
                z = np.load(fh, allow_pickle=False)
                if not isinstance(z, np.lib.npyio.NpzFile):  # a bare .npy array
                    raise ValueError("not an .npz archive")
                with z:
                    header = json.loads(str(z["header"]))
                    arrays = {name: np.array(z[name]) for name in cls._ARRAYS}
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            # numpy's own wording suggests loading pickles: name the problem, not that advice
            reason = "it holds pickled objects" if "allow_pickle" in str(exc) else str(exc)
            raise ConfigurationError(
                f"{os.fspath(file)!r} is not an mssr recording: {reason}"
            ) from exc
        name = os.fspath(file)
        if not isinstance(header, dict):
            raise ConfigurationError(f"{name!r}: the recording header is not a JSON object")
        if header.get("version") != RECORDING_VERSION:
            raise ConfigurationError(
                f"{name!r}: unsupported recording version {header.get('version')!r}"
            )
        for key in ("pose0", "config"):
            if key not in header:
                raise ConfigurationError(f"{name!r}: the recording header has no {key!r}")
        p = header["pose0"]
        try:
            pose0 = (float(p[0]), float(p[1]), float(p[2]))
            config = ExperimentConfig.from_dict(header["config"])
            meta = dict(header.get("meta", {}))
        except (TypeError, ValueError, KeyError, IndexError) as exc:
            raise ConfigurationError(f"{name!r}: bad recording header: {exc!r}") from exc
        cls._check_shapes(name, arrays)
        return cls(config=config, pose0=pose0, meta=meta, **arrays)

    @staticmethod
    def _check_shapes(name: str, a: dict[str, np.ndarray]) -> None:
        """ConfigurationError naming the first array whose shape does not fit the others."""
        n = a["t"].shape[0] if a["t"].ndim == 1 else -1
        k = a["laser_steps"].shape[0] if a["laser_steps"].ndim == 1 else -1
        b = a["laser_angles"].shape[0] if a["laser_angles"].ndim == 1 else -1
        expected: dict[str, tuple[int | None, ...]] = {
            "t": (n,), "ticks_left": (n,), "ticks_right": (n,), "compass_yaw": (n,),
            "gps_xy": (n, 2), "truth": (n, 3), "laser_steps": (k,),
            "laser_ranges": (k, b), "laser_angles": (b,), "sonar": (n, None),
            "path_points": (None, 2),
        }
        if n < 1:
            raise ConfigurationError(f"{name!r}: the recording has no rows (t has shape "
                                     f"{a['t'].shape})")
        for key, shape in expected.items():
            got = a[key].shape
            if len(got) != len(shape) or any(e is not None and g != e
                                             for g, e in zip(got, shape, strict=True)):
                want = tuple("any" if e is None else e for e in shape)
                raise ConfigurationError(
                    f"{name!r}: array {key!r} has shape {got}, expected {want}"
                )


@dataclass(frozen=True)
class Estimates:
    """The estimators' outputs over a recording: (N+1, 3) poses, r33 and gate verdicts."""

    odometry: FloatArray
    ekf: FloatArray
    r33: FloatArray
    accepted: npt.NDArray[np.bool_]


def fuse(rec: Recording, *, progress: Callable[[int, FusionStep], None] | None = None) -> Estimates:
    """Run :class:`Fusion` over a recording's measurements (what :func:`replay` does)."""
    c = rec.config
    geo = c.geometry
    fusion = Fusion(
        rec.pose0,
        wheelbase=c.wheelbase,
        delta=c.delta,
        r33_window=c.r33_window,
        r33_floor=c.r33_floor,
        r33_reference=c.r33_reference,
        p0_std=c.p0_std,
        gps_variance=c.gps_variance,
    )
    n = len(rec)
    odo = np.empty((n, 3))
    ekf = np.empty((n, 3))
    r33 = np.full(n, np.nan)
    acc = np.zeros(n, dtype=bool)
    odo[0] = ekf[0] = rec.pose0
    for k in range(1, n):
        d_right, d_left = geo.increments(
            int(rec.ticks_left[k - 1]),
            int(rec.ticks_right[k - 1]),
            int(rec.ticks_left[k]),
            int(rec.ticks_right[k]),
            bits=c.encoder_bits,
        )
        g = rec.gps_xy[k]
        gps = (float(g[0]), float(g[1])) if np.all(np.isfinite(g)) else None
        st = fusion.step(d_right, d_left, float(rec.compass_yaw[k]), gps)
        odo[k], ekf[k], r33[k], acc[k] = st.odometry, st.ekf, st.r33, st.accepted
        if progress is not None:
            progress(k, st)
    return Estimates(odo, ekf, r33, acc)


def distance_to_path(xy: FloatArray, points: FloatArray, *, closed: bool) -> FloatArray:
    """Distance of each of the (N, 2) positions to the polyline ``points`` (M, 2), m."""
    p = np.vstack([points, points[:1]]) if closed else points
    a = p[:-1]
    e = p[1:] - a
    len2 = np.sum(e * e, axis=1)
    best = np.full(xy.shape[0], np.inf)
    for start in range(0, xy.shape[0], 512):  # chunks bound the (chunk, M) temporaries
        q = xy[start : start + 512, None, :] - a[None, :, :]
        f = np.clip(np.sum(q * e[None], axis=2) / len2[None, :], 0.0, 1.0)
        d = q - f[:, :, None] * e[None]
        best[start : start + 512] = np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))
    return best


@dataclass(frozen=True)
class Tracking:
    """How closely the robot's true trajectory followed the path (Fig. 11), m."""

    rmse_m: float
    max_m: float

    @classmethod
    def compute(cls, rec: Recording) -> Tracking:
        """From the recording's truth and path."""
        d = distance_to_path(
            rec.truth[:, :2], rec.path_points, closed=bool(rec.meta.get("path_closed", False))
        )
        return cls(float(np.sqrt(np.mean(d * d))), float(np.max(d)))


@dataclass(frozen=True)
class Metrics:
    """Errors of one estimator against the truth (rows 1..N).

    Attributes:
        position_rmse_m: sqrt(mean(dx^2 + dy^2)), m.
        heading_rmse_rad: sqrt(mean(wrap(dtheta)^2)), rad.
        final_position_error_m: distance at the last step, m.
        x_rmse_m, y_rmse_m: per-axis RMSE, m.
        final_x_error_m, final_y_error_m: signed errors at the last step, m.
        final_heading_error_rad: wrapped signed heading error at the last step, rad.
    """

    position_rmse_m: float
    heading_rmse_rad: float
    final_position_error_m: float
    x_rmse_m: float
    y_rmse_m: float
    final_x_error_m: float
    final_y_error_m: float
    final_heading_error_rad: float

    @classmethod
    def compute(cls, estimate: FloatArray, truth: FloatArray) -> Metrics:
        """Metrics of ``estimate`` (N+1, 3) against ``truth`` (N+1, 3)."""
        e = estimate[1:] - truth[1:]
        if e.shape[0] == 0:
            raise ConfigurationError("a run needs at least one step to compute metrics")
        dth = wrap_angles(np.ascontiguousarray(e[:, 2]))
        return cls(
            position_rmse_m=float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
            heading_rmse_rad=float(np.sqrt(np.mean(dth**2))),
            final_position_error_m=float(math.hypot(e[-1, 0], e[-1, 1])),
            x_rmse_m=float(np.sqrt(np.mean(e[:, 0] ** 2))),
            y_rmse_m=float(np.sqrt(np.mean(e[:, 1] ** 2))),
            final_x_error_m=float(e[-1, 0]),
            final_y_error_m=float(e[-1, 1]),
            final_heading_error_rad=float(dth[-1]),
        )

    def to_dict(self) -> dict[str, float]:
        """The metrics as a dict of floats."""
        return asdict(self)


@dataclass(frozen=True)
class ExperimentResult:
    """A finished run: its recording, both estimators' outputs and their metrics."""

    recording: Recording
    estimates: Estimates
    odometry: Metrics
    ekf: Metrics
    wall_time_s: float = 0.0

    @property
    def tracking(self) -> Tracking:
        """How well the true trajectory followed the path."""
        return Tracking.compute(self.recording)

    @classmethod
    def from_estimates(
        cls, rec: Recording, est: Estimates, wall_time_s: float = 0.0
    ) -> ExperimentResult:
        """Score ``est`` against the recording's truth."""
        return cls(
            rec,
            est,
            Metrics.compute(est.odometry, rec.truth),
            Metrics.compute(est.ekf, rec.truth),
            wall_time_s,
        )

    def to_json_dict(self) -> dict[str, Any]:
        """``{"odometry": {...}, "ekf": {...}, "steps", "simulated_time_s", ...}``."""
        rec = self.recording
        return {
            "odometry": self.odometry.to_dict(),
            "ekf": self.ekf.to_dict(),
            "steps": len(rec) - 1,
            "simulated_time_s": float(rec.t[-1] - rec.t[0]),
            "source": rec.meta.get("source", "unknown"),
            "path": rec.meta.get("path", "unknown"),
            "completed": bool(rec.meta.get("completed", True)),
            "steer_by": rec.config.steer_by,
            "path_tracking": asdict(self.tracking),
            "seed": rec.config.seed,
        }

    def table(self) -> str:
        """A text table of RMSE and final errors of x, y, theta for both estimators."""
        rows = [
            ("position RMSE [m]", "position_rmse_m", 1.0),
            ("x RMSE [m]", "x_rmse_m", 1.0),
            ("y RMSE [m]", "y_rmse_m", 1.0),
            ("heading RMSE [deg]", "heading_rmse_rad", 180.0 / math.pi),
            ("final position error [m]", "final_position_error_m", 1.0),
            ("final x error [m]", "final_x_error_m", 1.0),
            ("final y error [m]", "final_y_error_m", 1.0),
            ("final heading error [deg]", "final_heading_error_rad", 180.0 / math.pi),
        ]
        out = [f"{'':28s}{'odometry':>12s}{'EKF':>12s}{'EKF/odo':>10s}"]
        for label, key, scale in rows:
            a = getattr(self.odometry, key) * scale
            b = getattr(self.ekf, key) * scale
            ratio = f"{abs(b) / abs(a):10.3f}" if a != 0 else f"{'-':>10s}"
            out.append(f"{label:28s}{a:12.4f}{b:12.4f}{ratio}")
        rec = self.recording
        tr = self.tracking
        out.append(
            f"true path vs planned (steered by {rec.config.steer_by}): RMS {tr.rmse_m:.4f} m, "
            f"max {tr.max_m:.4f} m"
        )
        out.append(
            f"{len(rec) - 1} steps of {rec.config.dt * 1e3:.0f} ms "
            f"({rec.t[-1] - rec.t[0]:.1f} s simulated, source {rec.meta.get('source', '?')}, "
            f"path {rec.meta.get('path', '?')}, seed {rec.config.seed})"
        )
        return "\n".join(out)


ProgressCallback = Callable[[int, Reading, FusionStep], None]
#: ``(config, pose0, world) -> MeasurementSource``: how :func:`run_experiment` gets its source.
SourceFactory = Callable[[ExperimentConfig, tuple[float, float, float], World], MeasurementSource]


def run_experiment(
    config: ExperimentConfig | None = None,
    *,
    path: Path | None = None,
    source_factory: SourceFactory | None = None,
    progress: ProgressCallback | None = None,
) -> ExperimentResult:
    """Drive ``path`` (default: the rounded rectangle) and score odometry against the EKF.

    The robot follows the path by pure pursuit at the paper's speeds, steered by the live EKF
    estimate (as the paper's robot was "programmed to follow predefined paths"); closed paths
    are driven ``config.laps`` times.

    Args:
        config: the settings (default :class:`ExperimentConfig`).
        path: the path to follow (default :meth:`ExperimentConfig.default_path`).
        source_factory: ``(config, pose0, world) -> MeasurementSource``
            (default :class:`InProcessSource`).
        progress: called after every step with (step, reading, fusion step).
    """
    cfg = config or ExperimentConfig()
    base = path if path is not None else cfg.default_path()
    world = cfg.world()
    route = base.repeated(cfg.laps)
    pose0 = route.start_pose
    follower = PathFollower(route, wheelbase=cfg.wheelbase)
    max_time = cfg.max_time
    if max_time is None:
        max_time = 3.0 * route.length / (0.5 * (follower.cruise_speed + follower.inner_speed)) + 10
    max_steps = math.ceil(max_time / cfg.dt)
    factory: SourceFactory = source_factory or InProcessSource
    geo = cfg.geometry
    fusion = Fusion(
        pose0,
        wheelbase=cfg.wheelbase,
        delta=cfg.delta,
        r33_window=cfg.r33_window,
        r33_floor=cfg.r33_floor,
        r33_reference=cfg.r33_reference,
        p0_std=cfg.p0_std,
        gps_variance=cfg.gps_variance,
    )
    t0 = time.perf_counter()
    source = factory(cfg, pose0, world)
    try:
        bits = int(source.encoder_bits)
        if bits != cfg.encoder_bits:  # the recording states the counters it really holds
            cfg = replace(cfg, encoder_bits=bits)
        first = source.reset()
        readings = [first]
        steps: list[FusionStep] = []
        est = pose0
        prev = first
        for k in range(1, max_steps + 1):
            v_right, v_left = follower.command(est)
            if follower.done:
                break
            r = source.step(v_right, v_left)
            d_right, d_left = geo.increments(
                prev.ticks_left, prev.ticks_right, r.ticks_left, r.ticks_right, bits
            )
            st = fusion.step(d_right, d_left, r.compass_yaw, r.gps_xy)
            readings.append(r)
            steps.append(st)
            est = st.ekf if cfg.steer_by == "ekf" else st.odometry
            prev = r
            if progress is not None:
                progress(k, r, st)
        laser_angles = source.laser_angles
        source_name = str(source.name)
    finally:
        source.close()
    meta = {
        "source": source_name,
        "path": base.name,
        "path_closed": base.closed,
        "completed": bool(follower.done),
    }
    rec = _recording(cfg, pose0, readings, laser_angles, meta, base.points)
    n = len(readings)
    odo = np.empty((n, 3))
    ekf = np.empty((n, 3))
    r33 = np.full(n, np.nan)
    acc = np.zeros(n, dtype=bool)
    odo[0] = ekf[0] = pose0
    for k, st in enumerate(steps, start=1):
        odo[k], ekf[k], r33[k], acc[k] = st.odometry, st.ekf, st.r33, st.accepted
    return ExperimentResult.from_estimates(
        rec, Estimates(odo, ekf, r33, acc), time.perf_counter() - t0
    )


def _recording(
    cfg: ExperimentConfig,
    pose0: tuple[float, float, float],
    readings: list[Reading],
    laser_angles: FloatArray | None,
    meta: dict[str, Any],
    path_points: FloatArray,
) -> Recording:
    scans = [(k, r.laser) for k, r in enumerate(readings) if r.laser is not None]
    beams = 0 if laser_angles is None else int(laser_angles.shape[0])
    return Recording(
        config=cfg,
        pose0=pose0,
        t=np.array([r.t for r in readings], dtype=np.float64),
        ticks_left=np.array([r.ticks_left for r in readings], dtype=np.int64),
        ticks_right=np.array([r.ticks_right for r in readings], dtype=np.int64),
        compass_yaw=np.array([r.compass_yaw for r in readings], dtype=np.float64),
        gps_xy=np.array(
            [r.gps_xy if r.gps_xy is not None else (np.nan, np.nan) for r in readings],
            dtype=np.float64,
        ).reshape(-1, 2),
        truth=np.array([r.truth for r in readings], dtype=np.float64),
        laser_steps=np.array([k for k, _ in scans], dtype=np.int64),
        laser_ranges=np.array([s for _, s in scans], dtype=np.float64).reshape(len(scans), beams),
        laser_angles=(
            np.zeros(0) if laser_angles is None else np.asarray(laser_angles, dtype=np.float64)
        ),
        sonar=np.array(
            [r.sonar if r.sonar is not None else () for r in readings], dtype=np.float64
        ).reshape(len(readings), -1),
        path_points=np.array(path_points, dtype=np.float64),
        meta=meta,
    )


def replay(rec: Recording) -> ExperimentResult:
    """Feed a recording back through the same fusion; returns the scored result."""
    t0 = time.perf_counter()
    est = fuse(rec)
    return ExperimentResult.from_estimates(rec, est, time.perf_counter() - t0)


def laser_map_points(rec: Recording, poses: FloatArray) -> FloatArray:
    """World-frame (P, 2) points of every finite laser return, placed with ``poses`` (N+1, 3)."""
    if rec.laser_steps.shape[0] == 0:
        return np.zeros((0, 2))
    p = poses[rec.laser_steps]
    ang = p[:, 2:3] + rec.laser_angles[None, :]
    r = rec.laser_ranges
    ok = np.isfinite(r)
    x = p[:, 0:1] + r * np.cos(ang)
    y = p[:, 1:2] + r * np.sin(ang)
    return np.column_stack([x[ok], y[ok]])


def laser_occupancy_grid(
    rec: Recording,
    poses: FloatArray,
    *,
    resolution: float = 0.05,
    margin: float = 0.5,
) -> tuple[npt.NDArray[np.uint8], tuple[float, float]]:
    """A 2-D occupancy map of the room from the recorded laser scans placed with ``poses``.

    Every finite return marks its cell as hit; the cells along the beam before it as seen
    free. A cell is drawn occupied (0) when at least half of its observations were hits,
    free (254) below a fifth, 128 in between, and unknown (205) when never observed: the
    ROS ``map_server`` convention.

    Args:
        rec: the recording (its laser scans and room size).
        poses: (N+1, 3) robot poses to place the scans with (the EKF's, say), m and rad.
        resolution: cell size, m.
        margin: map extent beyond the room's walls, m.

    Returns:
        (grid, origin): grid (H, W) uint8 with row 0 at the lowest y; origin (x, y) of the
        lower-left corner of cell (0, 0), m.
    """
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ConfigurationError(f"resolution must be positive, got {resolution!r}")
    if poses.shape != (len(rec), 3):
        raise ConfigurationError(f"poses must have shape ({len(rec)}, 3), got {poses.shape}")
    w, h = rec.config.room
    x0, y0 = -margin, -margin
    nx = math.ceil((w + 2 * margin) / resolution)
    ny = math.ceil((h + 2 * margin) / resolution)
    hits = np.zeros(nx * ny, dtype=np.int64)
    free = np.zeros(nx * ny, dtype=np.int64)
    if rec.laser_steps.shape[0]:
        finite = rec.laser_ranges[np.isfinite(rec.laser_ranges)]
        r_max = float(finite.max()) if finite.size else 0.0
        t = np.arange(0.0, r_max, resolution)

        def cells(px: FloatArray, py: FloatArray) -> npt.NDArray[np.int64]:
            ix = np.floor((px - x0) / resolution).astype(np.int64)
            iy = np.floor((py - y0) / resolution).astype(np.int64)
            inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
            return (iy * nx + ix)[inside]

        for k, ranges in zip(rec.laser_steps, rec.laser_ranges, strict=True):
            px, py, th = poses[k]
            ok = np.isfinite(ranges)
            r = ranges[ok]
            ang = th + rec.laser_angles[ok]
            c, s_ = np.cos(ang), np.sin(ang)
            hits += np.bincount(cells(px + r * c, py + r * s_), minlength=nx * ny)
            before = t[None, :] < (r[:, None] - resolution)
            fx = (px + t[None, :] * c[:, None])[before]
            fy = (py + t[None, :] * s_[:, None])[before]
            free += np.bincount(cells(fx, fy), minlength=nx * ny)
    seen = hits + free
    grid = np.full(nx * ny, 205, dtype=np.uint8)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(seen > 0, hits / np.maximum(seen, 1), 0.0)
    grid[(seen > 0) & (ratio < 0.2)] = 254
    grid[(seen > 0) & (ratio >= 0.2) & (ratio < 0.5)] = 128
    grid[(seen > 0) & (ratio >= 0.5)] = 0
    return grid.reshape(ny, nx), (x0, y0)


def write_laser_map(
    result: ExperimentResult,
    directory: str | os.PathLike[str],
    *,
    resolution: float = 0.05,
    name: str = "laser_map",
) -> list[str]:
    """Write the occupancy map drawn from the EKF poses as ``<name>.pgm`` + ``<name>.yaml``.

    The pair is the ROS ``map_server`` format (binary PGM, row 0 at the top; YAML with the
    resolution in m/cell and the origin of the lower-left pixel in m). No matplotlib needed.
    Returns the two paths (none when the run has no laser scans).
    """
    rec = result.recording
    if rec.laser_steps.shape[0] == 0:
        return []
    grid, (ox, oy) = laser_occupancy_grid(rec, result.estimates.ekf, resolution=resolution)
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    pgm = os.path.join(out_dir, f"{name}.pgm")
    yaml = os.path.join(out_dir, f"{name}.yaml")
    h, w = grid.shape
    with open(pgm, "wb") as fh:
        fh.write(f"P5\n{w} {h}\n255\n".encode("ascii"))
        fh.write(np.ascontiguousarray(grid[::-1]).tobytes())
    with open(yaml, "w", encoding="utf-8") as fh:
        fh.write(
            f"image: {name}.pgm\nresolution: {resolution!r}\norigin: [{ox!r}, {oy!r}, 0.0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
            "# drawn by mssr from the laser scans placed with the EKF poses\n"
        )
    return [pgm, yaml]


def write_figures(result: ExperimentResult, directory: str | os.PathLike[str]) -> list[str]:
    """Write the paper's figures as PNG files into ``directory``; returns their paths.

    ``paths.png`` (Fig. 8/11: true path, odometry, EKF, GPS fixes if any),
    ``deviation.png`` (Fig. 9/10: deviation in x, y and theta over time), ``r33.png`` (the
    adaptive compass variance) and, when the run has laser scans, ``laser_map.png`` (scans
    placed with the EKF poses, and with
    odometry for comparison). Needs matplotlib (ConfigurationError when it is missing).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ConfigurationError(
            "writing figures needs matplotlib: pip install 'mssr[plot]'"
        ) from exc
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    rec = result.recording
    est = result.estimates
    truth = rec.truth
    t = rec.t
    written: list[str] = []

    def save(fig: Any, name: str) -> None:
        p = os.path.join(out_dir, name)
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    fig, ax = plt.subplots(figsize=(7, 5.5))
    xmin, ymin, xmax, ymax = World.rectangle(*rec.config.room).bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1.5)
    ax.plot(truth[:, 0], truth[:, 1], "k-", lw=1.2, label="true path")
    ax.plot(est.odometry[:, 0], est.odometry[:, 1], ".", ms=2, color="tab:red",
            label="odometry alone")
    ax.plot(est.ekf[:, 0], est.ekf[:, 1], "+", ms=3, color="tab:blue", label="EKF with compass")
    fixes = np.all(np.isfinite(rec.gps_xy), axis=1)
    if fixes.any():
        fused = "fused" if rec.config.gps_variance is not None else "not fused"
        ax.plot(rec.gps_xy[fixes, 0], rec.gps_xy[fixes, 1], "x", ms=3, color="tab:green",
                alpha=0.6, label=f"GPS fixes ({fused})")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("True path and its estimates (Fig. 8 / 11)")
    ax.legend(loc="upper right", fontsize=8)
    save(fig, "paths.png")

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = ("x deviation [m]", "y deviation [m]", "heading deviation [deg]")
    for i, axi in enumerate(axes):
        for poses, lab, col in (
            (est.odometry, "odometry", "tab:red"),
            (est.ekf, "EKF", "tab:blue"),
        ):
            d = poses[:, i] - truth[:, i]
            if i == 2:
                d = np.degrees(wrap_angles(np.ascontiguousarray(d)))
            axi.plot(t, d, color=col, lw=1, label=lab)
        axi.axhline(0.0, color="k", lw=0.5)
        axi.set_ylabel(labels[i])
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("Deviation from the true path (Fig. 9 / 10)")
    save(fig, "deviation.png")

    fig, ax = plt.subplots(figsize=(7, 3))
    ax.semilogy(t, est.r33, lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("r33 [rad²]")
    ax.set_title("Adaptive compass variance, eq. (13)")
    save(fig, "r33.png")

    if rec.laser_steps.shape[0]:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), sharex=True, sharey=True)
        for axi, poses, title in ((axes[0], est.ekf, "EKF poses"),
                                  (axes[1], est.odometry, "odometry poses")):
            pts = laser_map_points(rec, poses)
            axi.plot(pts[:, 0], pts[:, 1], ",", color="tab:gray")
            axi.plot(poses[:, 0], poses[:, 1], "-", lw=0.8, color="tab:blue")
            axi.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k--", lw=0.6)
            axi.set_aspect("equal")
            axi.set_title(f"Laser map from {title}")
            axi.set_xlabel("x [m]")
        axes[0].set_ylabel("y [m]")
        save(fig, "laser_map.png")
    return written


def write_trajectory_comparison(
    with_ekf: ExperimentResult,
    without_ekf: ExperimentResult,
    directory: str | os.PathLike[str],
) -> str:
    """Fig. 11: the true trajectories of the robot steered with and without the EKF.

    ``with_ekf`` and ``without_ekf`` are runs of the same path with ``steer_by="ekf"`` and
    ``"odometry"``. Writes ``trajectories.png`` (dots: without the EKF; pluses: with it, as in
    the paper) and returns its path. Needs matplotlib.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ConfigurationError(
            "writing figures needs matplotlib: pip install 'mssr[plot]'"
        ) from exc
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    rec = with_ekf.recording
    fig, ax = plt.subplots(figsize=(7, 5.5))
    xmin, ymin, xmax, ymax = World.rectangle(*rec.config.room).bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1.5)
    p = rec.path_points
    if rec.meta.get("path_closed", False):
        p = np.vstack([p, p[:1]])
    ax.plot(p[:, 0], p[:, 1], "k--", lw=1.0, label="predefined path")
    for res, marker, colour, label in (
        (without_ekf, ".", "tab:red", "without EKF"),
        (with_ekf, "+", "tab:blue", "with EKF"),
    ):
        tr = res.tracking
        t = res.recording.truth
        ax.plot(t[:, 0], t[:, 1], marker, ms=3, color=colour,
                label=f"{label} (RMS off path {tr.rmse_m:.3f} m)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Trajectories along a predefined path with and without EKF (Fig. 11)")
    ax.legend(loc="upper right", fontsize=8)
    path = os.path.join(out_dir, "trajectories.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
