"""The experiment on simulated devices: the demo's run through :class:`mssr.robot.Runtime`.

:func:`run_on_devices` is ``mssr demo``'s default run (``--source devices``): the runtime a
real robot runs (the real drivers over virtual serial pairs, the runtime's control loop),
on the simulated rig's clock, with the experiment's own filter (:meth:`ExperimentConfig.fusion`)
and room (:meth:`ExperimentConfig.world`). Each cycle becomes one row of the demo's
:class:`~mssr.experiment.recording.Recording`; :func:`~mssr.experiment.run.replay`
of it reproduces the run's estimates exactly. :func:`robot_config` is the mapping of an
:class:`ExperimentConfig` onto the paper's :class:`~mssr.robot.config.RobotConfig` with
every device simulated.

``recording`` records (or serves live) the run through the runtime's own publisher
(:class:`mssr.record.RuntimePublisher`: the topics and frames of ``mssr run``, the
experiment's fusion settings as metadata), and adds the exact measurement table at the end
(:func:`mssr.experiment.recorder.experiment_metadata`) so ``mssr replay`` scores the run
bit for bit; a run stopped early (:meth:`mssr.robot.Runtime.request_stop`, e.g. on SIGINT)
keeps and finishes what it recorded.

Units: metres, seconds, radians, REP-103.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mssr.control.follower import PathFollower
from mssr.control.path import Path
from mssr.control.source import Reading
from mssr.errors import MssrError
from mssr.experiment.config import ExperimentConfig
from mssr.experiment.metrics import Estimates, ExperimentResult
from mssr.experiment.recording import Recording
from mssr.experiment.run import ProgressCallback, max_time
from mssr.fusion.pipeline import FusionStep
from mssr.robot.config import GpsDevice, LmsDevice, Mount, RobotConfig, paper_config

if TYPE_CHECKING:
    from mssr.messages import LaserScan
    from mssr.record.replay import FusionSettings
    from mssr.record.writer import Recorder
    from mssr.robot.loop import Runtime
    from mssr.robot.outputs import CycleRecord

#: ``recording(runtime, settings)``: the context to run in, giving the recorder the
#: runtime's publisher writes to (None: nothing recorded), e.g.
#: :func:`mssr.commands._recording.runtime_recording`
RecordingFactory = Callable[["Runtime", "FusionSettings"],
                            AbstractContextManager["Recorder | None"]]

__all__ = ["RecordingFactory", "robot_config", "run_on_devices"]

FloatArray = npt.NDArray[np.float64]

#: the width of the simulated board's encoder counters (the MSSR motor controllers')
_BOARD_ENCODER_BITS = 32


def robot_config(config: ExperimentConfig, pose0: tuple[float, float, float]) -> RobotConfig:
    """The paper's robot (board, GPS, LMS) with every device simulated, set up as
    ``config``: its geometry, period, seed, room, compass noise and filter settings; the
    robot starts at ``pose0`` (x, y m, theta rad). The GPS antenna sits at the robot's
    centre (the experiment's fusion takes a fix as the robot's position); the LMS streams
    its 180 deg / 1 deg scans (it is left out with ``laser_every = 0``)."""
    base = paper_config().all_simulated()
    devices = []
    for d in base.devices:
        if isinstance(d, GpsDevice):
            d = dataclasses.replace(d, mount=Mount(z=d.mount.z))
        elif isinstance(d, LmsDevice):
            if not config.laser_every:
                continue
            d = dataclasses.replace(d, stream=True, angle_deg=180, resolution_deg=1.0)
        devices.append(d)
    return dataclasses.replace(
        base,
        loop=dataclasses.replace(base.loop, rate_hz=1.0 / config.dt),
        robot=dataclasses.replace(
            base.robot,
            wheel_diameter=2.0 * config.wheel_radius,
            wheelbase=config.wheelbase,
            ticks_per_rev=config.ticks_per_rev,
            gear_ratio=config.gear_ratio,
            initial_pose=(float(pose0[0]), float(pose0[1]), float(pose0[2])),
        ),
        sim=dataclasses.replace(
            base.sim, seed=config.seed, room=config.room,
            compass_noise_std=config.compass_noise_std,
        ),
        noise=dataclasses.replace(
            base.noise, delta=config.delta, r33_window=config.r33_window,
            compass_std=config.compass_sigma,
            gps_variance=0.0 if config.gps_variance is None else config.gps_variance,
        ),
        devices=tuple(devices),
    )


def run_on_devices(
    config: ExperimentConfig | None = None,
    *,
    path: Path | None = None,
    progress: ProgressCallback | None = None,
    recording: RecordingFactory | None = None,
) -> ExperimentResult:
    """Drive ``path`` (default: the rounded rectangle, ``config.laps`` laps when closed)
    through :class:`mssr.robot.Runtime` on simulated devices and score it.

    The runtime runs ``config.fusion`` (the experiment's filter, ``r33_reference`` and
    ``gps_variance`` included) in ``config.world()``, steers by ``config.steer_by``, on the
    simulated clock paced by ``config.realtime_factor`` (0: flat out); the run lasts until
    the path is done or :func:`~mssr.experiment.run.max_time` of simulated time.
    Every ``laser_every``-th cycle keeps the newest LMS scan. ``progress`` is called after
    every cycle from the second with (step, reading, fusion step). ``recording``: see the
    module docstring; the result's ``recording.meta["stop_reason"]`` says how the run
    ended (``"path done"``, ``"duration"``, or what stopped it).
    """
    from mssr.experiment.recorder import (
        EXPERIMENT_METADATA,
        experiment_metadata,
        experiment_settings,
    )
    from mssr.robot.loop import Runtime

    cfg = config or ExperimentConfig()
    base = path if path is not None else cfg.default_path()
    route = base.repeated(cfg.laps)
    pose0 = route.start_pose
    limit = max_time(cfg, PathFollower(route, wheelbase=cfg.wheelbase))
    cfg = dataclasses.replace(cfg, encoder_bits=_BOARD_ENCODER_BITS)
    fusion = cfg.fusion(pose0)
    readings: list[Reading] = []
    steps: list[FusionStep] = []
    angles: list[FloatArray] = []
    holder: list[Runtime] = []
    latest: list[LaserScan | None] = [None, None]  # the newest scan, the last one kept
    stamps: list[int] = []  # each row's stamp on the loop's clock, ns (as the publisher's)
    scans_seen = [0, -1]  # scans handed on so far, the index of the newest
    kept: list[int] = []  # the index of each kept scan among them

    def publish(record: CycleRecord) -> None:
        if record.board is None:  # no board poll: no row (the encoders give the time base)
            return
        rt = holder[0]
        k = len(readings)
        if record.scan is not None:
            latest[0] = record.scan
            scans_seen[1] = scans_seen[0]
            scans_seen[0] += 1
        laser = None
        scan = latest[0]
        if (cfg.laser_every and k % cfg.laser_every == 0 and scan is not None
                and scan is not latest[1]):
            latest[1] = scan
            kept.append(scans_seen[1])
            laser = np.asarray(scan.ranges, dtype=np.float64)
            if not angles:
                angles.append(scan.angle_min + scan.angle_increment
                              * np.arange(laser.shape[0], dtype=np.float64))
        gps_xy = None
        if record.gps is not None and k > 0:
            gps_xy = rt.gps_position(record.gps)
        ticks = record.board.ticks
        r = Reading(
            t=record.t, ticks_left=int(ticks.left), ticks_right=int(ticks.right),
            compass_yaw=math.nan if record.compass_yaw is None else float(record.compass_yaw),
            truth=record.truth, gps_xy=gps_xy, laser=laser,
            sonar=None if record.board.sonar is None else record.board.sonar.distances,
        )
        readings.append(r)
        stamps.append(round(rt.clock.now() * 1e9))
        if k > 0:
            st = FusionStep(record.odometry, record.pose, record.compass_r33,
                            record.compass_accepted)
            steps.append(st)
            if progress is not None:
                progress(k, r, st)

    t0 = time.perf_counter()
    pace = cfg.realtime_factor if cfg.realtime_factor > 0 else None
    settings = experiment_settings(cfg, pose0)
    with Runtime(
        robot_config(cfg, pose0), path=route, publishers=[publish], simulated_clock=True,
        pace=pace, fusion=fusion, steer_by=cfg.steer_by, sim_world=cfg.world(),
    ) as rt:
        holder.append(rt)
        with (contextlib.nullcontext(None) if recording is None
              else recording(rt, settings)) as recorder:
            summary = None
            try:
                summary = rt.run(limit)
            finally:  # however the run ended: the table of what it measured, in the file
                stop = summary.stop_reason if summary is not None else rt.stop_reason
                meta = {
                    "source": "devices",
                    "path": base.name,
                    "path_closed": base.closed,
                    "completed": stop == "path done",
                    "stop_reason": stop or "error",
                }
                rec = Recording.from_readings(
                    cfg, pose0, readings, laser_angles=angles[0] if angles else None,
                    path_points=base.points, meta=meta,
                )
                if recorder is not None and steps:  # (no step: nothing to score)
                    recorder.metadata(EXPERIMENT_METADATA, experiment_metadata(
                        rec, recorder.time_offset_ns, stamps_ns=stamps, laser_scans=kept))
    if not steps:
        raise MssrError(f"the run stopped ({meta['stop_reason']}) before its first step")
    return ExperimentResult.from_estimates(
        rec, Estimates.from_steps(pose0, steps), time.perf_counter() - t0
    )
