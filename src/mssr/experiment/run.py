"""The experiment's loop: path follower -> source -> fusion -> recording, and its replay."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

from mssr.control.follower import PathFollower
from mssr.control.path import Path
from mssr.control.source import Reading
from mssr.experiment.config import ExperimentConfig
from mssr.experiment.metrics import Estimates, ExperimentResult
from mssr.experiment.recording import Recording
from mssr.experiment.sources import InProcessSource, SourceFactory
from mssr.fusion.pipeline import Fusion, FusionStep
from mssr.kinematics import DiffDriveGeometry

__all__ = ["ProgressCallback", "fuse", "fuse_reading", "max_time", "replay", "run_experiment"]

#: called after every step of a live run with (step, reading, fusion step)
ProgressCallback = Callable[[int, Reading, FusionStep], None]


def fuse_reading(
    fusion: Fusion, geometry: DiffDriveGeometry, bits: int, prev: Reading, r: Reading
) -> FusionStep:
    """One fusion step from two consecutive readings: the wheel increments between their
    encoder counters (``bits`` wide), the compass and the GPS fix of ``r``."""
    d_right, d_left = geometry.increments(
        prev.ticks_left, prev.ticks_right, r.ticks_left, r.ticks_right, bits
    )
    return fusion.step(d_right, d_left, r.compass_yaw, r.gps_xy)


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
    max_steps = math.ceil(max_time(cfg, follower) / cfg.dt)
    factory: SourceFactory = source_factory or InProcessSource
    geo = cfg.geometry
    fusion = cfg.fusion(pose0)
    t0 = time.perf_counter()
    source = factory(cfg, pose0, world)
    try:
        bits = int(source.encoder_bits)
        if bits != cfg.encoder_bits:  # the recording states the counters it really holds
            cfg = replace(cfg, encoder_bits=bits)
        prev = source.reset()
        readings = [prev]
        steps: list[FusionStep] = []
        est = pose0
        for k in range(1, max_steps + 1):
            v_right, v_left = follower.command(est)
            if follower.done:
                break
            r = source.step(v_right, v_left)
            st = fuse_reading(fusion, geo, bits, prev, r)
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
    rec = Recording.from_readings(
        cfg, pose0, readings, laser_angles=laser_angles, path_points=base.points, meta=meta
    )
    return ExperimentResult.from_estimates(
        rec, Estimates.from_steps(pose0, steps), time.perf_counter() - t0
    )


def max_time(config: ExperimentConfig, follower: PathFollower) -> float:
    """The run's limit of simulated time, s: ``config.max_time``, or 3x the nominal time of
    the follower's path at its mean wheel speed plus 10 s."""
    if config.max_time is not None:
        return config.max_time
    return 3.0 * follower.length / (0.5 * (follower.cruise_speed + follower.inner_speed)) + 10


def fuse(rec: Recording, *, progress: Callable[[int, FusionStep], None] | None = None) -> Estimates:
    """Run the configured :class:`Fusion` over a recording's measurements (what
    :func:`replay` does)."""
    c = rec.config
    geo = c.geometry
    fusion = c.fusion(rec.pose0)
    steps: list[FusionStep] = []
    prev = rec.reading(0)
    for k in range(1, len(rec)):
        r = rec.reading(k)
        st = fuse_reading(fusion, geo, c.encoder_bits, prev, r)
        steps.append(st)
        prev = r
        if progress is not None:
            progress(k, st)
    return Estimates.from_steps(rec.pose0, steps)


def replay(rec: Recording) -> ExperimentResult:
    """Feed a recording back through the same fusion; returns the scored result."""
    t0 = time.perf_counter()
    est = fuse(rec)
    return ExperimentResult.from_estimates(rec, est, time.perf_counter() - t0)
