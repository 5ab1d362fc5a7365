"""The paper's localisation experiment (Section IV): odometry alone against the EKF with compass.

The pieces, each usable on its own (each in its own module):

* :class:`ExperimentConfig` (``config``): every parameter (robot, noise, filter), with the
  paper's values as defaults (dT = 100 ms, 0.3 / 0.05 m/s wheel speeds, 500 ticks per
  revolution, 0.1 deg compass resolution, delta = 0.01).
* A *measurement source* (:class:`~mssr.control.source.MeasurementSource`): something that
  takes wheel speed commands and returns what the sensors report after each step.
  :class:`InProcessSource` (``sources``) simulates the sensors directly from the
  :class:`~mssr.sim.robot.SimulatedRobot`.
* :func:`run_on_devices` (``devices``): the run on simulated devices (``mssr demo``'s
  default) through :class:`mssr.robot.Runtime`, the runtime a real robot runs, on the
  simulated clock; :func:`robot_config` maps an :class:`ExperimentConfig` onto the paper's
  all-simulated :class:`~mssr.robot.config.RobotConfig`.
* The estimators are :class:`mssr.fusion.pipeline.Fusion` (odometry, the EKF with the
  compass and the adaptive r33 of eq. (13)); the steering is
  :class:`mssr.control.follower.PathFollower`.
* :class:`Recording` (``recording``): every measurement the fusion consumed (raw encoder
  counts, compass yaw, optional GPS and laser) plus the truth, saved as ``.npz``.
* :func:`run_experiment` and :func:`replay` (``run``): the loop (path follower -> source ->
  fusion -> recording) and its replay, returning an :class:`ExperimentResult` with
  :class:`Metrics` for both estimators and a text table (``metrics``).
* :func:`write_laser_map` (``laser_map``) and :func:`write_figures` (``figures``): the
  occupancy map and the paper's Fig. 8-11 (matplotlib, optional).

Units: metres, seconds, radians, REP-103 (x east/forward, yaw counter-clockwise from east).
"""

from __future__ import annotations

from mssr.experiment.config import ExperimentConfig
from mssr.experiment.devices import robot_config, run_on_devices
from mssr.experiment.figures import draw_figures, write_figures, write_trajectory_comparison
from mssr.experiment.laser_map import (
    laser_map_points,
    laser_occupancy_grid,
    write_laser_map,
)
from mssr.experiment.metrics import (
    Estimates,
    ExperimentResult,
    Metrics,
    Tracking,
    distance_to_path,
)
from mssr.experiment.recording import RECORDING_VERSION, Recording
from mssr.experiment.run import (
    ProgressCallback,
    fuse,
    fuse_reading,
    replay,
    run_experiment,
)
from mssr.experiment.sources import InProcessSource, SourceFactory

__all__ = [
    "RECORDING_VERSION",
    "Estimates",
    "ExperimentConfig",
    "ExperimentResult",
    "InProcessSource",
    "Metrics",
    "ProgressCallback",
    "Recording",
    "SourceFactory",
    "Tracking",
    "distance_to_path",
    "draw_figures",
    "fuse",
    "fuse_reading",
    "laser_map_points",
    "laser_occupancy_grid",
    "replay",
    "robot_config",
    "run_experiment",
    "run_on_devices",
    "write_figures",
    "write_laser_map",
    "write_trajectory_comparison",
]
