"""The experiment on simulated devices: mssr.robot.Runtime on the simulated clock
(run_on_devices, mssr demo's default run) and the ExperimentConfig -> RobotConfig mapping."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FsPath

import numpy as np
import pytest

from mssr.control import Path
from mssr.experiment import (
    ExperimentConfig,
    ExperimentResult,
    Recording,
    replay,
    robot_config,
    run_on_devices,
)
from mssr.robot.config import GpsDevice, LmsDevice

# An L-shaped drive of ~4.6 m: ~16 s simulated, a few seconds through the device stack.
L_PATH = Path(np.array([[2.0, 1.5], [4.0, 1.5], [5.0, 2.5], [5.0, 3.5]]), name="L")
CONFIG = ExperimentConfig(seed=4, laser_every=5)


@pytest.fixture(scope="module")
def device_run() -> ExperimentResult:
    return run_on_devices(CONFIG, path=L_PATH)


def test_every_device_is_read(device_run: ExperimentResult) -> None:
    rec = device_run.recording
    n = len(rec)
    assert rec.meta == {"source": "devices", "path": "L", "path_closed": False, "completed": True,
                        "stop_reason": "path done"}
    assert rec.config.encoder_bits == 32  # the board's counters, stated in the recording
    assert 130 < n < 200
    # Encoders: counts grow as the wheels turn forward (0.5 m/s max: < 160 ticks a step).
    dl = np.diff(rec.ticks_left)
    assert np.all((dl >= 0) & (dl < 160))
    # Compass: every step after the baseline row, whole tenths of a degree, near the truth.
    assert math.isnan(rec.compass_yaw[0])  # the runtime fuses nothing at the baseline
    assert np.all(np.isfinite(rec.compass_yaw[1:]))
    err = (rec.compass_yaw[1:] - rec.truth[1:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(err)) < math.radians(3.0)
    # Laser: the streamed 181-beam 180 deg scan kept every 5th step, ranges within the room.
    assert list(rec.laser_steps[:3]) == [5, 10, 15]
    assert len(rec.laser_steps) >= (n - 1) // 5 - 2
    assert rec.laser_ranges.shape[1] == 181
    assert rec.laser_angles[0] == pytest.approx(-math.pi / 2)
    assert rec.laser_angles[-1] == pytest.approx(math.pi / 2)
    finite = rec.laser_ranges[np.isfinite(rec.laser_ranges)]
    assert finite.size > 0.9 * rec.laser_ranges.size
    assert np.all((finite > 0) & (finite < 10.0))
    # Sonars: eight ranges per step, +inf beyond 4 m.
    assert rec.sonar.shape == (n, 8)
    s = rec.sonar[np.isfinite(rec.sonar)]
    assert np.all((s > 0) & (s <= 4.0))
    # GPS at 1 Hz, in the world frame, within a few sigma of the truth.
    fixes = np.all(np.isfinite(rec.gps_xy), axis=1)
    assert abs(int(fixes.sum()) - n // 10) <= 2
    d = np.hypot(*(rec.gps_xy[fixes] - rec.truth[fixes, :2]).T)
    assert np.all(d < 8.0)


def test_ekf_beats_odometry_through_the_runtime(device_run: ExperimentResult) -> None:
    assert device_run.ekf.heading_rmse_rad < 0.5 * device_run.odometry.heading_rmse_rad
    assert device_run.ekf.position_rmse_m < device_run.odometry.position_rmse_m
    end = device_run.recording.truth[-1, :2]
    assert math.hypot(end[0] - 5.0, end[1] - 3.5) < 0.15


def test_device_recording_replays_bit_identically(
    device_run: ExperimentResult, tmp_path: FsPath
) -> None:
    f = tmp_path / "dev.npz"
    device_run.recording.save(f)
    again = replay(Recording.load(f))
    np.testing.assert_array_equal(again.estimates.ekf, device_run.estimates.ekf)
    np.testing.assert_array_equal(again.estimates.odometry, device_run.estimates.odometry)
    assert again.to_json_dict() == device_run.to_json_dict()


def test_gps_fusion_and_the_r33_reference_replay_exactly() -> None:
    cfg = dataclasses.replace(CONFIG, gps_variance=2.25, r33_reference="prediction",
                              max_time=6.0)
    run = run_on_devices(cfg, path=L_PATH)
    assert run.recording.config.gps_variance == 2.25
    assert run.recording.config.r33_reference == "prediction"
    assert np.isfinite(run.recording.gps_xy).all(axis=1).sum() >= 4
    again = replay(run.recording)
    np.testing.assert_array_equal(again.estimates.ekf, run.estimates.ekf)
    unfused = replay(dataclasses.replace(
        run.recording, config=dataclasses.replace(run.recording.config, gps_variance=None)))
    assert not np.array_equal(unfused.estimates.ekf, run.estimates.ekf)
    np.testing.assert_array_equal(unfused.estimates.odometry, run.estimates.odometry)


def test_steering_by_odometry_drives_another_trajectory(device_run: ExperimentResult) -> None:
    odo = run_on_devices(dataclasses.replace(CONFIG, steer_by="odometry"), path=L_PATH)
    assert odo.recording.meta["completed"] is True
    a, b = odo.recording.truth, device_run.recording.truth
    m = min(len(a), len(b))
    assert np.max(np.hypot(*(a[:m, :2] - b[:m, :2]).T)) > 0.01
    # steered by odometry, the robot's dead-reckoned pose follows the path's end
    assert math.hypot(odo.estimates.odometry[-1, 0] - 5.0,
                      odo.estimates.odometry[-1, 1] - 3.5) < 0.15


def test_progress_is_called_per_step() -> None:
    seen: list[int] = []
    run = run_on_devices(dataclasses.replace(CONFIG, max_time=2.0), path=L_PATH,
                         progress=lambda k, r, st: seen.append(k))
    assert seen == list(range(1, len(run.recording)))
    assert run.recording.meta["completed"] is False


def test_robot_config_maps_the_experiment() -> None:
    cfg = ExperimentConfig(seed=7, dt=0.05, wheelbase=0.5, wheel_radius=0.06, room=(9.0, 7.0),
                           delta=0.02, r33_window=12, compass_sigma=0.01, gps_variance=1.0)
    rc = robot_config(cfg, (1.0, 2.0, 0.5))
    assert all(d.simulated for d in rc.devices)
    assert [d.name for d in rc.devices] == ["board", "gps", "lms"]
    assert rc.loop.period == pytest.approx(0.05)
    assert rc.robot.wheelbase == 0.5
    assert rc.robot.wheel_diameter == pytest.approx(0.12)
    assert rc.robot.initial_pose == (1.0, 2.0, 0.5)
    assert (rc.sim.seed, rc.sim.room) == (7, (9.0, 7.0))
    assert (rc.noise.delta, rc.noise.r33_window, rc.noise.compass_std) == (0.02, 12, 0.01)
    assert rc.noise.gps_variance == 1.0
    gps = next(d for d in rc.devices if isinstance(d, GpsDevice))
    assert (gps.mount.x, gps.mount.y) == (0.0, 0.0)  # the fix is the robot's position
    lms = next(d for d in rc.devices if isinstance(d, LmsDevice))
    assert lms.stream
    assert (lms.angle_deg, lms.resolution_deg) == (180, 1.0)
    no_laser = robot_config(dataclasses.replace(cfg, laser_every=0), (0.0, 0.0, 0.0))
    assert [d.name for d in no_laser.devices] == ["board", "gps"]
