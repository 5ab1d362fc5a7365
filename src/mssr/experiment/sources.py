"""Where the experiment's measurements come from.

A source is a :class:`~mssr.control.source.MeasurementSource`: it takes wheel speed
commands and returns what the sensors report after each step. :class:`InProcessSource`
simulates the sensors directly from the :class:`~mssr.sim.robot.SimulatedRobot`;
the run on simulated devices goes through :class:`mssr.robot.Runtime` instead
(:func:`mssr.experiment.devices.run_on_devices`). A :data:`SourceFactory` makes a source
for a run.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from mssr.control.source import MeasurementSource, Reading
from mssr.experiment.config import ExperimentConfig
from mssr.sim.robot import SimClock
from mssr.sim.world import World
from mssr.units import bearing_deg_to_yaw, yaw_to_bearing_deg

__all__ = ["InProcessSource", "SourceFactory", "compass_tenths"]

FloatArray = npt.NDArray[np.float64]

#: ``(config, pose0, world) -> MeasurementSource``: how
#: :func:`~mssr.experiment.run_experiment` gets its source.
SourceFactory = Callable[[ExperimentConfig, tuple[float, float, float], World], MeasurementSource]


def compass_tenths(yaw: float) -> float:
    """``yaw`` (rad, REP-103) quantised to a compass's 0.1 deg bearing steps, rad."""
    tenths = round(yaw_to_bearing_deg(yaw) * 10.0) % 3600
    return bearing_deg_to_yaw(tenths / 10.0)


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
        self.robot = config.robot(pose0, world)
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
        yaw = compass_tenths(s.theta + float(self._rng.normal(0.0, c.compass_noise_std)))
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
        self.robot.set_wheel_rates(
            v_right / c.wheel_radius * (1.0 + float(e[0])),
            v_left / c.wheel_radius * (1.0 + float(e[1])),
        )
        self.robot.advance(self.clock.dt)
        self.clock.tick()
        self._step += 1
        return self._read()

    def close(self) -> None:
        """Nothing to release (present for the :class:`MeasurementSource` protocol)."""
